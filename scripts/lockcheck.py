"""Does the installed Python environment equal ``requirements.lock``?

Standard library only: ``scripts/setup.sh`` runs it to decide whether ``.venv`` is up to date, the
suite runs it to prove the environment is the locked one, and the reference tests ask it, before
comparing any digit, whether the packages that move numbers are the locked ones.

    .venv/bin/python scripts/lockcheck.py [requirements.lock]   # exit 1 and one line per difference
"""

from __future__ import annotations

import re
import sys
import sysconfig
from collections.abc import Iterable, Mapping
from importlib import metadata
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "requirements.lock"

# Installed beside the locked packages and not in the lock: apeloop itself (editable) and the
# virtual environment's own pip, which installs the lock.
UNLOCKED = frozenset({"apeloop", "pip"})

# The packages whose version can move a reference record's digits: simulation, contact and
# rendering (sapien, mani-skill), inverse kinematics (mujoco, mink and its QP solver), the
# arithmetic (numpy, scipy, torch) and the meshes the assets are built from (trimesh).
NUMERIC = (
    "mani-skill",
    "sapien",
    "mujoco",
    "mujoco-core",
    "mink",
    "qpsolvers",
    "daqp",
    "numpy",
    "scipy",
    "torch",
    "trimesh",
    "gymnasium",
)

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^\]]*\])?==([^\s;\\]+)")


def canonical(name: str) -> str:
    """A distribution's name as PEP 503 compares them (``Mani_Skill`` is ``mani-skill``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: Path = LOCK) -> dict[str, str]:
    """``{name: version}`` of every ``name==version`` line of a pip requirements lock."""
    pins: dict[str, str] = {}
    for line in path.read_text().splitlines():
        m = _PIN.match(line)
        if m:
            pins[canonical(m.group(1))] = m.group(2)
    if not pins:
        raise ValueError(f"{path}: no 'name==version' lines; is this a requirements lock?")
    return pins


def installed() -> dict[str, str]:
    """``{name: version}`` of every distribution installed in the running interpreter's own
    environment (its site-packages; not whatever else a process put on ``sys.path``)."""
    paths = sorted({sysconfig.get_paths()[k] for k in ("purelib", "platlib")})
    found: dict[str, str] = {}
    for dist in metadata.distributions(path=paths):
        name = dist.metadata["Name"]
        if name:
            found.setdefault(canonical(name), dist.version)
    return found


def differences(lock: Mapping[str, str], have: Mapping[str, str], only: Iterable[str] | None = None) -> list[str]:
    """One line per package whose installed version is not the locked one, sorted by name
    (``mujoco 4.2.0 installed, 4.1.0 locked``); with ``only``, those packages alone, otherwise every
    locked package and every installed one the lock does not hold."""
    names = sorted({canonical(n) for n in only} if only is not None else set(lock) | set(have))
    out = []
    for name in names:
        want, got = lock.get(name), have.get(name)
        if want == got or (want is None and (only is not None or name in UNLOCKED)):
            continue
        if got is None:
            out.append(f"{name} not installed, {want} locked")
        elif want is None:
            out.append(f"{name} {got} installed, not in the lock")
        else:
            out.append(f"{name} {got} installed, {want} locked")
    return out


def main(argv: list[str]) -> int:
    path = Path(argv[0]) if argv else LOCK
    problems = differences(read_lock(path), installed())
    for line in problems:
        print(line)
    if problems:
        print(
            f"{len(problems)} package(s) differ from {path}: bash scripts/setup.sh installs the lock", file=sys.stderr
        )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
