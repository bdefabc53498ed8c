"""The depth camera of apeloop's tasks: rendering, part labels, depth noise and the ManiSkill
observation modes.

One camera, :data:`CAMERA`, watches the object. A pixel's *part label* is the index of the
object part it shows (in the asset's part order) or -1 (table, robot, background, or a pixel
whose depth the noise model dropped). Depth is float32 metres along the optical axis, 0 where
nothing was hit, with the task's depth-noise preset applied.

The harness itself makes the environments with ``obs_mode="none"`` and renders on demand with
:meth:`CameraTaskEnv.capture`. Every standard ManiSkill observation mode also works; the
camera entries of ``obs["sensor_data"]["depth_camera"]`` are, per mode:

==================== ==========================================================================
``none``             no observation at all (``{}``)
``state``            no camera: a flat (25,) float32 vector (robot qpos, qvel, TCP pose)
``state_dict``       no camera: ``agent`` (qpos, qvel) and ``extra`` (``tcp_pose``, (7,))
``depth+segmentation`` (default) ``depth`` (1, H, W, 1) float32 m, noisy; ``segmentation``
                     (1, H, W, 1) int16 part labels
``rgbd``             ``rgb`` (1, H, W, 3) uint8 and ``depth`` as above
``rgb``, ``depth``,  the named textures, as above (``+``-combinations too)
``segmentation``
``pointcloud``       no ``sensor_data`` (ManiSkill's empty dict is dropped: Gymnasium refuses
                     empty Dict spaces); ``obs["pointcloud"]`` holds ``xyzw`` (1, H*W, 4) float32
                     world-frame points (w = 0 where the ray hit nothing), ``rgb`` (1, H*W, 3)
                     uint8 and ``segmentation`` (1, H*W, 1) int16 part labels, as rendered
                     (the depth noise models a depth sensor and is not applied here)
``sensor_data``      ManiSkill's raw textures, untransformed (no noise, no part labels)
==================== ==========================================================================

Every camera mode also carries ``agent``, ``extra`` and ``sensor_param`` (OpenCV, pixel centres at
integers:
``intrinsic_cv`` (3, 3), ``extrinsic_cv`` (3, 4) world-to-camera, OpenGL ``cam2world_gl``
(4, 4)). Each depth observation draws from the same noise generator as :meth:`capture`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.envs.utils.observations import CameraObsTextures
from mani_skill.render.shaders import PREBUILT_SHADER_CONFIGS, ShaderConfig
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils

from harness.contract.geometry import FloatArray
from tasks.errors import TaskError
from tasks.noise import DepthNoise

CAMERA = "depth_camera"
FULL_GC_EVERY = 16
"""A dropped scene's full garbage collection runs at every FULL_GC_EVERY-th reconfiguration
(see :meth:`CameraTaskEnv._clear`)."""
_EXTRA_TEXTURES = ("position", "normal", "albedo")

DEPTH_SHADER_DIR = Path(__file__).parent / "shaders" / "depth"
"""apeloop's shader pack for depth and segmentation alone: the same PositionSegmentation
texture as ManiSkill's ``minimal`` pack (bit for bit), without its lighting, which lavapipe (the
CPU Vulkan driver) takes seconds to compile at the first picture of every process."""
DEPTH_SHADER = ShaderConfig(
    shader_pack=str(DEPTH_SHADER_DIR),
    texture_names={"PositionSegmentation": ["position", "depth", "segmentation"]},
    texture_transforms={
        "PositionSegmentation": PREBUILT_SHADER_CONFIGS["minimal"].texture_transforms["PositionSegmentation"]
    },
)


def shader_for(visual: CameraObsTextures, obs_mode: str) -> ShaderConfig:
    """The camera's shader pack: :data:`DEPTH_SHADER` unless the observation mode reads colour,
    normals or albedo, or ManiSkill's raw textures (``sensor_data``), which need ``minimal``."""
    if visual.rgb or visual.normal or visual.albedo or obs_mode == "sensor_data":
        return PREBUILT_SHADER_CONFIGS["minimal"]
    return DEPTH_SHADER


