"""rsl_rl over the batched envs: ``OnPolicyRunner(RslRlVecEnv("DodgeBall-v0", num_envs=4096,
device="cuda"), train_cfg, device="cuda").learn(...)``. Needs ``pip install wdodge[rsl_rl]``."""

import torch

from wdodge.envs import make
from wdodge.learners import FAULT_FLAGS, ended_metrics, require

_rsl_env = require("rsl_rl.env", "rsl_rl")
_tensordict = require("tensordict", "rsl_rl")


class RslRlVecEnv(_rsl_env.VecEnv):
  """All worlds of a wdodge task as an ``rsl_rl.env.VecEnv`` (rsl-rl-lib 5 and 6).

  Observations are a TensorDict with one group, ``obs_group`` ("policy", which rsl_rl's
  default ``obs_groups`` resolve for actor and critic), (N, obs_size). ``step`` returns
  dones (N,) long = terminated | truncated, and extras with ``time_outs`` (N,) (truncated:
  PPO and SAC bootstrap these), ``final_obs`` (the TensorDict of the episode's last obs
  where it ended, SAC's next obs there), the fault flags (N,) bool of ``FAULT_FLAGS``, and
  ``log``: the episode metrics (``Episode/return``, ``Episode/length``, task metrics,
  ``Episode/bad_reset``) of the worlds that ended, which rsl_rl's logger averages. A bad
  world (``bad_reset``) is done but not timed out: its last obs is all zeros, and neither
  PPO nor SAC bootstraps from it.

  Attributes:
    env: the native batched env.
    episode_length_buf: (N,) the env steps taken in each world's current episode; writing
      it (``init_at_random_ep_len``) restarts each world's step counter from the values given.
  """

  def __init__(self, task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0,
               obs_group: str = "policy", **config):  # fmt: skip
    self.env = make(task, num_worlds=num_envs, device=device, seed=seed, **config)
    self.num_envs = num_envs
    self.num_actions = self.env.action_size
    self.device = self.env.device
    self.cfg = self.env.config
    self.obs_group = obs_group
    self._obs = self._observations(self.env.reset())

  @property
  def max_episode_length(self) -> int:
    return self.env.max_episode_steps

  @property
  def episode_length_buf(self) -> torch.Tensor:
    return self.env.step_count.clone()

  @episode_length_buf.setter
  def episode_length_buf(self, value: torch.Tensor):
    state = self.env.get_state()
    state["step_count"] = torch.as_tensor(value, device=self.device).to(state["step_count"].dtype)
    self.env.set_state(state)

  def _observations(self, obs: torch.Tensor):
    return _tensordict.TensorDict({self.obs_group: obs.clone()}, batch_size=[self.num_envs], device=self.device)

  def get_observations(self):
    return self._obs

  def reset(self, seed: int | None = None):
    self._obs = self._observations(self.env.reset(seed=seed))
    return self._obs, {}

  def step(self, actions: torch.Tensor):
    obs, reward, terminated, truncated, info = self.env.step(actions)
    self._obs = self._observations(obs)
    ended, bad = info["done"], info["bad_reset"]
    log = {}
    if bool(ended.any()):
      metrics = {**ended_metrics(info, ended), "bad_reset": bad[ended]}
      log = {f"Episode/{k}": v.float() for k, v in metrics.items()}
    extras = {
      "time_outs": truncated & ~bad, "final_obs": self._observations(info["final_obs"]), "log": log,
      **{flag: info[flag].clone() for flag in FAULT_FLAGS},
    }  # fmt: skip
    return self._obs, reward.clone(), (terminated | truncated).long(), extras
