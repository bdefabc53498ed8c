"""Turn an :class:`~tasks.assets.spec.ArticulationSpec` into a SAPIEN articulation."""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import sapien.physx as physx

from harness.contract.geometry import matrix_to_quat_wxyz, pose_from_wxyz
from tasks.assets.spec import ArticulationSpec, FloatArray


def to_sapien_pose(t: FloatArray) -> sapien.Pose:
    """A SAPIEN pose from a (4, 4) matrix."""
    return sapien.Pose(p=np.asarray(t[:3, 3], dtype=np.float32), q=matrix_to_quat_wxyz(t[:3, :3]).astype(np.float32))


def world_pose(pose: Any) -> FloatArray:
    """(4, 4) of a SAPIEN pose or of a batched ManiSkill pose (its first environment's)."""
    if isinstance(pose, sapien.Pose):
        return pose_from_wxyz(np.asarray(pose.p), np.asarray(pose.q))
    return pose_from_wxyz(pose.p[0].cpu().numpy(), pose.q[0].cpu().numpy())


def build_articulation(scene: Any, spec: ArticulationSpec, name: str) -> Any:
    """Build ``spec`` in a ManiSkill scene as a fixed-root articulation called ``name``."""
    builder = scene.create_articulation_builder()
    grip = physx.PhysxMaterial(static_friction=1.5, dynamic_friction=1.2, restitution=0.0)
    plain = physx.PhysxMaterial(static_friction=0.6, dynamic_friction=0.5, restitution=0.0)
    link_builders: dict[str, Any] = {}
    joint_of = {j.child: j for j in spec.joints}
    for link in spec.links:
        parent = link_builders[joint_of[link.name].parent] if link.name in joint_of else None
        lb = builder.create_link_builder(parent)
        lb.set_name(link.name)
        material = sapien.render.RenderMaterial(base_color=list(link.color), roughness=0.7)
        for g in link.geoms:
            pose = to_sapien_pose(g.pose)
            phys = grip if g.grasp else plain
            if g.shape == "box":
                lb.add_box_collision(pose=pose, half_size=g.half_size.tolist(), material=phys, density=link.density)
                lb.add_box_visual(pose=pose, half_size=g.half_size.tolist(), material=material)
            else:
                lb.add_capsule_collision(
                    pose=pose,
                    radius=float(g.half_size[1]),
                    half_length=float(g.half_size[0]),
                    material=phys,
                    density=link.density,
                )
                lb.add_capsule_visual(
                    pose=pose, radius=float(g.half_size[1]), half_length=float(g.half_size[0]), material=material
                )
        if link.name in joint_of:
            j = joint_of[link.name]
            lb.set_joint_name(f"{j.child}_joint")
            lb.set_joint_properties(
                type=j.type,
                limits=[list(j.limits)],
                pose_in_parent=to_sapien_pose(j.pose_in_parent),
                pose_in_child=to_sapien_pose(j.pose_in_child),
                friction=j.friction,
                damping=j.damping,
            )
        link_builders[link.name] = lb
    builder.initial_pose = sapien.Pose(p=[0.0, 0.0, float(spec.links[0].extents[2])])
    articulation = builder.build(name=name, fix_root_link=True)
    # The builder's friction argument does not reach PhysX; set friction and damping here.
    for joint in articulation.active_joints:
        j = joint_of[joint.name.removesuffix("_joint")]
        joint.set_friction(j.friction)
        joint.set_drive_properties(stiffness=0.0, damping=j.damping)
    return articulation
