"""RealSense sources: a live D435 and recorded sessions (.db3 written by librealsense 2.59, legacy
ROS1 .bag), plus a writer of genuine .db3 recordings through ``rs.software_device``.

Every source is a context manager that always releases the device or file, and an iterator of
:class:`otpviz.types.Frame`. Playback is deterministic: every depth frame exactly once, in order,
as fast as the consumer reads (``realtime=True`` paces it to the recorded timestamps). It drives
the played-back sensors directly into a bounded blocking queue, since ``rs.pipeline`` playback
drops or repeats the first frames.
"""

from __future__ import annotations

import logging
import queue
import struct
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from otpviz.geometry import Intrinsics
from otpviz.sources.pacing import Pacer
from otpviz.types import Frame

log = logging.getLogger(__name__)

RECORDING_SUFFIXES = (".db3", ".bag")
#: the D435's depth resolutions (width, height) and frame rates (librealsense 2.59's mode table)
D435_RESOLUTIONS = {"424x240": (424, 240), "480x270": (480, 270), "640x360": (640, 360), "640x480": (640, 480), "848x480": (848, 480)}
D435_FPS = (6, 15, 30, 60, 90)


class SourceError(Exception):
    """A source cannot deliver frames; the message is one line naming the file or device."""


def _rs():
    try:
        import pyrealsense2 as rs
    except ImportError as exc:  # libusb missing on a fresh machine, typically
        raise SourceError(f"pyrealsense2 cannot be imported ({exc}); install libusb-1.0-0") from None
    return rs


def _extrinsics_matrix(ext) -> np.ndarray:
    """4x4 from an rs.extrinsics (rotation stored column-major)."""
    m = np.eye(4)
    m[:3, :3] = np.asarray(ext.rotation, dtype=float).reshape(3, 3).T
    m[:3, 3] = ext.translation
    return m


class _FramePairer:
    """Pairs each depth frame with the color frame nearest in time, at most one frame late."""

    def __init__(self) -> None:
        self._held: dict | None = None
        self._colors: deque[dict] = deque(maxlen=4)

    def push(self, item: dict) -> list[dict]:
        if item["stream"] == "color":
            self._colors.append(item)
            return []
        out = [] if self._held is None else [self._pair(self._held)]
        self._held = item
        return out

    def finish(self) -> list[dict]:
        out = [] if self._held is None else [self._pair(self._held)]
        self._held = None
        return out

    def _pair(self, depth: dict) -> dict:
        if self._colors:
            best = min(self._colors, key=lambda c: abs(c["timestamp_ms"] - depth["timestamp_ms"]))
            if abs(best["timestamp_ms"] - depth["timestamp_ms"]) <= 0.75 * depth.get("period_ms", 33.4):
                depth = dict(depth, color=best["data"], color_intrinsics=best["intrinsics"])
        return depth


