"""Estimators in their own process, behind a proxy the episode drives like any estimator.

:class:`IsolatedEstimator` starts the estimator server (:mod:`harness.remote.server`) in a
fresh interpreter, which imports and builds the estimator there: no plugin holds a reference to
the simulator, the ground truth or the runner, and a plugin that hangs or crashes takes down its
own process only. An estimate that exceeds the timeout kills the process
(:class:`EstimatorTimeout`); a process that dies raises :class:`EstimatorCrashed` naming its exit
code; either way the next call starts a fresh one.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import time
import weakref
from typing import Any

import numpy as np

from harness.contract.errors import ContractError
from harness.contract.estimator import Estimator, EstimatorError
from harness.contract.registry import CATEGORIES
from harness.contract.types import ArticulationEstimate, Goal, Observation
from harness.remote.server import PROTOCOL, Channel, ProtocolError, observation_message

PIPE_BYTES = 1 << 20
"""Pipe buffer asked for towards the estimator (Linux): a 320x240 observation in one go."""


class EstimatorTimeout(EstimatorError):
    """The estimator did not answer within its timeout; its process was killed."""


class EstimatorCrashed(EstimatorError):
    """The estimator's process died (or broke the protocol)."""


class RemoteError(EstimatorError):
    """An exception raised by the estimator in its process. Each remote type gets a subclass of
    this one with the remote name (``DICArtEstimatorError``), so records read as they would
    in process; :attr:`remote_type` holds the name."""

    remote_type = "RemoteError"


_REMOTE_TYPES: dict[str, type[RemoteError]] = {}


def remote_error(type_name: Any, message: Any) -> RemoteError:
    """The harness-side exception for an error the estimator's process reported."""
    name = type_name if isinstance(type_name, str) and type_name.isidentifier() and len(type_name) <= 100 else None
    cls = _REMOTE_TYPES.get(name or "")
    if cls is None:
        cls = RemoteError if name is None else type(name, (RemoteError,), {"remote_type": name})
        if len(_REMOTE_TYPES) < 256:
            _REMOTE_TYPES[name or ""] = cls
    return cls(str(message))


def _child_env(python: str | None) -> dict[str, str]:
    """The server's environment: with this interpreter, this process's ``sys.path`` on
    ``PYTHONPATH`` (classes registered in code by tests import there too); with another
    interpreter (a researcher's own environment), the environment unchanged."""
    env = dict(os.environ)
    if python is None or os.path.abspath(python) == os.path.abspath(sys.executable):  # not realpath: venvs link
        paths = [os.path.abspath(p) if p else os.getcwd() for p in sys.path]
        env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


def _kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    for f in (proc.stdin, proc.stdout):
        if f is not None:
            f.close()


