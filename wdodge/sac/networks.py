"""Actor and critic networks for SAC.

The actor is a tanh-squashed diagonal Gaussian; the critic is a pair of independent Q
networks (clipped double-Q, Fujimoto et al. 2018, as used by Haarnoja et al. 2018b).
Equation numbers refer to Haarnoja et al. 2018b, "Soft Actor-Critic Algorithms and
Applications" (arXiv:1812.05905).
"""

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


def mlp(in_size: int, hidden_sizes: Sequence[int], out_size: int) -> nn.Sequential:
  """Fully connected ReLU network with a linear output layer."""
  layers: list[nn.Module] = []
  sizes = [in_size, *hidden_sizes]
  for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
    layers += [nn.Linear(fan_in, fan_out), nn.ReLU()]
  layers.append(nn.Linear(sizes[-1], out_size))
  return nn.Sequential(*layers)


def tanh_log_det_jacobian(pre_tanh: torch.Tensor) -> torch.Tensor:
  """log|d tanh(u)/du| summed over the last axis, in the overflow-free form.

  log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)); the correction term of
  Appendix C ("Enforcing action bounds").
  """
  return (2.0 * (math.log(2.0) - pre_tanh - F.softplus(-2.0 * pre_tanh))).sum(-1)


def gaussian_log_prob(sample: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
  """Log density of a diagonal Gaussian, summed over the last axis."""
  z = (sample - mean) * torch.exp(-log_std)
  return (-0.5 * z.square() - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)


class Actor(nn.Module):
  """pi(a|s): a = tanh(u), u ~ N(mean(s), std(s)^2), actions in [-1, 1]^action_size."""

  def __init__(self, obs_size: int, action_size: int, hidden_sizes: Sequence[int]):
    super().__init__()
    self.trunk = mlp(obs_size, hidden_sizes, 2 * action_size)

  def distribution(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and log std of the pre-squash Gaussian, each (B, action_size)."""
    mean, raw_log_std = self.trunk(obs).float().chunk(2, dim=-1)  # float32 out, also under autocast
    # Smoothly bound log std (CleanRL): keeps gradients alive at the limits.
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw_log_std) + 1.0)
    return mean, log_std

  def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Reparameterised action a = f(eps; s) (eq. 8) and its log prob, (B, A) and (B,)."""
    mean, log_std = self.distribution(obs)
    pre_tanh = mean + torch.exp(log_std) * torch.randn_like(mean)
    log_prob = gaussian_log_prob(pre_tanh, mean, log_std) - tanh_log_det_jacobian(pre_tanh)
    return torch.tanh(pre_tanh), log_prob

  def mode(self, obs: torch.Tensor) -> torch.Tensor:
    """Deterministic action tanh(mean), (B, action_size)."""
    mean, _ = self.distribution(obs)
    return torch.tanh(mean)


class TwinQ(nn.Module):
  """Two independent soft Q networks Q_1(s, a), Q_2(s, a)."""

  def __init__(self, obs_size: int, action_size: int, hidden_sizes: Sequence[int]):
    super().__init__()
    self.q1 = mlp(obs_size + action_size, hidden_sizes, 1)
    self.q2 = mlp(obs_size + action_size, hidden_sizes, 1)

  def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Q_1 and Q_2, each (B,)."""
    x = torch.cat([obs, action], dim=-1)
    return self.q1(x).squeeze(-1).float(), self.q2(x).squeeze(-1).float()


class FusedTwinQ(nn.Module):
  """TwinQ as one network of stacked weights: each layer is one batched matmul over both
  critics (torch.baddbmm), half the kernel launches of two networks. The same functions:
  weights w{l} (2, fan_in, fan_out) and biases b{l} (2, 1, fan_out) hold Q_1's and Q_2's
  layer l, initialised by TwinQ's draws. Its state_dict is TwinQ's (q1.0.weight, ...), so
  checkpoints of either load into the other."""

  def __init__(self, obs_size: int, action_size: int, hidden_sizes: Sequence[int]):
    super().__init__()
    twin = TwinQ(obs_size, action_size, hidden_sizes)
    self.num_layers = len(hidden_sizes) + 1
    for layer in range(self.num_layers):
      w, b = self.stack(twin.state_dict(), layer)
      self.register_parameter(f"w{layer}", nn.Parameter(w))
      self.register_parameter(f"b{layer}", nn.Parameter(b))

  @staticmethod
  def stack(twin_state: dict, layer: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Layer ``layer``'s (weight, bias) stacked from a TwinQ state dict."""
    key = 2 * layer  # nn.Sequential index of the Linear: ReLUs sit between
    w = torch.stack([twin_state[f"q{k}.{key}.weight"].detach().t() for k in (1, 2)])
    b = torch.stack([twin_state[f"q{k}.{key}.bias"].detach() for k in (1, 2)])[:, None, :]
    return w.contiguous(), b

  @staticmethod
  def split(w: torch.Tensor, b: torch.Tensor, layer: int) -> dict[str, torch.Tensor]:
    """The TwinQ entries of a stacked layer (the inverse of stack)."""
    out = {}
    for k in (0, 1):
      out[f"q{k + 1}.{2 * layer}.weight"] = w[k].t().contiguous()
      out[f"q{k + 1}.{2 * layer}.bias"] = b[k, 0].clone()
    return out

  def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Q_1 and Q_2, each (B,)."""
    x = torch.cat([obs, action], dim=-1)
    h = x.expand(2, *x.shape)  # both critics read the same input: a view, no copy
    for layer in range(self.num_layers):
      if layer:
        h = torch.relu(h)
      h = torch.baddbmm(getattr(self, f"b{layer}"), h, getattr(self, f"w{layer}"))
    q = h.squeeze(-1).float()
    return q[0], q[1]

  def _save_to_state_dict(self, destination, prefix, keep_vars):
    entries = {}
    for layer in range(self.num_layers):
      w, b = getattr(self, f"w{layer}"), getattr(self, f"b{layer}")
      entries.update(self.split(w if keep_vars else w.detach(), b if keep_vars else b.detach(), layer))
    for name in sorted(entries, key=lambda n: n.startswith("q2")):  # TwinQ's order: Q_1's layers, then Q_2's
      destination[prefix + name] = entries[name]

  def _load_from_state_dict(self, state_dict, prefix, metadata, strict, missing_keys, unexpected_keys, error_msgs):
    twin = {key.removeprefix(prefix): value for key, value in state_dict.items() if key.startswith(prefix)}
    expected = {name for layer in range(self.num_layers) for name in self.split(
      getattr(self, f"w{layer}"), getattr(self, f"b{layer}"), layer)}  # fmt: skip
    missing_keys += [prefix + k for k in sorted(expected - set(twin))]
    unexpected_keys += [prefix + k for k in sorted(set(twin) - expected)]
    if expected - set(twin):
      return
    with torch.no_grad():
      for layer in range(self.num_layers):
        w, b = self.stack(twin, layer)
        for name, value in ((f"w{layer}", w), (f"b{layer}", b)):
          param = getattr(self, name)
          if value.shape != param.shape:
            error_msgs.append(f"size mismatch for {prefix}{name}: {tuple(value.shape)} in the checkpoint, "
                              f"{tuple(param.shape)} here")  # fmt: skip
            continue
          param.copy_(value)