class RecordingSource:
    """Play a ``.db3`` or ``.bag`` recording deterministically."""

    def __init__(self, path: Path, realtime: bool = False, queue_frames: int = 30) -> None:
        self.path = Path(path)
        self.realtime = realtime
        self.queue_frames = queue_frames
        self._sensors: list = []
        self._playback = None
        self.intrinsics: Intrinsics | None = None
        self.depth_scale: float | None = None
        self.color_intrinsics: Intrinsics | None = None
        self.depth_to_color: np.ndarray | None = None
        self.fps: float | None = None
        self.device_name = ""
        self.mount = None  # a RealSense recording does not say where the camera was (its sidecar does)

    def __enter__(self) -> RecordingSource:
        rs = _rs()
        check_recording_file(self.path)
        try:
            device = rs.context().load_device(str(self.path))
        except RuntimeError as exc:
            raise SourceError(f"{self.path}: cannot be read as a RealSense recording ({_first_line(exc)})") from None
        self._playback = device.as_playback()
        self._playback.set_real_time(False)
        self._queue: queue.Queue = queue.Queue(maxsize=self.queue_frames)
        self._stopped = threading.Event()
        self._abort = threading.Event()
        depth_profile = color_profile = None
        for sensor in device.query_sensors():
            profiles = sensor.get_stream_profiles()
            for p in profiles:
                if p.stream_type() == rs.stream.depth and depth_profile is None:
                    if p.format() != rs.format.z16:
                        raise SourceError(f"{self.path}: depth stream is {p.format()}, expected z16")
                    depth_profile = p.as_video_stream_profile()
                    self.depth_scale = float(sensor.get_option(rs.option.depth_units)) if sensor.supports(
                        rs.option.depth_units) else 0.001
                elif p.stream_type() == rs.stream.color and color_profile is None:
                    color_profile = p.as_video_stream_profile()
            self._sensors.append((sensor, profiles))
        if depth_profile is None:
            self._playback = None
            self._sensors = []
            raise SourceError(f"{self.path}: recording has no depth stream")
        self.intrinsics = Intrinsics.from_rs(depth_profile.get_intrinsics())
        self.fps = float(depth_profile.fps())
        if color_profile is not None:
            self.color_intrinsics = Intrinsics.from_rs(color_profile.get_intrinsics())
            try:
                self.depth_to_color = _extrinsics_matrix(depth_profile.get_extrinsics_to(color_profile))
            except RuntimeError:
                self.depth_to_color = None
        self.device_name = _device_name(device)
        self.duration_s = self._playback.get_duration().total_seconds()
        self._playback.set_status_changed_callback(self._on_status)
        self._playback.pause()
        for sensor, profiles in self._sensors:
            sensor.open(profiles)
            sensor.start(self._on_frame)
        self._playback.resume()
        return self

    def _on_status(self, status) -> None:
        if status == _rs().playback_status.stopped:
            self._stopped.set()

    def _on_frame(self, frame) -> None:
        rs = _rs()
        vf = frame.as_video_frame()
        kind = "depth" if frame.profile.stream_type() == rs.stream.depth else "color"
        if kind == "color" and frame.profile.format() not in (rs.format.rgb8, rs.format.bgr8):
            return
        data = np.asanyarray(vf.get_data()).copy()
        if kind == "color" and frame.profile.format() == rs.format.bgr8:
            data = data[..., ::-1].copy()
        item = {
            "stream": kind,
            "data": data,
            "timestamp_ms": frame.get_timestamp(),
            "frame_number": frame.get_frame_number(),
            "intrinsics": vf.profile.as_video_stream_profile().get_intrinsics(),
            "period_ms": 1000.0 / max(frame.profile.fps(), 1),
        }
        # blocking put: playback waits for the consumer, so no frame is dropped
        while not self._abort.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def __iter__(self) -> Iterator[Frame]:
        if self._playback is None:
            raise SourceError(f"{self.path}: use the source in a with-block")
        pairer, pacer = _FramePairer(), Pacer() if self.realtime else None
        for item in self._items():
            for d in pairer.push(item):
                if pacer is not None:
                    pacer.wait(d["timestamp_ms"] / 1000.0)
                yield self._frame(d)
        for d in pairer.finish():
            yield self._frame(d)

    def _items(self):
        while True:
            try:
                yield self._queue.get(timeout=0.05)
            except queue.Empty:
                if self._stopped.is_set() and self._queue.empty():
                    return

    def _frame(self, d: dict) -> Frame:
        depth = d["data"]
        if depth.dtype != np.uint16 or depth.ndim != 2:
            raise SourceError(f"{self.path}: depth frame {d['frame_number']} is not 16-bit single-channel")
        return Frame(
            depth=depth,
            depth_scale=self.depth_scale,
            intrinsics=self.intrinsics,
            timestamp_s=d["timestamp_ms"] / 1000.0,
            frame_number=int(d["frame_number"]),
            arrival_s=time.perf_counter(),
            color=d.get("color"),
            color_intrinsics=self.color_intrinsics if d.get("color") is not None else None,
            depth_to_color=self.depth_to_color if d.get("color") is not None else None,
        )

    def __exit__(self, *exc) -> None:
        self._abort.set()
        _release(sensor for sensor, _ in self._sensors)
        self._sensors = []
        self._playback = None


