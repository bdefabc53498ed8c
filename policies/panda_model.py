"""A MuJoCo kinematic model of the very Panda the simulator uses, for mink IK.

The model is compiled from the URDF that ships inside ManiSkill (``panda_v2.urdf``): visual
elements (``.glb`` meshes MuJoCo cannot read) are dropped, mesh paths point at the collision
meshes, and fixed links are kept so ``panda_hand_tcp`` exists as a frame. Nothing is downloaded.
"""

from __future__ import annotations

import functools
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from harness.contract import ApeloopError

TCP_FRAME = "panda_hand_tcp"
ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")


class PandaModelError(ApeloopError, RuntimeError):
    """ManiSkill's Panda description is missing or MuJoCo cannot compile it."""


def panda_urdf_path() -> Path:
    """Path of the Panda URDF inside the installed ManiSkill package."""
    import mani_skill

    path = Path(mani_skill.__file__).parent / "assets" / "robots" / "panda" / "panda_v2.urdf"
    if not path.is_file():
        raise PandaModelError(f"ManiSkill's Panda URDF is missing: {path}")
    return path


def _mujoco_urdf(urdf: Path) -> str:
    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    meshdir = urdf.parent
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        mesh.set("filename", str((meshdir / name).resolve()))
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(
        ext,
        "compiler",
        {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "true", "strippath": "false"},
    )
    return re.sub(r"^<\?xml[^>]*>", "", ET.tostring(root, encoding="unicode"))


@functools.lru_cache(maxsize=1)
def load_panda_model() -> mujoco.MjModel:
    """The compiled kinematic Panda (cached; treat it as read-only)."""
    try:
        return mujoco.MjModel.from_xml_string(_mujoco_urdf(panda_urdf_path()))
    except ValueError as exc:
        raise PandaModelError(f"MuJoCo cannot compile the Panda URDF: {exc}") from exc


def arm_qpos_indices(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the seven arm joints, in order."""
    return np.array([model.jnt_qposadr[model.joint(n).id] for n in ARM_JOINTS])


def tcp_pose(model: mujoco.MjModel, qpos_arm: np.ndarray) -> np.ndarray:
    """(4, 4) pose of ``panda_hand_tcp`` in the robot base frame for arm joints (7,) rad."""
    data = mujoco.MjData(model)
    data.qpos[arm_qpos_indices(model)] = qpos_arm
    mujoco.mj_kinematics(model, data)
    body = model.body(TCP_FRAME).id
    t = np.eye(4)
    t[:3, :3] = data.xmat[body].reshape(3, 3)
    t[:3, 3] = data.xpos[body]
    return t
