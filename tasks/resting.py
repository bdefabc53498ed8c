"""An object set on the table in the simulator: lifted so that no part starts inside it."""

from __future__ import annotations

from typing import Any

from mani_skill.utils.geometry.trimesh_utils import get_component_meshes, merge_meshes
from mani_skill.utils.structs.pose import Pose

TABLE_CONTACT_TOLERANCE = 5e-4
"""How far (m) an object's collision geometry may dip below the table top before it is lifted."""


def rest_on_table(articulation: Any) -> float:
    """Lift ``articulation`` (a ManiSkill articulation at its episode's joint state) so that its
    lowest collision point rests on the table top (z = 0) when a part dips below it: a real hinge
    whose shaft or lid hangs lower than the base's box (the box stands on the table) would
    otherwise start inside the table, and the contact throws the lid. Returns the lift (m; 0 for an
    object whose lowest point is its root box's, every procedural one)."""
    # Link by link at the poses the simulator holds (ManiSkill's get_collision_meshes would set the
    # root pose again, which moves the state by float round-off).
    low = 0.0
    for k, link in enumerate(articulation._objs[0].links):
        mesh = merge_meshes(get_component_meshes(link))
        if mesh is not None:
            mesh.apply_transform(articulation.links[k].pose[0].sp.to_transformation_matrix())
            low = min(low, float(mesh.vertices[:, 2].min()))
    if low >= -TABLE_CONTACT_TOLERANCE:
        return 0.0
    pose = articulation.pose.raw_pose.clone()  # (1, 7): position, wxyz quaternion
    pose[0, 2] -= low
    articulation.set_root_pose(Pose.create(pose))
    return -low
