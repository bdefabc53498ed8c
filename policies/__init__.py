"""apeloop policies: the kinematic Panda model, mink IK and the scripted grasp-and-pull policy
(registered as ``grasp-pull``). Policy errors are :class:`harness.contract.PolicyError`."""

from policies.grasp_pull import FAILURE_CLASSES, GraspPullPolicy, PolicyConfig
from policies.ik import IkResult, PandaIk
from policies.panda_model import PandaModelError, load_panda_model, tcp_pose

__all__ = [
    "FAILURE_CLASSES",
    "GraspPullPolicy",
    "IkResult",
    "PandaIk",
    "PandaModelError",
    "PolicyConfig",
    "load_panda_model",
    "tcp_pose",
]
