"""apeloop policies: the kinematic Panda model and mink IK the grasp-and-pull policy builds on."""

from policies.ik import IkResult, PandaIk
from policies.panda_model import PandaModelError, load_panda_model, tcp_pose

__all__ = ["IkResult", "PandaIk", "PandaModelError", "load_panda_model", "tcp_pose"]
