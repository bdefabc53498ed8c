"""One generic registry: names to lazily imported ``"module:attr"`` objects.

Every extension point of apeloop is a registry filled from a Python entry-point group, apeloop's
own entries included (they are declared in its ``pyproject.toml``), so a new task, policy,
estimator, category or command is one module plus one entry point:

========== ======================= =====================================================
registry   entry-point group       an entry names
========== ======================= =====================================================
TASKS      ``apeloop.tasks``       a task environment class (registered with Gymnasium)
POLICIES   ``apeloop.policies``    a :class:`~harness.contract.policy.Policy` class
ESTIMATORS ``apeloop.estimators``  an :class:`~harness.contract.estimator.Estimator` class
CATEGORIES ``apeloop.categories``  a :class:`~harness.contract.categories.CategorySpec`
COMMANDS   ``apeloop.commands``    ``register(subparsers)``, adding ``apeloop`` subcommands
========== ======================= =====================================================

Spec strings name an entry and its options: ``NAME[:key=value,...]``. Values are parsed as
int, float, ``true``/``false`` (any case) or left as strings.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import importlib
import inspect
from collections.abc import Iterator
from importlib import metadata
from typing import Any, Generic, TypeVar

from harness.contract.errors import ApeloopError

T = TypeVar("T")


class RegistryError(ApeloopError, ValueError):
    """Unknown name (with a did-you-mean), a name registered twice, or a malformed spec."""


def parse_value(text: str) -> Any:
    """``"3"`` -> 3, ``"0.5"`` -> 0.5, ``"true"``/``"FALSE"`` -> bool, anything else stays a string."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """Split ``NAME[:key=value,...]`` into the name and its options."""
    name, _, rest = spec.partition(":")
    name = name.strip()
    if not name:
        raise RegistryError(f"malformed spec {spec!r}: expected NAME[:key=value,...]")
    options: dict[str, Any] = {}
    if rest.strip():
        for item in rest.split(","):
            key, eq, value = item.partition("=")
            if not eq or not key.strip():
                raise RegistryError(f"malformed spec {spec!r}: option {item!r} is not key=value")
            if key.strip() in options:
                raise RegistryError(f"malformed spec {spec!r}: option {key.strip()!r} given twice")
            options[key.strip()] = parse_value(value.strip())
    return name, options


def _option_type(default: Any, annotation: Any = None) -> type | None:
    """The type an option's default asks for (None: any); a default of None asks for text when
    the annotation says ``str | None`` (a checkpoint path), else takes anything."""
    for t in (bool, int, float, str):  # bool before int: True is an int too
        if isinstance(default, t):
            return t
    if default is None and isinstance(annotation, str) and annotation.replace(" ", "") in ("str|None", "None|str"):
        return str
    return None


def _is_a(value: Any, wanted: type) -> bool:
    """Whether a parsed spec value is of the option's type (an integer passes for a number)."""
    if wanted is bool or isinstance(value, bool):
        return isinstance(value, bool) and wanted is bool
    if wanted is float:
        return isinstance(value, (int, float))
    return isinstance(value, wanted)


def check_options(kind: str, name: str, cls: Any, options: dict[str, Any]) -> dict[str, Any]:
    """Refuse, naming the valid ones, an option the class does not take, and a value whose type
    differs from its default's (a number for a number, true/false for a flag); returns the
    options with a text option's value kept as text (``coupling=true`` is ``"true"``, for the
    class to judge), or as given where there is no signature to read."""
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):  # no signature to read: the constructor decides
        return options
    keyword = [p for p in params.values() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    defaults = {p.name: p.default for p in keyword}
    annotations = {p.name: p.annotation for p in keyword}
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        fields = getattr(cls, "option_fields", None)  # a dataclass whose fields the keywords set
        if not dataclasses.is_dataclass(fields):
            return options
        defaults = {f.name: f.default for f in dataclasses.fields(fields)}
        annotations = {f.name: f.type for f in dataclasses.fields(fields)}
    known = list(defaults)
    out = dict(options)
    for key, value in options.items():
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            takes = f"its options: {', '.join(known)}" if known else "it takes no options"
            raise RegistryError(f"{kind} {name!r} has no option {key!r}{hint}; {takes}")
        wanted = _option_type(defaults[key], annotations.get(key))
        if wanted is str and not isinstance(value, str):  # parsed as a number or flag: it was text
            out[key] = str(value).lower() if isinstance(value, bool) else str(value)
            continue
        if wanted is not None and not _is_a(value, wanted):
            what = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}[wanted]
            sep = " (options are separated by commas: NAME:key=value,key=value)" if ":" in str(value) else ""
            raise RegistryError(f"{kind} {name!r}: option {key!r} must be {what}, got {value!r}{sep}")
    return out


