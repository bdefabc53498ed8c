"""The root of every apeloop exception, and the contract's own."""

from __future__ import annotations


class ApeloopError(Exception):
    """Root of every error apeloop raises on purpose. Each package subclasses it once (its own
    root), and the command line turns any of them into one line and exit status 2."""


class ContractError(ApeloopError, ValueError):
    """A value breaks the data contract (non-finite number, bad rotation, unknown part...)."""
