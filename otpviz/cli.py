"""The ``otpviz`` command line. Errors are one line on stderr and a non-zero exit."""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from otpviz import __version__

app = typer.Typer(
    help="otpviz: visual debugging of object-transfer-point (OTP) prediction for human-initiated handovers.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


class UserError(Exception):
    """A problem with the user's input: reported as one line, exit code 2."""


def fail(message: str, code: int = 2) -> None:
    typer.echo(f"otpviz: error: {message}", err=True)
    raise typer.Exit(code)


def check_output(path: Path, force: bool) -> Path:
    """Refuse to overwrite without ``--force``; the folder must exist and be writable."""
    if path.exists() and not force:
        raise UserError(f"{path}: exists; pass --force to overwrite it")
    if path.is_dir():
        raise UserError(f"{path}: is a folder, expected a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"{path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{path}: folder {parent} is not writable")
    return path


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _run(fn):
    """Turn the errors users cause into one line and exit 2 (Ctrl-C: exit 130)."""
    from otpviz.evaluation.datasets import DataError
    from otpviz.sources.realsense import SourceError

    try:
        return fn()
    except (UserError, DataError, SourceError) as exc:
        fail(str(exc))
    except KeyError as exc:  # unknown config names
        fail(str(exc.args[0]) if exc.args else str(exc))
    except KeyboardInterrupt:
        typer.echo("otpviz: interrupted", err=True)
        raise typer.Exit(130) from None


ConfigOpt = Annotated[
    Optional[list[str]],
    typer.Option("--config", "-c", help="Predictor configuration (repeatable), or 'all'. Default: paper."),
]


@app.command("eval")
def eval_cmd(
    paths: Annotated[Optional[list[Path]], typer.Argument(help="Motion CSVs or folders of them (dataset format).")] = None,
    config: ConfigOpt = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the figures as JSON here.")] = None,
    csv_out: Annotated[Optional[Path], typer.Option("--csv", help="Write one row per motion and config here.")] = None,
    list_configs: Annotated[bool, typer.Option("--list-configs", help="List the configurations and exit.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing --json/--csv files.")] = False,
) -> None:
    """Score predictor configurations on recorded motions with the paper's protocol."""

    def body():
        from otpviz.evaluation.datasets import find_motion_files, load_motion
        from otpviz.evaluation.report import format_csv, format_table
        from otpviz.evaluation.runner import evaluate
        from otpviz.prediction.configs import CONFIGS, resolve_configs
        from otpviz.prediction.otp import ALIASES

        if list_configs:
            aliases = {v: k for k, v in ALIASES.items()}
            for name, cfg in CONFIGS.items():
                alias = f" (= {aliases[name]})" if name in aliases else ""
                typer.echo(f"{name + alias:20s} {cfg.description}")
            return
        if not paths:
            raise UserError("no motions given: pass motion CSVs or folders (see otpviz eval --help)")
        configs = resolve_configs(config)
        for out in (json_out, csv_out):
            if out is not None:
                check_output(out, force)
        from otpviz.evaluation.recordings import evaluate_recordings, find_recordings, is_recording_path

        if any(is_recording_path(p) for p in paths):
            if not all(is_recording_path(p) for p in paths):
                raise UserError("give either depth recordings (.db3/.bag) or motion CSVs, not both")
            recordings = find_recordings(paths)
            with typer.progressbar(length=len(recordings), label=f"{len(recordings)} recordings x {len(configs)} configs",
                                   file=sys.stderr) as bar:
                result = evaluate_recordings(recordings, configs, on_recording=lambda _: bar.update(1))
        else:
            files = find_motion_files(paths)
            motions = [load_motion(f) for f in files]
            with typer.progressbar(motions, label=f"{len(motions)} motions x {len(configs)} configs", file=sys.stderr) as bar:
                result = evaluate(bar, configs)
        if result.n_motions == 0:
            raise UserError(f"all {result.n_skipped} motions are marked invalid: nothing to score")
        typer.echo(format_table(result))
        if json_out is not None:
            write_text_atomic(json_out, json.dumps(result.to_json(), indent=1) + "\n")
            typer.echo(f"wrote {json_out}", err=True)
        if csv_out is not None:
            write_text_atomic(csv_out, format_csv(result))
            typer.echo(f"wrote {csv_out}", err=True)

    _run(body)


@app.command("synth-motions")
def synth_motions_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the motions into.")],
    count: Annotated[int, typer.Option("--count", "-n", help="Number of motions.")] = 6,
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same motions).")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing motions.")] = False,
) -> None:
    """Write parametric static handovers (the paper's setting) as hand trajectories with ground truth."""

    def body():
        from otpviz.evaluation.datasets import save_motion
        from otpviz.evaluation.synthetic import static_handover_set

        if not 1 <= count <= 10000:
            raise UserError(f"--count must be in 1..10000, got {count}")
        motions = static_handover_set(count, seed=seed)
        existing = [m.name for m in motions if (out / f"{m.name}.csv").exists()]
        if existing and not force:
            raise UserError(f"{out / (existing[0] + '.csv')}: exists; pass --force to overwrite")
        if out.exists() and not out.is_dir():
            raise UserError(f"{out}: is a file, expected a folder")
        for m in motions:
            save_motion(m, out)
        typer.echo(f"wrote {len(motions)} motions to {out}")

    _run(body)


