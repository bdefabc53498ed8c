"""Tasks, estimators and policies by name: the only place the harness reaches them, always
through the registries of :mod:`harness.contract.registry`."""

from __future__ import annotations

from typing import Any

from harness.contract.estimator import Estimator
from harness.contract.policy import Policy
from harness.contract.registry import ESTIMATORS, POLICIES, TASKS, RegistryError, parse_spec
from harness.estimators.oracle import NoisyOracleEstimator, OracleEstimator
from harness.eval.config import EvalConfig

PRIVILEGED: tuple[type[Estimator], ...] = (OracleEstimator, NoisyOracleEstimator)
"""The only classes that receive ground truth, compared by identity (a subclass is not one)."""


def is_privileged(estimator: Estimator) -> bool:
    """True only for apeloop's own oracles: a plugin cannot grant itself ground truth."""
    return type(estimator) in PRIVILEGED


def _build(registry: Any, spec: str) -> Any:
    name, options = parse_spec(spec)
    cls = registry.get(name)
    try:
        return cls(**options)
    except TypeError as exc:
        raise RegistryError(f"{registry.kind} {name!r} rejects options {options}: {exc}") from exc


def make_estimator(spec: str) -> Estimator:
    """Build the estimator a spec string names, e.g. ``noisy-oracle:trans_m=0.05``."""
    est = _build(ESTIMATORS, spec)
    if not isinstance(est, Estimator):
        raise RegistryError(f"estimator {spec!r} built a {type(est).__name__}, not an Estimator")
    return est


def make_policy(spec: str) -> Policy:
    """Build the policy a spec string names, e.g. ``grasp-pull``."""
    policy = _build(POLICIES, spec)
    if not isinstance(policy, Policy):
        raise RegistryError(f"policy {spec!r} built a {type(policy).__name__}, not a Policy")
    return policy


def estimator_config(estimator: Estimator) -> dict[str, Any]:
    """The resolved options of an estimator, for provenance (its public scalar attributes)."""
    return {
        k: v for k, v in vars(estimator).items() if not k.startswith("_") and isinstance(v, int | float | str | bool)
    }


def task_class(task: str) -> Any:
    """The environment class registered as ``task`` (importing it registers it with Gymnasium)."""
    return TASKS.get(task)


def check_task_inputs(config: EvalConfig) -> None:
    """Fail before any output on what would make every episode fail: a broken user asset."""
    if config.asset is not None:
        task_class(config.task).check_asset(config.asset)


def make_task_env(config: EvalConfig) -> Any:
    """The task environment an episode drives (CPU, the policy's controller, render on demand)."""
    import gymnasium as gym

    task_class(config.task)
    control_mode = POLICIES.get(parse_spec(config.policy)[0]).control_mode
    kwargs: dict[str, Any] = {"split": config.split, "depth_noise": config.depth_noise}
    if config.asset is not None:
        kwargs["asset"] = config.asset
    return gym.make(config.task, obs_mode="none", control_mode=control_mode, **kwargs)