class Registry(Generic[T]):
    """Maps names to objects, imported only when first used.

    Args:
        kind: What the entries are, for messages (``estimator``).
        group: The entry-point group the entries come from.
    """

    def __init__(self, kind: str, group: str | None = None) -> None:
        self.kind = kind
        self.group = group
        self._entries: dict[str, str | T] = {}
        self._collisions: dict[str, set[str]] = {}
        self._entry_points_loaded = False

    def register(self, name: str, target: str | T) -> None:
        """Register ``target`` (an object or a ``"module:attr"`` string) as ``name``."""
        self._load_entry_points()
        if name in self._entries:
            raise RegistryError(f"{self.kind} {name!r} is already registered")
        self._entries[name] = target

    def unregister(self, name: str) -> None:
        """Forget ``name`` (tests use :meth:`registered` instead)."""
        self._entries.pop(name, None)

    @contextlib.contextmanager
    def registered(self, name: str, target: str | T) -> Iterator[None]:
        """Register ``name`` for the duration of a ``with`` block."""
        self.register(name, target)
        try:
            yield
        finally:
            self.unregister(name)

    def _load_entry_points(self) -> None:
        if self._entry_points_loaded or self.group is None:
            return
        self._entry_points_loaded = True
        for ep in metadata.entry_points(group=self.group):
            old = self._entries.get(ep.name)
            if old is None:
                self._entries[ep.name] = ep.value
            elif old != ep.value:  # two distributions claim one name
                self._collisions.setdefault(ep.name, {str(old)}).add(ep.value)

    def names(self) -> list[str]:
        """All registered names, sorted."""
        self._load_entry_points()
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        self._load_entry_points()
        return name in self._entries

    def target(self, name: str) -> str | T:
        """What ``name`` is registered as, without importing it: a ``"module:attr"`` string (or
        the object, once imported or when registered as one)."""
        self._check(name)
        return self._entries[name]

    def _check(self, name: str) -> None:
        self._load_entry_points()
        if name in self._collisions:
            raise RegistryError(
                f"{self.kind} {name!r} is registered by several packages: {sorted(self._collisions[name])}"
            )
        if name not in self._entries:
            close = difflib.get_close_matches(name, self._entries, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise RegistryError(f"unknown {self.kind} {name!r}{hint} Choose one of {self.names()}")

    def get(self, name: str) -> T:
        """The object registered as ``name``."""
        self._check(name)
        target = self._entries[name]
        if isinstance(target, str):
            module, _, attr = target.partition(":")
            try:
                obj = getattr(importlib.import_module(module), attr)
            except (ImportError, AttributeError) as exc:
                raise RegistryError(f"{self.kind} {name!r}: cannot import {target!r}: {exc}") from exc
            self._entries[name] = obj
            return obj  # type: ignore[no-any-return]
        return target


ESTIMATORS: Registry[Any] = Registry("estimator", "apeloop.estimators")
TASKS: Registry[Any] = Registry("task", "apeloop.tasks")
POLICIES: Registry[Any] = Registry("policy", "apeloop.policies")
CATEGORIES: Registry[Any] = Registry("category", "apeloop.categories")
COMMANDS: Registry[Any] = Registry("command", "apeloop.commands")
