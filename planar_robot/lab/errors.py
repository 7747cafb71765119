"""The lab demo's errors, in one module."""

from __future__ import annotations

__all__ = ['DemoError', 'ScenarioError']


class DemoError(RuntimeError):
    """A scenario that could not run or be read back; the message says which step, with logs."""


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the key."""
