"""What a closed-loop evaluation is: its configuration, presets, episode seeds and shards."""

from __future__ import annotations

import dataclasses
import difflib
import os
import re
from typing import Any

from harness.contract.categories import VIEWPOINTS
from harness.contract.errors import ApeloopError
from harness.contract.registry import POLICIES, TASKS

MAX_EPISODES = 1_000_000
"""The most episodes one run may ask for (its seeds are listed in the run's provenance)."""


class HarnessError(ApeloopError):
    """Root of the harness's own errors."""


class RunError(HarnessError, RuntimeError):
    """A run cannot start or resume (bad output directory, mismatched configuration...)."""


def _check_name(kind: str, name: str, choices: list[str]) -> None:
    if name not in choices:
        close = difflib.get_close_matches(name, choices, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise RunError(f"unknown {kind} {name!r}{hint} Choose one of {choices}")


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """A closed-loop evaluation.

    Attributes:
        task: Registered task id (``OpenDrawer-v2``, ``OpenLaptop-v2``, or a plugin's).
        estimator: Estimator spec string, ``NAME[:key=value,...]``.
        episodes: Number of episodes (1 to :data:`MAX_EPISODES`).
        seed: Run seed; episode ``i`` uses :func:`episode_seeds`.
        split: Instance split to evaluate on (held-out ``test`` by default).
        depth_noise: Depth-noise preset.
        n_points: Points in the observation's point cloud.
        asset: A user URDF directory (PartNet-Mobility layout with ``apeloop.json``), or a
            directory of them (each episode draws one from its seed), to evaluate on instead
            of the procedural instances; the task reads it, the harness only passes it on.
        policy: Registered policy spec, ``NAME[:key=value,...]``.
        episode_timeout: Seconds one episode may take in a worker (its watchdog), counted from
            the moment its seed is sent; a worker's start-up is outside it.
        estimator_timeout: Seconds one estimate may take (the estimator's own process is
            killed past it and the episode recorded as ``estimator_timeout``).
        estimator_python: The Python interpreter that runs the estimator's process (your own
            environment, with apeloop installed in it); None: this one.
        viewpoint: The task's camera: ``rig`` (fixed to the robot's table, the closed-loop
            default) or ``wide`` (viewpoints drawn around the object, for estimator benchmarks).
        shard: Run only this shard of the episodes (:class:`Shard`, :func:`run_seeds`); None:
            all of them. ``episodes`` and ``seed`` stay the whole run's, so every shard of a run
            has the same configuration but for this field.

    ``episode_timeout``, ``estimator_timeout`` and ``estimator_python`` change how faults are handled, never an episode's record: a run resumes
    under other values (:data:`RESUMABLE_FIELDS`).
    """

    task: str
    estimator: str
    episodes: int = 100
    seed: int = 0
    split: str = "test"
    depth_noise: str = "none"
    n_points: int = 1024
    asset: str | None = None
    policy: str = "grasp-pull"
    episode_timeout: float = 120.0
    estimator_timeout: float = 60.0
    estimator_python: str | None = None
    viewpoint: str = "rig"
    shard: Shard | None = None

    def __post_init__(self) -> None:
        _check_name("task", self.task, TASKS.names())
        _check_name("policy", self.policy.partition(":")[0], POLICIES.names())
        if not 1 <= self.episodes <= MAX_EPISODES:
            raise RunError(f"episodes must lie in [1, {MAX_EPISODES}], got {self.episodes}")
        if self.viewpoint not in VIEWPOINTS:
            raise RunError(f"unknown viewpoint {self.viewpoint!r}; choose one of {list(VIEWPOINTS)}")
        if self.n_points < 1:
            raise RunError(f"n_points must be >= 1, got {self.n_points}")
        for name in ("episode_timeout", "estimator_timeout"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < 86_400:
                raise RunError(f"{name} must be a number of seconds in (0, 86400), got {value!r}")
        if self.asset is not None and self.split != "test":
            raise RunError(
                f"--split {self.split} chooses among the procedural objects, and --asset gives the objects: "
                "leave --split out with --asset"
            )
        if self.asset is not None:  # one run, however its directory was typed (relative, ~)
            object.__setattr__(self, "asset", os.path.abspath(os.path.expanduser(self.asset)))
        if self.shard is not None:
            # config.json holds the shard as an object: make it a Shard, so equality (resume) holds
            object.__setattr__(self, "shard", _checked_shard(self.shard, self.episodes))

    def to_dict(self) -> dict[str, Any]:
        """The JSON-able configuration (``config.json``); ``shard`` only when there is one, so an
        unsharded run's file is what apeloop wrote before shards existed (and older versions,
        which refuse unknown keys, still read it)."""
        d = dataclasses.asdict(self)
        if self.shard is None:
            del d["shard"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EvalConfig:
        """Rebuild a configuration; keys missing from older runs take their defaults."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - fields)
        if unknown:
            raise RunError(f"configuration has unknown keys {unknown}; known: {sorted(fields)}")
        return cls(**d)


RESUMABLE_FIELDS = ("episodes", "episode_timeout", "estimator_timeout", "estimator_python")
"""Configuration a run may change when it resumes: more episodes, other fault limits."""


PRESETS: dict[str, dict[str, int]] = {
    # A few fixed seeds for CI regression runs: about ten seconds a task on a laptop CPU.
    "ci": {"episodes": 6, "seed": 0},
    # The numbers the project reports.
    "full": {"episodes": 100, "seed": 0},
}


def episode_seeds(seed: int, n: int) -> list[int]:
    """Seeds of a run's episodes: ``(seed * 1_000_003 + i) mod 2**31``; prefix-stable in ``n``."""
    return [(seed * 1_000_003 + i) % 2**31 for i in range(n)]


def episode_index(seed: int, episode_seed: int) -> int:
    """The position ``i`` of ``episode_seed`` in the seeds of run seed ``seed`` (the inverse of
    :func:`episode_seeds`): the same in every shard and every resume of the run."""
    return (episode_seed - seed * 1_000_003) % 2**31


@dataclasses.dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count`` (``apeloop eval --shard INDEX/COUNT``).

    Episode ``i`` of a run (seed ``episode_seeds(seed, episodes)[i]``) belongs to shard
    ``i mod count``: the shards are disjoint, cover every episode once, and each is
    prefix-stable in the episode count, as the run's seeds are (a run with more episodes adds
    episodes to the end of every shard and moves none). Shards differ in size by at most one.
    """

    index: int
    count: int

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def select(self, seeds: list[int]) -> list[int]:
        """The seeds of this shard: every ``count``-th of ``seeds``, from position ``index``."""
        return seeds[self.index :: self.count]


def _checked_shard(shard: Any, episodes: int) -> Shard:
    """``shard`` (a :class:`Shard`, or its ``config.json`` object) as a :class:`Shard`, checked."""
    index: Any = None
    count: Any = None
    if isinstance(shard, Shard):
        index, count = shard.index, shard.count
    elif isinstance(shard, dict) and set(shard) == {"index", "count"}:
        index, count = shard["index"], shard["count"]
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in (index, count)):
        raise RunError(f"shard must be {{'index': I, 'count': N}}, two whole numbers, got {shard!r}")
    if not 0 <= index < count:
        raise RunError(f"shard {index}/{count}: need 0 <= index < count (shards are numbered from 0)")
    if count > episodes:  # a job array larger than the run: some of its jobs would do nothing
        raise RunError(f"shard {index}/{count}: {count} shards of {episodes} episodes would leave some empty")
    return Shard(index, count)


def parse_shard(spec: str) -> Shard:
    """Parse ``INDEX/COUNT`` (``--shard``); :class:`RunError` saying what is wrong otherwise."""
    match = re.fullmatch(r"\s*([0-9]+)\s*/\s*([0-9]+)\s*", spec)
    if match is None:
        raise RunError(f"--shard {spec!r}: expected INDEX/COUNT, two whole numbers with 0 <= INDEX < COUNT, e.g. 0/4")
    index, count = int(match[1]), int(match[2])
    if count == 0:
        raise RunError(f"--shard {spec!r}: the count must be at least 1")
    if index >= count:
        raise RunError(f"--shard {spec!r}: the index must be below the count (shards 0 to {count - 1})")
    return Shard(index, count)


def run_seeds(config: EvalConfig) -> list[int]:
    """The seeds a run with ``config`` evaluates, in order: its episodes' seeds, or its shard's."""
    seeds = episode_seeds(config.seed, config.episodes)
    return seeds if config.shard is None else config.shard.select(seeds)
