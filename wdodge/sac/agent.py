"""The SAC learner: networks, optimisers, temperature and the update step.

Haarnoja et al. 2018b ("Soft Actor-Critic Algorithms and Applications", arXiv:1812.05905),
Algorithm 1 with automatic entropy tuning: per gradient step, one critic step on the soft
Bellman residual, one actor step, one temperature step and a Polyak update of the target
critics.
"""

import contextlib
import copy
import dataclasses
import math
from typing import Literal

import torch
from torch import nn

from wdodge.checks import check, check_bools, check_counts, check_float32, is_finite, is_int, plain_fields
from wdodge.sac import distributed, losses
from wdodge.sac.networks import Actor, FusedTwinQ, TwinQ
from wdodge.sac.normalizer import RunningNormalizer
from wdodge.sac.replay import Batch

# Bounds that turn a typo into an error rather than an allocation failure or a run that never ends.
MAX_WIDTH = 65536  # a hidden layer: two of them are 16 GiB of float32 weights
MAX_UTD = 100.0  # updates per env sample (the paper's 0.1)
MAX_N_STEP = 1000  # transitions summed into one (an episode's length)


@dataclasses.dataclass(frozen=True)
class SACConfig:
  """Learner hyperparameters.

  Networks and optimisation default to Haarnoja et al. 2018b, Table 1; the update ratio
  to the hierarchical paper's protocol (200 updates per 2,000 env samples).
  """

  hidden_sizes: tuple[int, ...] = (256, 256)
  """Hidden layer widths of the actor and of each critic."""
  actor_lr: float = 3e-4
  """Adam learning rate of the actor."""
  critic_lr: float = 3e-4
  """Adam learning rate of the twin critics."""
  alpha_lr: float = 3e-4
  """Adam learning rate of log(alpha)."""
  discount: float = 0.99
  """Discount gamma per transition of this learner (per high-level step for the high level)."""
  tau: float = 0.005
  """Polyak rate of the target critics: target <- (1 - tau) target + tau online."""
  batch_size: int = 256
  """Transitions per gradient update."""
  buffer_size: int = 1_000_000
  """Replay capacity in transitions (must hold at least one env step of every world)."""
  utd_ratio: float = 0.1
  """Gradient updates per env sample (one world step); 0.1 is the paper's 200 per 2,000."""
  learning_starts: int = 10_000
  """Env samples of uniform random actions before the first update."""
  init_alpha: float = 1.0
  """Initial entropy temperature alpha."""
  target_entropy: float | None = None
  """Entropy target H_target of eq. 18; None means -action_size."""
  normalize_obs: bool = True
  """Normalise observations by running statistics (stored with checkpoints)."""
  compile: bool = False
  """torch.compile the loss computations of the update step."""
  cuda_graph: bool = False
  """Replay the update step (replay sample included) as a captured CUDA graph; CUDA only.
  docs/results.md measures it against eager and torch.compile."""
  cuda_graph_collect: bool = False
  """Replay the collector's torch work around each env step (acting, then the replay write,
  normaliser and episode sums) as two captured CUDA graphs (wdodge.sac.capture): the same
  transitions and statistics with no host sync and a handful of launches a step. CUDA only;
  the env must return tensors that keep their addresses (wdodge envs do)."""
  precision: Literal["float32", "tf32", "bf16"] = "float32"
  """Arithmetic of the networks in the update: "float32" (full precision), "tf32" (float32
  matmuls on TF32 tensor cores, CUDA only) or "bf16" (torch.autocast to bfloat16; losses,
  log-probs and optimiser states stay float32). Acting is float32 always."""
  fused_critic: bool = False
  """Run the twin critics as one network of stacked weights (networks.FusedTwinQ): the same
  Q values and updates, half the launches. Checkpoints keep the two-critic layout either way."""
  n_step: int = 1
  """Transitions of a world summed into one replay transition (nstep.NStepWriter): the critic
  regresses on n discounted rewards and gamma^n V(s_t+n). 1 is the paper's one-step SAC."""
  overlap_updates: bool = False
  """Run each env step's collection on one CUDA stream beside the updates owed after the
  step before on another (wdodge.sac.overlap): the same updates per env sample, the acting
  policy at most one update phase old. CUDA only, one process (no torchrun), not with
  cuda_graph_collect."""

  def __post_init__(self):
    plain_fields(self)  # NumPy scalars as Python numbers: the checks and JSON take them
    sizes = self.hidden_sizes
    ok = isinstance(sizes, (tuple, list)) and len(sizes) >= 1 and all(is_int(h) and 1 <= h <= MAX_WIDTH for h in sizes)
    check(ok, "hidden_sizes", f"a non-empty tuple of ints in [1, {MAX_WIDTH:,}]", sizes)
    for name in ("actor_lr", "critic_lr", "alpha_lr", "utd_ratio", "init_alpha"):
      value = getattr(self, name)
      check(is_finite(value) and value > 0, name, "a finite float > 0", value)
      check_float32(name, value)
    check(self.utd_ratio <= MAX_UTD, "utd_ratio", f"a finite float in (0, {MAX_UTD}] (updates per env sample)",
          self.utd_ratio)  # fmt: skip
    check(is_finite(self.discount) and 0.0 <= self.discount <= 1.0, "discount", "in [0, 1]", self.discount)
    check(is_finite(self.tau) and 0.0 < self.tau <= 1.0, "tau", "in (0, 1]", self.tau)
    check_counts(self, "batch_size", "buffer_size", int32=True)
    check(self.batch_size <= self.buffer_size, "batch_size", f"<= buffer_size ({self.buffer_size:,})", self.batch_size)
    check(is_int(self.n_step) and 1 <= self.n_step <= MAX_N_STEP, "n_step", f"an int in [1, {MAX_N_STEP}]", self.n_step)
    check(is_int(self.learning_starts) and self.learning_starts >= 0, "learning_starts", "an int >= 0",
          self.learning_starts)  # fmt: skip
    entropy = self.target_entropy
    check(entropy is None or is_finite(entropy), "target_entropy", "a finite float or None", entropy)
    check(self.precision in ("float32", "tf32", "bf16"), "precision", "'float32', 'tf32' or 'bf16'", self.precision)
    check_bools(self, "normalize_obs", "compile", "cuda_graph", "cuda_graph_collect", "fused_critic", "overlap_updates")
    # Before torch's per-capture RNG states, every graph drawing from the default generator reads
    # one offset tensor that each replay rewrites: two graphs replayed on two streams would race on it.
    check(not (self.overlap_updates and self.cuda_graph_collect), "cuda_graph_collect",
          "False with overlap_updates (a captured collection and update would share the RNG's offset tensor)",
          self.cuda_graph_collect)  # fmt: skip


