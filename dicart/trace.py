"""Why DICArt's accuracy does not rise with its reverse steps (``apeloop bench-dicart --trace``).

On rendered observations of a category's task (the validation split by default), each reverse
process runs with a hook on every step (:meth:`~dicart.model.diffusion.DiscreteDiffusion.sample`'s
``on_step``) and records, per step t:

- ``masked``: the share of tokens that are [MASK] after the step;
- ``changed``: how many tokens (of the estimate's L) the step changed; ``revised``: of those,
  tokens that held a bin and now hold another bin (a decoded token revised, or a uniform noise
  draw); ``to_mask``: bins returned to [MASK];
- ``agree_final``: the share of the step's predicted x0 (its argmax at every position) that
  equals the final tokens;
- the **anytime estimate**: the estimate decoded from this step's predicted x0 distribution at
  every position (what stopping here would give), with its target part's rotation and
  translation errors and the root's, against the ground truth.

Seen together they say where the estimate is decided: if the first step's anytime estimate is
already as good as the last one's, later steps only revise tokens that do not matter.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from dicart.checkpoint import DEFAULT_STEPS
from dicart.estimator import DICArtEstimator
from harness.contract import CATEGORIES, ArticulationEstimate
from harness.metrics.pose import articulation_errors

VARIANTS: dict[str, dict[str, Any]] = {
    "flow": {"reverse": "flow"},
    "flow-tau0": {"reverse": "flow", "tau": 0.0},
    "commit": {"reverse": "commit"},
    "vanilla": {"reverse": "vanilla"},
}
"""The reverse processes traced: flow routing (shipped), routing without Gumbel noise, the
paper's equations as written (each token decided once: no routing), and D3PM's posterior."""


def _part_errors(est: ArticulationEstimate, gt: ArticulationEstimate, name: str) -> tuple[float, float]:
    e = articulation_errors(est, gt).parts[name]
    return e.rotation_error_deg, e.translation_error_m


def trace_observation(
    est: DICArtEstimator, obs: Any, gt_cam: ArticulationEstimate, target: str, seed: int
) -> list[dict[str, float]]:
    """Per step of one estimate of ``obs``: the module doc's quantities."""
    est.reset(seed)
    enc = est.encode(obs)
    mask_id = enc.model.diffusion.mask_id
    rows: list[dict[str, Any]] = []
    preds: list[torch.Tensor] = []

    def on_step(t: int, x: torch.Tensor, x_next: torch.Tensor, probs: torch.Tensor) -> None:
        was_bin, now_bin = x != mask_id, x_next != mask_id
        changed = x_next != x
        anytime = est.decode(enc, probs, obs)
        root = anytime.parts[0].name
        rot, trans = _part_errors(anytime, gt_cam, target)
        root_rot, root_trans = _part_errors(anytime, gt_cam, root)
        rows.append(
            {
                "t": t,
                "masked": float((~now_bin).float().mean()),
                "changed": float(changed.sum(-1).float().mean()),
                "revised": float((changed & was_bin & now_bin).sum(-1).float().mean()),
                "to_mask": float((was_bin & ~now_bin).sum(-1).float().mean()),
                "target_rot_deg": rot,
                "target_trans_m": trans,
                "root_rot_deg": root_rot,
                "root_trans_m": root_trans,
            }
        )
        preds.append(probs.argmax(-1))

    final = est.decode(enc, est.sample(enc, on_step), obs)
    last = preds[-1]
    for row, pred in zip(rows, preds, strict=True):
        row["agree_final"] = float((pred == last).float().mean())
    rows[-1]["final_target_rot_deg"], rows[-1]["final_target_trans_m"] = _part_errors(final, gt_cam, target)
    return rows


