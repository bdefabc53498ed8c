"""Estimators in their own process: observations and estimates cross the boundary bit for bit,
the estimator's errors arrive with their type and message, a hang or a crash costs one call and
a restart, prints never corrupt the stream, and nothing of the harness's process is reachable.

The estimators below are imported by module path in the server process, as plugins are."""

from __future__ import annotations

import gc
import hashlib
import os
import re
import struct
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.contract import (
    CATEGORIES,
    ESTIMATORS,
    ArticulationEstimate,
    Estimator,
    EstimatorError,
    Goal,
    Joint,
    Observation,
    Part,
    RegistryError,
)
from harness.contract.geometry import axis_angle_matrix
from harness.estimators.dummy import DummyEstimator
from harness.estimators.oracle import OracleEstimator
from harness.eval.factory import estimator_config, estimator_provenance, open_estimator
from harness.eval.isolation import EstimatorCrashed, EstimatorTimeout, IsolatedEstimator
from harness.remote.server import Channel, ProtocolError, class_provenance

pytestmark = pytest.mark.unit

HERE = __name__  # tests.harness.eval.test_isolation, importable in the server through PYTHONPATH


def _obs(target: str = "drawer_0", n: int = 1024, seed: int = 0) -> Observation:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.3, 3.0, (240, 320)).astype(np.float32)
    depth[0, :4] = [0.0, -0.0, np.float32(1e-40), np.float32(3.4e38)]  # zero, signed zero, subnormal, huge
    intrinsics = np.array([[301.5, 0.0, 159.75], [0.0, 299.25, 119.5], [0.0, 0.0, 1.0]])
    extrinsics = np.eye(4)
    extrinsics[:3, :3] = axis_angle_matrix(rng.normal(size=3), 0.7)
    extrinsics[:3, 3] = rng.normal(size=3)
    points = rng.normal(size=(n, 3)).astype(np.float32)
    return Observation(depth, depth > 1.0, intrinsics, extrinsics, "drawer", Goal(target, 1 / 3), points)


def _digest(a: Any) -> str:
    a = np.asarray(a)
    return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + a.tobytes()).hexdigest()


def _awkward_estimate(obs: Observation) -> ArticulationEstimate:
    """An estimate with numbers JSON could get wrong: irrational, tiny, negative zero."""
    rng = np.random.default_rng(7)
    spec = CATEGORIES.get(obs.category)
    parts = []
    for name in spec.parts:
        pose = np.eye(4)
        pose[:3, :3] = axis_angle_matrix(rng.normal(size=3), float(rng.uniform(0, np.pi)))
        pose[:3, 3] = [np.pi / 7, -0.0, 5e-324]
        parts.append(Part(name, pose, rng.uniform(0.01, 0.3, 3)))
    axis = rng.normal(size=3)
    joints = [
        Joint(spec.root, n, spec.joint_type, axis / np.linalg.norm(axis), rng.normal(size=3), 1 / 3, [0.0, 0.4])
        for n in spec.children
    ]
    diagnostics = {k: _digest(getattr(obs, k)) for k in ("depth", "mask", "intrinsics", "extrinsics", "points")}
    diagnostics.update(
        pid=os.getpid(),
        category=obs.category,
        goal=[obs.goal.target_part, obs.goal.amount],
        np_scalar=np.float32(0.1),
        np_array=np.arange(3),
    )
    return ArticulationEstimate(obs.category, tuple(parts), tuple(joints), diagnostics)


class EchoEstimator(Estimator):
    """Answers with :func:`_awkward_estimate`; ``target_part`` selects a fault: ``raise``,
    ``oserror``, ``unencodable``, ``hang``, ``crash`` or ``print``."""

    def __init__(self, scale: float = 1.0, label: str = "echo") -> None:
        self.scale, self.label = scale, label
        self.derived = int(scale * 10)
        self._hidden = object()
        self.seeds: list[int] = []

    def reset(self, seed: int) -> None:
        self.seeds.append(seed)

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        fault = obs.goal.target_part
        if fault == "raise":
            raise ValueError(f"cannot estimate a cloud of {len(obs.points)} points")
        if fault == "oserror":
            raise FileNotFoundError(2, "No such file or directory", "weights.pt")
        if fault == "unencodable":
            return ArticulationEstimate(obs.category, (Part("body", np.eye(4), np.ones(3)),), (), {"s": {1}})
        if fault == "hang":
            while True:
                time.sleep(0.05)
        if fault == "crash":
            os._exit(3)
        if fault == "print":
            print("chatty estimator says hello " * 100)
            sys.stdout.write("more\n" * 1000)
            sys.stdout.flush()
            os.write(1, b"APE1\xff\xff\xff\xff raw bytes on fd 1\n")
        return _awkward_estimate(obs)


