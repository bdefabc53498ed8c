"""The environment the suite runs in is ``requirements.lock``, every package of it, and nothing
else; the lock reader and the difference lines say what a drifted environment differs in; the
reference tests compare to the last digit on a machine like the records' own, and say why not."""

from __future__ import annotations

import json
import re
import runpy
from pathlib import Path

import pytest

from tests import reproducibility
from tests.reproducibility import ROOT, lockcheck, require_locked_numbers

pytestmark = pytest.mark.unit

read_lock, differences, canonical = lockcheck["read_lock"], lockcheck["differences"], lockcheck["canonical"]


def test_the_installed_environment_is_the_lock() -> None:
    moved = differences(read_lock(), lockcheck["installed"]())
    assert not moved, "the environment is not requirements.lock: " + "; ".join(moved)


def test_the_lock_pins_every_package_with_hashes_and_the_cpu_torch() -> None:
    entries = re.split(r"\n(?=\S)", (ROOT / "requirements.lock").read_text())
    requirements = [e for e in entries if not e.startswith("#")]
    assert len(requirements) == len(read_lock()), "every requirement is an exact 'name==version' pin"
    unhashed = [e.split()[0] for e in requirements if "--hash=sha256:" not in e]
    assert not unhashed, f"pins without a hash: {unhashed}"
    pins = read_lock()
    assert pins["torch"].endswith("+cpu")
    for name in ("numpy", "mujoco", "mink", "sapien", "mani-skill", "pytest", "ruff", "mypy", "mutmut", "ray", "uv"):
        assert name in pins, f"{name} is not locked"


def test_differences_name_each_package_in_one_line() -> None:
    lock = {"mujoco": "4.1.0", "numpy": "2.4.6", "rich": "15.0.0"}
    have = {"mujoco": "4.2.0", "numpy": "2.4.6", "Extra_Pkg": "1.0", "pip": "23.2.1", "apeloop": "0.1.0"}
    have = {canonical(k): v for k, v in have.items()}
    assert differences(lock, have) == [
        "extra-pkg 1.0 installed, not in the lock",
        "mujoco 4.2.0 installed, 4.1.0 locked",
        "rich not installed, 15.0.0 locked",
    ]
    assert differences(lock, have, only=["Mujoco", "numpy", "scipy"]) == ["mujoco 4.2.0 installed, 4.1.0 locked"]


def test_read_lock_takes_pins_and_refuses_a_file_without_any(tmp_path: Path) -> None:
    lock = tmp_path / "requirements.lock"
    lock.write_text(
        "# header\nMani_Skill==3.0.1 \\\n    --hash=sha256:ab\ntorch==2.13.0+cpu \\\n    --hash=sha256:cd\n"
    )
    assert read_lock(lock) == {"mani-skill": "3.0.1", "torch": "2.13.0+cpu"}
    lock.write_text("numpy>=1.26\n")
    with pytest.raises(ValueError, match="no 'name==version' lines"):
        read_lock(lock)


def test_the_reference_guard_fails_in_one_line_on_a_moved_package(monkeypatch: pytest.MonkeyPatch) -> None:
    installed = lockcheck["installed"]()
    monkeypatch.setitem(lockcheck, "installed", lambda: {**installed, "mujoco": "0.0.1"})
    with pytest.raises(pytest.fail.Exception) as info:
        require_locked_numbers()
    message = str(info.value)
    assert "\n" not in message
    assert f"mujoco 0.0.1 installed, {read_lock()['mujoco']} locked" in message


def test_reference_differences_are_exact_unless_told_and_outcomes_always_exact() -> None:
    want = {"success": True, "failure": None, "steps": 120, "trace": [0.25053101778, 1.0]}
    moved = {**want, "trace": [0.25053089857, 1.0]}
    assert reproducibility.differences(moved, want, "r") == ["r.trace[0]: 0.25053089857 != 0.25053101778"]
    assert reproducibility.differences(moved, want, "r", reproducibility.ACROSS_MACHINES) == []
    for outcome in ({"success": False}, {"failure": "slipped"}, {"steps": 121}):
        assert reproducibility.differences({**moved, **outcome}, want, "r", (1.0, 1e9)), outcome
    assert reproducibility.differences({"a": 1}, {"a": 1, "b": 2}, "r") == ["r: keys ['b'] differ"]
    assert reproducibility.differences([1.0], [1.0, 2.0], "r") == ["r: length 1 != 2"]


def test_references_of_another_machine_are_compared_within_the_tolerance(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    here = reproducibility.machine()
    assert set(here) == {"cpu_vendor", "torch_cpu_capability", "numpy_simd"} and here["torch_cpu_capability"]
    written = tmp_path / "machine.json"
    monkeypatch.setattr(reproducibility, "MACHINE", written)
    written.write_text(json.dumps(here))
    assert reproducibility.reference_tolerance() == reproducibility.EXACT
    assert "to the last digit" in reproducibility.describe()
    written.write_text(json.dumps({**here, "torch_cpu_capability": "AVX512"}))
    assert reproducibility.reference_tolerance() == reproducibility.ACROSS_MACHINES
    assert "outcomes exactly" in reproducibility.describe()


def test_the_reference_comparison_names_added_fields_and_the_largest_moves() -> None:
    compare = runpy.run_path(str(ROOT / "tests" / "fixtures" / "reference" / "compare.py"))
    old = {"a": {"trace": [1.0, 2.0], "failure": None, "steps": 5}}
    new = {"a": {"trace": [1.5, 2.25], "failure": "slipped", "steps": 5, "amount": 0.15}}
    assert compare["largest_differences"](old, new) == {"trace[*]": 0.5, "failure": "changed", "amount": "added"}
    assert compare["largest_differences"](old, old) == {}
