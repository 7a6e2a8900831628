"""Wire a session to Rerun for the three ways a user looks at it: export to an .rrd, replay a
recording into a viewer, view a live camera. Everything here is at the edge: processes,
ports, files."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import rerun as rr

from otpviz import __version__
from otpviz.geometry import CameraMount
from otpviz.prediction.learned import LearnedConfig
from otpviz.prediction.otp import PredictorConfig
from otpviz.session import build_session, run
from otpviz.sources.annotations import Annotation
from otpviz.sources.recorded import Recorded, open_recorded
from otpviz.viz.blueprint import default_blueprint
from otpviz.viz.beside import beside_names, copy_report_predictions
from otpviz.viz.rerun_sink import BackgroundSink, Logged, RerunSink
from otpviz.viz.rrd_file import SavedRrd, saved_rrd

log = logging.getLogger(__name__)


def session_info(source_name: str, configs: list[PredictorConfig], annotation: Annotation | None) -> dict[str, str]:
    """What a bug report needs to explain itself: versions, source, configurations."""
    import importlib.metadata as md

    def version(pkg: str) -> str:
        try:
            return md.version(pkg)
        except md.PackageNotFoundError:
            return "not installed"

    return {
        "source": source_name,
        "annotation": str(annotation.path) if annotation else "none (no reference OTP, default camera mount)",
        "otpviz": __version__,
        "librealsense (pyrealsense2)": version("pyrealsense2"),
        "rerun-sdk": version("rerun-sdk"),
        "configurations": json.dumps([dataclasses.asdict(c) for c in configs]),
    }


def new_recording(name: str) -> rr.RecordingStream:
    return rr.RecordingStream("otpviz", recording_id=f"otpviz-{name}-{int(time.time())}")


def blueprint_for(configs: list[PredictorConfig], live: bool = False, beside: list[str] = ()):
    """The default layout for these configurations (``learned`` estimates the time to the
    transfer); ``live``: with the frames lost and thinned; ``beside``: a report's configurations
    shown beside a re-run's (:mod:`otpviz.viz.beside`)."""
    return default_blueprint([c.name for c in configs] + list(beside),
                             time_to_transfer=any(isinstance(c, LearnedConfig) for c in configs), live=live)


def process_recording(
    recorded: Recorded,
    rec: rr.RecordingStream,
    configs: list[PredictorConfig],
    realtime: bool = False,
    on_progress: Callable[[int], None] | None = None,
    on_start: Callable[[RerunSink], None] | None = None,
    window_s: tuple[float | None, float | None] = (None, None),
    every: int = 1,
) -> Logged:
    """Track, predict and log every frame of a recording or a report (:func:`look_at`) into
    ``rec``; returns what was logged. ``on_start(sink)`` is called once the source is open; ``window_s``
    and ``every`` thin what is logged (see :class:`RerunSink`), never what is tracked. Paced to
    the recording's clock (``realtime``), the logging runs behind the session, as live."""
    ann = recorded.annotation
    with open_recorded(recorded.path, realtime=realtime) as source:
        session = build_session(configs, ann, mount=source.mount)
        sink = RerunSink(rec, [c.name for c in configs], session.tracker.mount, session_info(recorded.path.name, configs, ann),
                         window_s=window_s, every=every, live=realtime, sidecar=ann.raw if ann else None)
        if on_start is not None:
            on_start(sink)
        logger = BackgroundSink(sink) if realtime else sink
        read = run(source, session, [logger], on_progress=on_progress,
                   waiting=logger.session_waiting if realtime else None)
    if recorded.report_configs:  # the report's own predictions beside the re-run's
        copy_report_predictions(recorded.path, recorded.report_configs, rec)
    return sink.logged(read)


def process_camera(cam, rec: rr.RecordingStream, configs: list[PredictorConfig], mount: CameraMount | None,
                   initializer=None, hand: str = "right", annotation: Annotation | None = None) -> Logged:
    """Track, predict and log a live camera (an open :class:`LiveSource`, a recording played as
    one with its ``annotation``) into ``rec``. The logging runs behind the session
    (:class:`BackgroundSink`), which tracks every frame the camera delivers. ``mount`` (None: the
    annotation's, else the default) places the camera."""
    if annotation is not None and mount is not None:
        annotation = dataclasses.replace(annotation, mount=mount)
    session = build_session(configs, annotation, mount=mount, initializer=initializer, hand=hand)
    sink = RerunSink(rec, [c.name for c in configs], session.tracker.mount, session_info(cam.device_name, configs, annotation),
                     live=True, sidecar=annotation.raw if annotation else None)
    logger = BackgroundSink(sink)
    return sink.logged(run(cam, session, [logger], waiting=logger.session_waiting))


