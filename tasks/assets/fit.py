"""Whether a user asset (:mod:`tasks.assets.urdf`) can run in its category's task, checked
before any episode: the category and parts the contract names, and joint ranges that reach
the task's success amount at the asset's smallest scale. Every refusal names the fix."""

from __future__ import annotations

import numpy as np

from harness.contract.categories import CategorySpec
from tasks.assets.urdf import UrdfAsset
from tasks.assets.urdf_tree import UrdfError


def check_fit(asset: UrdfAsset, category: CategorySpec, success_amount: float | None, where: object) -> UrdfAsset:
    """Refuse an asset (``where`` names it) that cannot run in ``category``'s task: of another
    category, with parts that are not a layout of the category (:meth:`CategorySpec.layout`), or with a part that opens less than
    ``success_amount`` (m or rad; default the category's) even at its smallest scale.

    Returns:
        ``asset``.

    Raises:
        UrdfError: the one-line reason, naming the fix (:func:`fit_problem`).
    """
    amount = category.success_amount if success_amount is None else success_amount
    problem = fit_problem(asset, category, amount, where)
    if problem is not None:
        raise UrdfError(problem)
    return asset


def fit_problem(asset: UrdfAsset, category: CategorySpec, success_amount: float, where: object) -> str | None:
    """Why ``asset`` cannot run in ``category``'s task (see :func:`check_fit`); None if it can."""
    if asset.category != category.name:
        return (
            f"{where}: the asset is a {asset.category!r} ('category' of its mapping file); "
            f"{category.task_id} needs a {category.name!r}"
        )
    layout = category.layout_problem(asset.part_names)
    if layout is None:
        return reach_problem(asset, success_amount, category.task_id)
    extra = asset.part_names[len(category.parts) :]
    fix = (
        f"; to run it with {len(category.children)} of them, move the links of {', '.join(extra)} "
        f"({', '.join(asset.part_links[p] for p in extra)}) from 'parts' to 'keep_closed' in its mapping file "
        "and drop their 'joint_dynamics' and 'handles' entries (the task then holds them shut)"
        if extra
        else ""
    )
    return f"{where}: {category.task_id} cannot run it: {layout} (part names and order: docs/parts.md){fix}"


def reach_problem(asset: UrdfAsset, success_amount: float, task_id: str) -> str | None:
    """Why ``asset`` can never succeed in ``task_id`` (a child opens less than ``success_amount``,
    m or rad, even at its smallest scale), naming the fix; None when every child can."""
    scale = asset.scale_range[0] if asset.scale_range else asset.scale
    for part in asset.part_names[1:]:
        link, joint = asset.part_links[part], asset.child_joints[part]
        lo, hi = asset.joint_limits[part]
        travel = asset.travel(part, scale)
        if travel >= success_amount - 1e-9:
            continue
        if hi <= lo:
            return (
                f"{asset.urdf}: part {part!r} (link {link!r}) cannot move: joint {joint!r} has limits "
                f"[{lo:.3f}, {hi:.3f}]; give it its range in mobility.urdf (<limit lower=... upper=...>)"
            )
        if asset.joint_types[part] == "revolute":
            deg, need = np.rad2deg(travel), np.rad2deg(success_amount)
            return (
                f"{asset.urdf}: part {part!r} (link {link!r}) turns only {deg:.1f} degrees (joint {joint!r}, "
                f"limits [{lo:.3f}, {hi:.3f}] rad), short of the {need:.1f} degrees {task_id} needs of a hinge "
                f"(its task options, success_angle_deg and success_share, set how far a lid must open): raise "
                "the joint's upper limit in mobility.urdf if the real hinge opens that far"
            )
        need_scale = success_amount / (hi - lo)
        return (
            f"{asset.urdf}: part {part!r} (link {link!r}) slides only {travel:.3f} m at scale {scale:.4g} (joint "
            f"{joint!r}, limits [{lo:.3f}, {hi:.3f}] before scale), short of the {success_amount:.3f} m {task_id} "
            f'counts as success: set "scale" in the mapping to at least {need_scale:.4g}, or make the task with '
            "a smaller success_distance"
        )
    return None
