"""DICArt: discrete-diffusion articulated pose estimation (CVPR 2026), built into apeloop as the
``dicart`` estimator, with its training data, training loop and shipped checkpoints.

Layout (see ``dicart/README.md`` for the recipe and its measurements):

- :mod:`dicart.model`: tokenizer, discrete diffusion, network, kinematic coupling;
- :mod:`dicart.checkpoint`: the configurations and the checkpoint files;
- :mod:`dicart.estimator`: the apeloop estimator (observation in, estimate out);
- :mod:`dicart.data`: ``apeloop gen-data``, training samples rendered from the tasks;
- :mod:`dicart.trainer`: ``apeloop train``;
- :mod:`dicart.bench`, :mod:`dicart.trace`, :mod:`dicart.paper`: ``apeloop bench-dicart`` (its
  ``--trace``) and ``apeloop accuracy``;
- :mod:`dicart.cli`: the subcommands; :mod:`dicart.errors`: :class:`DICArtError` and its subclasses.

The names below are imported on first use, so ``import dicart`` (and the command line's
``import dicart.cli``) does not import torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dicart.checkpoint import Checkpoint, NetConfig, TrainConfig, load_checkpoint, save_checkpoint
    from dicart.data import GenConfig, generate, load_dataset
    from dicart.errors import CheckpointError, ConfigError, DataError, DICArtError, DICArtEstimatorError
    from dicart.estimator import DICArtEstimator
    from dicart.model import DICArtNet, DiscreteDiffusion, PoseTokenizer, load_network
    from dicart.trainer import train

_EXPORTS = {
    "Checkpoint": "dicart.checkpoint",
    "NetConfig": "dicart.checkpoint",
    "TrainConfig": "dicart.checkpoint",
    "load_checkpoint": "dicart.checkpoint",
    "save_checkpoint": "dicart.checkpoint",
    "GenConfig": "dicart.data",
    "generate": "dicart.data",
    "load_dataset": "dicart.data",
    "CheckpointError": "dicart.errors",
    "ConfigError": "dicart.errors",
    "DataError": "dicart.errors",
    "DICArtError": "dicart.errors",
    "DICArtEstimatorError": "dicart.errors",
    "DICArtEstimator": "dicart.estimator",
    "DICArtNet": "dicart.model",
    "DiscreteDiffusion": "dicart.model",
    "PoseTokenizer": "dicart.model",
    "load_network": "dicart.model",
    "train": "dicart.trainer",
}

__all__ = [
    "Checkpoint",
    "CheckpointError",
    "ConfigError",
    "DICArtError",
    "DICArtEstimator",
    "DICArtEstimatorError",
    "DICArtNet",
    "DataError",
    "DiscreteDiffusion",
    "GenConfig",
    "NetConfig",
    "PoseTokenizer",
    "TrainConfig",
    "generate",
    "load_checkpoint",
    "load_dataset",
    "load_network",
    "save_checkpoint",
    "train",
]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'dicart' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
