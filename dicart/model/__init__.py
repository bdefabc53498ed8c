"""The DICArt model: pose tokens, the discrete diffusion over them, the network that denoises
them and the kinematic coupling of the children to the parent.

- :mod:`dicart.model.tokenizer`: part poses to 6 tokens each and back;
- :mod:`dicart.model.diffusion`: the schedule, forward process, loss and reverse processes;
- :mod:`dicart.model.network`: the point encoder, token denoiser and kinematic heads;
- :mod:`dicart.model.kinematics`: children's poses from the parent pose and the joints, the
  kinematic heads' targets and loss.
"""

from dicart.model.diffusion import REVERSE_PROCESSES, Denoiser, DiscreteDiffusion
from dicart.model.kinematics import couple, direction_loss, head_targets, kin_loss, signed_angle
from dicart.model.network import (
    MOMENT_SCALE,
    DICArtNet,
    PointEncoder,
    child_count,
    load_network,
    point_moments,
    point_normals,
    timestep_embedding,
    warm_start,
)
from dicart.model.tokenizer import EULER, PERIODIC, TOKENS_PER_PART, PoseTokenizer

__all__ = [
    "EULER",
    "MOMENT_SCALE",
    "PERIODIC",
    "REVERSE_PROCESSES",
    "TOKENS_PER_PART",
    "DICArtNet",
    "Denoiser",
    "DiscreteDiffusion",
    "PointEncoder",
    "PoseTokenizer",
    "child_count",
    "couple",
    "direction_loss",
    "head_targets",
    "kin_loss",
    "load_network",
    "point_moments",
    "point_normals",
    "signed_angle",
    "timestep_embedding",
    "warm_start",
]
