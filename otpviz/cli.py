"""The ``otpviz`` command line: parse, validate, dispatch. Errors are one line on stderr and exit
code 2; the work lives in the modules each command names."""

from __future__ import annotations

import json
import math
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Annotated, Optional

import typer

from otpviz import DEV_SET, __version__
from otpviz.cliapp import app, command, report_failures, write_output
from otpviz.outputs import check_output_folder, check_outputs, is_stdout
from otpviz.validate import (
    UserError, check_fps, check_hand, check_memory_limit, check_suffix, check_window, check_window_within, check_workers,
    check_rrd, check_seed, check_viewer, parse_mount, parse_pixel, parse_resolution,
    parse_vec3, plural, recording_arg,
)


ConfigOpt = Annotated[
    Optional[list[str]],
    typer.Option("--config", "-c", metavar="NAME", help="Predictor configuration (repeatable), or 'all'. Default: paper."),
]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output files.")]
WebOpt = Annotated[bool, typer.Option("--web", help="Serve the web viewer on 127.0.0.1 and print its URL.")]
SaveOpt = Annotated[Optional[Path], typer.Option("--save", metavar="F.rrd", help="Write an .rrd instead of opening a viewer.")]
CameraOpt = Annotated[str, typer.Option(metavar="X,Y,Z", help="Camera position in the robot frame (m).")]
TiltOpt = Annotated[float, typer.Option(metavar="DEG", help="Camera tilt down, degrees in (-90, 90).")]
HandOpt = Annotated[str, typer.Option(metavar="SIDE", help="The hand that hands over: right, left or any.")]
ResolutionOpt = Annotated[str, typer.Option(metavar="WxH", help="Depth resolution (a D435 mode: 424x240, 640x480, ...).")]
RateOpt = Annotated[int, typer.Option(metavar="N", help="Frames per second: 6, 15, 30, 60 or 90.")]
WorkersOpt = Annotated[Optional[int], typer.Option(
    metavar="N", help="Local worker processes on 127.0.0.1 (Dask). Default: every core for batches worth it "
    "(2+ recordings, 100+ motions or renders), else 1: no cluster.")]
SchedulerOpt = Annotated[Optional[str], typer.Option(
    metavar="ADDRESS", help="Run on this Dask scheduler (tcp://host:8786) instead of local workers.")]
RecordingArg = Annotated[
    Optional[Path], typer.Argument(metavar="RECORDING", help="A .db3 or .bag recording, or an .rrd otpviz wrote (a report "
                                   "re-runs from the file alone). Default: the bundled one.")
]


def recorded_arg(recording: Path | None):
    """What a recording or a report to read says of itself (default: the bundled recording;
    :func:`otpviz.sources.recorded.look_at`); says when a report lacks frames a re-run would track."""
    from otpviz.sources.recorded import check_recorded_file, look_at

    src = recording_arg(recording)
    check_recorded_file(src)
    recorded = look_at(src)
    if recorded.gaps:
        typer.echo(f"otpviz: warning: {recorded.gaps}", err=True)
    return recorded


# -- the commands, in the README's order ---------------------------------------------------------


@command("replay")
def replay_cmd(
    recording: RecordingArg = None,
    config: ConfigOpt = None,
    web: WebOpt = False,
    save: SaveOpt = None,
    realtime: Annotated[bool, typer.Option("--realtime", help="Pace the replay to the recorded timestamps and log as live does "
                                          "(depth, color and clouds at up to 30 a second, thinned when the viewer falls behind).")] = False,
    force: ForceOpt = False,
) -> None:
    """Replay a recording through tracker and predictors into the Rerun viewer."""
    from otpviz.prediction.configs import resolve_configs
    from otpviz.viz.app import process_recording, view
    from otpviz.viz.beside import beside_names

    from otpviz.sources.annotations import sidecar_path

    configs = resolve_configs(config)
    recorded = recorded_arg(recording)
    src = recorded.path
    check_rrd(save, "--save", [src, sidecar_path(src)], force)
    check_viewer(web, save)
    view(lambda rec: process_recording(recorded, rec, configs, realtime=realtime), configs, web, save, src.stem,
         typer.echo, live=realtime, beside=beside_names(recorded))


