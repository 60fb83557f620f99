"""Figures of wdodge.eval: hit rates with their intervals, reaction distributions, top-down paths."""

import pathlib

import matplotlib

matplotlib.use("Agg")  # files only: no display needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def hit_rates(results: dict, path: pathlib.Path, title: str) -> None:
  """Bar per controller label: the hit rate and its 95 % bootstrap interval, the part of it
  shot at a flipped robot hatched."""
  labels = list(results)
  means = np.array([results[k]["hit_rate"]["mean"] for k in labels])
  lo = means - np.array([results[k]["hit_rate"]["lo"] for k in labels])
  hi = np.array([results[k]["hit_rate"]["hi"] for k in labels]) - means
  # Hits on a flipped robot over all flights: the flipped share times their hit rate (NaN: none flipped).
  flipped = np.nan_to_num([results[k]["flipped"]["mean"] * results[k]["hit_rate_flipped"]["mean"] for k in labels])
  x, drawn = np.arange(len(labels)), ~np.isnan(means)  # positions, not names: a label without flights keeps its slot
  fig, ax = plt.subplots(figsize=(max(4.8, 1.2 + 1.1 * len(labels)), 3.2))  # wide enough for the title
  ax.bar(x[drawn], means[drawn], yerr=[lo[drawn], hi[drawn]], capsize=4, color="tab:red", alpha=0.8, label="hit")
  ax.bar(x[drawn], flipped[drawn], color="none", edgecolor="black", hatch="//", label="hit while flipped")
  for i in x[~drawn]:  # no counted flight: say so, not a bar of 0
    ax.text(i, 0.02, "no flights", ha="center", fontsize=7)
  ax.set_xticks(x, labels)
  ax.set_xlim(-0.6, len(labels) - 0.4)
  ax.legend(fontsize=7, loc="upper right")
  ax.set_ylim(0.0, 1.0)
  ax.set_ylabel("balls that hit (fraction)")
  ax.set_title(f"{title}: hit rate, 95% bootstrap CI", fontsize=9)
  ax.tick_params(axis="x", rotation=30)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def hit_by_arrival(results: dict, path: pathlib.Path, title: str) -> None:
  """Hit rate per straight arrival band (the ball's distance over its speed at the shot), one
  line per controller label with its 95 % bootstrap interval: which balls come too fast."""
  bands = list(dict.fromkeys(band for r in results.values() for band in r["hit_rate_by_arrival"]))
  bands.sort(key=lambda band: float(band.split("-")[0]))
  fig, ax = plt.subplots(figsize=(max(4.8, 1.5 + 0.9 * len(bands)), 3.2))
  for i, (label, result) in enumerate(results.items()):
    stats = result["hit_rate_by_arrival"]
    x = [j for j, band in enumerate(bands) if band in stats]
    mean = np.array([stats[bands[j]]["mean"] for j in x])
    err = [mean - [stats[bands[j]]["lo"] for j in x], np.array([stats[bands[j]]["hi"] for j in x]) - mean]
    ax.errorbar(np.array(x) + 0.06 * (i - len(results) / 2), mean, yerr=err, marker="o", ms=3, capsize=3,
                color=f"C{i}", label=label)  # fmt: skip
  ax.set_xticks(range(len(bands)), bands, fontsize=7)
  ax.set_ylim(0.0, 1.0)
  ax.set_xlabel("straight arrival time of the ball from its shot")
  ax.set_ylabel("balls that hit (fraction)")
  ax.set_title(f"{title}: hit rate by arrival time, 95% bootstrap CI", fontsize=9)
  if results:
    ax.legend(fontsize=7)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def reactions(flights_by_label: dict, path: pathlib.Path, title: str) -> None:
  """Histograms of reaction distance and time per label (full against partial where both ran),
  each label with the share of its measured flights that read a reaction: the root's velocity
  parted from its twin's, which did not see the ball (wdodge.reaction)."""
  fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
  for i, (label, groups) in enumerate(flights_by_label.items()):
    measured = [f for g in groups for ep in g for f in ep if f["counted"] and f["measured"]]
    reacted = [f for f in measured if not np.isnan(f["reaction_time"])]
    share = f"{label} (reacted {len(reacted)} of {len(measured)})"
    if not reacted:  # in the legend all the same: a controller that ignores the ball says so
      axes[1].plot([], [], ls="none", color=f"C{i}", label=share)
      continue
    for ax, key in zip(axes, ("reaction_distance", "reaction_time")):
      ax.hist([f[key] for f in reacted], bins=25, histtype="step", density=True, color=f"C{i}", label=share)
  axes[0].set_xlabel("ball distance at reaction (m)")
  axes[1].set_xlabel("reaction time after first seen (s)")
  axes[0].set_ylabel("density")
  if axes[1].get_legend_handles_labels()[0]:  # no flight measured: an empty figure, no legend
    axes[1].legend(fontsize=7)
  fig.suptitle(f"{title}: reactions (the root parts from its twin that does not see the ball)", fontsize=9)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def paths(frames_by_label: dict, path: pathlib.Path, worlds: int, title: str) -> None:
  """Top-down torso (black) and ball (red) paths of the first ``worlds`` worlds of each
  label's first episode; a cross where a ball hit."""
  labels = list(frames_by_label)
  fig, axes = plt.subplots(len(labels), worlds, figsize=(2.6 * worlds, 2.6 * len(labels)), squeeze=False)
  for row, label in enumerate(labels):
    frames = frames_by_label[label]
    for w in range(worlds):
      ax = axes[row, w]
      root = frames["root_pos"][:, w]
      ax.plot(root[:, 0], root[:, 1], "k-", lw=1)
      spawned, hit = frames["spawned"][:, w], frames["hit"][:, w]
      for b in range(spawned.shape[1]):
        starts = list(np.flatnonzero(spawned[:, b])) + [len(spawned)]
        for start, stop in zip(starts[:-1], starts[1:]):
          ball = frames["ball_pos"][start:stop, w, b]
          near = np.linalg.norm(ball[:, :2] - root[start:stop, :2], axis=1) < 8.0  # the shot, not its flight away
          ax.plot(ball[near, 0], ball[near, 1], "r-", lw=0.5, alpha=0.6)
          if hit[start:stop, b].any():
            t = start + int(np.argmax(hit[start:stop, b]))
            ax.plot(*frames["ball_pos"][t, w, b, :2], "rx", ms=5)
      ax.set_aspect("equal", adjustable="datalim")
      ax.tick_params(labelsize=6)
      if w == 0:
        ax.set_ylabel(label, fontsize=8)
  fig.suptitle(f"{title}: torso (black) and ball (red) paths, x marks a hit", fontsize=9)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


