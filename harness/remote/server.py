"""An estimator in its own process: a framed wire protocol and the estimator server.

The harness never holds a non-privileged estimator in its own process: it starts this server
(:class:`harness.eval.isolation.IsolatedEstimator` does), which imports and builds the estimator
and answers requests over the child's stdin and stdout, so the estimator holds no reference to
the simulator, the ground truth or the runner. Run it as::

    python -m harness.remote.server

The harness starts it with its own interpreter by default. To run your estimator in your own
Python environment (your torch, your CUDA), install apeloop and your package there and give the
harness that interpreter (``open_estimator(spec, python="/path/to/env/bin/python")``); the server
then imports your estimator there and only observations and estimates cross the boundary.

Framing, in both directions: ``b"APE1"``, the header's length (4 bytes, big-endian), the header
(UTF-8 JSON object), then the raw bytes of each array the header's ``arrays`` lists
(``{"name", "dtype", "shape"}``, dtypes of kinds ``b i u f`` only, C order). Nothing is ever
pickled: an estimate travels back as :meth:`ArticulationEstimate.to_dict` JSON and is rebuilt,
and so validated, with :meth:`ArticulationEstimate.from_dict`.

Requests (``op``) and their replies (``{"ok": true, ...}``):

- ``init``: ``class`` (``module:qualname``), ``name`` (optional, for messages), ``options``, ``protocol``, ``torch_threads`` (an
  int sets torch's thread count if torch is importable; null leaves it) -> ``options`` (the
  estimator's resolved options) and ``provenance`` (:func:`class_provenance`).
- ``prepare``: ``category`` -> nothing.
- ``reset``: ``seed`` -> nothing.
- ``estimate``: ``observation`` (``category``, ``goal``) with the arrays ``depth``, ``mask``,
  ``intrinsics``, ``extrinsics``, ``points`` -> ``estimate``.
- ``close``: the server closes the estimator, answers and exits 0 (also on end of input).

A failure answers ``{"ok": false, "error": {"type": NAME, "message": TEXT}}`` and the server goes
on. The server takes fds 0 and 1 for the protocol at start, points fd 1 at stderr (a plugin that
prints cannot corrupt the stream) and fd 0 at ``/dev/null``, and exits when its parent does.
"""

from __future__ import annotations

import hashlib
import importlib
import io
import json
import os
import re
import select
import signal
import struct
import sys
import threading
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from harness.contract.estimator import Estimator, EstimatorError
from harness.contract.registry import check_options
from harness.contract.types import ArticulationEstimate, Goal, Observation

PROTOCOL = 1
"""Version of the message set; ``init`` refuses another."""

MAGIC = b"APE1"
MAX_HEADER_BYTES = 64 << 20
MAX_ARRAY_BYTES = 1 << 30
_DTYPE = re.compile(r"[<>|=][biuf][1248]")
_OBSERVATION_ARRAYS = ("depth", "mask", "intrinsics", "extrinsics", "points")

Arrays = dict[str, np.ndarray]


class ProtocolError(EstimatorError):
    """A malformed frame or message: the other side is not speaking this protocol."""