@dataclass(frozen=True)
class LiveConfig:
    #: depth (and color) resolutions to ask the camera for, the first it offers at ``fps``
    modes: tuple[tuple[int, int], ...] = ((640, 480),)
    fps: int = 30
    color: bool = True
    record_to: Path | None = None  # also write what the camera delivers to this .db3
    #: a recording played as a camera: librealsense's real-time playback hands its frames over on
    #: the recording's clock and drops them when the consumer is slow, as a D435 does
    playback: Path | None = None
    #: a playback starts again at its end, its frames numbered and timed on after the last one:
    #: a session as long as one likes from a short recording (memory over an hour, say)
    loop: bool = False
    #: frames the reader holds while the session is busy (a burst): 1 s at 90 fps
    queue_frames: int = 90


#: a looping playback's frame number this far below the last one: it started again (a late
#: frame is a frame or two behind)
LOOP_BACK_FRAMES = 30
#: how long the session waits for a frame before it gives up on the camera (s), in waits of WAIT_S
FRAME_TIMEOUT_S, WAIT_S = 5.0, 0.1


class LiveSource:
    """A connected D435 through ``rs.pipeline``, or a recording played as one (``playback``).

    librealsense hands every frame to a callback as it arrives (from its own thread), which
    copies it into a queue of up to ``queue_frames``: a session that is busy for a while loses
    nothing, and one that falls further behind loses the newest frames, as a camera would.
    Frames the camera sent that never reached the session (the queue full, or a gap in the frame
    numbers) are counted in the next frame's ``lost_before`` and in ``lost``."""

    def __init__(self, config: LiveConfig = LiveConfig()) -> None:
        self.config = config
        self._pipeline = None
        self._playback = None
        self._writer = None
        self.intrinsics: Intrinsics | None = None
        self.color_intrinsics: Intrinsics | None = None
        self.depth_to_color: np.ndarray | None = None  # 4x4, depth camera frame to color camera frame (m)
        self.depth_scale: float | None = None
        self.fps: float | None = None
        self.device_name = ""
        self.tracked = 0  # frames handed to the session
        self.lost = 0  # frames the camera sent that never reached the session
        self.loops = 0  # times a looping playback started again
        self._raw_last: int | None = None  # the last frame number librealsense gave
        self._shift = (0, 0.0)  # added to a looping playback's frame numbers and times (s)
        self._last_t = 0.0

    def __enter__(self) -> LiveSource:
        rs = _rs()
        ctx = rs.context()
        cfg = self.config
        pipeline = rs.pipeline(ctx)
        if cfg.playback is not None:
            check_recording_file(cfg.playback)
            rc = rs.config()
            rc.enable_device_from_file(str(cfg.playback), repeat_playback=cfg.loop)
            if not cfg.color:
                rc.disable_stream(rs.stream.color)
            name = f"{cfg.playback.name} (played as a camera)"
            try:
                resolved = rc.resolve(rs.pipeline_wrapper(pipeline))
            except RuntimeError as exc:
                raise SourceError(f"{cfg.playback}: cannot be played ({_first_line(exc)})") from None
            # paused until the session takes frames: a playback started by the pipeline itself drops
            # its first frame now and then (1 start in 12 here)
            resolved.get_device().as_playback().pause()
        else:
            devices = ctx.query_devices()
            if len(devices) == 0:
                raise SourceError("no RealSense camera connected (is it plugged into a USB 3 port?)")
            name = _device_name(devices[0])
            rc, resolved = self._camera_config(rs, pipeline, name)
        streams = resolved.get_streams()
        depth = next((s for s in streams if s.stream_type() == rs.stream.depth), None)
        if depth is None:
            raise SourceError(f"{cfg.playback or name}: no depth stream")
        if depth.format() != rs.format.z16:
            raise SourceError(f"{cfg.playback or name}: depth stream is {depth.format()}, expected z16")
        color = next((s for s in streams if s.stream_type() == rs.stream.color), None) if cfg.color else None
        if color is not None and color.format() not in (rs.format.rgb8, rs.format.bgr8):
            color = None  # a recording's YUYV or raw color: left out, as RecordingSource does
        self._bgr = color is not None and color.format() == rs.format.bgr8
        has_color = color is not None
        self.intrinsics = Intrinsics.from_rs(depth.as_video_stream_profile().get_intrinsics())
        # color as the camera gives it, with its own camera: resampling it onto the depth image
        # (rs.align) costs milliseconds a frame that the tracker, which never looks at color, would pay
        self.color_intrinsics = Intrinsics.from_rs(color.as_video_stream_profile().get_intrinsics()) if has_color else None
        self.depth_to_color = _extrinsics_matrix(depth.get_extrinsics_to(color)) if has_color else None
        self.fps = float(depth.fps())
        sensor = resolved.get_device().first_depth_sensor()
        self.depth_scale = float(sensor.get_option(rs.option.depth_units)) if sensor.supports(rs.option.depth_units) \
            else float(sensor.get_depth_scale())
        self.device_name = name if cfg.playback is not None else _device_name(resolved.get_device())
        if cfg.playback is not None and cfg.record_to is not None:  # librealsense cannot record a playback
            self._writer = RecordingWriter(cfg.record_to, self.intrinsics, round(self.fps), self.depth_scale, color=has_color,
                                           color_intrinsics=self.color_intrinsics, depth_to_color=self.depth_to_color).__enter__()
        self._frames: queue.Queue = queue.Queue(maxsize=cfg.queue_frames)
        self._dropped = 0  # frames lost to a full queue since the last one queued
        self._last_number: int | None = None
        self._error: BaseException | None = None
        # frames before the session asks for the first one (a viewer starting) are not the
        # session's to lose: a camera's are let go, a playback waits, paused
        self._consuming = threading.Event()
        try:
            profile = pipeline.start(rc, self._on_frames)
        except RuntimeError as exc:
            self.__exit__(None, None, None)  # the --record file, if any
            what = f"{cfg.playback}: cannot be played" if cfg.playback is not None else f"{name}: cannot start streaming"
            raise SourceError(f"{what} ({_first_line(exc)})") from None
        self._pipeline = pipeline
        if cfg.playback is not None:
            self._playback = profile.get_device().as_playback()
            self._playback.set_real_time(True)
        return self

    def _camera_config(self, rs, pipeline, name: str):
        """(config, resolved profile) of the first of the config's modes the camera streams at its fps."""
        cfg = self.config
        # color at the depth's rate where the camera has one (a D435's color stops at 60 fps), else
        # at 30 fps beside it, else none
        color_rates = (cfg.fps, 30, None) if cfg.color else (None,)
        for width, height in cfg.modes:
            for color_fps in color_rates:
                rc = rs.config()
                rc.enable_stream(rs.stream.depth, width, height, rs.format.z16, cfg.fps)
                if color_fps is not None:
                    rc.enable_stream(rs.stream.color, width, height, rs.format.rgb8, color_fps)
                if rc.can_resolve(rs.pipeline_wrapper(pipeline)):
                    if cfg.record_to is not None:
                        rc.enable_record_to_file(str(cfg.record_to))
                    return rc, rc.resolve(rs.pipeline_wrapper(pipeline))
        modes = " or ".join(f"{w}x{h}" for w, h in cfg.modes)
        raise SourceError(f"{name}: mode depth {modes}@{cfg.fps} is not supported")

    def _on_frames(self, frames) -> None:
        """librealsense's callback, on its thread: copy the frame out and queue it."""
        if not self._consuming.is_set():
            return
        try:
            arrival = time.perf_counter()
            frames = frames.as_frameset()
            depth = frames.get_depth_frame()
            if not depth:
                return
            color = frames.get_color_frame() if self.color_intrinsics is not None else None
            raw, t = depth.get_frame_number(), depth.get_timestamp() / 1000.0
            if self.config.loop and self._raw_last is not None and raw + LOOP_BACK_FRAMES < self._raw_last:
                # the playback started again: its frames go on after the last one
                self.loops += 1
                self._shift = (self._last_number + 1 - raw, self._last_t + 1.0 / self.fps - t)
            number, t = raw + self._shift[0], t + self._shift[1]
            if self._last_number is not None and number <= self._last_number:
                # a repeat, or a frame that came after a later one (real-time playback does that
                # now and then): the later one counted it as lost, and the tracker would refuse it
                return
            gap = 0 if self._last_number is None else number - self._last_number - 1
            self._last_number, self._last_t, self._raw_last = number, t, raw
            frame = Frame(
                depth=np.asanyarray(depth.get_data()).copy(),
                depth_scale=self.depth_scale,
                intrinsics=self.intrinsics,
                timestamp_s=t,
                frame_number=number,
                arrival_s=arrival,
                color=(np.asanyarray(color.get_data())[..., ::-1] if self._bgr else np.asanyarray(color.get_data())).copy()
                if color else None,
                color_intrinsics=self.color_intrinsics if color else None,
                depth_to_color=self.depth_to_color if color else None,
                lost_before=gap,
            )
            if self._writer is not None:
                self._writer.write(frame.depth, frame.timestamp_s, frame.frame_number, frame.color)
            frame.lost_before += self._dropped
            try:
                self._frames.put_nowait(frame)
                self._dropped = 0
            except queue.Full:  # the session is more than queue_frames behind: this frame is lost
                self._dropped = frame.lost_before + 1
        except BaseException as exc:  # raised in the session's thread
            self._error = exc

    def __iter__(self) -> Iterator[Frame]:
        rs = _rs()
        waited = 0.0
        self._consuming.set()
        if self._playback is not None:
            self._playback.resume()
        while self._pipeline is not None:
            if self._error is not None:
                raise self._error
            try:
                frame = self._frames.get(timeout=WAIT_S)
            except queue.Empty:
                if self._playback is not None and self._playback.current_status() == rs.playback_status.stopped:
                    return
                waited += WAIT_S
                if waited >= FRAME_TIMEOUT_S:
                    raise SourceError(f"{self.device_name}: no frame for {FRAME_TIMEOUT_S:g} s") from None
                continue
            waited = 0.0
            self.lost += frame.lost_before
            self.tracked += 1
            yield frame

    def __exit__(self, *exc) -> None:
        if self._pipeline is not None:
            try:
                self._pipeline.stop()  # no callback runs after this returns
            except RuntimeError:
                pass
            self._pipeline = None
        if self._writer is not None:
            self._writer.__exit__(*exc)
            self._writer = None