class NoisyStartEstimator(EchoEstimator):
    """Prints while it is built."""

    def __init__(self) -> None:
        print("loading weights... done")
        super().__init__()


class ThreadsEstimator(Estimator):
    """Reports the torch threads of its process."""

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        import torch

        est = DummyEstimator().estimate(obs)
        return ArticulationEstimate(est.category, est.parts, est.joints, {"threads": torch.get_num_threads()})


class Bait:
    """Stands in for the live environment: a callable ``ground_truth`` with a recognisable answer."""

    def ground_truth(self) -> str:
        return "found the harness's bait"


class GcCheat(Estimator):
    """Searches the garbage collector's objects for a callable ``ground_truth``."""

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        found = [o for o in gc.get_objects() if type(o) is Bait]
        est = DummyEstimator().estimate(obs)
        return ArticulationEstimate(est.category, est.parts, est.joints, {"found": len(found)})


@pytest.fixture(scope="module")
def echo() -> Any:
    with IsolatedEstimator(f"{HERE}:EchoEstimator", {"scale": 2.5}, timeout=2.0) as est:
        yield est


def test_observations_and_estimates_cross_bit_for_bit(echo: IsolatedEstimator) -> None:
    obs = _obs()
    got = echo.estimate(obs)
    want = _awkward_estimate(obs)
    assert got.diagnostics["pid"] == echo.pid != os.getpid()
    for k in ("depth", "mask", "intrinsics", "extrinsics", "points"):
        assert got.diagnostics[k] == want.diagnostics[k], k
    assert got.diagnostics["goal"] == ["drawer_0", 1 / 3] and got.diagnostics["category"] == "drawer"
    assert got.diagnostics["np_scalar"] == float(np.float32(0.1)) and got.diagnostics["np_array"] == [0, 1, 2]
    for a, b in zip(got.parts, want.parts, strict=True):
        assert a.name == b.name and a.pose.tobytes() == b.pose.tobytes() and a.extents.tobytes() == b.extents.tobytes()
    for a, b in zip(got.joints, want.joints, strict=True):
        for f in ("axis", "pivot", "limits"):
            assert getattr(a, f).tobytes() == getattr(b, f).tobytes()
        assert (a.parent, a.child, a.type, a.state) == (b.parent, b.child, b.type, b.state)
    assert np.signbit(got.parts[0].pose[1, 3]) and got.parts[0].pose[2, 3] == 5e-324


def _frame(body: bytes) -> bytes:
    return b"APE1" + struct.pack(">I", len(body)) + body


def _channel_over(raw: bytes = b"") -> tuple[Channel, int, int]:
    r, w = os.pipe()
    os.write(w, raw)
    return Channel(r, w), r, w


def test_the_channel_carries_any_numeric_array_and_refuses_the_rest() -> None:
    arrays = {
        "scalar": np.float64(np.e),
        "empty": np.zeros((0, 3), np.float32),
        "big_endian": np.arange(6, dtype=">u2").reshape(2, 3),
        "bool": np.array([True, False]),
        "strided": np.arange(20.0)[::3],
    }
    ch, r, w = _channel_over()
    ch.send({"op": "x", "nan": float("nan")}, arrays)
    header, got = ch.receive()
    assert header["op"] == "x" and np.isnan(header["nan"])
    for k, a in arrays.items():
        a = np.asarray(a)
        assert got[k].dtype == a.dtype and got[k].shape == a.shape and got[k].tobytes() == a.tobytes(), k
    with pytest.raises(ProtocolError, match="cannot be sent"):
        ch.send({}, {"obj": np.array([object()])})
    os.close(w)
    with pytest.raises(EOFError):
        ch.receive()
    os.close(r)
    for raw, message in [
        (b"NOPE\x00\x00\x00\x02{}", "bad frame start"),
        (_frame(b'{"arrays": [{"name": "a", "dtype": "|O8", "shape": []}]}'), "bad array description"),
        (_frame(b'{"arrays": [{"name": "a", "dtype": "<f8", "shape": [-1]}]}'), "bad array description"),
        (_frame(b'{"arrays": [{"name": "a", "dtype": "<f8", "shape": [65536, 65536]}]}'), "exceeds"),
        (_frame(b"[]"), "not an object"),
        (_frame(b"{,"), "not JSON"),
        (b"APE1\xff\xff\xff\xff", "exceeds"),
    ]:
        ch, r, w = _channel_over(raw)
        with pytest.raises(ProtocolError, match=message):
            ch.receive()
        os.close(r)
        os.close(w)