@dataclasses.dataclass
class Exported:
    """What :func:`export` wrote: ``logged`` None if it was interrupted before the first frame was
    read; ``saved.path``: where the file is (beside the output, for an interrupted run over an
    existing one)."""

    saved: SavedRrd
    logged: Logged | None = None


def export(
    recorded: Recorded,
    out: Path,
    configs: list[PredictorConfig],
    progress: Callable[[], Callable[[int], None]] | None = None,
    window_s: tuple[float | None, float | None] = (None, None),
    every: int = 1,
) -> Exported:
    """Write ``out`` (.rrd with the default blueprint) from a recording or a report
    (:func:`look_at`). On Ctrl-C the frames done so far are kept in a valid file (see
    :func:`saved_rrd` for where). ``progress()``, called once the source is open, gives the
    per-frame callback."""
    rec = new_recording(recorded.path.stem)
    started: list = []  # the sink and the progress callback, once the recording has been checked

    def on_progress(n: int) -> None:
        if started[1] is not None:
            started[1](n)

    try:
        with saved_rrd(rec, out, blueprint_for(configs, beside=beside_names(recorded))) as saved:
            result = Exported(saved)
            result.logged = process_recording(
                recorded, rec, configs, on_progress=on_progress, window_s=window_s, every=every,
                on_start=lambda sink: started.extend([sink, None if progress is None else progress()]))
    except KeyboardInterrupt:
        if started:  # what the file holds (the frame being logged when interrupted, in part)
            result.logged = started[0].logged(None)
    return result


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (next to the interpreter when no venv is active)."""
    beside = Path(sys.executable).parent / "rerun"
    exe = str(beside) if beside.exists() else shutil.which("rerun")
    if exe is None:
        raise FileNotFoundError("the rerun viewer executable is not found (pip install rerun-sdk)")
    return exe


def start_viewer(web: bool, memory_limit: str | None = None) -> tuple[subprocess.Popen, str, str | None]:
    """Start a viewer bound to 127.0.0.1 (dropping its oldest data past ``memory_limit``, e.g.
    ``2GB``; for the web viewer, its server too, which keeps what was logged for browsers that
    connect later). Returns (process, gRPC url to log to, web url or None)."""
    grpc_port = free_port()
    args = [rerun_executable(), "--bind", "127.0.0.1", "--port", str(grpc_port)]
    if memory_limit is not None:
        args += ["--memory-limit", memory_limit]
    web_url = None
    if web:
        web_port = free_port()
        args += ["--serve-web", "--web-viewer-port", str(web_port)]
        if memory_limit is not None:
            args += ["--server-memory-limit", memory_limit]
        web_url = f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy"
    # its own process group: the `rerun` entry point starts the viewer binary as a child, and
    # stopping the group stops both
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the rerun viewer exited at start (code {proc.returncode})")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", grpc_port)) == 0:
                return proc, url, web_url
        time.sleep(0.1)
    stop_viewer(proc)
    raise RuntimeError("the rerun viewer did not start within 20 s")


def stop_viewer(proc: subprocess.Popen) -> None:
    """Stop a viewer started by :func:`start_viewer` and everything it started."""
    for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


def view(run_into: Callable[[rr.RecordingStream], Logged], configs: list[PredictorConfig], web: bool,
         save: Path | None, name: str, echo: Callable[[str], None] = print, memory_limit: str | None = None,
         live: bool = False, beside: list[str] = ()) -> None:
    """Shared by replay and live: ``run_into(rec)`` logs a session into a viewer (native, or the
    web viewer on 127.0.0.1) or into the .rrd ``save``. ``save`` is written under a temporary
    name: a failed run leaves nothing, an interrupted one (Ctrl-C, SIGTERM) a valid file of the
    frames done (beside ``save`` if it existed, see :func:`saved_rrd`), and then
    KeyboardInterrupt goes on up. The viewer process is stopped on every
    exit path but one: a native viewer window stays open once its run is complete. ``beside``:
    see :func:`blueprint_for`."""
    rec = new_recording(name)
    blueprint = blueprint_for(configs, live, beside)
    if save is not None:
        try:
            with saved_rrd(rec, save, blueprint) as saved:
                logged = run_into(rec)
        except KeyboardInterrupt:
            kept = "" if saved.path == save else f", {save} is left as it was"
            echo(f"wrote {saved.path}: what was logged before the interruption{kept}")
            raise
        echo(f"wrote {save}: {logged.describe()}")
        return
    proc, url, web_url = start_viewer(web, memory_limit)
    done = False
    try:
        rec.connect_grpc(url, default_blueprint=blueprint)
        if web_url:
            echo(f"web viewer: {web_url}  (Ctrl-C to stop)")
        try:
            run_into(rec)
        finally:
            rec.flush()
            rec.disconnect()
        if web:
            echo("done; the web viewer keeps serving until Ctrl-C")
            proc.wait()
        done = True
    finally:
        if web or not done:
            stop_viewer(proc)
