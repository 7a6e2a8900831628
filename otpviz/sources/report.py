"""An .rrd that otpviz wrote, read back as a recording (a bug report that replays).

otpviz stores in every .rrd, besides what the viewer shows, what a re-run needs: the depth frames
(lossless 16-bit PNG at ``world/camera/depth``, with their frame numbers and sensor times) and a
static JSON document at ``session/source``: the depth camera's intrinsics and depth units, the
camera mount, the sidecar the run had, and which frames carry depth (``export --every N``,
``--from``/``--to``, live's 30 a second and a live camera's lost frames leave some out). A re-run
tracks the frames that have depth. Color is stored as JPEG and is not read back: the tracker
never looks at color.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from otpviz.geometry import CameraMount, Intrinsics
from otpviz.sources.pacing import Pacer
from otpviz.sources.realsense import SourceError
from otpviz.types import Frame

REPORT_ENTITY = "session/source"
DEPTH_ENTITY = "world/camera/depth"
REPORT_FORMAT = "otpviz report 1"
#: logged beside each depth image: its frame's time (s, sensor clock) exactly, as the source gave it
DEPTH_TIME_FIELD = "timestamp_s"


def report_document(recording: str, configs: list[str], intrinsics: Intrinsics, depth_scale: float,
                    mount: CameraMount | None, sidecar: dict | None, logged: dict) -> str:
    """The JSON stored at REPORT_ENTITY. ``logged``: how the run chose the frames that carry depth
    (``every``, ``window_s``, ``live``) and how many it logged, lost and thinned."""
    return json.dumps({
        "format": REPORT_FORMAT,
        "recording": recording,
        "configs": configs,
        "intrinsics": {**asdict(intrinsics), "coeffs": list(intrinsics.coeffs)},
        "depth_scale": depth_scale,
        "camera": None if mount is None else {"position_m": list(mount.position_m), "tilt_deg": mount.tilt_deg,
                                              "yaw_deg": mount.yaw_deg},
        "sidecar": sidecar,
        "logged": logged,
    }, separators=(",", ":"))


@dataclass
class Report:
    """What :func:`read_report` found in an .rrd: its document and its depth frames, in frame order."""

    path: Path
    recording: str
    configs: list[str]  # the names of the configurations the report's run predicted with
    intrinsics: Intrinsics
    depth_scale: float
    mount: CameraMount | None
    sidecar: dict | None
    logged: dict
    frame_numbers: np.ndarray  # (N,) int
    times_s: np.ndarray  # (N,) sensor clock
    blobs: list[bytes]  # the PNGs, one per frame

    def describe_gaps(self) -> str | None:
        """A sentence for a report that lacks frames (depth left out, frames a live camera lost),
        else None: a re-run tracks the frames it has, so its track may differ from the report's."""
        n, logged = len(self.frame_numbers), self.logged
        lacking, lost = max(0, int(logged.get("frames", 0)) - n), int(logged.get("lost", 0))
        cut = any(v is not None for v in logged.get("window_s", ()))
        if not lacking and not lost and not cut:
            return None
        parts = ["cut with --from/--to (the report's tracking began before the cut)"] if cut else []
        if lacking:
            why = [f"--every {logged['every']}"] if logged.get("every", 1) > 1 else []
            if logged.get("live"):
                why.append("live: depth at up to 30 a second" + (f", {logged['thinned']} frames thinned" if logged.get("thinned") else ""))
            parts.append(f"depth for {n} of the {n + lacking} frames it logged" + (f" ({'; '.join(why)})" if why else ""))
        if lost:
            parts.append(f"{lost} camera frames lost before tracking")
        return f"{self.path}: {', '.join(parts)}: a re-run tracks the {n} frames it has, so its track may differ from the report's"


def is_report_path(path: Path) -> bool:
    return Path(path).suffix == ".rrd"


