"""The scripted grasp-and-pull policy: an estimate in, joint targets out.

The policy sees the estimated articulation (world frame), the goal and the robot's state, never
ground truth. It plans a whole episode up front as joint-space segments solved with mink IK
(:meth:`GraspPullPolicy.start`), then plays them one control step at a time
(:meth:`GraspPullPolicy.act`):

- **prismatic** (drawers): the handle is looked for in the observed points on the estimated
  drawer's front (:mod:`policies.handles`); where none is seen, it is taken to be centred on the
  +x face of the part's amodal box. Approach along the face normal from ``pregrasp_distance`` in 1 cm steps with the
  gripper half open, close on the bar, pull along the estimated joint axis. The approach may
  tilt downwards (0, 15, 30, 45 degrees, first that IK solves) and the hand may roll 180 deg.
- **revolute** (laptop lids): the closed fingers touch the lid's inner face near its free edge
  and push it along an arc about the estimated hinge (axis through its pivot) up to
  ``lid_target_deg`` beyond which the task counts as done.

Each failed episode gets one of :data:`~policies.outcome.FAILURE_CLASSES`
(:func:`policies.outcome.classify`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from harness.contract import ArticulationEstimate, Goal, Observation, Outcome, Policy, PolicyError, RobotState
from harness.contract.geometry import FloatArray, axis_angle_matrix, invert_pose, make_pose
from policies.handles import find_handle
from policies.ik import PandaIk
from policies.outcome import FAILURE_CLASSES, GRASP_MISS_GAP, classify

GRIPPER_OPEN, GRIPPER_HALF, GRIPPER_CLOSED = 1.0, 0.4, -1.0  # normalised pd_joint_pos gripper actions
GRASP_HOLD_GAP = 0.003  # m: a gap above this after closing holds the handle


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    """Tunable constants of :class:`GraspPullPolicy` (metres, degrees, control steps)."""

    pregrasp_distance: float = 0.12  # first approach waypoint in front of the handle
    handle_depth: float = 0.008  # grasp this far behind the box's front face (half a typical bar)
    pull_distance: float = 0.22  # how far to pull a drawer along its axis
    pull_step: float = 0.01
    tilts_deg: tuple[float, ...] = (0.0, 15.0, 30.0, 45.0)
    lid_target_deg: float = 120.0  # push the lid this far (the task's default success is 110)
    lid_overshoot_deg: float = 2.0  # lead the lid by this much so the fingers keep pressing
    lid_contact_below_edge: float = 0.03  # contact this far below the lid's free edge
    lid_contact_gap: float = 0.012  # fingertips start this far off the inner face
    lid_tilt_deg: float = 20.0  # push direction tilted down from horizontal
    lid_pre_distance: float = 0.07
    arc_step_deg: float = 3.0
    settle_steps: int = 25  # steps to reach the first waypoint
    approach_steps: int = 2  # steps per approach waypoint
    close_steps: int = 12
    pull_steps: int = 3  # steps per pull/arc waypoint
    ik_pos_tol: float = 2e-3
    ik_rot_tol: float = 3e-2
    look_for_handle: bool = True  # find the handle in the observed points (False: the box's face centre)


@dataclasses.dataclass(frozen=True)
class Segment:
    """Hold one joint target for a number of control steps.

    Attributes:
        qpos_arm: (7,) arm joint targets, rad.
        gripper: Normalised gripper action (-1 closed, 1 open).
        steps: Control steps to hold it.
        phase: ``approach``, ``grasp``, ``pull`` or ``release``.
        tcp: (3,) planned TCP position in the world frame, metres.
    """

    qpos_arm: FloatArray
    gripper: float
    steps: int
    phase: str
    tcp: FloatArray


@dataclasses.dataclass(frozen=True)
class Plan:
    """A planned episode: segments, the grasp point and the strategy's parameters."""

    segments: tuple[Segment, ...]
    grasp_point: FloatArray
    strategy: str
    tilt_deg: float
    handle: dict[str, Any] = dataclasses.field(default_factory=dict)

    def waypoints(self) -> FloatArray:
        """(S, 3) planned TCP positions, world frame."""
        return np.stack([s.tcp for s in self.segments])


def _hold(
    qs: Sequence[FloatArray], points: Sequence[FloatArray], gripper: float, steps: int, phase: str
) -> list[Segment]:
    """One segment per (joint target, planned TCP point), all with the same gripper and steps."""
    return [Segment(q, gripper, steps, phase, p) for q, p in zip(qs, points, strict=True)]


