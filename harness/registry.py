"""One generic registry: names to lazily imported ``"module:attr"`` objects.

Spec strings name an entry and its options: ``NAME[:key=value,...]``. Values are parsed as
int, float, ``true``/``false`` or left as strings. Third-party entries come from the Python
entry-point group given to :meth:`Registry.load_entry_points`.
"""

from __future__ import annotations

import difflib
import importlib
from importlib import metadata
from typing import Any, Generic, TypeVar

T = TypeVar("T")


class RegistryError(ValueError):
    """Unknown name (with a did-you-mean), a name registered twice, or a malformed spec."""


def parse_value(text: str) -> Any:
    """``"3"`` -> 3, ``"0.5"`` -> 0.5, ``"true"`` -> True, anything else stays a string."""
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


class Registry(Generic[T]):
    """Maps names to objects, imported only when first used."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, str | T] = {}
        self._entry_points_loaded = False
        self._group: str | None = None

    def register(self, name: str, target: str | T) -> None:
        """Register ``target`` (an object or a ``"module:attr"`` string) as ``name``."""
        if name in self._entries:
            raise RegistryError(f"{self.kind} {name!r} is already registered")
        self._entries[name] = target

    def load_entry_points(self, group: str) -> None:
        """Also look up names in the entry-point ``group`` (done lazily on first lookup)."""
        self._group = group

    def _load_plugins(self) -> None:
        if self._entry_points_loaded or self._group is None:
            return
        self._entry_points_loaded = True
        for ep in metadata.entry_points(group=self._group):
            if ep.name not in self._entries:
                self._entries[ep.name] = ep.value

    def names(self) -> list[str]:
        """All registered names, sorted."""
        self._load_plugins()
        return sorted(self._entries)

    def get(self, name: str) -> T:
        """The object registered as ``name``."""
        self._load_plugins()
        if name not in self._entries:
            close = difflib.get_close_matches(name, self._entries, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise RegistryError(f"unknown {self.kind} {name!r}{hint} Choose one of {self.names()}")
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
