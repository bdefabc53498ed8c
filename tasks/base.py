"""The shared machinery of apeloop's articulated-object tasks.

:class:`ArticulatedTaskEnv` puts a Panda on a table in front of one articulated object, seen by
one depth camera. Subclasses name the category, draw the joint states and the target part, and
define success. Every random choice comes from the episode seed: the instance (from a split),
its pose on the table, its joint states, the camera jitter and the target part.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.structs.types import SimConfig

from harness.contract import ArticulationEstimate, Joint, Part
from harness.geometry import FloatArray, invert_pose, make_pose, pose_from_wxyz, rot_z
from tasks.assets.asset import Asset, ProceduralAsset
from tasks.assets.build import to_sapien_pose
from tasks.assets.splits import SPLIT_SIZE, make_instance
from tasks.noise import DepthNoise, make_depth_noise

CAMERA = "depth_camera"
# The Panda stands on a pedestal 0.35 m below the table top, just off the table's near edge:
# from there its hand points horizontally at handles 0.15-0.55 m above the table.
ROBOT_BASE = np.array([-0.615, 0.0, -0.35])
# A retracted start pose (TCP about 0.3 m above the table's near edge, pointing down), so the
# arm does not stand between the camera and the object when the estimator looks.
PANDA_REST = np.array([0.0, -0.609, 0.0, -1.795, 0.0, 1.186, np.pi / 4, 0.04, 0.04])
TABLE_HALF = np.array([0.625, 0.9, 0.02])
TABLE_CENTRE_X = 0.175  # the table spans x in [-0.45, 0.8]; the robot stands off its near edge


class TaskError(ValueError):
    """A task was configured with a value it cannot use."""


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


class ArticulatedTaskEnv(BaseEnv):
    """Base class; see :class:`tasks.open_drawer.OpenDrawerEnv` for a task card."""

    SUPPORTED_ROBOTS: ClassVar[list[str]] = ["panda"]
    CATEGORY: ClassVar[str] = ""
    CAMERA_EYE: ClassVar[tuple[float, float, float]] = (0.8, 0.45, 0.5)
    """Nominal camera position in the root part's canonical frame, metres (looks at its centre)."""
    success_amount: float = 1.0
    agent: Panda

    def __init__(
        self,
        *args: Any,
        split: str = "test",
        instance: int | None = None,
        asset: Asset | None = None,
        depth_noise: str = "none",
        camera_width: int = 320,
        camera_height: int = 240,
        robot_uids: str = "panda",
        robot_init_qpos_noise: float = 0.02,
        reconfiguration_freq: int | None = None,
        **kwargs: Any,
    ) -> None:
        if split not in SPLIT_SIZE:
            raise TaskError(f"unknown split {split!r}; choose one of {sorted(SPLIT_SIZE)}")
        if instance is not None and not 0 <= instance < SPLIT_SIZE[split]:
            raise TaskError(f"instance {instance} outside split {split!r} (0..{SPLIT_SIZE[split] - 1})")
        if asset is not None and asset.category != self.CATEGORY:
            raise TaskError(f"asset {asset.instance_id!r} is a {asset.category!r}; this task needs a {self.CATEGORY!r}")
        self.split = split
        self.instance = instance
        self.fixed_asset = asset
        self.noise: DepthNoise = make_depth_noise(depth_noise)
        self.camera_size = (int(camera_width), int(camera_height))
        self.robot_init_qpos_noise = robot_init_qpos_noise
        self.asset: Asset
        self.target_part: str = ""
        self._initial_state = np.zeros(0)
        self._render_count = 0
        kwargs.setdefault("obs_mode", "depth+segmentation")
        kwargs.setdefault("sim_backend", "cpu")
        if int(kwargs.get("num_envs", 1)) != 1:
            raise TaskError(
                "apeloop tasks run one environment per process (num_envs=1); use the harness's workers to parallelise"
            )
        if reconfiguration_freq is None:
            # A new procedural instance may be drawn every episode; a fixed one never changes.
            reconfiguration_freq = 0 if (asset is not None or instance is not None) else 1
        super().__init__(*args, robot_uids=robot_uids, reconfiguration_freq=reconfiguration_freq, **kwargs)

    # ------------------------------------------------------------------ configuration
    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=[-0.25, 0.45, 0.75], target=[0.2, 0.0, 0.15])
        w, h = self.camera_size
        return [CameraConfig(CAMERA, pose=pose, width=w, height=h, fov=np.deg2rad(55), near=0.05, far=3.0)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at([-0.4, 0.9, 0.9], [0.1, 0.0, 0.2])
        return CameraConfig("render_camera", pose=pose, width=512, height=512, fov=1.0)

    # ------------------------------------------------------------------ loading
    def _seeded_rng(self, stream: int) -> np.random.Generator:
        """A generator derived from the episode seed only; ``stream`` separates its uses."""
        return seeded_rng(int(self._episode_seed[0]), stream)

    def _load_agent(self, options: dict[str, Any]) -> None:
        super()._load_agent(options, sapien.Pose(p=ROBOT_BASE.tolist()))

    def _choose_asset(self) -> Asset:
        if self.fixed_asset is not None:
            return self.fixed_asset
        index = self.instance
        if index is None:
            index = episode_instance(int(self._episode_seed[0]), self.split)
        return ProceduralAsset(make_instance(self.CATEGORY, self.split, index))

    def _load_scene(self, options: dict[str, Any]) -> None:
        tb = self.scene.create_actor_builder()
        pose = sapien.Pose(p=[TABLE_CENTRE_X, 0.0, -TABLE_HALF[2]])
        tb.add_box_collision(pose=pose, half_size=TABLE_HALF.tolist())
        tb.add_box_visual(
            pose=pose,
            half_size=TABLE_HALF.tolist(),
            material=sapien.render.RenderMaterial(base_color=[0.9, 0.9, 0.88, 1]),
        )
        pedestal = sapien.Pose(p=[ROBOT_BASE[0], 0.0, ROBOT_BASE[2] - 0.25])
        tb.add_box_collision(pose=pedestal, half_size=[0.12, 0.12, 0.25])
        tb.add_box_visual(pose=pedestal, half_size=[0.12, 0.12, 0.25])
        tb.initial_pose = sapien.Pose()
        self.table = tb.build_kinematic(name="table")
        self.asset = self._choose_asset()
        self.object = self.asset.build(self.scene, "object")
        names = [j.name for j in self.object.active_joints]
        self._joint_index = {}
        for part, joint in self.asset.child_joints.items():
            if joint not in names:
                raise TaskError(f"{self.asset.instance_id}: joint {joint!r} of part {part!r} not in {names}")
            self._joint_index[part] = names.index(joint)
        self._lower = np.array([float(j.get_limits()[0, 0]) for j in self.object.active_joints])
        link_ids = {link.name: int(link.per_scene_id[0]) for link in self.object.links}
        self._label_of_id = {link_ids[self.asset.part_links[p]]: i for i, p in enumerate(self.asset.part_names)}

    # ------------------------------------------------------------------ episodes
    def _sample_object_pose(self, rng: np.random.Generator) -> FloatArray:
        """Pose of the root part frame on the table (x, y, yaw), facing the robot."""
        raise NotImplementedError

    def _sample_joint_states(self, rng: np.random.Generator) -> dict[str, float]:
        """Initial state (0 = closed) of every child part."""
        raise NotImplementedError

    def _sample_target(self, rng: np.random.Generator) -> str:
        """The part to open."""
        raise NotImplementedError

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        rng = self._seeded_rng(1)
        with torch.device(self.device):
            root = self._sample_object_pose(rng)  # the root *part* frame
            root_link = root @ invert_pose(self.asset.part_offsets[self.asset.part_names[0]])
            self.object.set_root_pose(to_sapien_pose(root_link))
            qpos = self._lower.copy()
            for part, state in self._sample_joint_states(rng).items():
                qpos[self._joint_index[part]] += state
            self.object.set_qpos(torch.tensor(qpos[None], dtype=torch.float32))
            self.object.set_qvel(torch.zeros((1, len(qpos))))
            self._initial_state = qpos - self._lower
            self.target_part = self._sample_target(rng)
            noise = rng.normal(0.0, self.robot_init_qpos_noise, size=9) * np.r_[np.ones(7), 0, 0]
            self.agent.reset(torch.tensor((PANDA_REST + noise)[None], dtype=torch.float32))
            self.agent.robot.set_pose(sapien.Pose(p=ROBOT_BASE.tolist()))
            centre = root[:3, 3]
            eye = root[:3, :3] @ np.asarray(self.CAMERA_EYE) + centre + rng.uniform(-0.05, 0.05, size=3)
            look = centre + rng.uniform(-0.03, 0.03, size=3)
            self._sensors[CAMERA].camera.set_local_pose(sapien_utils.look_at(eye.tolist(), look.tolist()).sp)
        self._noise_rng = self._seeded_rng(2)
        # Gymnasium's np_random: re-seeded only by reset(seed=...), as Env.reset would do.
        main_seed = int(self._main_seed[0])
        if getattr(self, "_np_random_seed", None) != main_seed:
            self._np_random, self._np_random_seed = np.random.default_rng(main_seed), main_seed

    # ------------------------------------------------------------------ state
    def joint_states(self) -> np.ndarray:
        """Current state (0 = closed) of every active joint, simulator order."""
        return self.object.get_qpos()[0].cpu().numpy().astype(np.float64) - self._lower

    def progress(self) -> float:
        """How far the target part has moved from its initial state (m or rad)."""
        i = self._joint_index[self.target_part]
        return float(self.joint_states()[i] - self._initial_state[i])

    @staticmethod
    def _world_pose(pose: Any) -> np.ndarray:
        """(4, 4) of a SAPIEN pose (CPU simulation: read straight from PhysX, which is two orders
        of magnitude cheaper than ManiSkill's batched wrappers and runs every control step) or of
        a batched ManiSkill pose."""
        if isinstance(pose, sapien.Pose):
            return pose_from_wxyz(np.asarray(pose.p), np.asarray(pose.q))
        return pose_from_wxyz(pose.p[0].cpu().numpy(), pose.q[0].cpu().numpy())

    def ground_truth(self) -> ArticulationEstimate:
        """Ground-truth articulation, world frame (privileged: the harness decides who sees it)."""
        parts = []
        for name in self.asset.part_names:
            link = self.object.links_map[self.asset.part_links[name]]
            t = self._world_pose(link._objs[0].entity_pose if not self.gpu_sim_enabled else link.pose)
            parts.append(Part(name, t @ self.asset.part_offsets[name], self.asset.extents[name]))
        states = self.joint_states()
        joints = []
        root = self.asset.part_names[0]
        active = self.object.active_joints
        for name in self.asset.part_names[1:]:
            i = self._joint_index[name]
            t = self._world_pose(
                active[i]._objs[0].get_global_pose() if not self.gpu_sim_enabled else active[i].get_global_pose()
            )
            lim = active[i].get_limits()[0].cpu().numpy() - self._lower[i]
            kind = "revolute" if "revolute" in str(active[i].type[0]) else "prismatic"
            joints.append(Joint(root, name, kind, t[:3, 0], t[:3, 3], float(states[i]), lim))  # type: ignore[arg-type]
        return ArticulationEstimate(self.CATEGORY, tuple(parts), tuple(joints))

    # ------------------------------------------------------------------ sensing
    def camera_params(self) -> tuple[FloatArray, FloatArray]:
        """(intrinsics (3, 3), extrinsics (4, 4) world-to-camera, OpenCV)."""
        cam = self._sensors[CAMERA].camera
        k = cam.get_intrinsic_matrix()[0].cpu().numpy().astype(np.float64)
        e = cam.get_extrinsic_matrix()[0].cpu().numpy().astype(np.float64)
        return k, np.vstack([e[:3], [0.0, 0.0, 0.0, 1.0]])

    def _render_raw(self) -> tuple[np.ndarray, np.ndarray]:
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        sensor = self._sensors[CAMERA]
        sensor.capture()
        data = sensor.get_obs(rgb=False, depth=True, position=False, segmentation=True)
        depth = data["depth"][0, ..., 0].cpu().numpy().astype(np.float32) / 1000.0
        seg = data["segmentation"][0, ..., 0].cpu().numpy().astype(np.int32)
        return depth, seg

    def capture(self) -> Capture:
        """Render the depth camera: depth in metres (noise applied), part labels, parameters."""
        depth, seg = self._render_raw()
        labels = np.full(seg.shape, -1, dtype=np.int16)
        for sid, label in self._label_of_id.items():
            labels[seg == sid] = label
        depth = self.noise.apply(depth, self._noise_rng)
        labels[depth <= 0] = -1
        k, e = self.camera_params()
        return Capture(depth, labels, k, e)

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
        counts = np.zeros(len(self.asset.part_names), dtype=np.int64)
        try:
            for label, name in enumerate(self.asset.part_names):
                keep = self.object.links_map[self.asset.part_links[name]]._objs[0].entity
                for entity, comp, _ in bodies:
                    comp.visibility = 1.0 if entity is keep else 0.0
                _, seg = self._render_raw()
                counts[label] = int(np.count_nonzero(seg == int(keep.per_scene_id)))
        finally:
            for _, comp, vis in bodies:
                comp.visibility = vis
        return counts

    def _get_obs_sensor_data(self, apply_texture_transforms: bool = True) -> dict[str, Any]:
        if self.obs_mode in ("state", "state_dict", "none"):
            return super()._get_obs_sensor_data(apply_texture_transforms)
        cap = self.capture()
        return {
            CAMERA: {
                "depth": torch.from_numpy(cap.depth)[None, ..., None],
                "segmentation": torch.from_numpy(cap.part_labels.astype(np.int16))[None, ..., None],
            }
        }

    def get_sensor_params(self) -> dict[str, dict[str, torch.Tensor]]:
        # ManiSkill hands out its cached intrinsics tensor; observations must not share data.
        return {name: {k: v.clone() for k, v in params.items()} for name, params in super().get_sensor_params().items()}

    def _get_obs_extra(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        return {"tcp_pose": self.agent.tcp.pose.raw_pose}

    # ------------------------------------------------------------------ evaluation
    def _info_arrays(self) -> dict[str, torch.Tensor]:
        gt = self.ground_truth()
        return {
            "gt_part_poses": torch.tensor(np.stack([p.pose for p in gt.parts])[None]),
            "gt_part_extents": torch.tensor(np.stack([p.extents for p in gt.parts])[None]),
            "gt_joint_axes": torch.tensor(np.stack([j.axis for j in gt.joints])[None]),
            "gt_joint_pivots": torch.tensor(np.stack([j.pivot for j in gt.joints])[None]),
            "gt_joint_states": torch.tensor(np.array([[j.state for j in gt.joints]])),
            "target_index": torch.tensor([self.asset.part_names.index(self.target_part)]),
            "progress": torch.tensor([self.progress()]),
        }

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict[str, Any]) -> torch.Tensor:
        return info["progress"].to(torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict[str, Any]) -> torch.Tensor:
        return self.compute_dense_reward(obs, action, info) / self.success_amount


def seeded_rng(seed: int, stream: int) -> np.random.Generator:
    """The generator of one use (``stream``) of an episode seed."""
    return np.random.default_rng([seed, stream])


def episode_instance(seed: int, split: str) -> int:
    """Index of the procedural instance that episode ``seed`` draws from ``split``."""
    return int(seeded_rng(seed, 0).integers(SPLIT_SIZE[split]))


def table_pose(x: float, y: float, yaw: float, half_height: float) -> FloatArray:
    """(4, 4) pose of a box centre whose box (``half_height`` tall) stands on the table."""
    return make_pose(rot_z(yaw), [x, y, half_height])
