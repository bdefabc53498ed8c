"""The category kits of apeloop's built-in categories: one :class:`~harness.contract.CategorySpec`
per category, each named by one entry point of ``apeloop.categories``.

A kit holds the category's facts and names, by ``"module:attr"``, the code particular to it:
its procedural generators and split families, the PartNet-Mobility importer's rules, the success
rule and the policy's manipulation strategy, and it ships its ``mean-pose`` statistics
(``mean_pose_stats/<category>.json``, written by ``apeloop fit-mean-pose``). A new category is a
kit of its own plus a task (``docs/extending.md``); nothing in the harness names one.

Importing this package is cheap (the contract and the standard library): an estimator's
process reads a kit without importing the simulator.
"""

from tasks.kits.door import DOOR
from tasks.kits.drawer import DRAWER
from tasks.kits.laptop import LAPTOP

__all__ = ["DOOR", "DRAWER", "LAPTOP"]
