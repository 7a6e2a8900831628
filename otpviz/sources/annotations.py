"""The JSON sidecar beside a recording (``<recording>.json``): what the depth cannot say.

Keys shared with the dataset's sidecars: ``robot_position``, ``human_initial_position``,
``reference_otp``, ``transfer_time`` (robot frame, m, s; the recording's device clock). Own keys:
``camera`` (``position_m``, ``tilt_deg``, ``yaw_deg``: the depth camera's pose in the robot frame),
``scenario`` (free text or an object), ``hand`` (``right``, the default, ``left`` or ``any``: the
hand that hands over, which the depth initializer looks for) and, for synthetic recordings, per
frame: ``hand_truth`` and ``chest_truth`` (``[t, x, y, z]``, robot frame: the drawn hand's centre
and the BODY_34 chest joint) and ``hand_visible`` (one boolean per ``hand_truth`` row: the hand's
centre projects into the depth image and is not hidden behind another surface; see
:func:`otpviz.sources.synthetic.hand_visible`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from otpviz.outputs import write_text_atomic
from otpviz.sidecars import DataError, check_fields, read_sidecar, truth_rows
from otpviz.geometry import CameraMount

CAMERA_KEYS = ("position_m", "tilt_deg")


@dataclass
class Annotation:
    path: Path
    mount: CameraMount
    robot_position: np.ndarray
    human_position: np.ndarray
    reference_otp: np.ndarray
    transfer_time: float
    scenario: object = None
    hand_truth: np.ndarray | None = None  # (N, 4): t, x, y, z
    hand_visible: np.ndarray | None = None  # (N,) bool, one per hand_truth row
    chest_truth: np.ndarray | None = None  # (M, 4): t, x, y, z
    hand: str = "right"  # the hand that hands over: right, left or any
    raw: dict = field(default_factory=dict)

    def truth_at(self, t: float, tol_s: float = 1e-3) -> np.ndarray | None:
        """Ground-truth hand position (robot frame) at device time ``t``, if there is one."""
        k = _row_at(self.hand_truth, t, tol_s)
        return None if k is None else self.hand_truth[k, 1:]

    def chest_at(self, t: float, tol_s: float = 1e-3) -> np.ndarray | None:
        """Ground-truth chest (robot frame) at device time ``t``, if there is one."""
        k = _row_at(self.chest_truth, t, tol_s)
        return None if k is None else self.chest_truth[k, 1:]

    def visible_at(self, t: float, tol_s: float = 1e-3) -> bool | None:
        """Whether the true hand can be seen at device time ``t``; None where unknown."""
        k = _row_at(self.hand_truth, t, tol_s)
        return None if k is None or self.hand_visible is None else bool(self.hand_visible[k])


def _row_at(rows: np.ndarray | None, t: float, tol_s: float) -> int | None:
    """Index of the ``[t, ...]`` row at time ``t`` (within ``tol_s``), or None."""
    if rows is None or len(rows) == 0:
        return None
    k = int(np.searchsorted(rows[:, 0], t))
    best = min((j for j in (k - 1, k) if 0 <= j < len(rows)), key=lambda j: abs(rows[j, 0] - t))
    return best if abs(rows[best, 0] - t) <= tol_s else None


def sidecar_path(recording: Path) -> Path:
    return Path(recording).with_suffix(".json")


def read_annotation(recording: Path) -> Annotation:
    """The sidecar of ``recording``; DataError (one line) if it is missing or incomplete."""
    path = sidecar_path(recording)
    if not path.exists():
        raise DataError(f"{path}: no annotation beside {Path(recording).name} (create one with otpviz annotate)")
    return annotation_from(read_sidecar(path), path)  # every key's type and range checked


def annotation_from(meta: dict, path: Path, mount: CameraMount | None = None) -> Annotation:
    """The annotation a sidecar's content gives (``path``: where it came from, for errors; a
    sidecar file, or the report that carries one). ``mount`` replaces the sidecar's camera."""
    check_fields(meta, path)
    if mount is None:
        if "camera" not in meta:
            raise DataError(f"{path}: missing key camera (its position_m and tilt_deg: the camera pose in the robot frame)")
        cam = meta["camera"]
        mount = CameraMount(position_m=tuple(float(c) for c in cam["position_m"]), tilt_deg=float(cam["tilt_deg"]),
                            yaw_deg=float(cam.get("yaw_deg", 0.0)))
    visible = np.asarray(meta["hand_visible"], bool) if "hand_visible" in meta else None
    return Annotation(
        path=path,
        mount=mount,
        robot_position=np.asarray(meta["robot_position"], float),
        human_position=np.asarray(meta["human_initial_position"], float),
        reference_otp=np.asarray(meta["reference_otp"], float),
        transfer_time=float(meta["transfer_time"]),
        scenario=meta.get("scenario"),
        hand_truth=truth_rows(meta, "hand_truth", path),
        hand_visible=visible,
        chest_truth=truth_rows(meta, "chest_truth", path),
        hand=meta.get("hand", "right"),
        raw=meta,
    )


def write_annotation(
    recording: Path,
    reference_otp,
    transfer_time: float,
    human_position,
    mount: CameraMount,
    robot_position=None,
    scenario: str = "",
    hand: str = "right",
    force: bool = False,
) -> Path:
    """Write a sidecar for a user's own recording; refuses to overwrite without ``force``."""
    path = sidecar_path(recording)
    if path.exists() and not force:
        raise DataError(f"{path}: exists; pass --force to overwrite it")
    robot = list(mount.position_m) if robot_position is None else [float(c) for c in robot_position]
    meta = {
        "robot_position": robot,
        "human_initial_position": [float(c) for c in human_position],
        "reference_otp": [float(c) for c in reference_otp],
        "transfer_time": float(transfer_time),
        "valid": True,
        "camera": {"position_m": list(mount.position_m), "tilt_deg": mount.tilt_deg, "yaw_deg": mount.yaw_deg},
        "scenario": scenario,
        "hand": hand,
        "frame": {"name": "robot", "description": "z up, y from the robot towards the human, x = y cross z; m, s"},
    }
    check_fields(meta, path)  # what a reader would refuse is not written
    write_text_atomic(path, json.dumps(meta, indent=1) + "\n")
    return path