class GraspPullPolicy(Policy):
    """Plans grasp-and-pull (drawers) and push-along-the-arc (lids) episodes from an estimate,
    then plays the plan and classifies the outcome.

    Args:
        config: The policy's constants; or give any :class:`PolicyConfig` field as a keyword
            (``--policy grasp-pull:pull_distance=0.25``).
    """

    failure_classes = FAILURE_CLASSES
    control_mode = "pd_joint_pos"

    option_fields: ClassVar[type] = PolicyConfig
    """What ``--policy grasp-pull:key=value`` may set (checked before a run starts)."""

    def __init__(self, config: PolicyConfig | None = None, **overrides: Any) -> None:
        self.config = dataclasses.replace(config or PolicyConfig(), **overrides)
        self.ik = PandaIk(posture_cost=1e-4)
        self._plan: Plan | None = None
        self._observation: Observation | None = None

    def observe(self, observation: Observation) -> None:
        """Keep the observation to look for a drawer's handle in (its points are computed only
        when a drawer is planned)."""
        self._observation = observation

    # ------------------------------------------------------------------ the Policy protocol
    def start(self, estimate: ArticulationEstimate, goal: Goal, robot: RobotState) -> dict[str, Any]:
        """Plan the episode (see :meth:`plan`); returns the plan for the record."""
        self._plan = None
        plan = self.plan(estimate, goal.target_part, robot.arm, robot.base_pose)
        self._observation = None  # one observation per episode
        self._plan, self._seg, self._left, self._done = plan, -1, 0, False
        self._grasp_error: float | None = None
        self._gap_after_grasp: float | None = None
        self._slipped = False
        return {
            "strategy": plan.strategy,
            "tilt_deg": plan.tilt_deg,
            "grasp_point": plan.grasp_point.tolist(),
            "waypoints": plan.waypoints().tolist(),
            **({"handle": plan.handle} if plan.handle else {}),
        }

    def act(self, robot: RobotState) -> NDArray[np.float32] | None:
        """Hold each segment's joint target for its steps; ``None`` after the last one."""
        if self._plan is None or self._done:
            return None
        segments = self._plan.segments
        while self._left == 0:
            if self._seg >= 0:
                self._end_segment(segments[self._seg], robot)
            self._seg += 1
            if self._seg >= len(segments):
                self._done = True
                return None
            self._left = segments[self._seg].steps
        self._left -= 1
        seg = segments[self._seg]
        return np.r_[seg.qpos_arm, seg.gripper].astype(np.float32)

    def stop(self, robot: RobotState) -> None:
        """The episode ended inside a segment: judge that segment as if it had finished."""
        if self._plan is not None and not self._done and self._seg >= 0:
            self._end_segment(self._plan.segments[self._seg], robot)
        self._done = True

    def _end_segment(self, seg: Segment, robot: RobotState) -> None:
        plan = self._plan
        assert plan is not None
        if seg.phase == "approach" and self._grasp_error is None and np.allclose(seg.tcp, plan.grasp_point):
            self._grasp_error = float(np.linalg.norm(robot.tcp - plan.grasp_point))
        if seg.phase == "grasp":
            self._gap_after_grasp = robot.finger_gap
        held = self._gap_after_grasp is not None and self._gap_after_grasp > GRASP_HOLD_GAP
        if seg.phase == "pull" and plan.strategy == "pull" and held and robot.finger_gap < GRASP_MISS_GAP:
            self._slipped = True

    def outcome(self, success: bool, progress: Sequence[float]) -> Outcome:
        """The failure class (see the module docstring) and the grasp tracking error."""
        if self._plan is None:
            raise PolicyError("outcome() before start()", failure="no_ik_solution")
        failure = classify(
            success, self._plan.strategy, progress, self._grasp_error, self._gap_after_grasp, self._slipped
        )
        return Outcome(failure, {"grasp_tracking_error_m": self._grasp_error})

    # ------------------------------------------------------------------ planning

    def _chain(self, q: FloatArray, base_inv: FloatArray, poses: Sequence[FloatArray]) -> list[FloatArray] | None:
        qs = []
        for pose in poses:
            r = self.ik.solve(
                q, base_inv @ pose, max_iters=200, pos_tol=self.config.ik_pos_tol, rot_tol=self.config.ik_rot_tol
            )
            if not r.converged:
                return None
            q = r.qpos_arm
            qs.append(q)
        return qs

    def plan(
        self, estimate: ArticulationEstimate, target_part: str, qpos_arm: FloatArray, robot_base: FloatArray
    ) -> Plan:
        """Plan an episode.

        Args:
            estimate: Estimated articulation, world frame.
            target_part: The child part to open.
            qpos_arm: (7,) current arm joints, rad.
            robot_base: (4, 4) robot base pose, world frame.

        Raises:
            PolicyError: no IK solution for any approach the strategy allows.
        """
        joint = estimate.joint_of(target_part)
        if joint.type == "prismatic":
            return self._plan_pull(estimate, target_part, qpos_arm, robot_base)
        return self._plan_push_arc(estimate, target_part, qpos_arm, robot_base)

    def _plan_pull(self, est: ArticulationEstimate, target: str, q0: FloatArray, base: FloatArray) -> Plan:
        c = self.config
        part, joint = est.part(target), est.joint_of(target)
        n = part.pose[:3, 0]
        front = part.pose[:3, 3] + n * part.extents[0]
        obs = self._observation if c.look_for_handle else None
        seen = None if obs is None else find_handle(obs.world_points(), part.pose, part.extents)
        grasp = (front if seen is None else seen.grasp) - n * c.handle_depth
        handle: dict[str, Any] = {}
        if c.look_for_handle:
            handle = {"seen": seen is not None, "points": 0 if seen is None else seen.points}
            if seen is not None:
                handle["moved_from_face_centre_m"] = float(np.linalg.norm(seen.grasp - front))
        up = np.array([0.0, 0.0, 1.0])
        base_inv = invert_pose(base)
        n_pull = round(c.pull_distance / c.pull_step)
        for tilt in c.tilts_deg:
            a = np.deg2rad(tilt)
            z = -n * np.cos(a) - up * np.sin(a)
            for flip in (1.0, -1.0):
                y = -(up * np.cos(a) - n * np.sin(a)) * flip
                rot = np.stack([np.cross(y, z), y, z], axis=1)
                approach = [grasp - z * c.pregrasp_distance] + [grasp - z * 0.01 * k for k in range(8, -1, -1)]
                pull = [grasp + joint.axis * c.pull_step * k for k in range(1, n_pull + 1)]
                points = approach + pull
                qs = self._chain(q0, base_inv, [make_pose(rot, p) for p in points])
                if qs is None:
                    continue
                segs = _hold(qs[:1], points[:1], GRIPPER_HALF, c.settle_steps, "approach")
                segs += _hold(qs[1:9], points[1:9], GRIPPER_HALF, c.approach_steps, "approach")
                segs += _hold(qs[9:10], points[9:10], GRIPPER_HALF, 5, "approach")
                segs += _hold(qs[9:10], points[9:10], GRIPPER_CLOSED, c.close_steps, "grasp")
                segs += _hold(qs[10:], pull, GRIPPER_CLOSED, c.pull_steps, "pull")
                return Plan(tuple(segs), grasp, "pull", tilt, handle)
        raise PolicyError(
            f"no IK solution to grasp {target!r} at {np.round(grasp, 3).tolist()} for tilts {c.tilts_deg}",
            failure="no_ik_solution",
        )

    def _plan_push_arc(self, est: ArticulationEstimate, target: str, q0: FloatArray, base: FloatArray) -> Plan:
        c = self.config
        part, joint, root = est.part(target), est.joint_of(target), est.parts[0]
        xl, zl = part.pose[:3, 0], part.pose[:3, 2]
        contact = (
            part.pose[:3, 3]
            + xl * (part.extents[0] - c.lid_contact_below_edge)
            - zl * (part.extents[2] + c.lid_contact_gap)
        )
        away = -root.pose[:3, 0]
        away = away - joint.axis * (away @ joint.axis)
        away /= np.linalg.norm(away)
        a = np.deg2rad(c.lid_tilt_deg)
        z = away * np.cos(a) - np.array([0.0, 0.0, 1.0]) * np.sin(a)
        z /= np.linalg.norm(z)
        sweep = np.deg2rad(c.lid_target_deg) - joint.state
        if sweep <= 0:
            sweep = np.deg2rad(c.arc_step_deg)
        n_arc = int(np.ceil(np.rad2deg(sweep) / c.arc_step_deg))
        lead = np.deg2rad(c.lid_overshoot_deg)
        arc = [
            joint.pivot + axis_angle_matrix(joint.axis, sweep * k / n_arc + lead) @ (contact - joint.pivot)
            for k in range(1, n_arc + 1)
        ]
        n_pre = round(c.lid_pre_distance / 0.01)
        approach = [contact - z * 0.01 * k for k in range(n_pre, -1, -1)]
        base_inv = invert_pose(base)
        for flip in (1.0, -1.0):
            y = np.cross(z, joint.axis) * flip
            y /= np.linalg.norm(y)
            rot = np.stack([np.cross(y, z), y, z], axis=1)
            points = approach + arc
            qs = self._chain(q0, base_inv, [make_pose(rot, p) for p in points])
            if qs is None:
                continue
            segs = _hold(qs[:1], points[:1], GRIPPER_CLOSED, c.settle_steps, "approach")
            segs += _hold(qs[1 : n_pre + 1], points[1 : n_pre + 1], GRIPPER_CLOSED, c.approach_steps, "approach")
            segs += _hold(qs[n_pre + 1 :], arc, GRIPPER_CLOSED, c.pull_steps, "pull")
            return Plan(tuple(segs), contact, "push_arc", c.lid_tilt_deg)
        raise PolicyError(
            f"no IK solution to push {target!r} at {np.round(contact, 3).tolist()} along its arc",
            failure="no_ik_solution",
        )
