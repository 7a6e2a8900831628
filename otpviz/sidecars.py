"""JSON sidecars and data errors: what every layer that reads files shares (sources, evaluation,
the CLI). Neutral and low in the stack, so sources never reach up into evaluation.

A sidecar holds at least ``robot_position``, ``human_initial_position``, ``reference_otp``
(robot frame, m) and ``transfer_time`` (s, on the data's own clock).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REQUIRED_KEYS = ("robot_position", "human_initial_position", "reference_otp", "transfer_time")


class DataError(ValueError):
    """Bad input data; the message is one line naming the file and the problem."""


def vec3(meta: dict, key: str, path: Path) -> np.ndarray:
    """``meta[key]`` as a finite 3-vector; DataError naming ``path`` otherwise."""
    try:
        v = np.asarray(meta[key], dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{path}: {key!r} is not a list of 3 numbers") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise DataError(f"{path}: {key!r} is not a list of 3 finite numbers")
    return v


def read_sidecar(path: Path) -> dict:
    """Read and check a JSON sidecar (a motion's or a recording's)."""
    try:
        meta = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text (JSON) file") from None
    if not isinstance(meta, dict):
        raise DataError(f"{path}: expected a JSON object")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise DataError(f"{path}: missing key(s) {', '.join(missing)}")
    for key in ("robot_position", "human_initial_position", "reference_otp"):
        vec3(meta, key, path)
    try:
        tt = float(meta["transfer_time"])
    except (TypeError, ValueError):
        raise DataError(f"{path}: 'transfer_time' is not a number") from None
    if not np.isfinite(tt):
        raise DataError(f"{path}: 'transfer_time' is not finite")
    return meta