class IsolatedEstimator(Estimator):
    """Proxy of an estimator class run by a server process.

    Args:
        class_path: The estimator class, ``module:qualname`` (importable in ``python``).
        options: Its keyword arguments (from the spec string).
        timeout: Seconds one estimate (or reset) may take before the process is killed.
        start_timeout: Seconds starting the process (imports, ``init``) or ``prepare`` may take.
        python: Interpreter to run the server with (default: this one).
        threads: torch threads in the server (e.g. 1 in evaluation workers; None: torch's default).
        name: The registered name, for messages (the class name if None).

    Raises:
        EstimatorError: the server could not start or the estimator could not be built (a
            :class:`RemoteError` named after the estimator's own exception).
    """

    def __init__(
        self,
        class_path: str,
        options: dict[str, Any] | None = None,
        *,
        timeout: float = 60.0,
        start_timeout: float = 300.0,
        python: str | None = None,
        threads: int | None = None,
        name: str | None = None,
    ) -> None:
        self.class_path, self._options, self.name = class_path, dict(options or {}), name
        self.timeout, self.start_timeout = float(timeout), float(start_timeout)
        self.python, self.threads = python, threads
        self._proc: subprocess.Popen[bytes] | None = None
        self._channel: Channel | None = None
        self._prepared: list[str] = []
        self.starts = 0
        self.resolved: dict[str, Any] = {}
        self.provenance: dict[str, Any] = {}
        self._start()

    @property
    def options(self) -> dict[str, Any]:
        """The estimator's resolved options, as its process reported them."""
        return dict(self.resolved)

    @property
    def pid(self) -> int | None:
        """The server's process id (None while none runs)."""
        return None if self._proc is None else self._proc.pid

    def _start(self) -> None:
        python = self.python or sys.executable
        try:
            proc = subprocess.Popen(
                [python, "-m", "harness.remote.server"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=_child_env(self.python),
                bufsize=0,
            )
        except OSError as exc:
            raise EstimatorError(f"cannot start the estimator's process with {python}: {exc}") from None
        assert proc.stdin is not None and proc.stdout is not None
        with contextlib.suppress(AttributeError, OSError):  # Linux: one observation, one write
            fcntl.fcntl(proc.stdin.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        self._proc, self._channel = proc, Channel(proc.stdout.fileno(), proc.stdin.fileno(), deadlines=True)
        self._finalizer = weakref.finalize(self, _kill, proc)
        self.starts += 1
        try:
            self._init()
        except EstimatorCrashed as exc:
            self._stop()
            raise EstimatorCrashed(
                f"{exc} while starting {self.class_path} (its stderr says why; is apeloop installed for {python}?)"
            ) from None
        except BaseException:
            self._stop()
            raise

    def _init(self) -> None:
        request = {
            "op": "init",
            "protocol": PROTOCOL,
            "class": self.class_path,
            "name": self.name,
            "options": self._options,
            "torch_threads": self.threads,
        }
        reply = self._call(request, None, self.start_timeout)
        self.resolved, self.provenance = dict(reply.get("options") or {}), dict(reply.get("provenance") or {})
        for category in self._prepared:
            self._call({"op": "prepare", "category": category}, None, self.start_timeout)

    def _stop(self) -> None:
        if self._proc is not None:
            self._finalizer.detach()
            _kill(self._proc)
        self._proc, self._channel = None, None

    def _exit_code(self) -> str:
        assert self._proc is not None
        try:
            code = self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            return "closed its protocol stream"
        if code < 0:
            try:
                return f"was killed by signal {-code} ({signal.Signals(-code).name})"
            except ValueError:
                return f"was killed by signal {-code}"
        return f"exited with code {code}"

    def _call(self, header: dict[str, Any], arrays: dict[str, np.ndarray] | None, timeout: float) -> dict[str, Any]:
        """Send one request and return its reply; a dead or silent process is stopped here and
        started again by the next call."""
        if self._channel is None:
            self._start()
        assert self._channel is not None
        op = header["op"]
        deadline = time.monotonic() + timeout
        try:
            self._channel.send(header, arrays, deadline)
            reply, _ = self._channel.receive(deadline)
        except TimeoutError:
            self._stop()
            raise EstimatorTimeout(
                f"{op} took longer than the {timeout:g} s estimator timeout; its process was killed"
            ) from None
        except (EOFError, OSError):
            how = self._exit_code()
            self._stop()
            raise EstimatorCrashed(f"estimator process {how}") from None
        except ProtocolError as exc:
            self._stop()
            raise EstimatorCrashed(f"estimator process broke the protocol: {exc}") from None
        if reply.get("ok") is True:
            return reply
        error = reply.get("error")
        if reply.get("ok") is not False or not isinstance(error, dict):
            self._stop()
            raise EstimatorCrashed(f"estimator process sent a malformed reply to {op}")
        raise remote_error(error.get("type"), error.get("message"))

    def prepare(self, category: str) -> None:
        self._call({"op": "prepare", "category": category}, None, self.start_timeout)
        if category not in self._prepared:
            self._prepared.append(category)

    def reset(self, seed: int) -> None:
        self._call({"op": "reset", "seed": int(seed)}, None, self.timeout)

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        body, arrays = observation_message(obs)
        reply = self._call({"op": "estimate", "observation": body}, arrays, self.timeout)
        try:
            return ArticulationEstimate.from_dict(reply["estimate"])
        except ContractError:
            raise
        except Exception as exc:  # anything the process sent is checked, never trusted
            raise ContractError(f"the estimator's process sent a malformed estimate: {exc!r}") from None

    def close(self) -> None:
        """Ask the estimator to close and its process to exit (killed after 5 s)."""
        if self._channel is not None and self._proc is not None:
            try:
                self._call({"op": "close"}, None, 5.0)
                self._proc.wait(timeout=5.0)
            except (EstimatorError, subprocess.TimeoutExpired):
                pass
        self._stop()

    def __enter__(self) -> IsolatedEstimator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bench_overhead(estimates: int = 200, python: str | None = None) -> dict[str, float]:
    """Milliseconds per estimate of the trivial ``dummy`` estimator in process and through the
    process boundary (1,024 points and a 320x240 depth image); medians over ``estimates``."""
    from harness.estimators.dummy import DummyEstimator

    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 2.0, (240, 320)).astype(np.float32)
    intrinsics = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
    category = CATEGORIES.get(CATEGORIES.names()[0])  # any registered one: the dummy boxes its parts
    obs = Observation(
        depth, depth > 1.0, intrinsics, np.eye(4), category.name, Goal(category.parts[-1], 0.1),
        rng.uniform(-0.3, 0.3, (1024, 3)).astype(np.float32),
    )  # fmt: skip

    def median_ms(est: Estimator) -> float:
        times = []
        for _ in range(estimates):
            t0 = time.perf_counter()
            est.estimate(obs)
            times.append(time.perf_counter() - t0)
        return float(np.median(times)) * 1e3

    local = median_ms(DummyEstimator())
    with IsolatedEstimator("harness.estimators.dummy:DummyEstimator", python=python, threads=1) as remote:
        remote.estimate(obs)  # warm up (first imports in the server)
        isolated = median_ms(remote)
    return {"in_process_ms": local, "isolated_ms": isolated, "overhead_ms": isolated - local, "estimates": estimates}
