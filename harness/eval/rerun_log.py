"""One rerun recording per episode: what the estimator saw, what it estimated, what the robot did.

Entity paths follow the scene: ``world/points`` (the observed cloud, world frame),
``world/gt/<part>`` beside ``world/est/<part>`` (boxes), ``world/gt/axes`` and
``world/est/axes`` (joint axes through their pivots), ``world/plan/waypoints``,
``world/robot/tcp`` (the gripper's path) and ``plots/progress``. Static things are logged once;
the trajectory lives on the ``step`` timeline.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from harness.contract import ArticulationEstimate
from harness.contract.geometry import invert_pose, matrix_to_quat_wxyz, transform_points, wxyz_to_xyzw
from harness.eval.records import EpisodeRecord

GT_COLOR, EST_COLOR = (60, 200, 90, 255), (230, 80, 60, 255)


def _log_articulation(rec: rr.RecordingStream, root: str, art: ArticulationEstimate, color: tuple[int, ...]) -> None:
    for p in art.parts:
        quat = wxyz_to_xyzw(matrix_to_quat_wxyz(p.pose[:3, :3]))
        rec.log(
            f"{root}/{p.name}",
            rr.Boxes3D(
                centers=[p.pose[:3, 3]],
                half_sizes=[p.extents],
                quaternions=[rr.Quaternion(xyzw=quat)],
                colors=[color],
                labels=[p.name],
            ),
            static=True,
        )
    if art.joints:
        origins = np.stack([j.pivot for j in art.joints])
        vectors = np.stack([j.axis * 0.2 for j in art.joints])
        rec.log(
            f"{root}/axes",
            rr.Arrows3D(
                origins=origins, vectors=vectors, colors=[color] * len(art.joints), labels=[j.child for j in art.joints]
            ),
            static=True,
        )


def _points3(value: Any) -> np.ndarray | None:
    """``value`` as an (N, 3) array of finite points, or None if it is not one."""
    if value is None:
        return None
    try:
        pts = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    except (TypeError, ValueError):
        return None
    return pts if len(pts) and np.isfinite(pts).all() else None


def write_episode(path: Path, record: EpisodeRecord, points_camera: np.ndarray) -> None:
    """Write ``path`` (.rrd) for one episode record and its observed cloud (camera frame)."""
    rec = rr.RecordingStream("apeloop", recording_id=f"episode-{record.seed}")
    rec.save(str(path))
    if record.camera_extrinsics is not None:
        world = transform_points(invert_pose(record.camera_extrinsics), points_camera.astype(np.float64))
        rec.log("world/points", rr.Points3D(world, radii=0.002), static=True)
    status = "success" if record.success else f"failed: {record.failure} {record.error or ''}"
    rec.log(
        "summary",
        rr.TextDocument(f"seed {record.seed} {record.instance} target {record.target_part}: {status}"),
        static=True,
    )
    if record.ground_truth is not None:
        _log_articulation(rec, "world/gt", record.ground_truth, GT_COLOR)
    if record.estimate is not None:
        _log_articulation(rec, "world/est", record.estimate, EST_COLOR)
    # a plan is the policy's own JSON (Policy.start): draw the points it names, if it names any
    plan = record.plan or {}
    for key, radius, color in (("waypoints", 0.004, (80, 120, 250, 255)), ("grasp_point", 0.01, (250, 200, 0, 255))):
        pts = _points3(plan.get(key))
        if pts is not None:
            rec.log(f"world/plan/{key}", rr.Points3D(pts, radii=radius, colors=[color]), static=True)
    trace = record.trace or {}
    tcp = list(trace.get("tcp", []))
    for i, (p, prog) in enumerate(zip(tcp, trace.get("progress", []), strict=False)):
        rec.set_time("step", sequence=i)
        rec.log("world/robot/tcp", rr.Points3D([p], radii=0.006))
        rec.log("world/robot/path", rr.LineStrips3D([tcp[: i + 1]]))
        rec.log("plots/progress", rr.Scalars([prog]))
    rec.flush()
    rec.disconnect()
