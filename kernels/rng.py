"""Per-world random streams: one uint32 Warp RNG state per world, advanced in place."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _seed_worlds(
  # In:
  seed: int,
  # Out:
  rng_out: wp.array(dtype=wp.uint32),
):
  worldid = wp.tid()
  rng_out[worldid] = wp.rand_init(seed, worldid)


def seed_worlds(rng: wp.array, seed: int):
  """Starts world w's stream at offset w of ``seed`` (in [0, 2**32)), so a seed reproduces a
  whole batch. Seeds past 2**31 pass as their int32 bit pattern: every uint32 seed is its own."""
  seed = int(seed)
  wp.launch(_seed_worlds, dim=rng.shape[0], inputs=[seed - 2**32 if seed >= 2**31 else seed], outputs=[rng],
            device=rng.device)  # fmt: skip