def run(
    category: str,
    steps: Sequence[int] = (DEFAULT_STEPS, 100),
    variants: Sequence[str] = tuple(VARIANTS),
    observations: int = 20,
    split: str = "val",
    checkpoint: str | None = None,
) -> dict[str, Any]:
    """Trace every variant at every step count on ``observations`` rendered observations.

    Returns:
        ``{"category", "split", "observations", "traces": {"<variant>/steps-<n>": {"t": [...],
        "<quantity>": [mean per step, ...], "final": {...}}}}``.
    """
    from harness.eval import EvalConfig, episode_seeds, make_task_env

    config = EvalConfig(CATEGORIES.get(category).task_id, "oracle", episodes=observations, split=split)
    env = make_task_env(config)
    scenes = []
    try:
        for seed in episode_seeds(config.seed, observations):
            env.reset(seed=seed)
            task = env.unwrapped
            obs = task.observe(n_points=config.n_points)
            gt_cam = task.ground_truth().transformed(obs.extrinsics)
            scenes.append((seed, obs, gt_cam, task.target_part))
    finally:
        env.close()
    traces: dict[str, Any] = {}
    for variant in variants:
        for n in steps:
            est = DICArtEstimator(checkpoint=checkpoint, steps=n, **VARIANTS[variant])
            per_obs = [trace_observation(est, obs, gt, target, seed) for seed, obs, gt, target in scenes]
            keys = [k for k in per_obs[0][0] if k != "t"]
            entry: dict[str, Any] = {"t": [r["t"] for r in per_obs[0]]}
            for k in keys:
                entry[k] = [float(np.mean([o[i][k] for o in per_obs])) for i in range(len(per_obs[0]))]
            entry["final"] = {
                "target_rot_deg_mean": float(np.mean([o[-1]["final_target_rot_deg"] for o in per_obs])),
                "target_rot_deg_median": float(statistics.median(o[-1]["final_target_rot_deg"] for o in per_obs)),
                "target_trans_m_mean": float(np.mean([o[-1]["final_target_trans_m"] for o in per_obs])),
                "first_step_target_rot_deg_mean": float(np.mean([o[0]["target_rot_deg"] for o in per_obs])),
                "first_step_target_trans_m_mean": float(np.mean([o[0]["target_trans_m"] for o in per_obs])),
                "revised_per_estimate": float(np.mean([sum(r["revised"] for r in o) for o in per_obs])),
            }
            traces[f"{variant}/steps-{n}"] = entry
    return {"category": category, "split": split, "observations": observations, "traces": traces}


def plot(result: dict[str, Any], path: Any) -> Any:
    """Per traced variant: the anytime estimate's target rotation error and the tokens changed, against t."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for name, tr in result["traces"].items():
        axes[0].plot(tr["t"], tr["target_rot_deg"], marker=".", label=name)
        axes[1].plot(tr["t"], tr["target_trans_m"], marker=".", label=name)
        axes[2].plot(tr["t"], tr["changed"], marker=".", label=name)
    axes[0].set_ylabel("anytime target rotation error, mean (deg)")
    axes[1].set_ylabel("anytime target translation error, mean (m)")
    axes[2].set_ylabel("tokens changed by the step")
    for ax in axes:
        ax.set_xlabel("t (reverse runs from T = 100 to 0)")
        ax.invert_xaxis()
        ax.legend(fontsize=6)
    fig.suptitle(f"{result['category']}: {result['observations']} {result['split']} observations")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def to_markdown(result: dict[str, Any]) -> str:
    lines = [
        f"### {result['category']}: {result['observations']} {result['split']} observations",
        "",
        "| variant | first step: target rot deg, trans m | final: target rot deg (mean, median), trans m | tokens revised per estimate |",
        "|---|---|---|---|",
    ]
    for name, tr in result["traces"].items():
        f = tr["final"]
        lines.append(
            f"| {name} | {f['first_step_target_rot_deg_mean']:.2f}, {f['first_step_target_trans_m_mean']:.4f} "
            f"| {f['target_rot_deg_mean']:.2f}, {f['target_rot_deg_median']:.2f}, {f['target_trans_m_mean']:.4f} "
            f"| {f['revised_per_estimate']:.2f} |"
        )
    return "\n".join(lines)