@command("live")
def live_cmd(
    config: ConfigOpt = None,
    playback: Annotated[Optional[Path], typer.Option(
        "--playback", metavar="REC", help="Play this recording (.db3 or .bag) as a camera, on its own clock: frames the "
        "session cannot take in time are lost, as on a D435. Checks that this machine keeps up, without a camera.")] = None,
    loop: Annotated[bool, typer.Option("--loop", help="With --playback: start again at the end, the frames numbered "
                                       "and timed on (a long session from a short recording; Ctrl-C stops).")] = False,
    record: Annotated[Optional[Path], typer.Option("--record", metavar="F.db3", help="Also record the camera to this .db3.")] = None,
    web: WebOpt = False,
    save: SaveOpt = None,
    camera: Annotated[Optional[str], typer.Option(
        metavar="X,Y,Z", help="Camera position in the robot frame (m). Default: a --playback recording's sidecar, "
        "else 0,0,1.1.")] = None,
    tilt: Annotated[Optional[float], typer.Option(
        metavar="DEG", help="Camera tilt down, degrees in (-90, 90). Default: the sidecar's, else 10.")] = None,
    init_pixel: Annotated[Optional[str], typer.Option("--init-pixel", metavar="U,V", help="Start tracking at this depth pixel.")] = None,
    hand: HandOpt = "right",
    resolution: Annotated[Optional[str], typer.Option(
        metavar="WxH", help="Depth resolution (a D435 mode). Default: 848x480 where the camera offers it, else 640x480.")] = None,
    fps: RateOpt = 30,
    memory_limit: Annotated[str, typer.Option(
        "--memory-limit", metavar="SIZE", help="The viewer's memory limit (rerun's --memory-limit; with --web also its "
        "server's): past it the viewer drops the oldest data, so an hour of live stays bounded. The limit "
        "bounds rerun's store: the viewer process held 1.5-1.8 GB above it at 848x480 (3.5-3.9 GB with 2GB).")] = "2GB",
    force: ForceOpt = False,
) -> None:
    """View a live D435 (or a recording played as one): tracker and predictors, in the Rerun viewer.
    Every frame the camera delivers is tracked and logged; depth, color and point clouds are shown
    at up to 30 a second (--record keeps every frame), and thinned further when the viewer falls
    behind, never the hand, the OTPs or the states."""
    from otpviz.prediction.configs import resolve_configs
    from otpviz.sources.annotations import sidecar_path
    from otpviz.sources.realsense import LiveConfig, LiveSource
    from otpviz.tracking.init import PixelInitializer
    from otpviz.sources.recorded import look_at
    from otpviz.viz.app import process_camera, view

    configs = resolve_configs(config)
    if record is not None and record.suffix != ".db3":
        raise UserError(f"{record}: --record writes a .db3 file")
    inputs = [] if playback is None else [playback, sidecar_path(playback)]
    check_outputs([record], inputs, force)
    check_rrd(save, "--save", [record, *inputs], force)
    modes = [parse_resolution(resolution)] if resolution is not None else [(848, 480), (640, 480)]
    check_fps(fps)
    check_memory_limit(memory_limit)
    annotation = None if playback is None else look_at(recording_arg(playback)).annotation
    mount = None
    if camera is not None or tilt is not None or annotation is None:
        mount = parse_mount(camera or "0,0,1.1", 10.0 if tilt is None else tilt)
    check_hand(hand)
    initializer = None if init_pixel is None else PixelInitializer(*parse_pixel(init_pixel))
    check_viewer(web, save)

    # the camera opens first, so "no camera" is said before any viewer starts
    if loop and playback is None:
        raise UserError("--loop plays a recording again and again: it needs --playback REC")
    with LiveSource(LiveConfig(modes=tuple(modes), fps=fps, record_to=record, playback=playback, loop=loop)) as cam:
        view(lambda rec: process_camera(cam, rec, configs, mount, initializer, hand, annotation), configs, web, save,
             "live", typer.echo, memory_limit=memory_limit, live=True)
    if cam.lost:
        typer.echo(f"otpviz: warning: {cam.lost} of {cam.lost + cam.tracked} camera frames were lost before tracking "
                   "(this machine did not keep up)", err=True)