@dataclasses.dataclass(frozen=True)
class Capture:
    """One rendered depth frame with everything the harness derives observations from.

    Attributes:
        depth: (H, W) float32 metres along the optical axis; 0 where nothing was hit.
        part_labels: (H, W) int16 index into the asset's part names; -1 off the object.
        intrinsics: (3, 3) OpenCV camera matrix.
        extrinsics: (4, 4) world-to-camera, OpenCV convention.
    """

    depth: np.ndarray
    part_labels: np.ndarray
    intrinsics: FloatArray
    extrinsics: FloatArray

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool object mask."""
        return self.part_labels >= 0


def part_labels(segmentation: np.ndarray, label_of_id: dict[int, int]) -> np.ndarray:
    """(H, W) int16 part labels of a (H, W) per-scene segmentation id image; -1 elsewhere."""
    labels = np.full(segmentation.shape, -1, dtype=np.int16)
    for sid, label in label_of_id.items():
        labels[segmentation == sid] = label
    return labels


def _depth_and_segmentation(data: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 depth in metres and (H, W) int32 segmentation ids of one camera frame."""
    depth = data["depth"][0, ..., 0].cpu().numpy().astype(np.float32) / 1000.0
    seg = data["segmentation"][0, ..., 0].cpu().numpy().astype(np.int32)
    return depth, seg


def has_cuda() -> bool:
    """Whether a CUDA device can render (torch is loaded with ManiSkill already)."""
    import torch

    return bool(torch.cuda.is_available())