def _jsonable(x: Any) -> Any:
    """numpy scalars and arrays as Python values (for estimator diagnostics); else TypeError."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON-able")


class Channel:
    """Framed messages over a pair of file descriptors.

    Args:
        rfd: Descriptor to read messages from.
        wfd: Descriptor to write messages to.
        deadlines: Make ``wfd`` non-blocking, so that :meth:`send` and :meth:`receive` can give
            up at a deadline (the harness's side; the server blocks).
    """

    def __init__(self, rfd: int, wfd: int, deadlines: bool = False) -> None:
        self._r = io.FileIO(rfd, "rb", closefd=False)
        self._w = io.FileIO(wfd, "wb", closefd=False)
        self._rfd, self._wfd, self._deadlines = rfd, wfd, deadlines
        if deadlines:
            os.set_blocking(wfd, False)

    def _wait(self, fd: int, write: bool, deadline: float | None) -> None:
        if deadline is None:
            return
        poller = select.poll()  # poll, not select: no limit on the descriptor's number
        poller.register(fd, select.POLLOUT if write else select.POLLIN)
        if not poller.poll(max(deadline - time.monotonic(), 0.0) * 1e3):
            raise TimeoutError("no answer before the deadline")

    def _read_exact(self, n: int, deadline: float | None) -> bytearray:
        buf = bytearray(n)
        view, got = memoryview(buf), 0
        while got < n:
            self._wait(self._rfd, False, deadline)
            k = self._r.readinto(view[got:])
            if k == 0:
                raise EOFError("the other side closed the stream")
            got += k or 0
        return buf

    def _write_all(self, data: bytes | memoryview, deadline: float | None) -> None:
        view, done = memoryview(data).cast("B"), 0
        while done < len(view):
            if self._deadlines:
                self._wait(self._wfd, True, deadline)
            k = self._w.write(view[done:])
            done += k or 0

    def send(self, header: dict[str, Any], arrays: Arrays | None = None, deadline: float | None = None) -> None:
        """Write one message: ``header`` (JSON-able; numpy values become Python ones), then the
        raw bytes of ``arrays``."""
        arrays = {k: np.asarray(v, order="C") for k, v in (arrays or {}).items()}
        for name, a in arrays.items():
            if not _DTYPE.fullmatch(a.dtype.str):
                raise ProtocolError(f"array {name!r}: dtype {a.dtype} cannot be sent (numbers and bools only)")
        specs = [{"name": k, "dtype": a.dtype.str, "shape": list(a.shape)} for k, a in arrays.items()]
        body = json.dumps({**header, "arrays": specs}, default=_jsonable).encode()
        if len(body) > MAX_HEADER_BYTES:
            raise ProtocolError(f"message header of {len(body)} bytes exceeds {MAX_HEADER_BYTES}")
        self._write_all(MAGIC + struct.pack(">I", len(body)) + body, deadline)
        for a in arrays.values():
            if a.nbytes:
                self._write_all(a.data, deadline)

    def receive(self, deadline: float | None = None) -> tuple[dict[str, Any], Arrays]:
        """Read one message; :class:`ProtocolError` for anything but a well-formed one,
        ``EOFError`` when the stream ends, ``TimeoutError`` at the deadline."""
        prefix = bytes(self._read_exact(8, deadline))
        if prefix[:4] != MAGIC:
            raise ProtocolError(f"bad frame start {prefix!r}")
        (size,) = struct.unpack(">I", prefix[4:])
        if size > MAX_HEADER_BYTES:
            raise ProtocolError(f"message header of {size} bytes exceeds {MAX_HEADER_BYTES}")
        try:
            header = json.loads(bytes(self._read_exact(size, deadline)))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise ProtocolError(f"message header is not JSON: {exc}") from None
        if not isinstance(header, dict) or not isinstance(specs := header.pop("arrays", []), list):
            raise ProtocolError("message header is not an object with an 'arrays' list")
        arrays: Arrays = {}
        for spec in specs:
            name, dtype, shape = _array_spec(spec)
            count = int(np.prod(shape, dtype=np.int64)) if shape else 1
            nbytes = count * dtype.itemsize
            if nbytes > MAX_ARRAY_BYTES:
                raise ProtocolError(f"array {name!r} of {nbytes} bytes exceeds {MAX_ARRAY_BYTES}")
            arrays[name] = np.frombuffer(self._read_exact(nbytes, deadline), dtype=dtype).reshape(shape)
        return header, arrays


def _array_spec(spec: Any) -> tuple[str, np.dtype, tuple[int, ...]]:
    try:
        name, dtype, shape = spec["name"], spec["dtype"], spec["shape"]
        ok = isinstance(name, str) and isinstance(dtype, str) and _DTYPE.fullmatch(dtype) is not None
        ok = ok and isinstance(shape, list) and len(shape) <= 8
        ok = ok and all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 2**40 for n in shape)
    except (TypeError, KeyError):
        ok = False
    if not ok:
        raise ProtocolError(f"bad array description {spec!r}")
    return name, np.dtype(dtype), tuple(shape)


def observation_message(obs: Observation) -> tuple[dict[str, Any], Arrays]:
    """An observation as a message body: its scalars in JSON, its arrays raw."""
    body = {"category": obs.category, "goal": {"target_part": obs.goal.target_part, "amount": obs.goal.amount}}
    return body, {k: np.asarray(getattr(obs, k)) for k in _OBSERVATION_ARRAYS}


def observation_from_message(body: Any, arrays: Arrays) -> Observation:
    """Inverse of :func:`observation_message`: the same arrays, bit for bit; validated."""
    missing = [k for k in _OBSERVATION_ARRAYS if k not in arrays]
    if missing or not isinstance(body, dict) or not isinstance(body.get("goal"), dict):
        raise ProtocolError(f"malformed observation (missing arrays {missing})")
    try:
        goal = Goal(body["goal"]["target_part"], body["goal"]["amount"])
        return Observation(**{k: arrays[k] for k in _OBSERVATION_ARRAYS}, category=body["category"], goal=goal)
    except KeyError as exc:
        raise ProtocolError(f"malformed observation: no {exc}") from None


def class_path(cls: type) -> str:
    """``module:qualname`` of a class, as ``init`` takes it."""
    return f"{cls.__module__}:{cls.__qualname__}"


def import_class(path: str) -> Any:
    """The object at ``module:qualname``."""
    module, sep, qualname = path.partition(":")
    if not sep or not module or not qualname:
        raise EstimatorError(f"class path {path!r} is not module:qualname")
    if "<locals>" in qualname:
        raise EstimatorError(f"{path} is defined inside a function; define it at module level to run it apart")
    obj: Any = importlib.import_module(module)
    for attr in qualname.split("."):
        obj = getattr(obj, attr)
    return obj


def resolved_options(estimator: Estimator) -> dict[str, Any]:
    """An estimator's resolved options: its public scalar attributes (weights' hashes among them)."""
    return {
        k: v for k, v in vars(estimator).items() if not k.startswith("_") and isinstance(v, int | float | str | bool)
    }


def _source_files(module: Any) -> tuple[Path | None, list[Path]]:
    """The estimator's source: the ``*.py`` files under its module's package directory (the
    module's own file for a top-level module)."""
    file = getattr(module, "__file__", None)
    if not file:
        return None, []
    path = Path(file).resolve()
    if hasattr(module, "__path__") or "." in module.__name__:
        root = path.parent
        return root, sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
    return path.parent, [path]


def class_provenance(cls: type, path: str | None = None) -> dict[str, Any]:
    """Where an estimator class comes from: the ``module:qualname`` it is imported by (``path``,
    default its own), the distribution that provides that top-level module and its version,
    and a SHA-256 over the module's source files."""
    path = path or class_path(cls)
    name = path.partition(":")[0]
    module = sys.modules[name]
    dists = sorted(set(metadata.packages_distributions().get(name.split(".")[0], [])))
    version = None
    if len(dists) == 1:
        try:
            version = metadata.version(dists[0])
        except metadata.PackageNotFoundError:
            pass
    root, files = _source_files(module)
    digest = hashlib.sha256()
    for p in files:
        digest.update(str(p.relative_to(root) if root else p.name).encode() + b"\0")
        digest.update(hashlib.sha256(p.read_bytes()).digest())
    return {
        "class": path,
        "distribution": ",".join(dists) or None,
        "version": version,
        "source_sha256": digest.hexdigest() if files else None,
        "source_files": len(files),
    }


def _set_torch_threads(n: int) -> None:
    try:  # optional: imported by name so that the contract itself never depends on torch
        torch = importlib.import_module("torch")
    except ImportError:
        return
    torch.set_num_threads(n)


class _Server:
    """One estimator, built by ``init``, driven by the requests that follow."""

    def __init__(self) -> None:
        self.estimator: Estimator | None = None

    def _built(self) -> Estimator:
        if self.estimator is None:
            raise EstimatorError("no estimator: the first request must be init")
        return self.estimator

    def handle(self, header: dict[str, Any], arrays: Arrays) -> dict[str, Any]:
        op = header.get("op")
        if op == "init":
            if self.estimator is not None:
                raise EstimatorError("init was already done")
            if header.get("protocol") != PROTOCOL:
                raise ProtocolError(f"protocol {header.get('protocol')!r} requested, this server speaks {PROTOCOL}")
            if header.get("torch_threads") is not None:
                _set_torch_threads(int(header["torch_threads"]))
            path = str(header.get("class"))
            cls = import_class(path)
            if not (isinstance(cls, type) and issubclass(cls, Estimator)):
                raise EstimatorError(f"{path} is a {type(cls).__name__}, not an Estimator class")
            options = dict(header.get("options") or {})
            options = check_options("estimator", str(header.get("name") or cls.__name__), cls, options)
            self.estimator = cls(**options)
            return {"options": resolved_options(self.estimator), "provenance": class_provenance(cls, path)}
        if op == "prepare":
            self._built().prepare(str(header["category"]))
            return {}
        if op == "reset":
            self._built().reset(int(header["seed"]))
            return {}
        if op == "estimate":
            obs = observation_from_message(header.get("observation"), arrays)
            est = self._built().estimate(obs)
            if not isinstance(est, ArticulationEstimate):
                raise EstimatorError(f"estimate() returned {type(est).__name__}, not ArticulationEstimate")
            return {"estimate": est.to_dict()}
        if op == "close":
            if self.estimator is not None:
                self.estimator.close()
            return {}
        raise ProtocolError(f"unknown request {op!r}")


def _error(exc: Exception) -> dict[str, Any]:
    return {"ok": False, "error": {"type": type(exc).__name__, "message": str(exc)}}


def serve(channel: Channel) -> int:
    """Answer requests until ``close`` or the end of input; the exit status."""
    server = _Server()
    while True:
        try:
            header, arrays = channel.receive()
        except EOFError:
            return 0
        try:
            reply: dict[str, Any] = {"ok": True, **server.handle(header, arrays)}
        except Exception as exc:  # the estimator's failure travels back; the server goes on
            reply = _error(exc)
        try:
            try:
                channel.send(reply)
            except OSError:
                raise
            except Exception as exc:  # a reply that cannot be encoded (diagnostics that are not JSON)
                channel.send(_error(exc))
        except OSError:  # the harness is gone
            return 1
        if header.get("op") == "close":
            return 0


def _exit_with_parent(parent: int) -> None:
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="apeloop-parent-watch", daemon=True).start()


def main() -> int:
    """The server's entry point: protocol on the original fds 0 and 1, prints to stderr."""
    rfd, wfd = os.dup(0), os.dup(1)  # not inheritable: a plugin's subprocesses never get them
    sys.stdout.flush()
    os.dup2(2, 1)
    if isinstance(sys.stdout, io.TextIOWrapper):
        sys.stdout.reconfigure(line_buffering=True)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the harness's to handle
    _exit_with_parent(os.getppid())
    return serve(Channel(rfd, wfd))


if __name__ == "__main__":
    sys.exit(main())