@command("export")
def export_cmd(
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="A .db3 or .bag recording (its .json sidecar beside it, "
                                              "if any), or an .rrd otpviz wrote.")],
    out: Annotated[Path, typer.Option("--out", "-o", metavar="F.rrd", help="The .rrd file to write.")],
    config: ConfigOpt = None,
    start: Annotated[Optional[float], typer.Option("--from", metavar="S", help="Log from this time on the recording's clock (s).")] = None,
    stop: Annotated[Optional[float], typer.Option("--to", metavar="S", help="Log up to this time (s).")] = None,
    every: Annotated[int, typer.Option(metavar="N", help="Depth, color and point clouds on every N-th frame only (never the predictions).")] = 1,
    force: ForceOpt = False,
) -> None:
    """Track, predict and write everything to an .rrd (blueprint, versions and configs inside).
    Ctrl-C keeps a valid .rrd of the frames done. --from/--to cut a time window (tracking still
    runs from the start) and --every thins the heavy streams, for small bug reports.

    The .rrd is itself a source (a report that replays: export, replay and eval take it). Its size
    with one configuration (every one): 2.8 (3.3) MB a second at 424x240, 6.6 (7.1) at 640x480,
    8.3 (8.7) at 848x480. The smallest report that re-runs exactly keeps the start: 424x240 and
    --to a second after the transfer; --from and --every leave out frames a re-run would track."""
    from otpviz.prediction.configs import resolve_configs
    from otpviz.sources.annotations import sidecar_path
    from otpviz.sources.report import is_report_path
    from otpviz.viz.app import export, rerun_executable

    configs = resolve_configs(config)
    if out.suffix != ".rrd":
        raise UserError(f"{out}: the output must be an .rrd file")
    recorded = recorded_arg(recording)
    src = recorded.path
    check_window(start, stop, every)
    check_outputs([out], [src, sidecar_path(src)], force)
    if start is not None or stop is not None:
        check_window_within(start, stop, recorded.span(), src)
    t_start = time.perf_counter()
    with ExitStack() as stack:
        def progress():  # once the source is open
            if recorded.annotation is None:
                where = "the run it reports had no sidecar" if is_report_path(src) else f"no sidecar {sidecar_path(src).name}"
                typer.echo(f"otpviz: warning: {src}: {where}: no reference OTP"
                           + ("" if is_report_path(src) else ", and the default camera mount (1.1 m up, tilted 10 degrees)"),
                           err=True)
            bar = stack.enter_context(typer.progressbar(length=recorded.frames, label=f"exporting {src.name}", file=sys.stderr))
            return lambda n: bar.update(1)

        done = export(recorded, out, configs, progress=progress, window_s=(start, stop), every=every)
    elapsed = time.perf_counter() - t_start
    where = done.saved.path
    size = where.stat().st_size / 1e6
    logged = done.logged.describe() if done.logged is not None else "no frames"
    if done.saved.interrupted:
        kept = f"; {out} is left as it was" if where != out else ""
        typer.echo(f"otpviz: interrupted: {where} holds {logged} ({size:.1f} MB), valid and readable{kept}", err=True)
        raise typer.Exit(130)
    typer.echo(f"wrote {out}: {logged} ({size:.1f} MB; took {elapsed:.1f} s). View it with: {rerun_executable()} {out}")