class CameraTaskEnv(BaseEnv):
    """A ManiSkill environment whose camera labels the pixels of one articulated object.

    Subclasses set ``camera_size`` and ``noise`` before ``BaseEnv.__init__``,
    ``_label_of_id`` (per-scene segmentation id of each part's link -> part label) when they
    load the scene, and ``_noise_rng`` (the depth-noise generator) at every reset.
    """

    camera_size: tuple[int, int]
    noise: DepthNoise
    _label_of_id: dict[int, int]
    _noise_rng: np.random.Generator

    @classmethod
    def check_inputs(cls, split: str, depth_noise: str) -> None:
        """Refuse, without building an environment, a split or depth-noise preset this task does
        not know (:class:`~tasks.errors.TaskError` naming the valid ones)."""
        from tasks.assets.splits import split_size
        from tasks.noise import make_depth_noise

        make_depth_noise(depth_noise)
        category = getattr(cls, "category", None)
        if category is not None:
            split_size(category.name, split)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=[-0.25, 0.45, 0.75], target=[0.2, 0.0, 0.15])
        w, h = self.camera_size
        shader = shader_for(self.obs_mode_struct.visual, self.obs_mode)
        if shader is DEPTH_SHADER:  # ManiSkill sets the texture formats of its own packs only
            sapien.render.set_picture_format("PositionSegmentation", "r16g16b16a16sint")
        return [
            CameraConfig(
                CAMERA, pose=pose, width=w, height=h, fov=np.deg2rad(55), near=0.05, far=3.0, shader_config=shader
            )
        ]

    def _clear(self) -> None:
        """ManiSkill's scene clearing, with its full garbage collection at every
        :data:`FULL_GC_EVERY`-th call only.

        ManiSkill runs ``gc.collect()`` whenever it drops a scene (to release GPU memory at
        once): a pass over every object of the process, 0.13 s of a 0.19 s drawer reset here and
        more in a worker holding torch and a model. apeloop's tasks drop the scene at every reset
        (each episode draws a new object), so the dropped scenes' reference cycles wait for the
        next full collection instead (at most FULL_GC_EVERY of them wait), or the automatic
        collector's. :meth:`close` always collects.
        """
        self._clears = getattr(self, "_clears", 0) + 1
        if self._clears % FULL_GC_EVERY == 0:
            super()._clear()
            return
        self._close_viewer()  # then what BaseEnv._clear drops, the same way
        self.__dict__.update(agent=None, _sensors={}, _human_render_cameras={}, scene=None, _hidden_objects=[])

    def close(self) -> None:
        super()._clear()

    def camera_params(self) -> tuple[FloatArray, FloatArray]:
        """(intrinsics (3, 3), extrinsics (4, 4) world-to-camera), OpenCV conventions.

        OpenCV puts pixel (u, v)'s centre at the integer coordinates (u, v); SAPIEN's matrix
        puts it at (u + 0.5, v + 0.5) (its principal point is W / 2, H / 2), so the principal
        point moves by half a pixel here. Without that, a cloud back-projected with the OpenCV
        model is shifted by 0.5 z / f (2.3 mm at 1 m for this camera).
        """
        cam = self._sensors[CAMERA].camera
        k = cam.get_intrinsic_matrix()[0].cpu().numpy().astype(np.float64)
        k[:2, 2] -= 0.5
        e = cam.get_extrinsic_matrix()[0].cpu().numpy().astype(np.float64)
        return k, np.vstack([e[:3], [0.0, 0.0, 0.0, 1.0]])

    def _render(self, **textures: bool) -> dict[str, torch.Tensor]:
        """Render the camera alone and read the textures named ``True`` (batched tensors)."""
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        sensor = self._sensors[CAMERA]
        sensor.capture()
        data: dict[str, torch.Tensor] = sensor.get_obs(**textures)
        return data

    def _render_raw(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) depth in metres, noise-free, and (H, W) per-scene segmentation ids."""
        return _depth_and_segmentation(self._render(rgb=False, depth=True, position=False, segmentation=True))

    def _sense(self, depth: np.ndarray, seg: np.ndarray, noisy: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Depth with the noise applied (if ``noisy``) and the part labels, -1 where that depth is 0."""
        labels = part_labels(seg, self._label_of_id)
        if noisy:
            depth = self.noise.apply(depth, self._noise_rng)
        labels[depth <= 0] = -1
        return depth, labels

    def capture(self) -> Capture:
        """Render the depth camera: depth in metres (noise applied), part labels, parameters."""
        depth, labels = self._sense(*self._render_raw())
        k, e = self.camera_params()
        return Capture(depth, labels, k, e)

    def _part_entities(self) -> list[sapien.Entity]:
        """The SAPIEN entity of every part's link, in part order."""
        raise NotImplementedError

    def amodal_pixel_counts(self) -> np.ndarray:
        """Pixels each part covers when rendered alone (everything else hidden), part order.

        Costs one render per part; used for the visible ratio (see :mod:`tasks.points`).
        """
        if self.gpu_sim_enabled:
            raise TaskError("amodal_pixel_counts needs the CPU simulation backend")
        bodies = []
        for entity in self.scene.sub_scenes[0].entities:
            comp = entity.find_component_by_type(sapien.render.RenderBodyComponent)
            if comp is not None:
                bodies.append((entity, comp, comp.visibility))
        parts = self._part_entities()
        counts = np.zeros(len(parts), dtype=np.int64)
        try:
            for label, keep in enumerate(parts):
                for entity, comp, _ in bodies:
                    comp.visibility = 1.0 if entity is keep else 0.0
                _, seg = self._render_raw()
                counts[label] = int(np.count_nonzero(seg == int(keep.per_scene_id)))
        finally:
            for _, comp, vis in bodies:
                comp.visibility = vis
        return counts

    def _camera_images(self, visual: CameraObsTextures) -> dict[str, torch.Tensor]:
        """The camera's entry of ``sensor_data`` for the textures of an observation mode."""
        labelled = visual.depth or visual.segmentation
        data = self._render(
            rgb=visual.rgb,
            depth=labelled,
            position=visual.position,
            segmentation=labelled,
            normal=visual.normal,
            albedo=visual.albedo,
        )
        out: dict[str, torch.Tensor] = {}
        if visual.rgb:
            out["rgb"] = data["rgb"]
        if labelled:
            depth, labels = self._sense(*_depth_and_segmentation(data), noisy=visual.depth)
            if visual.depth:
                out["depth"] = torch.from_numpy(depth)[None, ..., None]
            if visual.segmentation:
                out["segmentation"] = torch.from_numpy(labels)[None, ..., None]
        for key in _EXTRA_TEXTURES:
            if getattr(visual, key) and key in data:
                out[key] = data[key]
        return out

    def _get_obs_sensor_data(self, apply_texture_transforms: bool = True) -> dict[str, Any]:
        if self.obs_mode in ("state", "state_dict", "none", "pointcloud") or not apply_texture_transforms:
            # pointcloud: ManiSkill builds xyzw from its raw segmentation; get_obs relabels it.
            return super()._get_obs_sensor_data(apply_texture_transforms)
        return {CAMERA: self._camera_images(self.obs_mode_struct.visual)}

    def get_obs(self, info: dict[str, Any] | None = None, unflattened: bool = False) -> Any:
        obs = super().get_obs(info, unflattened)
        if self.obs_mode == "pointcloud":
            seg = obs["pointcloud"]["segmentation"]
            labels = part_labels(seg.cpu().numpy().astype(np.int32), self._label_of_id)
            obs["pointcloud"]["segmentation"] = torch.from_numpy(labels).to(seg.device)
            if not obs.get("sensor_data", True):
                del obs["sensor_data"]  # emptied by ManiSkill; Gymnasium refuses empty Dict spaces
        return obs

    def get_sensor_params(self) -> dict[str, dict[str, torch.Tensor]]:
        # ManiSkill hands out its cached intrinsics tensor; observations must not share data. Its
        # intrinsic_cv puts pixel centres at half-integers: move them to OpenCV's integers, as
        # camera_params() does, so both say the same.
        out = {name: {k: v.clone() for k, v in params.items()} for name, params in super().get_sensor_params().items()}
        if "intrinsic_cv" in out.get(CAMERA, {}):
            out[CAMERA]["intrinsic_cv"][..., :2, 2] -= 0.5
        return out
