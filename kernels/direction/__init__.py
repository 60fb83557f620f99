"""The direction task's own kernels: goal sampling, the progress reward, the observation."""