@command("eval")
def eval_cmd(
    paths: Annotated[Optional[list[Path]], typer.Argument(
        metavar="PATH", help="Motion CSVs (dataset format), depth recordings (.db3/.bag with sidecars, or .rrd reports otpviz wrote), or folders of either.")] = None,
    config: ConfigOpt = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", metavar="F", help="Write the figures as JSON here (- : to the standard output).")] = None,
    csv_out: Annotated[Optional[Path], typer.Option("--csv", metavar="F", help="Write one row per motion and config here (- : to the standard output).")] = None,
    rrd_out: Annotated[Optional[Path], typer.Option("--rrd", metavar="F.rrd", help="Write the run as a Rerun dashboard here.")] = None,
    markdown_out: Annotated[Optional[Path], typer.Option(
        "--markdown", metavar="F.md", help="Write the figures as Markdown tables here, headed by this command (- : to the standard output).")] = None,
    list_configs: Annotated[bool, typer.Option("--list-configs", help="List the configurations and exit.")] = False,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    force: ForceOpt = False,
) -> None:
    """Score predictor configurations with the paper's protocol: on motion files, or end to end
    (depth -> tracker -> predictors) on recordings. A motion or recording that cannot be read is
    named, the others are scored, and the exit code is 1."""
    from otpviz.evaluation.report import format_csv, format_markdown, format_table
    from otpviz.prediction.configs import describe_configs, resolve_configs
    from otpviz.viz.dashboard import write_dashboard

    if list_configs:
        typer.echo("\n".join(describe_configs()))
        return
    if not paths:
        raise UserError("nothing to score: pass motion CSVs, recordings or folders of them (see otpviz eval --help)")
    configs = resolve_configs(config)
    outs = [json_out, csv_out, check_suffix(rrd_out, ".rrd", "--rrd"), markdown_out]
    kind, result = _score(paths, configs, outs, force, workers, scheduler,
                          lambda n, kind: f"{plural(n, kind)} x {plural(len(configs), 'config')}")
    if result.skipped:
        typer.echo(f"skipped as invalid: {', '.join(f'{n} ({why})' for n, why in result.skipped.items())}", err=True)
    if result.n_motions == 0:
        raise UserError(f"no {kind} could be scored ({result.n_skipped} marked invalid, {len(result.failures)} unreadable)")
    if not any(map(is_stdout, outs)):  # the table would mix with what goes to stdout
        typer.echo(format_table(result))
    write_output(json_out, lambda: json.dumps(result.to_json(), indent=1) + "\n")
    write_output(csv_out, lambda: format_csv(result))
    write_output(rrd_out, write=lambda p: write_dashboard(result, p, p.stem))
    write_output(markdown_out, lambda: format_markdown(result, _command_line()))
    if result.failures:
        raise typer.Exit(1)


@command("sweep")
def sweep_cmd(
    paths: Annotated[list[Path], typer.Argument(metavar="DATA", help="Motion CSVs, recordings (.db3/.bag with sidecars, or .rrd reports), or folders of either.")],
    config: Annotated[str, typer.Option("--config", "-c", metavar="NAME", help="The configuration to vary.")] = "paper",
    settings: Annotated[list[str], typer.Option("--set", metavar="FIELD=V1,V2,...", help="A field's values (repeatable: a grid).")] = [],
    metric: Annotated[str, typer.Option(metavar="NAME", help="Sort by this figure (lead_0.2_in_15cm, end_10cm, coarse_all, ...).")] = "lead_0.2_in_15cm",
    json_out: Annotated[Optional[Path], typer.Option("--json", metavar="F", help="Write every point's figures as JSON here (- : to the standard output).")] = None,
    csv_out: Annotated[Optional[Path], typer.Option("--csv", metavar="F", help="Write one row per point here (- : to the standard output).")] = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    force: ForceOpt = False,
) -> None:
    """Score a grid of a configuration's parameter values with the eval protocol, best first."""
    from otpviz.evaluation.sweep import check_metric, format_sweep, grid, ranked, sweep_csv, sweep_json
    from otpviz.prediction.configs import resolve_configs

    configs = resolve_configs(grid(config, settings))
    check_metric(metric)
    _, result = _score(paths, configs, [json_out, csv_out], force, workers, scheduler,
                       lambda n, kind: f"{plural(len(configs), 'point')} x {plural(n, kind)}")
    rows = ranked(result, metric)
    if not any(map(is_stdout, (json_out, csv_out))):
        typer.echo(format_sweep(rows, metric))
    write_output(json_out, lambda: json.dumps(sweep_json(rows, metric, result), indent=1) + "\n")
    write_output(csv_out, lambda: sweep_csv(rows))
    if result.failures:
        raise typer.Exit(1)


