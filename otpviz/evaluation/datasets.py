"""Hand-trajectory motions in the format of the dynamic-handover dataset.

A motion ``<name>`` is three files in one folder: ``<name>.csv`` (``t,x,y,z``: the reaching hand),
``<name>_chest.csv`` (same columns: the human's chest; optional) and ``<name>.json`` (sidecar with
``robot_position``, ``human_initial_position``, ``reference_otp``, ``transfer_time`` and ``valid``).
Everything is in the robot frame (z up, y from the robot towards the human), meters and seconds.
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from otpviz.outputs import write_text_atomic
from otpviz.sidecars import MAX_RANGE_M, DataError, check_transfer_time, far_rows, read_sidecar, vec3

CSV_HEADER = "t,x,y,z"


@dataclass
class Motion:
    """One recorded reach. Arrays: ``t`` (N,) s, ``hand`` and ``chest`` (N, 3) m, robot frame."""

    name: str
    t: np.ndarray
    hand: np.ndarray
    robot_position: np.ndarray
    human_position: np.ndarray
    reference_otp: np.ndarray
    transfer_time: float
    chest: np.ndarray | None = None
    valid: bool = True
    meta: dict = field(default_factory=dict)


def read_trajectory_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``t,x,y,z`` CSV: (t (N,), xyz (N, 3)); rejects bad headers, NaNs and unsorted time."""
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().strip().replace(" ", "")
            if header != CSV_HEADER:
                raise DataError(f"{path}: bad header {header!r}, expected {CSV_HEADER!r}")
            with warnings.catch_warnings():  # an empty table is reported below, in one line
                warnings.simplefilter("ignore")
                data = np.loadtxt(fh, delimiter=",", ndmin=2, dtype=float)
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise DataError(f"{path}: not a numeric t,x,y,z table ({exc})") from None
    if data.shape[0] < 2 or data.shape[1] != 4:
        raise DataError(f"{path}: needs at least 2 rows of 4 columns, got shape {data.shape}")
    if not np.isfinite(data).all():
        row = int(np.nonzero(~np.isfinite(data).all(axis=1))[0][0])
        raise DataError(f"{path}: non-finite value (NaN/inf) in data row {row + 1}")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise DataError(f"{path}: time column is not strictly increasing")
    return data[:, 0].copy(), data[:, 1:4].copy()


def load_motion(csv_path: Path) -> Motion:
    """Load the motion whose hand trajectory is ``csv_path`` (sidecar and chest beside it)."""
    csv_path = Path(csv_path)
    if not csv_path.exists():
        raise DataError(f"{csv_path}: no such file")
    name = csv_path.stem
    sidecar = csv_path.with_suffix(".json")
    if not sidecar.exists():
        raise DataError(f"{csv_path}: no sidecar {sidecar.name} beside it")
    meta = read_sidecar(sidecar)
    t, hand = read_trajectory_csv(csv_path)
    chest = None
    chest_path = csv_path.with_name(f"{name}_chest.csv")
    if chest_path.exists():
        tc, chest = read_trajectory_csv(chest_path)
        if tc.shape != t.shape or not np.allclose(tc, t, atol=1e-6):
            raise DataError(f"{chest_path}: time column differs from {csv_path.name}")
    check_transfer_time(float(meta["transfer_time"]), float(t[0]), float(t[-1]), sidecar)
    robot = vec3(meta, "robot_position", sidecar)
    for what, file, rows in (("hand", csv_path, hand), ("chest", chest_path, chest)):
        far = far_rows(rows, robot) if rows is not None else []
        if len(far):
            raise DataError(f"{file}: the {what} in data row {far[0] + 1} is more than {MAX_RANGE_M:g} m from the robot "
                            f"({np.round(rows[far[0]], 3).tolist()})")
    return Motion(
        name=name,
        t=t,
        hand=hand,
        chest=chest,
        robot_position=robot,
        human_position=vec3(meta, "human_initial_position", sidecar),
        reference_otp=vec3(meta, "reference_otp", sidecar),
        transfer_time=float(meta["transfer_time"]),
        valid=meta.get("valid", True),
        meta=meta,
    )


def _motion_sort_key(p: Path):
    # motion_normal_10 after motion_normal_9
    stem = p.stem
    head, _, tail = stem.rpartition("_")
    return (head, int(tail)) if tail.isdigit() else (stem, -1)


def find_motion_files(paths: list[Path]) -> list[Path]:
    """Hand-trajectory CSVs named by ``paths`` (files, or folders scanned for ``<name>.csv``
    with a ``<name>.json`` beside them), in natural order."""
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            hits = sorted(
                (c for c in p.glob("*.csv") if not c.stem.endswith("_chest") and c.with_suffix(".json").exists()),
                key=_motion_sort_key,
            )
            if not hits:
                raise DataError(f"{p}: no motions (<name>.csv with <name>.json) in this folder")
            found.extend(hits)
        elif p.suffix == ".json" and p.with_suffix(".csv").exists():
            found.append(p.with_suffix(".csv"))
        elif not p.exists():
            raise DataError(f"{p}: no such file or folder")
        elif p.suffix == ".csv":
            found.append(p)
        else:
            raise DataError(f"{p}: not a motion (.csv with .json sidecar) or a folder of them")
    return found


def save_motion(motion: Motion, folder: Path) -> Path:
    """Write ``motion`` in the dataset format into ``folder``; returns the hand CSV path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    def write(path: Path, xyz: np.ndarray) -> None:
        rows = np.column_stack([motion.t, xyz])
        buf = io.StringIO()
        np.savetxt(buf, rows, delimiter=",", header=CSV_HEADER, comments="", fmt="%.4f")
        write_text_atomic(path, buf.getvalue())

    csv_path = folder / f"{motion.name}.csv"
    write(csv_path, motion.hand)
    if motion.chest is not None:
        write(folder / f"{motion.name}_chest.csv", motion.chest)
    meta = dict(motion.meta)
    meta.update(
        robot_position=[round(float(v), 4) for v in motion.robot_position],
        human_initial_position=[round(float(v), 4) for v in motion.human_position],
        reference_otp=[round(float(v), 4) for v in motion.reference_otp],
        transfer_time=round(float(motion.transfer_time), 4),
        valid=motion.valid,
    )
    write_text_atomic(folder / f"{motion.name}.json", json.dumps(meta, indent=1) + "\n")
    return csv_path