@app.command("bench")
def bench_cmd(
    dataset: Annotated[Path, typer.Option(help="Motions to benchmark on (falls back to synthetic ones).")] = Path(
        "../shared/datasets/dynamic-handover/dev"
    ),
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the figures as JSON here.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --json file.")] = False,
) -> None:
    """Print speed figures (predictor update time, eval throughput)."""

    def body():
        from otpviz import bench

        if json_out is not None:
            check_output(json_out, force)
        figures = bench.run(dataset, echo=typer.echo)
        if json_out is not None:
            write_text_atomic(json_out, json.dumps(figures, indent=1) + "\n")
            typer.echo(f"wrote {json_out}", err=True)

    _run(body)


RESOLUTIONS = {"424x240": (424, 240), "480x270": (480, 270), "640x360": (640, 360), "640x480": (640, 480), "848x480": (848, 480)}


def parse_resolution(text: str) -> tuple[int, int]:
    if text not in RESOLUTIONS:
        raise UserError(f"--resolution {text!r} is not a D435 depth mode ({', '.join(RESOLUTIONS)})")
    return RESOLUTIONS[text]


def parse_vec3(text: str, option: str) -> list[float]:
    try:
        v = [float(c) for c in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or not all(map(math.isfinite, v)):
        raise UserError(f"{option} must be three numbers x,y,z in meters, got {text!r}")
    return v


@app.command("synth")
def synth_cmd(
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output .db3 (or folder, with --suite).")] = None,
    motion: Annotated[Optional[Path], typer.Option(help="A dataset skeleton <name>_skeleton.npz (its .json beside it).")] = None,
    scenario: Annotated[Optional[str], typer.Option(help="A parametric static handover (see --list-scenarios).")] = None,
    suite: Annotated[Optional[str], typer.Option(help="'paper': the paper's 19 recordings, into the folder --out.")] = None,
    resolution: Annotated[str, typer.Option(help="Depth resolution: 424x240 or 640x480 (and other D435 modes).")] = "424x240",
    fps: Annotated[int, typer.Option(help="Frames per second (6..90).")] = 30,
    seed: Annotated[int, typer.Option(help="Random seed: same seed, same recording.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing recordings.")] = False,
    list_scenarios: Annotated[bool, typer.Option("--list-scenarios", help="List the scenarios and exit.")] = False,
) -> None:
    """Render synthetic D435 recordings (.db3 + .json sidecar with ground truth)."""

    def body():
        from otpviz.geometry import Intrinsics
        from otpviz.sources import body as bodies
        from otpviz.sources.synthetic import dataset_motion, scenario_motion, write_recording

        if list_scenarios:
            for name, sc in bodies.SCENARIOS.items():
                typer.echo(f"{name:18s} {describe_scenario(sc)}")
            return
        if sum(x is not None for x in (motion, scenario, suite)) != 1:
            raise UserError("give exactly one of --motion, --scenario or --suite")
        if out is None:
            raise UserError("give the output with --out/-o")
        if not 6 <= fps <= 90:
            raise UserError(f"--fps must be in 6..90, got {fps}")
        intr = Intrinsics.d435_depth(*parse_resolution(resolution))
        jobs = []
        if suite is not None:
            if suite != "paper":
                raise UserError(f"unknown suite {suite!r} (known: paper)")
            if out.exists() and not out.is_dir():
                raise UserError(f"{out}: is a file; --suite writes a folder")
            out.mkdir(parents=True, exist_ok=True)
            for k, name in enumerate(bodies.PAPER_SUITE):
                jobs.append((out / f"paper_{k + 1:02d}_{name}.db3", lambda n=name, k=k: scenario_motion(n, fps, seed * 1000 + k)))
        elif motion is not None:
            jobs.append((out, lambda: dataset_motion(motion, fps)))
        else:
            jobs.append((out, lambda: scenario_motion(scenario, fps, seed)))
        for path, _ in jobs:
            if path.suffix != ".db3":
                raise UserError(f"{path}: recordings are written as .db3")
            for existing in (path, path.with_suffix(".json")):
                if existing.exists() and not force:
                    raise UserError(f"{existing}: exists; pass --force to overwrite it")
            check_output(path, force=True)
        for path, make in jobs:
            m = make()
            tmp = path.with_name(f".{path.stem}.partial.db3")
            tmp.unlink(missing_ok=True)
            try:
                with typer.progressbar(length=len(m.t), label=f"{path.name}", file=sys.stderr) as bar:
                    write_recording(m, tmp, intr, fps, seed=seed, on_frame=lambda k, n: bar.update(1))
            except BaseException:
                tmp.unlink(missing_ok=True)
                tmp.with_suffix(".json").unlink(missing_ok=True)
                raise
            tmp.replace(path)
            tmp.with_suffix(".json").replace(path.with_suffix(".json"))
            size = path.stat().st_size / 1e6
            typer.echo(f"wrote {path} ({len(m.t)} frames, {len(m.t) / fps:.1f} s, {size:.1f} MB) and {path.with_suffix('.json').name}")

    _run(body)


def describe_scenario(sc) -> str:
    parts = [f"{sc.role}", f"{sc.height_m:.2f} m person", f"starts at x={sc.start_m[0]:+.1f} m, y={sc.start_m[1]:.1f} m"]
    if sc.obj:
        parts.append(f"holding a {sc.obj}")
    if sc.pregrasp:
        parts.append({"table": "takes the object from a table", "hand_change": "passes it left to right",
                      "two_hands": "holds it with both hands"}[sc.pregrasp])
    if not sc.approach:
        parts[2] = f"stands at x={sc.start_m[0]:+.1f} m, y={sc.stop_y_m:.1f} m"
    if sc.posture != "normal":
        parts.append("hands close to the body" if sc.posture == "close" else "hands far from the body")
    if sc.wave_s:
        parts.append(f"waves {sc.wave_s:.0f} s first")
    return ", ".join(parts)


@app.command("record")
def record_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", help="Output .db3 (the SDK's own recorder).")],
    seconds: Annotated[float, typer.Option(help="Stop after this long (Ctrl-C stops earlier).")] = 10.0,
    resolution: Annotated[str, typer.Option(help="Depth (and color) resolution.")] = "640x480",
    fps: Annotated[int, typer.Option(help="Frames per second: 6, 15, 30, 60 or 90.")] = 30,
    color: Annotated[bool, typer.Option(help="Record the color stream too.")] = True,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Record a live D435 session to a .db3."""

    def body():
        from otpviz.sources.realsense import LiveConfig, LiveSource

        if out.suffix != ".db3":
            raise UserError(f"{out}: librealsense 2.59 records .db3 files")
        if not 0 < seconds <= 3600:
            raise UserError(f"--seconds must be in (0, 3600], got {seconds}")
        check_output(out, force)
        w, h = parse_resolution(resolution)
        n = 0
        with LiveSource(LiveConfig(width=w, height=h, fps=fps, color=color, align_color=False, record_to=out)) as cam:
            t_end = time.monotonic() + seconds
            try:
                for _ in cam:
                    n += 1
                    if time.monotonic() >= t_end:
                        break
            except KeyboardInterrupt:
                pass
        typer.echo(f"wrote {out} ({n} frames)")

    _run(body)


@app.command("annotate")
def annotate_cmd(
    recording: Annotated[Path, typer.Argument(help="The recording (.db3 or .bag) to annotate.")],
    otp: Annotated[str, typer.Option(help="Reference OTP x,y,z in the robot frame (m).")],
    transfer_time: Annotated[float, typer.Option(help="Transfer time on the recording's clock (s).")],
    human: Annotated[str, typer.Option(help="The human's chest at the start, x,y,z robot frame (m).")],
    camera: Annotated[str, typer.Option(help="Camera position x,y,z in the robot frame (m).")] = "0,0,1.1",
    tilt: Annotated[float, typer.Option(help="Camera tilt down (degrees).")] = 10.0,
    scenario: Annotated[str, typer.Option(help="Free text: what happens in the recording.")] = "",
    hand: Annotated[str, typer.Option(help="The hand that hands over: right, left or any.")] = "right",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing sidecar.")] = False,
) -> None:
    """Write the JSON sidecar (reference OTP, camera pose, human position) for a recording."""

    def body():
        from otpviz.geometry import CameraMount
        from otpviz.sources.annotations import write_annotation

        if not recording.exists():
            raise UserError(f"{recording}: no such file")
        if not math.isfinite(transfer_time) or transfer_time < 0:
            raise UserError(f"--transfer-time must be a time >= 0 s, got {transfer_time}")
        try:
            mount = CameraMount(position_m=tuple(parse_vec3(camera, "--camera")), tilt_deg=tilt)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        path = write_annotation(recording, parse_vec3(otp, "--otp"), transfer_time, parse_vec3(human, "--human"),
                                mount, scenario=scenario, hand=hand, force=force)
        typer.echo(f"wrote {path}")

    _run(body)


BUNDLED = Path(__file__).resolve().parent.parent / "recordings" / "standing_handover.db3"


def _recording_arg(recording: Optional[Path]) -> Path:
    path = recording or BUNDLED
    if not path.exists():
        raise UserError(f"{path}: no such recording")
    return path


@app.command("export")
def export_cmd(
    recording: Annotated[Path, typer.Argument(help="A .db3 or .bag recording (its .json sidecar beside it, if any).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The .rrd file to write.")],
    config: ConfigOpt = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing .rrd.")] = False,
) -> None:
    """Track, predict and write everything to an .rrd (blueprint, versions and configs inside).
    Ctrl-C keeps a valid .rrd of the frames done."""

    def body():
        from otpviz.prediction.configs import resolve_configs
        from otpviz.viz.app import export

        configs = resolve_configs(config)
        if out.suffix != ".rrd":
            raise UserError(f"{out}: the output must be an .rrd file")
        check_output(out, force)
        src = _recording_arg(recording)
        t_start = time.perf_counter()
        with typer.progressbar(length=_frame_estimate(src), label=f"exporting {src.name}", file=sys.stderr) as bar:
            frames, interrupted = export(src, out, configs, on_progress=lambda n: bar.update(1))
        elapsed = time.perf_counter() - t_start
        size = out.stat().st_size / 1e6
        if interrupted:
            typer.echo(f"otpviz: interrupted: {out} holds the first {frames} frames ({size:.1f} MB), valid and readable", err=True)
            raise typer.Exit(130)
        typer.echo(f"wrote {out}: {frames} frames in {elapsed:.1f} s, {size:.1f} MB. View it with: rerun {out}")

    _run(body)


def _frame_estimate(recording: Path) -> int:
    from otpviz.sources.annotations import sidecar_path

    try:
        return int(json.loads(sidecar_path(recording).read_text())["n_frames"])
    except (OSError, KeyError, ValueError, TypeError):
        return 0


def _view(make_source_run, configs, web: bool, save: Optional[Path], force: bool, what: str):
    """Shared by replay and live: into a viewer (native or web on 127.0.0.1) or an .rrd."""
    from otpviz.viz.app import has_display, new_recording, start_viewer, stream_to_viewer
    from otpviz.viz.blueprint import default_blueprint

    if save is not None:
        if save.suffix != ".rrd":
            raise UserError(f"{save}: --save writes an .rrd file")
        check_output(save, force)
    elif not web and not has_display():
        raise UserError("no display for the native viewer: pass --web (viewer in a browser) or --save FILE.rrd")
    rec = new_recording(what)
    proc = None
    if save is not None:
        rec.save(str(save), default_blueprint=default_blueprint([c.name for c in configs]))
    else:
        proc, url, web_url = start_viewer(web)
        stream_to_viewer(rec, url, configs)
        if web_url:
            typer.echo(f"web viewer: {web_url}  (Ctrl-C to stop)")
    try:
        n = make_source_run(rec)
    except KeyboardInterrupt:
        n = None
    rec.flush()
    rec.disconnect()
    if save is not None:
        typer.echo(f"wrote {save}" + ("" if n is None else f" ({n} frames)"))
    elif proc is not None and web:
        typer.echo("done; the web viewer keeps serving until Ctrl-C")
        try:
            proc.wait()
        except KeyboardInterrupt:
            proc.terminate()


@app.command("replay")
def replay_cmd(
    recording: Annotated[Optional[Path], typer.Argument(help="A .db3 or .bag recording. Default: the bundled one.")] = None,
    config: ConfigOpt = None,
    web: Annotated[bool, typer.Option("--web", help="Serve the web viewer on 127.0.0.1 and print its URL.")] = False,
    save: Annotated[Optional[Path], typer.Option("--save", help="Write an .rrd instead of opening a viewer.")] = None,
    realtime: Annotated[bool, typer.Option("--realtime", help="Pace the replay to the recorded timestamps.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite the --save file.")] = False,
) -> None:
    """Replay a recording through tracker and predictors into the Rerun viewer."""

    def body():
        from otpviz.prediction.configs import resolve_configs
        from otpviz.viz.app import process_recording

        configs = resolve_configs(config)
        src = _recording_arg(recording)
        _view(lambda rec: process_recording(src, rec, configs, realtime=realtime), configs, web, save, force, src.stem)

    _run(body)


@app.command("live")
def live_cmd(
    config: ConfigOpt = None,
    web: Annotated[bool, typer.Option("--web", help="Serve the web viewer on 127.0.0.1 and print its URL.")] = False,
    save: Annotated[Optional[Path], typer.Option("--save", help="Write an .rrd instead of opening a viewer.")] = None,
    record: Annotated[Optional[Path], typer.Option("--record", help="Also record the camera to this .db3.")] = None,
    resolution: Annotated[str, typer.Option(help="Depth resolution.")] = "640x480",
    fps: Annotated[int, typer.Option(help="Frames per second.")] = 30,
    camera: Annotated[str, typer.Option(help="Camera position x,y,z in the robot frame (m).")] = "0,0,1.1",
    tilt: Annotated[float, typer.Option(help="Camera tilt down (degrees).")] = 10.0,
    init_pixel: Annotated[Optional[str], typer.Option("--init-pixel", help="Start tracking at depth pixel U,V.")] = None,
    hand: Annotated[str, typer.Option(help="The hand that hands over: right, left or any.")] = "right",
    force: Annotated[bool, typer.Option("--force", help="Overwrite --save / --record files.")] = False,
) -> None:
    """View a live D435: tracker and predictors, in the Rerun viewer."""

    def body():
        from otpviz.geometry import CameraMount
        from otpviz.prediction.configs import resolve_configs
        from otpviz.session import Session, run
        from otpviz.sources.realsense import LiveConfig, LiveSource
        from otpviz.tracking.init import DepthInitializer, PixelInitializer
        from otpviz.tracking.tracker import HandTracker
        from otpviz.types import HANDS
        from otpviz.viz.app import session_info
        from otpviz.viz.rerun_sink import RerunSink

        configs = resolve_configs(config)
        if record is not None:
            if record.suffix != ".db3":
                raise UserError(f"{record}: --record writes a .db3 file")
            check_output(record, force)
        w, h = parse_resolution(resolution)
        mount = CameraMount(position_m=tuple(parse_vec3(camera, "--camera")), tilt_deg=tilt)
        if hand not in HANDS:
            raise UserError(f"--hand must be right, left or any, got {hand!r}")
        initializer = DepthInitializer(mount, hand=hand)
        if init_pixel is not None:
            try:
                u, v = (int(c) for c in init_pixel.split(","))
            except ValueError:
                raise UserError(f"--init-pixel must be U,V (two integers), got {init_pixel!r}") from None
            initializer = PixelInitializer(u, v)
        live = LiveConfig(width=w, height=h, fps=fps, record_to=record)

        def go(rec):
            session = Session(HandTracker(initializer=initializer, mount=mount), configs, None)
            sink = RerunSink(rec, [c.name for c in configs], mount, session_info(cam.device_name, configs, None))
            return run(cam, session, [sink])

        # the camera opens first, so "no camera" is said before any viewer starts
        with LiveSource(live) as cam:
            _view(go, configs, web, save, force, "live")

    _run(body)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"otpviz {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """otpviz: visual debugging of object-transfer-point (OTP) prediction."""


if __name__ == "__main__":
    app()
