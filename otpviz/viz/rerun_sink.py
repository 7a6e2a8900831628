"""Log a session to Rerun: one entity tree (robot frame at ``world``, z up), three timelines
(``frame``, ``sensor_time``, ``reach``), static things logged once.

The 3D view back-projects the depth image through the camera's pinhole, so the scene cloud costs
one compressed image per frame instead of a point cloud; only the hand region is logged as points.
Depth (lossless PNG) and color (JPEG) are encoded on a worker thread (:class:`ImageEncoder`).
"""

from __future__ import annotations

import os
import queue
import sys
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from concurrent.futures import Future, ThreadPoolExecutor

import cv2
import numpy as np
import rerun as rr

from otpviz.evaluation.metrics import COARSE_BOX_M, FINE_BOXES_M
from otpviz.evaluation.truth import HIDDEN, HIDDEN_NEAR, HIDDEN_TRACKED, MISSED, OFF_HAND, ON_HAND, verdict
from otpviz.session import SessionFrame
from otpviz.sources.report import DEPTH_ENTITY, DEPTH_TIME_FIELD, REPORT_ENTITY, report_document
from otpviz.geometry import CameraMount
from otpviz.types import Event, Phase, TrackStatus

def _rgb(*c: int) -> np.ndarray:
    # numpy colors convert much faster than tuples, and this runs for every entity every frame
    return np.array([c], dtype=np.uint8)


GREEN, RED, GREY = _rgb(40, 200, 70), _rgb(230, 50, 40), _rgb(150, 150, 150)
BOX_COLORS = {"inside": GREEN, "outside": RED, "none": GREY}
ERROR_COLORS = np.array([[240, 100, 160], [160, 220, 60], [80, 160, 255]], dtype=np.uint8)  # x, y, z: not the boxes' red and green
OTP_COLORS = {"static": _rgb(80, 140, 255), "dynamic": _rgb(255, 170, 0), "integrated": _rgb(255, 255, 255)}
BODY, BODY_POINTS = _rgb(200, 120, 255), _rgb(120, 90, 150)
REGION, BOUNDARY, SEED, APPROX, HAND, TRAIL, TRUTH = (
    _rgb(90, 170, 255), _rgb(255, 220, 0), _rgb(0, 255, 255), _rgb(255, 120, 0), _rgb(255, 255, 255), _rgb(200, 200, 200), _rgb(0, 255, 0))
SPREAD = np.array([[255, 255, 255, 110]], dtype=np.uint8)  # the 90 % region: a faint wireframe
_NONE = np.zeros((0, 3), dtype=np.float32)  # an empty point set: nothing to draw this frame
#: a HIDDEN track's position: grey, as a position the tracker does not vouch for
HIDDEN_HAND = _rgb(150, 150, 150)
BEHIND = _rgb(255, 60, 200)  # the region's points next to a nearer surface
#: the truth lane: the hand tracked green (olive while it is hidden), something else tracked red or
#: crimson, the hand in view missed orange (not the boxes' green and red: those say where the
#: prediction is)
VERDICT_COLORS = {ON_HAND: _rgb(60, 170, 110), OFF_HAND: _rgb(210, 40, 130), HIDDEN_NEAR: _rgb(140, 150, 60),
                  HIDDEN_TRACKED: _rgb(150, 30, 50), MISSED: _rgb(255, 150, 0), HIDDEN: GREY}
REGION_MAX_POINTS = 1500
BODY_MAX_POINTS = 300
TRAIL_FRAMES = 45


JPEG_QUALITY = 80  # color is logged as JPEG
#: depth is logged as 16-bit PNG, lossless, run-length deflate at level 1 on the "up" filter (each
#: row less the one above): on the 90 fps wave render 68 kB a frame in 2.3 ms at 424x240, 238 kB in
#: 7.7 ms at 848x480 (libpng choosing a filter per row: 4 % smaller in twice the time; deflate's
#: default strategy 71 kB; level 6 3 % smaller in 9 ms; raw in rerun's compressed chunks about
#: 90 kB). RVL in numpy would be 53 kB but costs 4.4 ms holding the GIL, where OpenCV releases it
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
              cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
ENCODE_MAX_PENDING = 8  # frames waiting for the encoder before the session waits for it
#: the nice value the logging and encoding threads add to theirs: with the CPU short, the session
#: goes first (live at 90 fps, 640x480 and 848x480, every configuration: p95 delay 7-15 ms at the
#: same priority, 6-11 ms with this)
LOGGING_NICE = 10
#: a live session logs depth, color and the point clouds at most this often (per second on the
#: sensor clock), the hand, the OTPs and the plots for every frame: at 90 fps the images of every
#: frame cost a 2-core machine the tracker's frames (a 16-bit PNG at 848x480 takes 5-12 ms)
LIVE_HEAVY_HZ = 30.0
#: camera clock jitter a frame may arrive early by and still be the one due for its heavy streams (s)
HEAVY_SLACK_S = 0.002
#: (name, half sizes in m) of the precision boxes drawn around the reference OTP
BOXES = (("coarse", COARSE_BOX_M / 2), ("fine", np.full(3, FINE_BOXES_M[0] / 2)))
#: (name, full sizes in m) of the box limits drawn as lines in the error plots
LIMITS = (("coarse", COARSE_BOX_M), ("fine", np.full(3, FINE_BOXES_M[0])))


