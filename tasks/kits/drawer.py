"""The ``drawer`` category: a cabinet body with one to four drawers (``OpenDrawer-v2``)."""

from harness.contract.categories import CategorySpec

DRAWER = CategorySpec(
    name="drawer",
    task_id="OpenDrawer-v2",
    parts=("body", "drawer_0", "drawer_1", "drawer_2", "drawer_3"),
    joint_type="prismatic",
    joint_limits=(0.0, 0.4),
    success_amount=0.15,
    success_rule="the target drawer moved out by >= 0.15 m and no other drawer by more than 0.02 m",
    min_children=1,
    strategy="policies.strategies:pull_handle",
    success="tasks.success:slide_rule",
    generators={"": (1, "tasks.assets.drawer:generate"), "varied": (1, "tasks.assets.drawer_varied:generate_varied")},
    importer="tasks.assets.import_rules:DRAWER_RULES",
    mean_pose="tasks.kits:mean_pose_stats/drawer.json",
)
"""A cabinet body with one to four drawers, sliding along the body's +x, named top to bottom, then
left to right as seen from the front (``docs/parts.md``); doors and other movable parts are
kept closed and are not parts. Procedural: the classic three-drawer cabinets and the ``varied``
family of layouts; imported: PartNet-Mobility ``StorageFurniture`` and ``Table`` objects."""
