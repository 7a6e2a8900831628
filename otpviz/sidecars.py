"""JSON sidecars and data errors: what every layer that reads files shares (sources, evaluation,
the CLI). Neutral and low in the stack, so sources never reach up into evaluation.

A sidecar holds at least ``robot_position``, ``human_initial_position``, ``reference_otp``
(robot frame, m) and ``transfer_time`` (s, on the data's own clock). :func:`check_fields` is the
one place where every key otpviz reads is checked for type and range, whichever command reads
it: numbers are finite numbers (never strings or booleans), booleans are booleans.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from otpviz.types import HANDS

REQUIRED_KEYS = ("robot_position", "human_initial_position", "reference_otp", "transfer_time")
#: every position a file gives lies this close to the robot (the robot's own within this of the
#: frame's origin): a handover happens within a few meters
MAX_RANGE_M = 20.0


class DataError(ValueError):
    """Bad input data; the message is one line naming the file and the problem."""


def is_number(v) -> bool:
    """A finite JSON number: not a string, not a boolean (``true`` is no 1 s), not NaN."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def vec3(meta: dict, key: str, path: Path) -> np.ndarray:
    """``meta[key]`` as a finite 3-vector; DataError naming ``path`` otherwise."""
    v = meta.get(key)
    if not (isinstance(v, list) and len(v) == 3 and all(map(is_number, v))):
        raise DataError(f"{path}: {key!r} must be a list of 3 finite numbers (m), got {_short(v)}")
    return np.asarray(v, dtype=float)


def check_near_robot(p: np.ndarray, robot: np.ndarray, what: str, path) -> np.ndarray:
    """``p`` (m) unless it lies more than :data:`MAX_RANGE_M` from the robot."""
    if _farther(p, robot):
        raise DataError(f"{path}: {what!r} {p.tolist()} is more than {MAX_RANGE_M:g} m from the robot")
    return p


def far_rows(rows: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """Indices of the (N, 3) ``rows`` (m) that lie more than :data:`MAX_RANGE_M` from ``robot``."""
    with np.errstate(all="ignore"):
        d = np.abs(np.asarray(rows, float) - np.asarray(robot, float))
        far = ~np.all(d <= MAX_RANGE_M, axis=1) | (np.linalg.norm(np.minimum(d, MAX_RANGE_M + 1), axis=1) > MAX_RANGE_M)
    return np.nonzero(far)[0]


def _farther(p: np.ndarray, q: np.ndarray) -> bool:
    """Whether ``p`` lies more than :data:`MAX_RANGE_M` from ``q`` (no overflow at 1e300)."""
    return len(far_rows(np.reshape(p, (1, 3)), q)) > 0


def check_transfer_time(t: float, t_first: float, t_last: float, path, tol_s: float = 1e-6) -> None:
    """The transfer time (s) must lie within the data's time span (give or take ``tol_s``)."""
    if not t_first - tol_s <= t <= t_last + tol_s:
        raise DataError(f"{path}: 'transfer_time' {t:g} s is outside the data ({t_first:.3f}..{t_last:.3f} s)")


def read_sidecar(path: Path) -> dict:
    """Read a JSON sidecar (a motion's or a recording's) and check it (:func:`check_fields`)."""
    try:
        meta = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text (JSON) file") from None
    return check_fields(meta, path)


def check_fields(meta, path) -> dict:
    """``meta`` if every key otpviz reads has the type and range it must have; DataError naming
    ``path``, the key and what is allowed otherwise. Also what ``annotate`` is about to write."""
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
    if not is_number(meta["transfer_time"]):
        raise DataError(f"{path}: 'transfer_time' must be a finite number of seconds, got {_short(meta['transfer_time'])}")
    if not isinstance(meta.get("valid", True), bool):
        raise DataError(f"{path}: 'valid' must be true or false, got {_short(meta['valid'])}")
    failures = meta.get("hard_failures", [])
    if not (isinstance(failures, list) and all(isinstance(f, str) for f in failures)):
        raise DataError(f"{path}: 'hard_failures' must be a list of strings, got {_short(failures)}")
    if meta.get("hand", "right") not in HANDS:
        raise DataError(f"{path}: 'hand' must be right, left or any, got {_short(meta['hand'])}")
    for key in ("fps", "n_frames"):
        if key in meta and not (is_number(meta[key]) and meta[key] > 0):
            raise DataError(f"{path}: {key!r} must be a number > 0, got {_short(meta[key])}")
    if "camera" in meta:
        _check_camera(meta["camera"], robot, path)
    for key in ("hand_truth", "chest_truth"):
        if key in meta:
            truth_rows(meta, key, path)
    if "hand_visible" in meta:
        visible, truth = meta["hand_visible"], meta.get("hand_truth")
        if not (isinstance(visible, list) and all(isinstance(v, bool) for v in visible)
                and isinstance(truth, list) and len(visible) == len(truth)):
            raise DataError(f"{path}: 'hand_visible' must be one true/false per hand_truth row")
    return meta


def _check_camera(cam, robot: np.ndarray, path) -> None:
    if not isinstance(cam, dict) or "position_m" not in cam or "tilt_deg" not in cam:
        raise DataError(f"{path}: 'camera' must hold position_m and tilt_deg (the camera pose in the robot frame)")
    check_near_robot(vec3(cam, "position_m", f"{path}: camera"), robot, "camera.position_m", path)
    if not (is_number(cam["tilt_deg"]) and -90 < cam["tilt_deg"] < 90):
        raise DataError(f"{path}: 'camera.tilt_deg' must be a number of degrees in (-90, 90), got {_short(cam['tilt_deg'])}")
    yaw = cam.get("yaw_deg", 0.0)
    if not (is_number(yaw) and -180 <= yaw <= 180):
        raise DataError(f"{path}: 'camera.yaw_deg' must be a number of degrees in [-180, 180], got {_short(yaw)}")


def truth_rows(meta: dict, key: str, path) -> np.ndarray | None:
    """The optional per-frame ``[t, x, y, z]`` rows (s, robot frame m) of ``meta[key]``, with
    increasing t; None without them."""
    if key not in meta:
        return None
    rows = meta[key]
    ok = isinstance(rows, list) and all(isinstance(r, list) and len(r) == 4 and all(map(is_number, r)) for r in rows)
    arr = np.asarray(rows, dtype=float).reshape(-1, 4) if ok else None
    if arr is None or np.any(np.diff(arr[:, 0]) <= 0):
        raise DataError(f"{path}: {key!r} must be rows of [t, x, y, z] (finite numbers) with increasing t")
    return arr


def _short(v) -> str:
    """A JSON value as a user wrote it, cut to one short phrase."""
    text = json.dumps(v)
    return text if len(text) <= 40 else text[:37] + "..."