def check_recording_file(path: Path) -> None:
    """SourceError (one line) unless ``path`` looks like a recording: suffix, a non-empty file."""
    if path.suffix not in RECORDING_SUFFIXES:
        raise SourceError(f"{path}: not a RealSense recording (expected .db3 or .bag)")
    if not path.is_file():
        raise SourceError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise SourceError(f"{path}: empty file")


def time_span(path: Path, exact: bool = False) -> tuple[float, float]:
    """(first, last) depth frame time of a recording (s, device clock). ``exact``: every frame
    read (seconds for a long recording); else the first frame's time and the playback duration
    after it, which is the frames' span for a camera's recording and for what otpviz writes
    (its writer stamps each message at its frame's time). SourceError if it is not a recording."""
    with RecordingSource(path) as src:
        first = next(iter(src), None)
        if first is None:
            raise SourceError(f"{path}: recording has no depth frames")
        last = first.timestamp_s + src.duration_s
        if exact:
            last = first.timestamp_s
            for frame in src:
                last = frame.timestamp_s
    return first.timestamp_s, last


def record_camera(config: LiveConfig, seconds: float) -> int:
    """Record a live camera to ``config.record_to`` for ``seconds`` (Ctrl-C stops earlier and
    keeps the file); returns the frames recorded."""
    n = 0
    with LiveSource(config) as cam:
        t_end = time.monotonic() + seconds
        try:
            for _ in cam:
                n += 1
                if time.monotonic() >= t_end:
                    break
        except KeyboardInterrupt:
            pass
    return n


