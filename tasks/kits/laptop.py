"""The ``laptop`` category: a base and a lid on a hinge (``OpenLaptop-v2``)."""

import math

from harness.contract.categories import CategorySpec

LAPTOP = CategorySpec(
    name="laptop",
    task_id="OpenLaptop-v2",
    parts=("base", "lid"),
    joint_type="revolute",
    joint_limits=(0.0, math.radians(150.0)),
    success_amount=math.radians(110.0),
    success_rule="the lid angle reached >= 110 degrees",
    strategy="policies.strategies:push_lid",
    success="tasks.success:lid_rule",
    generators={"": (2, "tasks.assets.laptop:generate")},
    importer="tasks.assets.import_rules:LAPTOP_RULES",
    mean_pose="tasks.kits:mean_pose_stats/laptop.json",
)
"""A laptop base and its lid on a hinge along the base's back edge; 0 rad = closed."""
