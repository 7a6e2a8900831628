"""Parameter ranges, checked where a configuration is made: a value outside its range is
refused with what is allowed, never with "absurd value"."""

from __future__ import annotations


def check_bounds(what: str, obj, allowed: dict[str, tuple[bool, str]]) -> None:
    """ValueError naming every field of ``obj`` whose check failed, its value and what it may
    be: ``allowed`` maps a field to (its check passed, what is allowed, e.g. "in (0, 1)")."""
    bad = [f"{field}={show(getattr(obj, field))} must be {rule}" for field, (ok, rule) in allowed.items() if not ok]
    if bad:
        raise ValueError(f"{what}: {'; '.join(bad)}")


def show(value) -> str:
    """A value as a command line gives it (a tuple as numbers separated by /)."""
    if isinstance(value, tuple) and all(isinstance(v, (int, float)) for v in value):
        return "/".join(f"{v:g}" for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)