def _pinhole(intr, image_plane_distance: float) -> rr.Pinhole:
    return rr.Pinhole(focal_length=[intr.fx, intr.fy], principal_point=[intr.ppx, intr.ppy],
                      resolution=[intr.width, intr.height], camera_xyz=rr.ViewCoordinates.RDF,
                      image_plane_distance=image_plane_distance)


def heavy_due(t_s: float, next_s: float | None, period_s: float) -> tuple[bool, float | None]:
    """Whether the frame at ``t_s`` (sensor clock, s) logs its heavy streams when they are due
    every ``period_s``, and when they are due next. On a grid from the first frame, so that a
    camera whose rate is not a multiple of 1/period_s still logs at 1/period_s on average; after a
    gap of more than a period the grid starts again."""
    if next_s is not None and t_s < next_s - HEAVY_SLACK_S:
        return False, next_s
    base = next_s if next_s is not None and t_s - next_s < period_s else t_s
    return True, base + period_s


def box_inside(integrated: np.ndarray | None, reference: np.ndarray, half_sizes: np.ndarray) -> bool:
    """Whether an OTP lies in the box of full size ``2 * half_sizes`` around the reference."""
    return integrated is not None and bool(np.all(np.abs(integrated - reference) <= half_sizes))


@dataclass(frozen=True)
class Logged:
    """What a run logged: ``frames`` of the ``read`` the source gave (a ``--from/--to`` window
    leaves some out; None: not known, as in an interrupted run), the first and last as (frame
    number, sensor time s); None if none."""

    read: int | None
    frames: int
    first: tuple[int, float] | None
    last: tuple[int, float] | None

    def describe(self) -> str:
        if not self.frames:
            return f"no frames logged (of {self.read} read)"
        (f0, t0), (f1, t1) = self.first, self.last
        of = f" of {self.read}" if self.read not in (None, self.frames) else ""
        return f"{self.frames}{of} frames, {f0}..{f1} at {t0:.2f}..{t1:.2f} s on the sensor clock"


