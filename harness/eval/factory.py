"""Tasks, estimators and policies by name: the only place the harness reaches them, always
through the registries of :mod:`harness.contract.registry`."""

from __future__ import annotations

import contextlib
from importlib import metadata
from typing import Any

from harness.contract.estimator import Estimator
from harness.contract.policy import Policy
from harness.contract.registry import CATEGORIES, ESTIMATORS, POLICIES, TASKS, RegistryError, check_options, parse_spec
from harness.estimators.oracle import NoisyOracleEstimator, OracleEstimator
from harness.eval.config import EvalConfig
from harness.eval.isolation import IsolatedEstimator, RemoteError
from harness.remote.server import class_path, class_provenance, import_class, resolved_options

PRIVILEGED: tuple[type[Estimator], ...] = (OracleEstimator, NoisyOracleEstimator)
"""The only classes that receive ground truth, compared by identity (a subclass is not one)."""


def is_privileged(estimator: Estimator) -> bool:
    """True only for apeloop's own oracles: a plugin cannot grant itself ground truth."""
    return type(estimator) in PRIVILEGED


def _build(registry: Any, spec: str) -> Any:
    name, options = parse_spec(spec)
    cls = registry.get(name)
    options = check_options(registry.kind, name, cls, options)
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


def _import_path(name: str, cls: type) -> str:
    """Where the estimator's process imports ``cls`` from: its ``module:qualname``, or, for a
    class whose ``__module__`` does not lead back to it, the entry point that named it."""
    path = class_path(cls)
    with contextlib.suppress(Exception):
        if import_class(path) is cls:
            return path
    for ep in metadata.entry_points(group=ESTIMATORS.group or "", name=name):
        with contextlib.suppress(Exception):
            if ep.load() is cls:
                return str(ep.value)
    raise RegistryError(f"estimator {name!r}: {path} does not import as the registered class")


def open_estimator(
    spec: str, *, timeout: float = 60.0, python: str | None = None, threads: int | None = None
) -> Estimator:
    """The estimator a spec string names, ready for episodes; call its ``close()`` after the last.

    apeloop's privileged oracles (:data:`PRIVILEGED`, by class) are built in this process, where
    the episode opens their ground-truth channel. Every other estimator runs in its own process
    behind an :class:`~harness.eval.isolation.IsolatedEstimator`, so it holds no reference to
    the simulator, the ground truth or the runner.

    Args:
        spec: ``NAME[:key=value,...]``, a name in :data:`~harness.contract.registry.ESTIMATORS`.
        timeout: Seconds one estimate may take before its process is killed
            (:class:`~harness.eval.isolation.EstimatorTimeout`).
        python: Interpreter of the estimator's process (default: this one).
        threads: torch threads in the estimator's process (1 inside evaluation workers).
    """
    name, options = parse_spec(spec)
    target = ESTIMATORS.target(name)  # a plugin's module is imported only in its own process
    if isinstance(target, str):
        if target in {class_path(p) for p in PRIVILEGED}:
            return make_estimator(spec)
        path = target
    else:
        if any(target is p for p in PRIVILEGED):
            return make_estimator(spec)
        if not (isinstance(target, type) and issubclass(target, Estimator)):
            raise RegistryError(f"estimator {spec!r} names a {type(target).__name__}, not an Estimator class")
        path = _import_path(name, target)
    try:
        return IsolatedEstimator(path, options, timeout=timeout, python=python, threads=threads, name=name)
    except RemoteError as exc:
        if exc.remote_type == "RegistryError":  # an option it does not take, or of the wrong type
            raise RegistryError(str(exc)) from exc
        if exc.remote_type == "TypeError":
            raise RegistryError(f"estimator {name!r} rejects options {options}: {exc}") from exc
        raise


def make_policy(spec: str) -> Policy:
    """Build the policy a spec string names, e.g. ``grasp-pull``."""
    policy = _build(POLICIES, spec)
    if not isinstance(policy, Policy):
        raise RegistryError(f"policy {spec!r} built a {type(policy).__name__}, not a Policy")
    return policy


def estimator_config(estimator: Estimator) -> dict[str, Any]:
    """The resolved options of an estimator, for provenance (its public scalar attributes; for
    an isolated one, as its process reported them)."""
    if isinstance(estimator, IsolatedEstimator):
        return estimator.options
    return resolved_options(estimator)


def estimator_provenance(estimator: Estimator) -> dict[str, Any]:
    """Where an estimator's code comes from: ``class`` (``module:qualname``), ``distribution``
    and ``version`` of the package that provides it, ``source_sha256`` over its package's
    ``*.py`` files (computed in the estimator's own process for an isolated one)."""
    if isinstance(estimator, IsolatedEstimator):
        return dict(estimator.provenance)
    return class_provenance(type(estimator))


def category_tasks() -> list[str]:
    """The task of every registered category, in the categories' name order: what a command
    that covers "every task" runs by default (the built-in ones and a plugin's alike)."""
    return [CATEGORIES.get(name).task_id for name in CATEGORIES.names()]


def task_class(task: str) -> Any:
    """The environment class registered as ``task`` (importing it registers it with Gymnasium)."""
    return TASKS.get(task)


def check_task_inputs(config: EvalConfig) -> None:
    """Fail before any output on what would make every episode fail: a split or depth-noise
    preset the task does not know, a broken user asset (or any broken object of a collection:
    the task checks them all)."""
    cls = task_class(config.task)
    if hasattr(cls, "check_inputs"):  # apeloop's tasks; a plugin task need not have it
        cls.check_inputs(config.split, config.depth_noise)
    if config.asset is not None:
        cls.check_asset(config.asset)


def make_task_env(config: EvalConfig) -> Any:
    """The task environment an episode drives (CPU, the policy's controller, render on demand)."""
    import gymnasium as gym

    task_class(config.task)
    control_mode = POLICIES.get(parse_spec(config.policy)[0]).control_mode
    kwargs: dict[str, Any] = {"split": config.split, "depth_noise": config.depth_noise}
    if config.asset is not None:
        kwargs["asset"] = config.asset
    if config.viewpoint != "rig":  # only then: a plugin task need not know the option
        kwargs["viewpoint"] = config.viewpoint
    return gym.make(config.task, obs_mode="none", control_mode=control_mode, **kwargs)