class RecordingWriter:
    """Write frames into a genuine .db3 through ``rs.software_device`` and ``rs.recorder``
    (lossless; the file is complete when the writer is closed)."""

    def __init__(self, path: Path, intrinsics: Intrinsics, fps: int, depth_scale: float = 0.001, color: bool = True,
                 color_intrinsics: Intrinsics | None = None, depth_to_color: np.ndarray | None = None):
        """``color_intrinsics`` and ``depth_to_color`` (4x4, depth camera frame to color camera
        frame, m) describe a color stream that is not aligned to depth, as a D435's own
        recorder writes it; by default color is aligned (the depth intrinsics, no offset)."""
        self.path = Path(path)
        self.intrinsics, self.fps, self.depth_scale, self.with_color = intrinsics, fps, depth_scale, color
        self.color_intrinsics = color_intrinsics or intrinsics
        self.depth_to_color = np.eye(4) if depth_to_color is None else np.asarray(depth_to_color, float)

    def __enter__(self) -> RecordingWriter:
        rs = _rs()
        if self.path.suffix != ".db3":
            raise SourceError(f"{self.path}: librealsense 2.59 writes .db3 recordings only")
        intr = self.intrinsics
        self._device = rs.software_device()
        self._device.register_info(rs.camera_info.name, "otpviz synthetic D435")
        self._streams = []

        def add(name, stream, fmt, bpp, uid, intr):
            sensor = self._device.add_sensor(name)
            vs = rs.video_stream()
            vs.type, vs.index, vs.uid = stream, 0, uid
            vs.width, vs.height, vs.fps, vs.bpp, vs.fmt, vs.intrinsics = intr.width, intr.height, self.fps, bpp, fmt, intr.to_rs()
            profile = sensor.add_video_stream(vs)
            return sensor, profile

        self._depth = add("Stereo Module", rs.stream.depth, rs.format.z16, 2, 0, intr)
        self._depth[0].add_read_only_option(rs.option.depth_units, self.depth_scale)
        if self.with_color:
            self._color = add("RGB Camera", rs.stream.color, rs.format.rgb8, 3, 1, self.color_intrinsics)
            ext = rs.extrinsics()
            # librealsense stores the rotation column-major
            ext.rotation = [float(c) for c in self.depth_to_color[:3, :3].T.ravel()]
            ext.translation = [float(c) for c in self.depth_to_color[:3, 3]]
            self._depth[1].register_extrinsics_to(self._color[1], ext)
        self._recorder = rs.recorder(str(self.path), self._device)
        self._times_s: list[float] = []
        self._queue = rs.frame_queue(4)
        for sensor, profile in [self._depth] + ([self._color] if self.with_color else []):
            sensor.open(profile)
            sensor.start(self._queue)
        return self

    def write(self, depth: np.ndarray, timestamp_s: float, frame_number: int, color: np.ndarray | None = None) -> None:
        rs = _rs()
        items = [(self._depth, np.ascontiguousarray(depth, dtype=np.uint16), 2)]
        if self.with_color:
            if color is None:
                raise ValueError("this recording has a color stream: pass color")
            ci = self.color_intrinsics
            if color.shape != (ci.height, ci.width, 3):
                raise ValueError(f"color is {color.shape}, the color stream is {ci.width}x{ci.height} RGB")
            items.append((self._color, np.ascontiguousarray(color, dtype=np.uint8), 3))
        self._times_s.append(float(timestamp_s))
        for (sensor, profile), pixels, bpp in items:
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pixels, pixels.shape[1] * bpp, bpp
            f.timestamp = timestamp_s * 1000.0
            f.domain = rs.timestamp_domain.hardware_clock
            f.frame_number = int(frame_number)
            f.profile = profile.as_video_stream_profile()
            if bpp == 2:
                f.depth_units = self.depth_scale
            sensor.on_video_frame(f)
        while self._queue.poll_for_frame():
            pass

    def __exit__(self, *exc) -> None:
        _release(sensor for sensor, _ in [self._depth] + ([self._color] if self.with_color else []))
        del self._recorder  # finalizes the file
        if exc[0] is None:
            restamp_db3(self.path, self._times_s)