HEALTH = ("losses", "gradients", "parameters")  # what SAC.update's "nonfinite" metric flags, in order


def _apply_gradients(*steps: tuple[torch.optim.Optimizer, torch.Tensor, list[nn.Parameter]]) -> torch.Tensor:
  """One optimiser step per (optimizer, loss, params), each on loss w.r.t. params only, with
  the gradients of all of them averaged across data-parallel ranks first (one all_reduce);
  returns the largest gradient magnitude (a device scalar, NaN where any gradient is NaN).

  autograd.grad leaves every other leaf alone: under the actor loss the backward pass
  flows through the critics to the action but computes no critic weight gradients.
  """
  grads = [torch.autograd.grad(loss, params) for _, loss, params in steps]
  flat = [g for step_grads in grads for g in step_grads]
  distributed.average_(flat)
  for (optimizer, _, params), step_grads in zip(steps, grads):
    for param, grad in zip(params, step_grads):
      param.grad = grad
    optimizer.step()
  return max_abs(flat)


def max_abs(tensors: list[torch.Tensor]) -> torch.Tensor:
  """The largest |element| of tensors, on their device without a host sync; NaN propagates
  (the inf-norm, which cannot overflow where a 2-norm of large finite values would)."""
  return torch.nn.utils.get_total_norm(tensors, norm_type=math.inf, foreach=None)


def check_device(config: SACConfig, device: torch.device | str) -> torch.device:
  """``device``, refused where this machine lacks it (CUDA) or where config's CUDA-only
  options cannot run: a launcher of many runs checks each run's before any starts."""
  where = torch.device(device)
  if where.type == "cuda" and not torch.cuda.is_available():
    raise ValueError(f"device {str(where)!r} needs CUDA, which this machine lacks (torch.cuda.is_available() is "
                     "False): pass --device cpu with the paper preset, or run on a GPU machine")  # fmt: skip
  cuda_only = (("cuda_graph", config.cuda_graph), ("cuda_graph_collect", config.cuda_graph_collect),
               ("overlap_updates", config.overlap_updates),
               ("precision='tf32'", config.precision == "tf32"))  # fmt: skip
  for flag, on in cuda_only:
    if on and where.type != "cuda":
      raise ValueError(f"sac.{flag} needs a CUDA device (cuda, cuda:N), got device {str(where)!r}")
  return where