def read_report(path: Path, with_depth: bool = True) -> Report:
    """The document and the depth frames of an .rrd otpviz wrote (``with_depth`` False: their
    numbers and times only, ``blobs`` empty); SourceError (one line) for a file that is not one
    (another program's .rrd, one without depth, a truncated one)."""
    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{path}: no such file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # rerun's warning for a file without its footer: the error says what matters
            doc, rows = _scan(path, with_depth)
    except Exception as exc:  # rerun raises its own kinds for a file that is not an .rrd or is cut short
        why = (str(exc).splitlines() or [type(exc).__name__])[0].replace(f"Failed to read RRD file at {path}: ", "")
        raise SourceError(f"{path}: cannot be read as an .rrd ({why})") from None
    if doc is None:
        raise SourceError(f"{path}: not an .rrd otpviz can re-run (no {REPORT_ENTITY} document: an eval dashboard, "
                          "another program's .rrd or an older otpviz's); view it with rerun")
    try:
        meta = json.loads(doc)
        if meta.get("format") != REPORT_FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, expected {REPORT_FORMAT!r}")
        intr = meta["intrinsics"]
        intrinsics = Intrinsics(**{**intr, "coeffs": tuple(intr["coeffs"])})
        cam = meta["camera"]
        mount = None if cam is None else CameraMount(tuple(cam["position_m"]), cam["tilt_deg"], cam["yaw_deg"])
        depth_scale = float(meta["depth_scale"])
    except (ValueError, KeyError, TypeError) as exc:
        raise SourceError(f"{path}: its {REPORT_ENTITY} document is damaged ({exc})") from None
    if not rows:
        raise SourceError(f"{path}: no depth frames (written from a source without 16-bit depth?)")
    rows.sort(key=lambda r: r[0])
    numbers, times, blobs = zip(*rows)
    return Report(path, meta.get("recording", path.stem), list(meta.get("configs", [])), intrinsics, depth_scale, mount, meta.get("sidecar"),
                  meta.get("logged", {}), np.array(numbers), np.array(times), list(blobs))


def _scan(path: Path, with_depth: bool) -> tuple[str | None, list[tuple[int, float, bytes]]]:
    """The report document's last value and the depth rows (:func:`_depth_rows`) of an .rrd."""
    from rerun.chunk import RrdReader

    doc, rows = None, []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == f"/{REPORT_ENTITY}" and chunk.is_static:
            doc = chunk.to_record_batch().column("TextDocument:text").to_pylist()[-1][0]
        elif chunk.entity_path == f"/{DEPTH_ENTITY}" and not chunk.is_static:
            rows += _depth_rows(chunk.to_record_batch(), with_depth)
    return doc, rows


def _depth_rows(batch, with_blob: bool) -> list[tuple[int, float, bytes]]:
    """(frame, sensor time in s, PNG or b"") of each row of a depth chunk that has a blob."""
    import pyarrow as pa

    if "EncodedDepthImage:blob" not in batch.schema.names:
        return []
    frames = batch.column("frame").to_pylist()
    if DEPTH_TIME_FIELD in batch.schema.names:  # exactly the source's time, where the timeline rounds it to ns
        times = [v[0] if v else None for v in batch.column(DEPTH_TIME_FIELD).to_pylist()]
    else:
        times = (np.asarray(batch.column("sensor_time").cast(pa.int64())) * 1e-9).tolist()
    blobs = batch.column("EncodedDepthImage:blob")
    out = []
    for k in range(batch.num_rows):
        cell = blobs[k]  # a list of one blob, each a list of bytes
        if not cell.is_valid or len(cell) == 0:
            continue
        blob = b""
        if with_blob:
            inner = cell.values  # ListArray of blobs
            offsets = inner.offsets.to_numpy()
            blob = inner.values.to_numpy(zero_copy_only=False)[offsets[0]:offsets[1]].tobytes()
        out.append((int(frames[k]), float(times[k]), blob))
    return out


class ReportSource:
    """The depth frames of an otpviz .rrd as a source, in frame order, like a recording's;
    ``realtime``: paced to their sensor times. ``mount``: the camera mount the report stores."""

    def __init__(self, path: Path, realtime: bool = False) -> None:
        self.path, self.realtime = Path(path), realtime
        self.report: Report | None = None
        self.mount: CameraMount | None = None
        self.intrinsics: Intrinsics | None = None
        self.depth_scale: float | None = None
        self.color_intrinsics = self.depth_to_color = None
        self.device_name = ""

    def __enter__(self) -> ReportSource:
        self.report = read_report(self.path)
        self.intrinsics, self.depth_scale, self.mount = self.report.intrinsics, self.report.depth_scale, self.report.mount
        self.device_name = f"{self.path.name} (a report of {self.report.recording})"
        return self

    def __iter__(self) -> Iterator[Frame]:
        import cv2

        rep = self.report
        if rep is None:
            raise SourceError(f"{self.path}: use the source in a with-block")
        shape = (self.intrinsics.height, self.intrinsics.width)
        pacer = Pacer() if self.realtime else None
        for number, t, blob in zip(rep.frame_numbers.tolist(), rep.times_s.tolist(), rep.blobs):
            if pacer is not None:
                pacer.wait(t)
            depth = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_UNCHANGED)
            if depth is None or depth.dtype != np.uint16 or depth.shape != shape:
                raise SourceError(f"{self.path}: depth of frame {number} is not a {shape[1]}x{shape[0]} 16-bit PNG")
            yield Frame(depth=depth, depth_scale=self.depth_scale, intrinsics=self.intrinsics, timestamp_s=t,
                        frame_number=int(number), arrival_s=time.perf_counter())

    def __exit__(self, *exc) -> None:
        self.report = None