def _score(paths, configs, outs, force: bool, workers, scheduler, label):
    """(kind, EvalResult) of eval and sweep: the outputs checked before anything is read and then
    against every input found, the inputs scored under a progress bar labelled
    ``label(count, kind)``, the unreadable ones reported."""
    from otpviz.evaluation.batch import collect_inputs, evaluate_inputs

    check_outputs(outs, paths, force)
    inputs = collect_inputs(paths)
    check_outputs(outs, inputs.reads, force)
    check_workers(workers, scheduler)
    _tell_about(inputs)
    kind, n = inputs.kind, len(inputs.items)
    with ExitStack() as stack:  # one item: no bar, so that its error stays one line
        bar = stack.enter_context(typer.progressbar(length=n, label=label(n, kind), file=sys.stderr)) if n > 1 else None
        result = evaluate_inputs(inputs, configs, on_item=lambda _: bar and bar.update(1), workers=workers,
                                 scheduler=scheduler)
    if result.n_motions == 0 and len(result.failures) == 1 and not result.skipped:
        raise UserError(result.failures[0].message)  # one bad file: the one line
    report_failures(result.failures)
    return kind, result


@command("synth")
def synth_cmd(
    out: Annotated[Optional[Path], typer.Option("--out", "-o", metavar="OUT", help="Output .db3 (or folder, with --suite).")] = None,
    motion: Annotated[Optional[Path], typer.Option(metavar="X_skeleton.npz", help="A dataset skeleton (its .json beside it).")] = None,
    scenario: Annotated[Optional[str], typer.Option(metavar="NAME", help="A parametric static handover (see --list-scenarios).")] = None,
    suite: Annotated[Optional[str], typer.Option(metavar="NAME", help="Into the folder --out: 'paper' (the paper's 19 recordings) or 'dynamic' (the skeletons of --dataset).")] = None,
    dataset: Annotated[Optional[Path], typer.Option(metavar="DIR", help="With --suite dynamic: a folder of motions with _skeleton.npz files.")] = None,
    count: Annotated[Optional[int], typer.Option(metavar="N", help="With --suite: only the first N recordings.")] = None,
    resolution: Annotated[str, typer.Option(metavar="WxH", help="Depth resolution: 424x240 or 640x480 (and other D435 modes).")] = "424x240",
    fps: RateOpt = 30,
    seed: Annotated[int, typer.Option(metavar="S", help="Random seed, 0..2^32-1: same seed, same recording.")] = 0,
    workers: Annotated[Optional[int], typer.Option(
        metavar="N", help="Local worker processes for a suite. Default: every core from 4 recordings on, else this process alone.")] = None,
    scheduler: SchedulerOpt = None,
    force: ForceOpt = False,
    list_scenarios: Annotated[bool, typer.Option("--list-scenarios", help="List the scenarios and exit.")] = False,
) -> None:
    """Render synthetic D435 recordings (.db3 + .json sidecar with ground truth)."""
    from otpviz.geometry import Intrinsics
    from otpviz.sources import body as bodies
    from otpviz.evaluation.parallel import render_all
    from otpviz.sources.synthetic import plan_renders, render_recording

    if list_scenarios:
        for name, sc in bodies.SCENARIOS.items():
            typer.echo(f"{name:18s} {bodies.describe(sc)}")
        return
    if sum(x is not None for x in (motion, scenario, suite)) != 1:
        raise UserError("give exactly one of --motion, --scenario or --suite")
    if out is None:
        raise UserError("give the output with --out/-o")
    if motion is not None and not motion.name.endswith("_skeleton.npz"):
        raise UserError(f"{motion}: --motion takes a dataset skeleton, <name>_skeleton.npz (its <name>.json beside it)")
    check_fps(fps)
    check_seed(seed)
    intr = Intrinsics.d435_depth(*parse_resolution(resolution))
    if count is not None and count < 1:
        raise UserError(f"--count must be at least 1, got {count}")
    jobs = plan_renders(out, fps, seed, motion=motion, scenario=scenario, suite=suite, dataset=dataset, count=count)
    for path, _ in jobs:
        if path.suffix != ".db3":
            raise UserError(f"{path}: recordings are written as .db3")
    if suite is not None:
        check_output_folder(out).mkdir(parents=True, exist_ok=True)
    inputs = [] if motion is None else [motion, motion.with_name(motion.name.removesuffix("_skeleton.npz") + ".json")]
    if dataset is not None and Path(dataset).is_dir():
        inputs += list(Path(dataset).iterdir())
    check_outputs([p for path, _ in jobs for p in (path, path.with_suffix(".json"))], inputs, force)
    check_workers(workers, scheduler)
    if len(jobs) == 1 and scheduler is None:  # one recording: a progress bar of its frames
        path, make = jobs[0]
        m = make()
        with typer.progressbar(length=len(m.t), label=f"{path.name}", file=sys.stderr) as bar:
            render_recording(m, path, intr, fps, seed=seed, on_frame=lambda k, n: bar.update(1))
        typer.echo(f"wrote {path} ({len(m.t)} frames, {path.stat().st_size / 1e6:.1f} MB) and {path.with_suffix('.json').name}")
        return
    with typer.progressbar(length=len(jobs), label=f"{plural(len(jobs), 'recording')}", file=sys.stderr) as bar:
        frames, failures = render_all(jobs, intr, fps, seed, workers, scheduler, on_done=lambda _: bar.update(1))
    typer.echo(f"wrote {plural(len(jobs) - len(failures), 'recording')} ({frames} frames) to {out}")
    report_failures(failures)
    if failures:
        raise typer.Exit(1)