class SAC:
  """Actor, twin critics with Polyak targets, temperature and optional obs normaliser.

  Observations go in raw; the agent normalises them (when enabled) on every use, so the
  replay buffer keeps raw observations and the statistics can keep moving.
  """

  def __init__(self, obs_size: int, action_size: int, config: SACConfig, device: torch.device | str):
    self.obs_size = obs_size
    self.action_size = action_size
    self.config = config
    self.device = check_device(config, device)
    self.target_entropy = -float(action_size) if config.target_entropy is None else config.target_entropy
    self._build_networks()
    self.obs_norm = RunningNormalizer(self._norm_size()).to(self.device) if config.normalize_obs else None
    self._actor_params = list(self.actor.parameters())
    self._critic_params = [p for module in self._critic_modules() for p in module.parameters()]
    fused = True if self.device.type == "cuda" else None  # one kernel per network step on the GPU
    # capturable keeps Adam's step count on the device, which a captured graph needs.
    adam = dict(fused=fused, capturable=config.cuda_graph)
    self.actor_opt = torch.optim.Adam(self._actor_params, lr=config.actor_lr, **adam)
    self.critic_opt = torch.optim.Adam(self._critic_params, lr=config.critic_lr, **adam)
    self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr, capturable=config.cuda_graph)
    self.generation = 0  # bumped by load_state_dict: a captured update must be captured again
    self._critic_loss = torch.compile(self._critic_loss_eager) if config.compile else self._critic_loss_eager
    self._actor_loss = torch.compile(self._actor_loss_eager) if config.compile else self._actor_loss_eager
    self._learned: list[torch.Tensor] | None = None  # parameters_max_abs's tensors, gathered once

  # ---- what a subclass (wdodge.sac.pixels) extends -----------------------------------------

  def _build_networks(self) -> None:
    """The actor, twin critics, their targets and log(alpha); a subclass builds its own
    modules after them (the order their random initial weights are drawn in)."""
    config = self.config
    self.actor = Actor(self.obs_size, self.action_size, config.hidden_sizes).to(self.device)
    critic_type = FusedTwinQ if config.fused_critic else TwinQ
    self.critic = critic_type(self.obs_size, self.action_size, config.hidden_sizes).to(self.device)
    self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
    self.log_alpha = nn.Parameter(torch.tensor(math.log(config.init_alpha), device=self.device))

  def _norm_size(self) -> int:
    """The width of what the observation normaliser covers."""
    return self.obs_size

  def _critic_modules(self) -> list[nn.Module]:
    """The modules the critic's loss trains, stepped by its optimiser."""
    return [self.critic]

  @property
  def alpha(self) -> torch.Tensor:
    return self.log_alpha.detach().exp()

  def normalize(self, obs: torch.Tensor) -> torch.Tensor:
    return obs if self.obs_norm is None else self.obs_norm(obs)

  def observe(self, obs: torch.Tensor, mask: torch.Tensor | None = None) -> None:
    """Folds raw observations (B, obs_size), rows where mask (B,) is true, into the normaliser."""
    if self.obs_norm is not None:
      self.obs_norm.update(obs, mask)

  @torch.no_grad()
  def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
    """Actions (B, action_size) in [-1, 1] for raw observations (B, obs_size)."""
    x = self.normalize(obs)
    return self.actor.mode(x) if deterministic else self.actor.sample(x)[0]

  def _autocast(self):
    """bfloat16 autocast of the network passes where precision is "bf16". No cast cache:
    a captured CUDA graph must cast the weights anew on every replay (PyTorch's CUDA graph
    notes), and each weight is cast once a pass anyway."""
    if self.config.precision != "bf16":
      return contextlib.nullcontext()
    return torch.autocast(self.device.type, dtype=torch.bfloat16, cache_enabled=False)

  @contextlib.contextmanager
  def _matmul_precision(self):
    """TF32 float32 matmuls, forward and backward, for the update alone where precision is
    "tf32" (torch.set_float32_matmul_precision("high")); torch's setting is restored after."""
    if self.config.precision != "tf32":
      yield
      return
    saved = torch.get_float32_matmul_precision()
    torch.set_float32_matmul_precision("high")
    try:
      yield
    finally:
      torch.set_float32_matmul_precision(saved)

  def _critic_loss_eager(
    self, obs: torch.Tensor, next_obs: torch.Tensor, batch: Batch, alpha: torch.Tensor
  ) -> tuple[torch.Tensor, torch.Tensor]:
    with torch.no_grad(), self._autocast():
      next_action, next_log_prob = self.actor.sample(next_obs)
      next_q1, next_q2 = self.critic_target(next_obs, next_action)
      target = losses.soft_q_target(
        batch.reward, batch.bootstrap, next_q1, next_q2, next_log_prob, alpha, self.config.discount
      )
    with self._autocast():
      q1, q2 = self.critic(obs, batch.action)
    return losses.critic_loss(q1, q2, target), q1.detach().mean()

  def _actor_loss_eager(self, obs: torch.Tensor, alpha: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    with self._autocast():
      action, log_prob = self.actor.sample(obs)
      q1, q2 = self.critic(obs, action)
    return losses.actor_loss(log_prob, q1, q2, alpha), log_prob

  def update(self, batch: Batch) -> dict[str, torch.Tensor]:
    """One gradient step of every part on a batch of raw transitions; returns detached
    scalar metrics and "nonfinite", a (3,) float flag of non-finite losses, gradients and
    parameters after the step (HEALTH; no host sync: a captured graph writes it too)."""
    with self._matmul_precision():
      return self._update(batch)

  def _inputs(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The networks' inputs from a batch: the critic's obs and next obs, and the actor's obs
    (a pixel agent, wdodge.sac.pixels, encodes them here)."""
    obs = self.normalize(batch.obs)
    return obs, self.normalize(batch.next_obs), obs

  def _update(self, batch: Batch) -> dict[str, torch.Tensor]:
    alpha = self.alpha
    obs, next_obs, actor_obs = self._inputs(batch)
    critic_loss, q_mean = self._critic_loss(obs, next_obs, batch, alpha)
    critic_grad = _apply_gradients((self.critic_opt, critic_loss, self._critic_params))

    # The temperature's loss reads the actor pass's log-probs (detached) and log(alpha),
    # which the actor's step leaves alone: both steps share one gradient all_reduce.
    actor_loss, log_prob = self._actor_loss(actor_obs, alpha)
    alpha_loss = losses.alpha_loss(self.log_alpha, log_prob, self.target_entropy)
    actor_grad = _apply_gradients(
      (self.actor_opt, actor_loss, self._actor_params), (self.alpha_opt, alpha_loss, [self.log_alpha])
    )

    self._update_targets()
    health = [torch.stack([critic_loss, actor_loss, alpha_loss]).detach(), torch.stack([critic_grad, actor_grad])]
    return {
      "nonfinite": torch.stack([~t.isfinite().all() for t in (*health, self.parameters_max_abs())]).float(),
      "critic_loss": critic_loss.detach(),
      "actor_loss": actor_loss.detach(),
      "alpha_loss": alpha_loss.detach(),
      "alpha": alpha,
      "entropy": -log_prob.detach().mean(),
      "q": q_mean,
    }

  @torch.no_grad()
  def parameters_max_abs(self) -> torch.Tensor:
    """The largest |weight| of the actor, critics, targets, log(alpha) and normaliser (NaN
    where any is NaN): a device scalar."""
    if self._learned is None:  # aliases: updates and loads write into them in place
      self._learned = [t for t in self.policy_tensors() if t.is_floating_point()]
    return max_abs(self._learned)

  def policy_tensors(self) -> list[torch.Tensor]:
    """Every learned tensor: what a checkpoint must never hold non-finite."""
    parts = [self.actor, self.critic, self.critic_target] + ([self.obs_norm] if self.obs_norm is not None else [])
    return [t.detach() for part in parts for t in (*part.parameters(), *part.buffers())] + [self.log_alpha.detach()]

  @torch.no_grad()
  def _update_targets(self) -> None:
    # One multi-tensor launch on CUDA for every weight, as torch.optim's foreach steps do, rather
    # than one per weight: the graphed update is bound by its kernel count (results/profile/h100).
    targets = list(self.critic_target.parameters())
    torch._foreach_lerp_(targets, list(self.critic.parameters()), self.config.tau)

  def state_dict(self) -> dict:
    """Everything needed to continue training, plus the sizes that rebuild the networks."""
    return {
      **self.policy_state_dict(),
      "critic": self.critic.state_dict(),
      "critic_target": self.critic_target.state_dict(),
      "log_alpha": self.log_alpha.detach().clone(),
      "actor_opt": self.actor_opt.state_dict(),
      "critic_opt": self._critic_opt_state(),
      "alpha_opt": self.alpha_opt.state_dict(),
    }

  def policy_state_dict(self) -> dict:
    """What acting needs (actor, normaliser, sizes, config): a small file for other learners."""
    return {
      "obs_size": self.obs_size,
      "action_size": self.action_size,
      "config": dataclasses.asdict(self.config),
      "actor": self.actor.state_dict(),
      "obs_norm": None if self.obs_norm is None else self.obs_norm.state_dict(),
    }

  def load_state_dict(self, state: dict) -> None:
    if (state["obs_size"], state["action_size"]) != (self.obs_size, self.action_size):
      raise ValueError(
        f"checkpoint is for obs_size={state['obs_size']}, action_size={state['action_size']}; "
        f"this agent has obs_size={self.obs_size}, action_size={self.action_size}"
      )
    self.actor.load_state_dict(state["actor"])
    self.critic.load_state_dict(state["critic"])
    self.critic_target.load_state_dict(state["critic_target"])
    with torch.no_grad():
      self.log_alpha.copy_(state["log_alpha"])
    if self.obs_norm is not None:
      self.obs_norm.load_state_dict(state["obs_norm"])
    self.actor_opt.load_state_dict(state["actor_opt"])
    self.critic_opt.load_state_dict(self._critic_opt_from(state["critic_opt"]))
    self.alpha_opt.load_state_dict(state["alpha_opt"])
    self._learned = None  # gathered afresh, should a load have replaced a tensor
    self.generation += 1

  def _critic_opt_state(self) -> dict:
    """The critic optimiser's state in the layout of TwinQ.parameters(), whichever critic runs."""
    state = self.critic_opt.state_dict()
    if not self.config.fused_critic:
      return state
    layers = self.critic.num_layers
    return _restack_adam(state, _fused_names(layers), _twin_names(layers), _fused_to_twin, layers)

  def _critic_opt_from(self, state: dict) -> dict:
    """A two-critic optimiser state (checkpoints) in the layout of this agent's critic."""
    if not self.config.fused_critic:
      return state
    layers = self.critic.num_layers
    return _restack_adam(state, _twin_names(layers), _fused_names(layers), _twin_to_fused, layers)


def _fused_to_twin(per_param: dict, layer: int) -> dict[str, torch.Tensor]:
  return FusedTwinQ.split(per_param[f"w{layer}"], per_param[f"b{layer}"], layer)


def _twin_to_fused(per_param: dict, layer: int) -> dict[str, torch.Tensor]:
  w, b = FusedTwinQ.stack(per_param, layer)
  return {f"w{layer}": w, f"b{layer}": b}


def _twin_names(num_layers: int) -> list[str]:
  """TwinQ's parameter names in parameters() order: Q_1's layers, then Q_2's."""
  return [f"q{k}.{2 * layer}.{kind}" for k in (1, 2) for layer in range(num_layers) for kind in ("weight", "bias")]


def _fused_names(num_layers: int) -> list[str]:
  return [f"{kind}{layer}" for layer in range(num_layers) for kind in ("w", "b")]


def _restack_adam(state: dict, names: list[str], new_names: list[str], convert, num_layers: int) -> dict:
  """An Adam state_dict over parameters ``names`` re-laid over ``new_names``: each tensor
  of a parameter's shape goes through ``convert(per_param, layer)``; the step count (the
  same for every parameter) is copied. A state with no steps yet stays empty."""
  (group,) = state["param_groups"]
  if len(group["params"]) != len(names):
    raise ValueError(f"critic_opt state must cover the {len(names)} critic parameters of a "
                     f"{num_layers}-layer TwinQ, got {len(group['params'])}")  # fmt: skip
  per_param = {names[i]: state["state"][index] for i, index in enumerate(group["params"]) if index in state["state"]}
  new_state = {}
  if per_param:
    sample = next(iter(per_param.values()))
    tensor_keys = [key for key, value in sample.items() if key != "step"]
    entries = {name: {"step": per_param[names[0]]["step"].clone()} for name in new_names}
    for key in tensor_keys:
      for layer in range(num_layers):
        for name, value in convert({n: p[key] for n, p in per_param.items()}, layer).items():
          entries[name][key] = value
    new_state = {i: entries[name] for i, name in enumerate(new_names)}
  return {"state": new_state, "param_groups": [dict(group, params=list(range(len(new_names))))]}


class UpdateSchedule:
  """Gradient updates owed for the env samples collected so far.

  After learning_starts samples, updates follow utd_ratio per sample; counting totals
  (rather than a running fraction) keeps the schedule exact across epochs and resumes.
  """

  def __init__(self, utd_ratio: float, learning_starts: int, updates_done: int = 0):
    self.utd_ratio = utd_ratio
    self.learning_starts = learning_starts
    self.updates_done = updates_done

  def owed(self, env_samples: int) -> int:
    """Updates to run now, given env_samples collected in total; counts them as done."""
    eligible = max(0, env_samples - self.learning_starts)
    due = math.floor(eligible * self.utd_ratio + 1e-9)
    owed = max(0, due - self.updates_done)
    self.updates_done += owed
    return owed
