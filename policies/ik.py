"""Differential IK on the kinematic Panda with mink: joint limits and posture regularisation,
and the arm's body positions for a plan to check its clearance."""

from __future__ import annotations

import dataclasses

import mink
import numpy as np

from policies.panda_model import TCP_FRAME, arm_qpos_indices, load_panda_model


@dataclasses.dataclass(frozen=True)
class IkResult:
    """Outcome of one IK solve.

    Attributes:
        qpos_arm: (7,) arm joint angles, rad.
        position_error: Remaining TCP position error, metres.
        rotation_error: Remaining TCP rotation error, rad.
        converged: Both errors below the requested tolerances.
        iterations: Iterations used.
    """

    qpos_arm: np.ndarray
    position_error: float
    rotation_error: float
    converged: bool
    iterations: int


WRIST_BODIES = ("panda_link5", "panda_link6", "panda_link7", "panda_hand")
"""The arm's bodies nearest a low grasp: where a plan meets the table first."""


class PandaIk:
    """mink IK to a TCP pose in the robot base frame, starting from a joint configuration."""

    def __init__(
        self, posture_cost: float = 1e-3, dt: float = 0.05, damping: float = 1e-3, orientation_cost: float = 1.0
    ) -> None:
        self.model = load_panda_model()
        self.configuration = mink.Configuration(self.model)
        self.arm = arm_qpos_indices(self.model)
        self.tcp_task = mink.FrameTask(
            TCP_FRAME, "body", position_cost=1.0, orientation_cost=orientation_cost, lm_damping=1.0
        )
        self.posture = mink.PostureTask(self.model, cost=posture_cost)
        self.limits = [mink.ConfigurationLimit(self.model)]
        self.dt = dt
        self.damping = damping
        ranges = np.array([self.model.jnt_range[j] for j in range(self.model.njnt)])
        self.arm_limits = (ranges[self.arm, 0].copy(), ranges[self.arm, 1].copy())
        """(lower, upper) (7,) arm joint limits, rad."""

    def solve(
        self,
        qpos_arm: np.ndarray,
        target: np.ndarray,
        max_iters: int = 60,
        pos_tol: float = 1e-3,
        rot_tol: float = 1e-2,
    ) -> IkResult:
        """Joint angles (7,) that put the TCP at ``target`` (4, 4, base frame)."""
        q = self.configuration.q.copy()
        q[self.arm] = qpos_arm
        self.configuration.update(q)
        self.posture.set_target(q)
        self.tcp_task.set_target(mink.SE3.from_matrix(target))
        err = self.tcp_task.compute_error(self.configuration)
        iterations = 0
        while iterations < max_iters:
            iterations += 1
            vel = mink.solve_ik(
                self.configuration, [self.tcp_task, self.posture], self.dt, "daqp", self.damping, limits=self.limits
            )
            self.configuration.integrate_inplace(vel, self.dt)
            err = self.tcp_task.compute_error(self.configuration)
            if np.linalg.norm(err[:3]) < pos_tol and np.linalg.norm(err[3:]) < rot_tol:
                break
        pe, re = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
        return IkResult(self.configuration.q[self.arm].copy(), pe, re, pe < pos_tol and re < rot_tol, iterations)

    def body_positions(self, qpos_arm: np.ndarray, names: tuple[str, ...] = WRIST_BODIES) -> np.ndarray:
        """(len(names), 3) origins of the named bodies, base frame, at ``qpos_arm``."""
        q = self.configuration.q.copy()
        q[self.arm] = qpos_arm
        self.configuration.update(q)
        data = self.configuration.data
        return np.stack([data.body(n).xpos.copy() for n in names])
