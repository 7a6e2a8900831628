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
#: every position a file gives lies this close to the robot (the robot's own within this of the
#: frame's origin): a handover happens within a few meters
MAX_RANGE_M = 20.0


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


def check_near_robot(p: np.ndarray, robot: np.ndarray, what: str, path) -> np.ndarray:
    """``p`` (m) unless it lies more than :data:`MAX_RANGE_M` from the robot."""
    if _farther(p, robot):
        raise DataError(f"{path}: {what!r} {p.tolist()} is more than {MAX_RANGE_M:g} m from the robot")
    return p


def _farther(p: np.ndarray, q: np.ndarray) -> bool:
    """Whether ``p`` lies more than :data:`MAX_RANGE_M` from ``q`` (no overflow at 1e300)."""
    with np.errstate(all="ignore"):
        d = np.abs(np.asarray(p, float) - np.asarray(q, float))
    return bool(not np.all(d <= MAX_RANGE_M) or np.linalg.norm(d) > MAX_RANGE_M)


def check_transfer_time(t: float, t_first: float, t_last: float, path) -> None:
    """The transfer time (s) must lie within the data's time span."""
    if not t_first - 1e-6 <= t <= t_last + 1e-6:
        raise DataError(f"{path}: 'transfer_time' {t:g} s is outside the data ({t_first:.3f}..{t_last:.3f} s)")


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
    robot = vec3(meta, "robot_position", path)
    if _farther(robot, np.zeros(3)):
        raise DataError(f"{path}: 'robot_position' {robot.tolist()} is more than {MAX_RANGE_M:g} m from the origin")
    for key in ("human_initial_position", "reference_otp"):
        check_near_robot(vec3(meta, key, path), robot, key, path)
    try:
        tt = float(meta["transfer_time"])
    except (TypeError, ValueError):
        raise DataError(f"{path}: 'transfer_time' is not a number") from None
    if not np.isfinite(tt):
        raise DataError(f"{path}: 'transfer_time' is not finite")
    return meta