@command("record")
def record_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", metavar="F.db3", help="Output .db3 (the SDK's own recorder).")],
    seconds: Annotated[float, typer.Option(metavar="S", help="Stop after this long (Ctrl-C stops earlier).")] = 10.0,
    resolution: ResolutionOpt = "640x480",
    fps: RateOpt = 30,
    color: Annotated[bool, typer.Option(help="Record the color stream too.")] = True,
    force: ForceOpt = False,
) -> None:
    """Record a live D435 session to a .db3."""
    from otpviz.sources.realsense import LiveConfig, record_camera

    if out.suffix != ".db3":
        raise UserError(f"{out}: librealsense 2.59 records .db3 files")
    if not 0 < seconds <= 3600:
        raise UserError(f"--seconds must be in (0, 3600], got {seconds}")
    check_fps(fps)
    check_outputs([out], (), force)
    n = record_camera(LiveConfig(modes=(parse_resolution(resolution),), fps=fps, color=color, record_to=out),
                      seconds)
    typer.echo(f"wrote {out} ({n} frames)")


@command("annotate")
def annotate_cmd(
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="The recording (.db3 or .bag) to annotate.")],
    otp: Annotated[str, typer.Option(metavar="X,Y,Z", help="Reference OTP in the robot frame (m).")],
    transfer_time: Annotated[float, typer.Option(metavar="T", help="Transfer time on the recording's clock (s).")],
    human: Annotated[str, typer.Option(metavar="X,Y,Z", help="The human's chest at the start, robot frame (m).")],
    camera: CameraOpt = "0,0,1.1",
    tilt: TiltOpt = 10.0,
    scenario: Annotated[str, typer.Option(metavar="TEXT", help="Free text: what happens in the recording.")] = "",
    hand: HandOpt = "right",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing sidecar.")] = False,
) -> None:
    """Write the JSON sidecar (reference OTP, camera pose, human position) for a recording."""
    from otpviz.sources.annotations import sidecar_path, write_annotation
    from otpviz.sources.realsense import time_span

    recording = recording_arg(recording)
    check_outputs([sidecar_path(recording)], [recording], force)
    mount = parse_mount(camera, tilt)
    otp_m, human_m = parse_vec3(otp, "--otp"), parse_vec3(human, "--human")
    t_first, t_last = time_span(recording, exact=True)  # also: it is a recording
    if not (math.isfinite(transfer_time) and t_first <= transfer_time <= t_last):
        raise UserError(f"--transfer-time {transfer_time} s is outside {recording.name}'s frames ({t_first:.3f}..{t_last:.3f} s)")
    path = write_annotation(recording, otp_m, transfer_time, human_m, mount, scenario=scenario, hand=hand, force=force)
    typer.echo(f"wrote {path}")


