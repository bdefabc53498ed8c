"""What the reference tests may promise, and how they compare.

Bit-exact reference records are a promise under two conditions: the locked environment
(``requirements.lock``: the same numpy, torch, mujoco, sapien builds) and the instruction set of
the machine that wrote them (torch, MKL and numpy pick their kernels by the CPU, and a wider sum
rounds otherwise: on the same lock, the DICArt network's output on the same input moved by 4e-7 and
a contact-rich pull's fingertip trace by up to 2 mm between the machine that wrote the earlier
records and an AVX2 AMD one, every outcome the same). So the reference tests first require the locked versions of the packages that
move numbers (one line naming each one that differs), then compare every field to the last digit
on a machine of the records' own kind (``machine.json``, written beside them), and on any other
machine compare the outcomes exactly and the numbers within :data:`ACROSS_MACHINES`.
"""

from __future__ import annotations

import json
import math
import runpy
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).parents[1]
MACHINE = ROOT / "tests" / "fixtures" / "reference" / "machine.json"
lockcheck: dict[str, Any] = runpy.run_path(str(ROOT / "scripts" / "lockcheck.py"))

EXACT = (0.0, 0.0)
# (relative, absolute): a pull's fingertip trace (2 mm), a near-zero rotation error's arccos
# (0.03 deg) and the progress of a contact-rich pull (0.6 %) move that far between instruction sets.
ACROSS_MACHINES = (1e-3, 0.05)


def require_locked_numbers() -> None:
    """Fail with one line naming every package that moves numbers and is not the locked release
    (``mujoco 4.2.0 installed, 4.1.0 locked``), before a reference test compares any digit."""
    moved = lockcheck["differences"](lockcheck["read_lock"](), lockcheck["installed"](), only=lockcheck["NUMERIC"])
    if moved:
        pytest.fail(
            "the reference records hold under requirements.lock only: "
            + "; ".join(moved)
            + " (bash scripts/setup.sh installs the lock)",
            pytrace=False,
        )


def machine() -> dict[str, Any]:
    """The traits of this machine that choose numeric kernels: the CPU's vendor (MKL's code path),
    torch's vector capability and the SIMD groups numpy dispatches to."""
    import numpy as np
    import torch

    vendor = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        vendor = next((ln.split(":")[1].strip() for ln in cpuinfo.read_text().splitlines() if "vendor_id" in ln), "")
    simd = np.show_config(mode="dicts")["SIMD Extensions"]
    return {
        "cpu_vendor": vendor,
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "numpy_simd": sorted(simd["found"]),
    }


def reference_tolerance() -> tuple[float, float]:
    """The (relative, absolute) tolerance the reference tests compare numbers with here: exact on a
    machine like the records' own, :data:`ACROSS_MACHINES` on another; the lock is required first."""
    require_locked_numbers()
    return EXACT if machine() == json.loads(MACHINE.read_text()) else ACROSS_MACHINES


def describe() -> str:
    """One line for the test report's header: where the reference records were written, and how
    this machine's results are compared with them."""
    there = json.loads(MACHINE.read_text())
    here = machine()
    how = "to the last digit" if here == there else f"outcomes exactly, numbers within {ACROSS_MACHINES}"
    return f"reference records written on {there}; this machine {here}: compared {how}"


def differences(a: Any, b: Any, path: str, tolerance: tuple[float, float] = EXACT) -> list[str]:
    """Every place where ``a`` and ``b`` differ: keys, lengths, text, and numbers beyond the
    (relative, absolute) ``tolerance`` (booleans compared as values, never as numbers)."""
    out: list[str] = []
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            out.append(f"{path}: keys {sorted(set(a) ^ set(b))} differ")
        for k in sorted(set(a) & set(b)):
            out += differences(a[k], b[k], f"{path}.{k}", tolerance)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
        else:
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                out += differences(x, y, f"{path}[{i}]", tolerance)
    elif _number(a) and _number(b) and (isinstance(a, float) or isinstance(b, float)):
        if not math.isclose(a, b, rel_tol=tolerance[0], abs_tol=tolerance[1]):
            out.append(f"{path}: {a!r} != {b!r}")
    elif a != b or type(a) is not type(b):
        out.append(f"{path}: {a!r} != {b!r}")
    return out


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)
