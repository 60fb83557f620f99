"""The dodge-ball task's own kernels: ball respawn, hit detection, the ball's observation."""