class RerunSink:
    """A session sink writing to a ``rr.RecordingStream`` (file, viewer or both)."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        configs: list[str],
        mount: CameraMount | None,
        info: dict[str, str],
        window_s: tuple[float | None, float | None] = (None, None),
        every: int = 1,
        live: bool = False,
        sidecar: dict | None = None,
    ):
        """``window_s``: only frames within (from, to) on the sensor clock are logged (None: no
        bound); ``every``: the heavy streams (depth, color, the body's and the hand region's
        points) only on every ``every``-th logged frame, never the predictions. ``live``: a
        camera (or a recording played as one) that can lose frames: every frame also plots the
        frames lost before tracking and the frames whose heavy streams were thinned, and the
        heavy streams are logged at most LIVE_HEAVY_HZ times a second. ``sidecar``: the run's
        sidecar content, stored with the camera and the depth format so that the .rrd can be
        re-run (:mod:`otpviz.sources.report`)."""
        if every < 1:
            raise ValueError(f"every must be at least 1, got {every}")
        self.rec, self.configs, self.mount = rec, configs, mount
        self.window_s, self.every, self.live = window_s, every, live
        self._logged = 0
        self.lost = self.thinned = 0  # frames lost before tracking; frames logged without heavy streams
        self._behind = False
        self._heavy = True  # whether this frame logs the heavy streams
        self._heavy_next_s: float | None = None  # live: when the heavy streams are due next (sensor clock)
        #: called between the parts of a frame's logging: a sink behind the session waits there
        #: for its turn (:class:`BackgroundSink`)
        self.yield_point: Callable[[], object] = lambda: None
        #: each configuration's entity path part: names such as fix+lin+tf are escaped
        self._part = {name: rr.escape_entity_path_part(name) for name in configs}
        self._span: list[tuple[int, float]] = []  # (frame, sensor time) of the first and last frame
        self._static_done = False
        self._color_camera_done = False
        self._trail: list[np.ndarray] = []
        self._info, self._sidecar = info, sidecar
        self._report: tuple | None = None  # (intrinsics, depth scale) of a source a re-run can read
        self._peak_logged: set[str] = set()
        self._body_status = None
        self._states: dict[str, str] = {}  # the latest state of each lane under states/
        self._spread_shown: set[str] = set()  # the configurations whose predictor gives a spread
        self._timing_shown: set[str] = set()  # those whose predictor estimates the time to the transfer
        self._box_states: dict[tuple[str, str], str] = {}  # (configuration, box) -> the state last logged
        self._on_reach = False  # whether the frames are on the reach timeline
        self._encoder = ImageEncoder(rec)
        self._columns = ColumnBatch(rec, lambda: self.yield_point())
        self._depth_style_done = False

    # -- static ------------------------------------------------------------------------------

    def _log_static(self, sf: SessionFrame) -> None:
        rec, frame = self.rec, sf.frame
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        mount = self.mount
        if mount is not None:
            rec.log("world/camera", rr.Transform3D(translation=mount.position_m, mat3x3=mount.rotation), static=True)
        if frame is not None:
            rec.log("world/camera", _pinhole(frame.intrinsics, image_plane_distance=0.12), static=True)
        if sf.reference_otp is not None:
            rec.log("world/otp/reference", rr.Points3D([sf.reference_otp], colors=_rgb(255, 0, 255), radii=0.02,
                                                       labels=["reference OTP"]), static=True)
        for name in self.configs:
            part = self._part[name]
            rec.log(f"plots/error/{part}", rr.SeriesLines(names=[f"|error {axis}| (m)" for axis in "xyz"],
                                                          colors=ERROR_COLORS), static=True)
            for label, lim in LIMITS:
                for i, axis in enumerate("xyz"):
                    rec.log(
                        f"plots/error/{part}/limit_{label}_{axis}",
                        rr.SeriesLines(colors=GREY, widths=1.0, names=f"{label} box {axis}: {lim[i]:.2f} m"),
                        static=True,
                    )
            rec.log(f"plots/weight/{part}", rr.SeriesLines(names=f"W ({name})"), static=True)
        rec.log("plots/speed", rr.SeriesLines(names="hand speed (m/s)"), static=True)
        rec.log("plots/speed/peak", rr.SeriesPoints(colors=RED, markers="diamond", marker_sizes=6.0, names="peak detected"), static=True)
        rec.log("plots/delay_ms", rr.SeriesLines(names="tracking delay (ms)"), static=True)
        if self.live:
            rec.log("plots/frames/lost", rr.SeriesLines(colors=RED, names="lost before tracking"), static=True)
            rec.log("plots/frames/thinned", rr.SeriesLines(colors=GREY, names="logged without depth, color, clouds"),
                    static=True)
        if frame is not None and frame.depth.dtype == np.uint16:
            self._report = (frame.intrinsics, frame.depth_scale)
            self._log_report()
        info_md = "\n".join(f"- **{k}**: {v}" for k, v in self._info.items())
        rec.log("session/info", rr.TextDocument(info_md, media_type=rr.MediaType.MARKDOWN), static=True)
        self._log_styles(sf)
        self._static_done = True

    # -- per frame ---------------------------------------------------------------------------

    def on_frame(self, sf: SessionFrame, behind: bool = False) -> None:
        """Log one frame; ``behind``: the logging lags the session (:class:`BackgroundSink`), so
        this frame leaves the heavy streams out."""
        lo, hi = self.window_s
        if (lo is not None and sf.observation.t < lo) or (hi is not None and sf.observation.t > hi):
            return
        self._heavy = self._logged % self.every == 0 and not behind
        if self._heavy and self.live:
            self._heavy, self._heavy_next_s = heavy_due(sf.observation.t, self._heavy_next_s, 1.0 / LIVE_HEAVY_HZ)
        self._logged += 1
        if not self._static_done:
            self._log_static(sf)
        obs = sf.observation
        times = frame_times(sf)
        set_times(self.rec, times)
        self._columns.frame(times)
        if self.live:
            self._log_losses(sf, behind)
        self._span = [self._span[0] if self._span else (obs.frame_number, obs.t), (obs.frame_number, obs.t)]
        if (sf.reach_pct is not None) != self._on_reach:
            # what is logged on change only must be logged again on the reach timeline too
            self._on_reach = sf.reach_pct is not None
            self._box_states.clear()
        self._log_images(sf, times)
        self._log_body(sf)
        self._log_hand(sf)
        for name in self.configs:
            self.yield_point()
            self._log_config(sf, name)
        self._log_timing(sf)
        self._log_events(sf)
        self._log_states(sf)

    def _log_losses(self, sf: SessionFrame, behind: bool) -> None:
        """What a live session did not see or did not show: frames lost before tracking, frames
        thinned, with an event where either begins (and where thinning ends)."""
        rec, number = self.rec, sf.observation.frame_number
        lost = sf.frame.lost_before if sf.frame is not None else 0
        if lost:
            self.lost += lost
            rec.log("events", rr.TextLog(f"frame {number}: {lost} camera frame{'s' * (lost > 1)} lost before tracking",
                                         level=rr.TextLogLevel.WARN))
        if behind != self._behind:
            self._behind = behind
            rec.log("events", rr.TextLog(
                f"frame {number}: the viewer falls behind: depth, color and clouds thinned" if behind
                else f"frame {number}: the viewer caught up ({self.thinned} frames thinned so far)",
                level=rr.TextLogLevel.WARN if behind else rr.TextLogLevel.INFO))
        self.thinned += behind
        self._columns.scalars("plots/frames/lost", self.lost)
        self._columns.scalars("plots/frames/thinned", self.thinned)

    def _log_images(self, sf: SessionFrame, times: dict) -> None:
        frame, rec = sf.frame, self.rec
        if frame is None or not self._heavy:
            return
        if frame.color is not None and not self._color_camera_done:
            self._log_color_camera(frame)
        depth = frame.depth
        if depth.dtype != np.uint16:  # float meters (analytic sources): PNG would round them
            rec.log(DEPTH_ENTITY, rr.DepthImage(depth, meter=1.0, colormap=rr.components.Colormap.Turbo, point_fill_ratio=0.35))
            depth = None
        elif not self._depth_style_done:
            # thin points: the hand region, its boundary and the OTPs stand out of the scene cloud
            rec.log(DEPTH_ENTITY, rr.EncodedDepthImage.from_fields(
                media_type=rr.components.MediaType.PNG, meter=1.0 / frame.depth_scale,
                colormap=rr.components.Colormap.Turbo, point_fill_ratio=0.35), static=True)
            self._depth_style_done = True
        self._encoder.submit(times, depth, frame.color)

    def _log_color_camera(self, frame) -> None:
        """The color camera's own pinhole and pose (static): a D435 recording's native color
        stream has its own intrinsics and sits about 15 mm beside the depth camera; aligned
        color (live view, synthetic recordings) gets the depth camera's."""
        intr = frame.color_intrinsics or frame.intrinsics
        depth_to_color = np.eye(4) if frame.depth_to_color is None else np.asarray(frame.depth_to_color, float)
        mount_r = np.eye(3) if self.mount is None else self.mount.rotation
        mount_t = np.zeros(3) if self.mount is None else np.asarray(self.mount.position_m, float)
        # robot from color = robot from depth camera, times depth camera from color camera
        r = mount_r @ depth_to_color[:3, :3].T
        t = mount_t - r @ depth_to_color[:3, 3]
        self.rec.log("world/color_camera", rr.Transform3D(translation=t, mat3x3=r), static=True)
        self.rec.log("world/color_camera", _pinhole(intr, image_plane_distance=0.1), static=True)
        self._color_camera_done = True

    def _log_styles(self, sf: SessionFrame) -> None:
        """Colors, sizes and labels, logged once as static: per frame only positions (and box
        colors) change, which keeps the per-frame logging cheap."""
        rec = self.rec
        styles = {
            "world/hand/region": (REGION, 0.003, None),
            "world/hand/boundary": (BOUNDARY, 0.004, None),
            "world/hand/behind": (BEHIND, 0.005, "region behind a nearer surface"),
            "world/hand/seed": (SEED, 0.012, "seed"),
            "world/hand/approx": (APPROX, 0.012, "x_approx"),
            "world/hand/position": (HAND, 0.02, "hand"),
            "world/hand/hidden": (HIDDEN_HAND, 0.02, "hidden hand: the track's position, not fed to predictors"),
            "world/hand/truth": (TRUTH, 0.01, "true hand"),
            "world/body/chest": (BODY, 0.03, "chest"),
            "world/body/shoulders": (BODY, 0.02, None),
            "world/body/points": (BODY_POINTS, 0.004, None),
            "world/body/truth": (TRUTH, 0.015, "true chest"),
        }
        for name in self.configs:
            for kind in ("static", "dynamic", "integrated"):
                styles[f"world/otp/{self._part[name]}/{kind}"] = (OTP_COLORS[kind], 0.025 if kind == "integrated" else 0.015, f"{kind} ({name})")
        for path, (color, radius, label) in styles.items():
            rec.log(path, rr.Points3D.from_fields(colors=color, radii=radius, labels=label, show_labels=False), static=True)
        rec.log("world/hand/trail", rr.LineStrips3D.from_fields(colors=TRAIL, radii=0.003), static=True)
        rec.log("world/body/heading", rr.Arrows3D.from_fields(colors=BODY, radii=0.01, labels="heading",
                                                              show_labels=False), static=True)
        for name in self.configs:
            rec.log(f"world/otp/{self._part[name]}/spread", rr.Ellipsoids3D.from_fields(
                colors=SPREAD, line_radii=0.002, fill_mode="MajorWireframe",
                labels=f"90 % region ({name})", show_labels=False), static=True)
        if sf.reference_otp is not None:
            for name in self.configs:
                for label, half in BOXES:
                    rec.log(f"world/otp/{self._part[name]}/box/{label}", rr.Boxes3D.from_fields(
                        centers=[sf.reference_otp], half_sizes=[half], radii=0.004 if label == "coarse" else 0.006,
                        show_labels=False), static=True)

    def _log_body(self, sf: SessionFrame) -> None:
        """The body track: chest, shoulders, heading, the person's (thinned) grid points."""
        rec, body = self.rec, sf.observation.body
        if sf.chest_truth is not None:
            self._columns.points("world/body/truth", sf.chest_truth[None])
        if body is None:
            return
        if body.chest is None:
            for path in ("chest", "shoulders", "points"):
                self._columns.points(f"world/body/{path}", _NONE)
            rec.log("world/body/heading", rr.Arrows3D.from_fields(vectors=_NONE, origins=_NONE))
        else:
            self._columns.points("world/body/chest", body.chest[None])
            self._columns.points("world/body/shoulders", np.stack([body.left_shoulder, body.right_shoulder]))
            if self._heavy:
                pts = body.points[body.mask]
                self._columns.points("world/body/points", pts[:: max(1, len(pts) // BODY_MAX_POINTS)])
            rec.log("world/body/heading", rr.Arrows3D.from_fields(
                origins=body.chest[None], vectors=np.array([[*(0.4 * body.heading), 0.0]])))
        if body.status is not self._body_status:
            self._body_status = body.status
            rec.log("events", rr.TextLog(f"frame {sf.observation.frame_number}: body {body.status.value}"
                                         + (f" ({body.reason})" if body.reason else ""),
                                         level=rr.TextLogLevel.INFO))

    def _log_hand(self, sf: SessionFrame) -> None:
        rec, obs = self.rec, sf.observation
        mount = self.mount
        to_robot = (lambda p: mount.to_robot(p)) if mount is not None else (lambda p: p)
        if obs.status is TrackStatus.LOST or obs.position is None:
            for path in ("region", "boundary", "behind", "seed", "approx", "position", "hidden"):
                self._columns.points(f"world/hand/{path}", _NONE)
        else:
            region = obs.region
            if len(region) > REGION_MAX_POINTS:
                region = region[:: int(np.ceil(len(region) / REGION_MAX_POINTS))]
            pos = obs.position_robot if obs.position_robot is not None else to_robot(obs.position)
            if self._heavy:
                self._columns.points("world/hand/region", to_robot(region))
                self._columns.points("world/hand/boundary", to_robot(obs.boundary))
                # where the region runs on behind something nearer: the forearm whose hand went
                # behind the torso or the other arm (a reason for "hidden")
                behind = _NONE if obs.behind is None or not len(obs.behind) else to_robot(obs.behind)
                self._columns.points("world/hand/behind", behind)
            self._columns.points("world/hand/seed", to_robot(obs.seed)[None])
            self._columns.points("world/hand/approx", to_robot(obs.approx)[None])
            # a hidden track's position is drawn apart: it is not the hand's, as far as the tracker can tell
            self._columns.points("world/hand/position", pos[None] if obs.seen else _NONE)
            self._columns.points("world/hand/hidden", _NONE if obs.seen else pos[None])
            self._trail = (self._trail + [pos])[-TRAIL_FRAMES:]
            if len(self._trail) > 1:
                rec.log("world/hand/trail", rr.LineStrips3D.from_fields(strips=[np.array(self._trail)]))
        if sf.truth is not None:
            self._columns.points("world/hand/truth", sf.truth[None])
        self._columns.scalars("plots/delay_ms", obs.delay_ms)
        step = next(iter(sf.steps.values()))
        self._columns.scalars("plots/speed", step.speed_mps)

    def _log_config(self, sf: SessionFrame, name: str) -> None:
        rec, step, ref = self.rec, sf.steps[name], sf.reference_otp
        part = self._part[name]
        base = f"world/otp/{part}"
        for kind in ("static", "dynamic", "integrated"):
            p = getattr(step, kind)
            self._columns.points(f"{base}/{kind}", _NONE if p is None else p[None])
        if step.spread is not None or name in self._spread_shown:
            self._spread_shown.add(name)
            shown = step.spread is not None and step.integrated is not None
            rec.log(f"{base}/spread", rr.Ellipsoids3D.from_fields(
                centers=step.integrated[None] if shown else _NONE, half_sizes=step.spread[None] if shown else _NONE))
        self._columns.scalars(f"plots/weight/{part}", step.weight)
        if Event.PEAK in step.events:
            rec.log("plots/speed/peak", rr.Scalars(step.speed_mps))
        if ref is None:
            return
        for label, half in BOXES:
            inside = box_inside(step.integrated, ref, half)
            state = "none" if step.integrated is None else "inside" if inside else "outside"
            # a box's color is logged when it changes only: the viewer shows the latest value
            # at each frame, and a log call is most of what a frame costs with many configurations
            if self._box_states.get((name, label)) != state:
                self._box_states[(name, label)] = state
                rec.log(f"{base}/box/{label}", rr.Boxes3D.from_fields(
                    colors=BOX_COLORS[state], labels=f"{label} box ({name}): {'inside' if inside else 'outside'}"))
        if step.integrated is not None:
            self._columns.scalars(f"plots/error/{part}", np.abs(step.integrated - ref))

    def _log_timing(self, sf: SessionFrame) -> None:
        """Each estimate of the time left to the transfer, and from the first one on the true time
        left (the sidecar's): where the estimate reaches 0 s a learnt reach ends, so an early or a
        late end shows as the two lines crossing zero apart."""
        rec = self.rec
        for name, step in sf.steps.items():
            if step.time_to_transfer_s is None:
                continue
            part = self._part[name]
            if name not in self._timing_shown:
                self._timing_shown.add(name)
                rec.log(f"plots/time_to_transfer/{part}", rr.SeriesLines(names=f"estimate ({name}) (s)"), static=True)
                if len(self._timing_shown) == 1 and sf.time_to_transfer_s is not None:
                    rec.log("plots/time_to_transfer/reference", rr.SeriesLines(
                        colors=GREY, names="true time left (sidecar) (s)"), static=True)
            self._columns.scalars(f"plots/time_to_transfer/{part}", step.time_to_transfer_s)
        if self._timing_shown and sf.time_to_transfer_s is not None:
            self._columns.scalars("plots/time_to_transfer/reference", sf.time_to_transfer_s)

    def logged(self, read: int | None) -> Logged:
        """What this sink logged of the ``read`` frames a source gave."""
        span = self._span or [None, None]
        return Logged(read, self._logged, *span)

    def _log_limits(self) -> None:
        """The box limits as constant lines from the first frame to the last, in one column each."""
        (f0, t0), (f1, t1) = self._span
        indexes = [rr.TimeColumn("frame", sequence=[f0, f1]), rr.TimeColumn("sensor_time", duration=[t0, t1])]
        for name in self.configs:
            for label, lim in LIMITS:
                for i, axis in enumerate("xyz"):
                    self.rec.send_columns(f"plots/error/{self._part[name]}/limit_{label}_{axis}", indexes=indexes,
                                          columns=rr.Scalars.columns(scalars=[lim[i], lim[i]]))

    def _log_states(self, sf: SessionFrame) -> None:
        """Each configuration's phase, the tracker's and the body's state, as lanes of a state
        timeline: logged when they change. Where the sidecar has the truth (renders), a lane
        judges the tracker's frame against it, as eval counts it: a TRACKED frame that is not
        the hand shows there."""
        obs = sf.observation
        lanes = {"tracker": tracker_state(obs)}
        judged = verdict(obs.seen, obs.position_robot, sf.truth, sf.hand_visible)
        if judged is not None or "truth" in self._states:
            if "truth" not in self._states:
                self.rec.log("states/truth", rr.StateConfiguration(
                    values=list(VERDICT_COLORS), colors=np.concatenate(list(VERDICT_COLORS.values()))), static=True)
            lanes["truth"] = judged or ""  # "": the sidecar cannot tell here (a gap in the lane)
        if obs.body is not None:
            lanes["body"] = obs.body.status.value
        for name, step in sf.steps.items():
            lanes[f"predictor/{self._part[name]}"] = predictor_state(step, self._states.get(f"predictor/{self._part[name]}"))
        for lane, state in lanes.items():
            if self._states.get(lane) != state:
                self._states[lane] = state
                self.rec.log(f"states/{lane}", rr.StateChange(state=state))

    def _log_events(self, sf: SessionFrame) -> None:
        rec, obs = self.rec, sf.observation
        lines = []
        for e in obs.events:
            lines.append((f"frame {obs.frame_number}: {e.replace('_', ' ')}" + (f" ({obs.reason})" if obs.reason else ""),
                          rr.TextLogLevel.WARN if e == "track_lost" else rr.TextLogLevel.INFO))
        if obs.status is TrackStatus.LOST and not obs.events:
            lines.append((f"frame {obs.frame_number}: lost ({obs.reason})", rr.TextLogLevel.WARN))
        if obs.status is TrackStatus.HIDDEN and self._states.get("tracker") != "hidden":
            # a hidden stretch has more than one cause (the image's edge, a surface): say which
            lines.append((f"frame {obs.frame_number}: hidden ({obs.reason})", rr.TextLogLevel.INFO))
        for name, step in sf.steps.items():  # every step is this frame's: held ones carry no events
            for e in step.events:
                lines.append((f"frame {obs.frame_number} [{name}]: {describe_event(e, step)}", rr.TextLogLevel.INFO))
        for text, level in lines:
            rec.log("events", rr.TextLog(text, level=level))

    def _log_report(self) -> None:
        """What a re-run of this .rrd needs (:mod:`otpviz.sources.report`); logged again at the end
        with the number of frames logged (a static entity keeps its last value)."""
        logged = {"every": self.every, "window_s": list(self.window_s), "live": self.live, "frames": self._logged,
                  "lost": self.lost, "thinned": self.thinned}
        self.rec.log(REPORT_ENTITY, rr.TextDocument(report_document(
            self._info.get("source", ""), self.configs, *self._report, self.mount, self._sidecar, logged),
            media_type=rr.MediaType.TEXT), static=True)

    def close(self) -> None:
        self._columns.flush()
        self._encoder.close()
        if self._static_done:
            self._log_limits()
        if self._report is not None:
            self._log_report()
        self.rec.flush()


#: the per-frame points and scalars go out as columns once they span this much sensor time (s)
COLUMN_BATCH_S = 0.2


class ColumnBatch:
    """The points and scalars logged every frame (OTPs, hand, chest, plots), sent as columns: one
    ``send_columns`` per entity every COLUMN_BATCH_S instead of a log call per entity and frame
    (about 70 calls a frame with every configuration, each some 50-100 µs of Python and GIL).
    The viewer shows them up to COLUMN_BATCH_S late; everything else is logged as it comes."""

    def __init__(self, rec: rr.RecordingStream, yield_point: Callable[[], object] = lambda: None) -> None:
        self.rec, self.yield_point = rec, yield_point
        self._times: list[dict] = []
        self._rows: dict[str, tuple[str, list[int], list[np.ndarray]]] = {}  # path -> (kind, frames, values)

    def frame(self, times: dict[str, tuple[str, float] | None]) -> None:
        """What follows is this frame's (:func:`frame_times`). A frame that enters or leaves the
        ``reach`` timeline starts a new batch: a batch is on one set of timelines."""
        if self._times and (self._spans_s(times) >= COLUMN_BATCH_S or (times["reach"] is None) != (self._times[0]["reach"] is None)):
            self.flush()
        self._times.append(times)

    def _spans_s(self, times) -> float:
        return times["sensor_time"][1] - self._times[0]["sensor_time"][1]

    def points(self, path: str, positions: np.ndarray) -> None:
        self._add(path, "points", np.asarray(positions, dtype=np.float64).reshape(-1, 3))

    def scalars(self, path: str, values) -> None:
        self._add(path, "scalars", np.atleast_1d(np.asarray(values, dtype=np.float64)))

    def _add(self, path: str, kind: str, value: np.ndarray) -> None:
        row = self._rows.setdefault(path, (kind, [], []))
        row[1].append(len(self._times) - 1)
        row[2].append(value)

    def flush(self) -> None:
        indexes_of: dict[tuple[int, ...], list] = {}  # most entities share one set of frames: their columns too
        for path, (kind, frames, values) in self._rows.items():
            self.yield_point()  # a flush is some 25 ms of Python: the session goes first
            indexes = indexes_of.get(tuple(frames))
            if indexes is None:
                indexes = indexes_of[tuple(frames)] = self._indexes(frames)
            lengths = [len(v) for v in values]
            flat = np.concatenate(values)
            columns = (rr.Points3D.columns(positions=flat) if kind == "points" else rr.Scalars.columns(scalars=flat))
            self.rec.send_columns(path, indexes=indexes, columns=columns.partition(lengths))
        self._times, self._rows = [], {}

    def _indexes(self, frames: list[int]) -> list:
        times = [self._times[k] for k in frames]
        # numpy columns (rerun converts a list value by value), in nanoseconds rounded as set_time rounds
        # them: rerun truncates a float array's
        nanos = np.round(np.array([t["sensor_time"][1] for t in times], dtype=np.float64) * 1e9).astype(np.int64)
        indexes = [rr.TimeColumn("frame", sequence=np.array([t["frame"][1] for t in times], dtype=np.int64)),
                   rr.TimeColumn("sensor_time", duration=nanos.astype("timedelta64[ns]"))]
        if times[0]["reach"] is not None:
            indexes.append(rr.TimeColumn("reach", sequence=np.array([t["reach"][1] for t in times], dtype=np.int64)))
        return indexes


class ImageEncoder:
    """Encodes depth (16-bit PNG) and color (JPEG) on one worker thread and logs them in frame
    order, each at its own frame's times. OpenCV releases the GIL while it encodes, so this runs
    on another core while the session tracks the next frames; at most ENCODE_MAX_PENDING frames
    wait."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self._pool: ThreadPoolExecutor | None = None  # started on the first image
        self._pending: deque[tuple[dict, Future]] = deque()

    def submit(self, times: dict[str, tuple[str, float] | None], depth: np.ndarray | None, color: np.ndarray | None) -> None:
        """``times``: timeline -> ("sequence" | "duration", value) of the current frame, or None
        where it has none; ``depth`` uint16. Frames done meanwhile are logged, then the current
        frame's times are set again."""
        if depth is None and color is None:
            return
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="otpviz-encode", initializer=yield_cpu)
        self._pending.append((times, self._pool.submit(_encode, depth, color)))
        logged = False
        while self._pending and (self._pending[0][1].done() or len(self._pending) > ENCODE_MAX_PENDING):
            self._log_next()
            logged = True
        if logged:
            set_times(self.rec, times)

    def close(self) -> None:
        """Log every frame still waiting (also after Ctrl-C: the file keeps what was processed)."""
        while self._pending:
            self._log_next()
        if self._pool is not None:
            self._pool.shutdown()

    def _log_next(self) -> None:
        # set_time + log costs a third of a send_columns with the same times
        times, future = self._pending.popleft()
        png, jpg = future.result()
        set_times(self.rec, times)
        if png is not None:  # with its frame's time as the source gave it: the timeline's nanoseconds round it
            self.rec.log(DEPTH_ENTITY, rr.EncodedDepthImage.from_fields(blob=png),
                         rr.AnyValues(**{DEPTH_TIME_FIELD: times["sensor_time"][1]}))
        if jpg is not None:
            self.rec.log("world/color_camera/color", rr.EncodedImage(contents=jpg, media_type="image/jpeg"))


def frame_times(sf: SessionFrame) -> dict[str, tuple[str, float] | None]:
    """The frame's place on each timeline: name -> ("sequence" | "duration", value), or None
    where it has none (``reach`` outside a reach)."""
    return {"frame": ("sequence", sf.observation.frame_number), "sensor_time": ("duration", sf.observation.t),
            "reach": None if sf.reach_pct is None else ("sequence", int(round(sf.reach_pct)))}


def set_times(rec: rr.RecordingStream, times: dict[str, tuple[str, float] | None]) -> None:
    """Log what follows at ``times`` (:func:`frame_times`)."""
    for name, when in times.items():
        if when is None:
            rec.disable_timeline(name)
        else:
            rec.set_time(name, **{when[0]: when[1]})


def yield_cpu() -> None:
    """Lower the calling thread's CPU priority by LOGGING_NICE, so that on a busy machine the
    session's threads run first (Linux, where a thread has a nice value of its own; elsewhere
    nothing)."""
    if sys.platform != "linux":
        return
    try:
        me = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, me, min(19, os.getpriority(os.PRIO_PROCESS, me) + LOGGING_NICE))
    except OSError:  # not permitted: the logging runs at the session's priority
        pass


def _encode(depth: np.ndarray | None, color: np.ndarray | None) -> tuple[bytes | None, bytes | None]:
    png = None if depth is None else cv2.imencode(".png", depth, PNG_PARAMS)[1].tobytes()
    jpg = None if color is None else cv2.imencode(".jpg", color[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1].tobytes()
    return png, jpg


def tracker_state(obs) -> str:
    """The tracker's lane: initialized, tracked, hidden, lost, re-anchored."""
    if obs.status is TrackStatus.LOST:
        return "lost"
    if obs.status is TrackStatus.HIDDEN:
        return "hidden"
    if "reanchored" in obs.events:
        return "re-anchored"
    if obs.status is TrackStatus.INITIALIZED:
        return "initialized"
    return "tracked"


def predictor_state(step, previous: str | None) -> str:
    """A configuration's lane: waiting, intent detected, dynamic OTP usable, after the peak,
    ended."""
    if step.phase is Phase.ENDED:
        return "ended"
    if Event.ABANDONED in step.events:  # the reach ended far from the robot: waiting for another
        return "intent detected"
    if Event.PEAK in step.events or previous == "after the peak":
        return "after the peak"
    if step.phase is Phase.BLENDING:
        return "dynamic OTP usable"
    if step.phase is Phase.FIXATION:
        return "intent detected"
    return "waiting"


def _s(v: float | None) -> str:
    return "unknown" if v is None else f"{v:.3f} s"


def describe_event(e: Event, step) -> str:
    if e is Event.INTENT:
        return f"intent detected, t_0 = {_s(step.t0)}, t_f = {_s(step.tf)}"
    if e is Event.DYNAMIC_USABLE:
        return f"t_s = {step.t:.3f} s: dynamic OTP usable"
    if e is Event.PEAK:
        return f"speed peak detected at {step.speed_mps:.2f} m/s: t_f -> {_s(step.tf)}"
    if e is Event.END_TIME and step.time_to_transfer_s is not None:
        return f"end of prediction: the estimated time to the transfer ran out ({step.time_to_transfer_s:+.2f} s)"
    if e is Event.END_TIME:
        return "end of prediction: t_f reached"
    if e is Event.ABANDONED:
        return "reach abandoned: it came to its end far from the robot (a pause, a step back); the prediction goes on"
    if e is Event.WITHDRAWN:
        return ("prediction withdrawn: the person went back out of the start distance; a new approach starts a new "
                "prediction")
    if e is Event.HESITATED:
        return ("the approach hesitated (a stall or a step back), or the person has stood since first seen: the prior now "
                "comes from the models trained on hesitant people")
    if e is Event.HESITATION_OVER:
        return "no stall or step back for a while: the prior comes from the walk-by models again"
    return "end of prediction: hand moving away"


def without_images(sf: SessionFrame) -> SessionFrame:
    """``sf`` with its frame's depth and color let go (a frame whose heavy streams are thinned)."""
    if sf.frame is None:
        return sf
    light = replace(sf.frame, depth=np.empty((0, 0), sf.frame.depth.dtype), color=None)
    return replace(sf, frame=light, observation=replace(sf.observation, frame=light))


#: the longest a background sink waits for the session to wait for a frame before it logs anyway (s)
TURN_WAIT_S = 0.05


class BackgroundSink:
    """A sink that logs on a thread of its own behind a bounded queue, so that logging never
    holds the session back. The two share the GIL, and a thread that wants it gets it only every
    5 ms: the logging takes its turns while the session waits for its next frame
    (``session_waiting``, set by :func:`otpviz.session.run`), between the parts of a frame (at
    most TURN_WAIT_S late, for a session that never waits). While more than ``thin_at`` frames
    wait, the frames taken from the queue leave the heavy streams out (depth, color, the point
    clouds, the hand region): the hand, the OTPs, the boxes, the states and the events are
    logged for every frame; a frame queued behind more than ``thin_at`` lets its depth and color
    go at once, so that a slow viewer costs the queue about 50 kB a frame, not 2 MB (848x480 with
    color). Only a full queue (the viewer cannot keep up even with those) makes the session wait."""

    def __init__(self, sink: RerunSink, capacity: int = 900, thin_at: int = 8, turn_wait_s: float = TURN_WAIT_S) -> None:
        self.sink, self.thin_at = sink, thin_at
        self.session_waiting = threading.Event()
        sink.yield_point = lambda: self.session_waiting.wait(turn_wait_s)
        self._queue: queue.Queue = queue.Queue(maxsize=capacity)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="otpviz-log", daemon=True)
        self._thread.start()

    def on_frame(self, sf: SessionFrame) -> None:
        self._raise()
        behind = self._queue.qsize() > self.thin_at
        item = (without_images(sf) if behind else sf, behind)
        while self._thread.is_alive():  # a full queue waits, unless the logging thread has died
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                self.session_waiting.set()  # the session waits for the logging: its turn
                try:
                    self._queue.put(item, timeout=0.1)
                    return
                except queue.Full:
                    continue
                finally:
                    self.session_waiting.clear()
        self._raise()

    def _work(self) -> None:
        yield_cpu()
        while True:
            item = self._queue.get()
            if item is None:
                return
            sf, queued_behind = item
            try:
                self.sink.yield_point()
                self.sink.on_frame(sf, behind=queued_behind or self._queue.qsize() > self.thin_at)
            except BaseException as exc:  # raised in the session's thread
                self._error = exc
                return

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def close(self) -> None:
        """Log every frame still queued, then close the sink (also after Ctrl-C: the file keeps
        what was processed)."""
        self.session_waiting.set()  # the session is done: nothing to wait for
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self.sink.close()
        self._raise()
