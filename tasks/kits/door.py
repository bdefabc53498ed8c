"""The ``door`` category: an appliance body with one hinged door (``OpenDoor-v1``)."""

import math

from harness.contract.categories import CategorySpec

DOOR = CategorySpec(
    name="door",
    task_id="OpenDoor-v1",
    parts=("body", "door"),
    joint_type="revolute",
    joint_limits=(0.0, math.radians(150.0)),
    success_amount=math.radians(60.0),
    success_rule="the door angle reached >= 60 degrees",
    strategy="policies.strategies:swing_door",
    success="tasks.success:door_rule",
    generators={"": (3, "tasks.assets.door:generate")},
    importer="tasks.assets.import_rules:DOOR_RULES",
    mean_pose="tasks.kits:mean_pose_stats/door.json",
)
"""A microwave, oven, dishwasher, safe or refrigerator body and its one hinged door, hinged
beside it (a vertical axis) or at its bottom (a horizontal one); 0 rad = closed. Other movable
parts (knobs, buttons, trays, a second door) are kept closed and are not parts."""