def depth_strip(frames: dict, steps: np.ndarray, path: pathlib.Path, title: str) -> None:
  """World 0 at ``steps``: the scene (``strip_scene`` (F, H, W, 3), MuJoCo's render) above the
  robot's depth image (``strip_depth`` (T+1, H, W), metres) that the high level read."""
  scenes, depth = frames["strip_scene"], frames["strip_depth"][steps]
  dt = float(frames["dt"])
  fig, axes = plt.subplots(2, len(steps), figsize=(2.2 * len(steps), 4.4), squeeze=False)
  for column, (t, scene, image) in enumerate(zip(steps, scenes, depth)):
    axes[0, column].imshow(scene)
    axes[0, column].set_title(f"t = {t * dt:.2f} s", fontsize=8)
    shown = axes[1, column].imshow(image, cmap="viridis_r", vmin=0.0, vmax=float(depth.max()))
    for ax in axes[:, column]:
      ax.set_xticks([])
      ax.set_yticks([])
  axes[0, 0].set_ylabel("scene", fontsize=8)
  axes[1, 0].set_ylabel("depth (m)", fontsize=8)
  fig.colorbar(shown, ax=axes[1, :].tolist(), fraction=0.02, pad=0.01)
  fig.suptitle(f"{title}: world 0, the depth camera beside the scene", fontsize=9)
  fig.savefig(path, dpi=110)
  plt.close(fig)