#: a frame's messages in a .db3, under /device_0/sensor_N/<Stream>_0/image/ (all at one timestamp)
_FRAME_TOPICS = ("/image/data", "/image/metadata", "/image/camera_info")


def restamp_db3(path: Path, frame_times_s: list[float]) -> None:
    """Stamp every frame's messages in the .db3 ``path`` at the frame's time. ``rs.recorder``
    stamps a message with the time it reached the recorder, and librealsense's real-time
    playback (and the RealSense Viewer) plays a file at those stamps: a file written faster or
    slower than its frames' clock would play at the writing's pace. ``frame_times_s`` are the
    frames' timestamps in the order they were written; the first frame keeps its stamp."""
    import sqlite3

    with closing(sqlite3.connect(path)) as db, db:
        topics = db.execute("SELECT id, name FROM topics").fetchall()
        streams: dict[str, list[int]] = {}
        for topic_id, name in topics:
            for suffix in _FRAME_TOPICS:
                if suffix in name:
                    streams.setdefault(name[: name.index(suffix)], []).append(topic_id)
        for prefix, ids in streams.items():
            frames: dict[int, list[tuple[int, bytes]]] = {}  # old stamp -> its messages, read before any update
            for msg_id, stamp, data in db.execute(
                    f"SELECT id, timestamp, data FROM messages WHERE topic_id IN ({','.join('?' * len(ids))})", ids):
                frames.setdefault(stamp, []).append((msg_id, bytes(data)))
            if len(frames) != len(frame_times_s):
                raise SourceError(f"{path}: {prefix} holds {len(frames)} frames, {len(frame_times_s)} were written")
            first = min(frames)
            for old, t in zip(sorted(frames), frame_times_s):
                new = first + round((t - frame_times_s[0]) * 1e9)
                for msg_id, data in frames[old]:
                    if data[4:12] == _stamp(old):  # a ROS header's stamp: the same time
                        data = data[:4] + _stamp(new) + data[12:]
                    db.execute("UPDATE messages SET timestamp = ?, data = ? WHERE id = ?", (new, data, msg_id))


def _stamp(ns: int) -> bytes:
    """A ROS 2 builtin_interfaces/Time in little-endian CDR: int32 seconds, uint32 nanoseconds."""
    return struct.pack("<iI", ns // 1_000_000_000, ns % 1_000_000_000)


def _release(sensors) -> None:
    """Stop and close each sensor; one that was never started or is already closed is fine."""
    for sensor in sensors:
        for call in (sensor.stop, sensor.close):
            try:
                call()
            except RuntimeError:
                pass


def _device_name(device) -> str:
    rs = _rs()
    try:
        return device.get_info(rs.camera_info.name)
    except RuntimeError:
        return "RealSense device"


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
