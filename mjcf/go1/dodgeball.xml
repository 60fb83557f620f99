<!-- The Go1 plus the ball of mjcf/dodgeball.xml: gravity compensated (gravcomp) on an undamped free
     joint, so between contacts it flies in a straight line at constant speed. Go1 geoms are
     contype 1 / conaffinity 0; the ball has both bits, so it collides with every Go1 geom and the
     floor. Its radius is set where the model is compiled. -->
<mujoco model="go1_dodgeball">
  <include file="go1.xml"/>
  <worldbody>
    <body name="ball" pos="0 -5 0.3" gravcomp="1">
      <freejoint name="ball_root"/>
      <geom name="ball_geom" type="sphere" size="0.15" mass="0.5" contype="1" conaffinity="1"
            margin="0" rgba="0.9 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