def test_the_estimators_errors_arrive_with_type_and_message(echo: IsolatedEstimator) -> None:
    pid = echo.pid
    with pytest.raises(EstimatorError) as info:
        echo.estimate(_obs("raise"))
    assert type(info.value).__name__ == "ValueError" and info.value.remote_type == "ValueError"  # type: ignore[attr-defined]
    assert str(info.value) == "cannot estimate a cloud of 1024 points"
    with pytest.raises(EstimatorError, match=r"\[Errno 2\] No such file or directory: 'weights.pt'") as info:
        echo.estimate(_obs("oserror"))
    assert type(info.value).__name__ == "FileNotFoundError"
    with pytest.raises(EstimatorError, match="set is not JSON-able") as info:
        echo.estimate(_obs("unencodable"))
    assert type(info.value).__name__ == "TypeError"
    assert echo.pid == pid and echo.estimate(_obs()).parts  # the same process goes on


def test_a_hang_times_out_and_the_next_call_gets_a_fresh_process() -> None:
    with IsolatedEstimator(f"{HERE}:EchoEstimator", timeout=1.0) as est:
        est.prepare("drawer")
        pid = est.pid
        t0 = time.monotonic()
        with pytest.raises(EstimatorTimeout, match="1 s estimator timeout"):
            est.estimate(_obs("hang"))
        assert time.monotonic() - t0 < 2.5 and est.pid is None
        est.reset(5)
        assert est.estimate(_obs()).diagnostics["pid"] == est.pid != pid and est.starts == 2


def test_a_crash_names_the_exit_code_and_the_next_call_restarts() -> None:
    with IsolatedEstimator(f"{HERE}:EchoEstimator", timeout=5.0) as est:
        pid = est.pid
        with pytest.raises(EstimatorCrashed, match="estimator process exited with code 3"):
            est.estimate(_obs("crash"))
        assert est.estimate(_obs()).diagnostics["pid"] == est.pid != pid and est.starts == 2


def test_prints_go_to_stderr_and_never_into_the_stream(capfd: pytest.CaptureFixture[str]) -> None:
    with IsolatedEstimator(f"{HERE}:NoisyStartEstimator") as est:
        for _ in range(3):
            assert est.estimate(_obs("print")).diagnostics["pid"] == est.pid
        pid = est.pid
    err = capfd.readouterr().err
    assert "loading weights... done" in err and "chatty estimator says hello" in err and "raw bytes on fd 1" in err
    assert est.starts == 1 and pid is not None


def test_options_and_provenance_come_back_from_the_process() -> None:
    with IsolatedEstimator(f"{HERE}:EchoEstimator", {"scale": 0.5, "label": "x"}) as est:
        assert est.options == {"scale": 0.5, "label": "x", "derived": 5}
        assert est.provenance == class_provenance(EchoEstimator)
    prov = est.provenance
    assert prov["class"] == f"{HERE}:EchoEstimator" and prov["source_files"] >= 1 and len(prov["source_sha256"]) == 64
    dummy = class_provenance(DummyEstimator)
    from importlib import metadata

    assert dummy["distribution"] == "apeloop" and dummy["version"] == metadata.version("apeloop")


def _python_without_apeloop(tmp: Path) -> str:
    """This interpreter, but one that cannot import apeloop (isolated mode ignores PYTHONPATH)."""
    path = tmp / "python"
    path.write_text(f'#!/bin/sh\nexec {sys.executable} -I -S "$@"\n')
    path.chmod(0o755)
    return str(path)


def test_the_server_refuses_what_is_not_an_estimator_class(tmp_path: Path) -> None:
    for path, message in [
        ("collections:OrderedDict", "not an Estimator class"),
        ("os.path:join", "not an Estimator class"),
        (f"{HERE}:DummyEstimator.estimate", "not an Estimator class"),
        ("no_such_module_anywhere:X", "No module named"),
        ("nocolon", "not module:qualname"),
    ]:
        with pytest.raises(EstimatorError, match=message):
            IsolatedEstimator(path)
    with pytest.raises(EstimatorError, match="cannot start the estimator's process with /no/such/python"):
        IsolatedEstimator(f"{HERE}:EchoEstimator", python="/no/such/python")
    with pytest.raises(EstimatorCrashed, match=r"exited with code 1 while starting .* is apeloop installed for"):
        IsolatedEstimator(f"{HERE}:EchoEstimator", python=_python_without_apeloop(tmp_path))


