"""apeloop harness: the data contract every package speaks, and the ``apeloop`` command line."""

from harness.contract import ArticulationEstimate, ContractError, Goal, Joint, Observation, Part

__all__ = ["ArticulationEstimate", "ContractError", "Goal", "Joint", "Observation", "Part"]
