"""Running observation normaliser whose statistics live on the device and in checkpoints."""

import torch
from torch import nn

from wdodge.sac import distributed


class RunningNormalizer(nn.Module):
  """Normalises inputs by a running mean and variance over every row seen so far.

  Statistics are merged batch by batch with the parallel algorithm of Chan et al. (1979),
  so a batch of thousands of worlds costs one reduction and no host synchronisation.

  Buffers:
    mean: running mean (size,)
    var: running (population) variance (size,)
    count: rows seen so far, float64 scalar
  """

  def __init__(self, size: int, clip: float = 10.0, eps: float = 1e-8):
    super().__init__()
    self.clip = clip
    self.eps = eps
    self.register_buffer("mean", torch.zeros(size))
    self.register_buffer("var", torch.ones(size))
    self.register_buffer("count", torch.zeros((), dtype=torch.float64))

  @torch.no_grad()
  def update(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> None:
    """Merges the rows of x (B, size) where mask (B,) is true into the statistics."""
    weight = torch.ones(x.shape[0], device=x.device) if mask is None else mask.to(x.dtype)
    if distributed.active():
      n, batch_mean, batch_var = _moments_across_ranks(x, weight)
    else:
      n = weight.sum()
      safe_n = n.clamp(min=1.0)
      batch_mean = (weight[:, None] * x).sum(0) / safe_n
      batch_var = (weight[:, None] * (x - batch_mean).square()).sum(0) / safe_n
    total = self.count + n.double()
    frac = (n.double() / total.clamp(min=1.0)).float()  # 0 when nothing new was seen
    delta = batch_mean - self.mean
    self.mean.add_(delta * frac)
    self.var.copy_((1.0 - frac) * self.var + frac * batch_var + delta.square() * frac * (1.0 - frac))
    self.count.copy_(total)

  def forward(self, x: torch.Tensor) -> torch.Tensor:
    # Before any update mean=0 and var=1, so this is the identity (up to the clip).
    normalised = (x - self.mean) * torch.rsqrt(self.var + self.eps)
    return normalised.clamp(-self.clip, self.clip)


def _moments_across_ranks(x: torch.Tensor, weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
  """The row count, mean and variance of the union of every rank's rows (two passes, as on
  one rank: the sums, then the squared deviations from the common mean), so that every
  rank merges the same moments and the statistics stay identical."""
  sums = distributed.sum_(torch.cat([weight.sum()[None], (weight[:, None] * x).sum(0)]))
  n, safe_n = sums[0], sums[0].clamp(min=1.0)
  mean = sums[1:] / safe_n
  var = distributed.sum_((weight[:, None] * (x - mean).square()).sum(0)) / safe_n
  return n, mean, var