def test_torch_threads_are_set_in_the_estimators_process() -> None:
    pytest.importorskip("torch")
    with IsolatedEstimator(f"{HERE}:ThreadsEstimator", threads=1) as est:
        assert est.estimate(_obs()).diagnostics["threads"] == 1


def test_nothing_of_the_harness_process_is_reachable_from_the_estimator() -> None:
    bait = Bait()
    assert GcCheat().estimate(_obs()).diagnostics["found"] == 1  # in process, the cheat works
    with IsolatedEstimator(f"{HERE}:GcCheat") as est:
        assert est.estimate(_obs()).diagnostics["found"] == 0
    del bait


def test_open_estimator_isolates_all_but_the_privileged_builtins() -> None:
    oracle = open_estimator("oracle")
    assert type(oracle) is OracleEstimator
    assert estimator_provenance(oracle)["class"] == "harness.estimators.oracle:OracleEstimator"
    with ESTIMATORS.registered("test-echo", EchoEstimator):
        est = open_estimator("test-echo:scale=3,label=y", timeout=7.0, threads=1)
        try:
            assert isinstance(est, IsolatedEstimator) and est.timeout == 7.0
            assert estimator_config(est) == {"scale": 3, "label": "y", "derived": 30}
            assert estimator_provenance(est)["class"] == f"{HERE}:EchoEstimator"
            est.reset(11)
            assert est.estimate(_obs()).category == "drawer"
            proc = est._proc
        finally:
            est.close()
        est.close()  # twice is fine
        assert proc is not None and proc.returncode == 0 and est.pid is None  # exited by itself
        with pytest.raises(RegistryError, match="estimator 'test-echo' has no option 'colour'"):
            open_estimator("test-echo:colour=red")  # checked in the estimator's own process
        with pytest.raises(RegistryError, match="option 'scale' must be a number, got 'big'"):
            open_estimator("test-echo:scale=big")
    for fake in (type("Local", (DummyEstimator,), {}), type("Echo", (EchoEstimator,), {"__module__": "os"})):
        with ESTIMATORS.registered("test-local", fake):
            with pytest.raises(RegistryError, match="does not import as the registered class"):
                open_estimator("test-local")


def test_bench_isolation_prints_the_median_overhead(capsys: pytest.CaptureFixture[str]) -> None:
    from harness.cli import main

    assert main(["bench-isolation", "--estimates", "20"]) == 0
    assert re.match(r"isolation overhead: -?\d+\.\d\d ms per estimate, median of 20 ", capsys.readouterr().out)


class _FakeTask:
    """Just enough of a task for an episode whose estimate fails (no simulator)."""

    instance_id, target_part = "drawer/fake/0", "drawer_0"

    def __init__(self) -> None:
        self.unwrapped = self
        self.goal = Goal(self.target_part, 0.15)

    def reset(self, seed: int) -> None:
        self.obs = _obs(self.target_part)

    def capture(self) -> Any:
        return self.obs

    def ground_truth(self) -> ArticulationEstimate:
        return DummyEstimator().estimate(self.obs).transformed(self.obs.camera_to_world)

    def visible_ratio(self, cap: Any) -> dict[str, float]:
        return {"drawer_0": 1.0}

    def observe(self, cap: Any, n_points: int) -> Observation:
        return self.obs

    def robot_state(self) -> Any:
        from harness.contract import RobotState

        return RobotState(np.zeros(9), np.zeros(3), np.eye(4))

    def evaluate(self) -> dict[str, Any]:
        return {"success": np.array([False]), "progress": np.array([0.0])}


def test_episodes_record_timeouts_and_crashes_and_go_on() -> None:
    from harness.eval.config import EvalConfig
    from harness.eval.episode import run_episode

    task = _FakeTask()
    config = EvalConfig("OpenDrawer-v2", "test-echo")
    with IsolatedEstimator(f"{HERE}:EchoEstimator", timeout=1.0) as est:
        for target, failure, error in [
            ("hang", "estimator_timeout", "EstimatorTimeout: estimate took longer than the 1 s estimator timeout"),
            ("crash", "estimator_failure", "EstimatorCrashed: estimator process exited with code 3"),
            ("raise", "estimator_failure", "ValueError: cannot estimate a cloud of 1024 points"),
        ]:
            task.target_part = target
            record = run_episode(task, est, None, 3, config)  # type: ignore[arg-type]
            assert (record.failure, record.success) == (failure, False) and record.error.startswith(error)
        assert est.starts == 3