@command("synth-motions")
def synth_motions_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR", help="Folder to write the motions into.")],
    count: Annotated[int, typer.Option("--count", "-n", metavar="N", help="Number of motions (1..10000).")] = 6,
    seed: Annotated[int, typer.Option(metavar="S", help="Random seed, 0..2^32-1 (same seed, same motions).")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing motions.")] = False,
) -> None:
    """Write parametric static handovers (the paper's setting) as hand trajectories with ground truth."""
    from otpviz.evaluation.datasets import save_motion
    from otpviz.evaluation.synthetic import static_handover_set

    if not 1 <= count <= 10000:
        raise UserError(f"--count must be in 1..10000, got {count}")
    check_seed(seed)
    check_output_folder(out)
    motions = static_handover_set(count, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    check_outputs([out / f"{m.name}{s}" for m in motions for s in (".csv", "_chest.csv", ".json")], (), force)
    for m in motions:
        save_motion(m, out)
    typer.echo(f"wrote {plural(len(motions), 'motion')} to {out}")


@command("fit")
def fit_cmd(
    data: Annotated[list[Path], typer.Argument(
        metavar="DATA", help="Motion folders or CSVs in the dataset format (each with its _chest.csv; "
        "its _skeleton.npz too, for --renders).")],
    out: Annotated[Path, typer.Option("--out", "-o", metavar="W.npz", help="The weights file to write.")],
    renders: Annotated[bool, typer.Option(
        "--renders/--no-renders", help="Also train on each motion rendered from its skeleton and tracked, as the depth "
        "pipeline sees it (minutes per hundred motions); --no-renders trains on the files alone.")] = True,
    epochs: Annotated[int, typer.Option(
        metavar="N", help="Training epochs of the OTP networks, 1..10000 (the time-to-transfer networks get 60/150 as "
        "many); fewer for a quick run.")] = 150,
    seed: Annotated[int, typer.Option(metavar="S", help="Random seed, 0..2^32-1: networks, noisy copies and folds.")] = 0,
    hold_out: Annotated[int, typer.Option(
        "--hold-out", metavar="N", help="Never train on the last N motions of DATA; score the final models on them.")] = 0,
    hesitant: Annotated[Optional[list[Path]], typer.Option(
        "--hesitant", metavar="PATH", help="Motions (a folder or CSVs, repeatable) of people who hesitate: pause, step "
        "back, come again. A second set of OTP models is trained on them and DATA together and used once an approach "
        "has hesitated; they are cross-validated with DATA and reported apart.")] = None,
    workers: WorkersOpt = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing weights file.")] = False,
) -> None:
    """Train learned's models on your motions and write them, with their provenance and
    cross-validated figures, to a weights file; run them with -c learned:weights_file=W.npz."""
    from otpviz.training.fit import FitSettings, check_renderable, fit, save_weights, split

    if out.suffix != ".npz":
        raise UserError(f"{out}: the weights file must be an .npz file")
    if not 1 <= epochs <= 10000:
        raise UserError(f"--epochs must be in 1..10000, got {epochs}")
    check_seed(seed)
    check_workers(workers)
    hesitant = hesitant or []
    check_outputs([out], [*data, *hesitant], force)
    settings = FitSettings(epochs=epochs, seed=seed, renders=renders, hold_out=hold_out)
    found = split(data, hold_out, settings.folds, hesitant)
    check_outputs([out], found.inputs(), force)
    if renders:
        check_renderable(found)
    left = f", {len(found.left_out)} left out ({_reasons(found.left_out)})" if found.left_out else ""
    of_which = f" ({len(found.hesitant)} hesitant)" if found.hesitant else ""
    typer.echo(f"training on {plural(len(found.train), 'motion')}{of_which}, {len(found.held_out)} held out{left}", err=True)
    progress = lambda label, total: typer.progressbar(length=total, label=label, file=sys.stderr)  # noqa: E731
    nets, spread, prov = fit(found, settings, workers, progress)
    partial = out.with_name(f".{out.stem}.partial.npz")  # written whole, then renamed: no half file on a failure
    try:
        save_weights(nets, partial, spread, prov)
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
    typer.echo(f"{settings.folds}-fold cross-validation: {_figures(prov['cv'])}")
    for folder, figures in (prov["cv_by_folder"] or {}).items():
        typer.echo(f"  of which {folder}: {_figures(figures)}")
    if prov["held_out"] is not None:
        typer.echo(f"held out ({len(found.held_out)}): {_figures(prov['held_out'])}")
    typer.echo(f"wrote {out}. Run it with: otpviz eval DATA -c learned:weights_file={out}")


def _tell_about(inputs) -> None:
    """What a batch does with inputs named twice and motions without a chest track."""
    if inputs.repeated:
        again = {p.resolve() for p in inputs.repeated}
        typer.echo(f"otpviz: note: {plural(len(again), inputs.kind)} named more than once "
                   f"({_some(p.stem for p in inputs.repeated)}): each is scored once", err=True)
    if inputs.no_chest:
        typer.echo(f"otpviz: warning: {plural(len(inputs.no_chest), inputs.kind)} without a <name>_chest.csv "
                   f"({_some(inputs.no_chest)}): the predictors take the sidecar's human_initial_position for the chest "
                   "throughout, which is far off for a walking person", err=True)


def _some(names, n: int = 5) -> str:
    """The first ``n`` distinct names, and ``...`` if there are more."""
    distinct = list(dict.fromkeys(names))
    return ", ".join(distinct[:n]) + (", ..." if len(distinct) > n else "")


def _command_line() -> str:
    """This run's command as typed (program name ``otpviz``), for outputs that name their source."""
    import shlex

    return shlex.join(["otpviz", *sys.argv[1:]])


def _reasons(left_out: dict[str, str]) -> str:
    from collections import Counter

    return ", ".join(f"{n} {why}" for why, n in Counter(left_out.values()).items())


def _figures(h: dict) -> str:
    return (f"0.5 s before {h['lead_0.5s_10/15cm'][0]} / {h['lead_0.5s_10/15cm'][1]} %, 0.2 s before "
            f"{h['lead_0.2s_10/15cm'][0]} / {h['lead_0.2s_10/15cm'][1]} %, the end {h['end_10/15cm'][0]} / "
            f"{h['end_10/15cm'][1]} % inside 10 / 15 cm; coarse box {h['coarse_box_all']} %")


@command("bench")
def bench_cmd(
    dataset: Annotated[Path, typer.Option(metavar="DIR", help="Motions to benchmark on. Default: the dev set beside the project.")] = DEV_SET,
    json_out: Annotated[Optional[Path], typer.Option("--json", metavar="F", help="Write the figures as JSON here (- : to the standard output).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --json file.")] = False,
) -> None:
    """Print speed figures (predictor, tracker, sources, export)."""
    from otpviz import bench

    check_outputs([json_out], (), force)
    echo = (lambda m: typer.echo(m, err=True)) if is_stdout(json_out) else typer.echo  # stdout: the JSON alone
    figures = bench.run(dataset, echo=echo, warn=lambda m: typer.echo(m, err=True))
    write_output(json_out, lambda: json.dumps(figures, indent=1) + "\n")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"otpviz {__version__}")
        raise typer.Exit()


@app.callback()
def main(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")] = False) -> None:
    """otpviz: visual debugging of object-transfer-point (OTP) prediction."""
