"""Benchmarks: printed figures, never assertions. ``otpviz bench`` or ``python -m otpviz.bench``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from otpviz.evaluation.datasets import Motion, find_motion_files, load_motion
from otpviz.evaluation.runner import evaluate
from otpviz.evaluation.synthetic import static_handover_set
from otpviz.prediction.configs import CONFIGS, make_predictor, resolve_configs
from otpviz.types import Phase

from otpviz import BUNDLED_RECORDING, DEV_SET


def bench_motions(dataset: Path | None) -> tuple[list[Motion], str]:
    """The dev motions if the dataset is there, else 300 synthetic static handovers."""
    if dataset is not None and dataset.is_dir():
        return [load_motion(f) for f in find_motion_files([dataset])], str(dataset)
    return static_handover_set(300, seed=0), "300 synthetic static handovers"


def predictor_update_ms(motions: list[Motion], config_name: str = "paper") -> dict[str, float]:
    """Median and p95 wall time of one ``update`` call, ms; and of the calls that predict (a
    step in fixation or blending): the median over all calls counts the cheap ones before a
    reach starts and after it ends."""
    cfg = resolve_configs([config_name])[0]
    times, predicting = [], []
    clock = time.perf_counter_ns
    for m in motions:
        pred = make_predictor(cfg, m.robot_position, m.human_position)
        chest = m.chest if m.chest is not None else [None] * len(m.t)
        for t, x, c in zip(m.t.tolist(), m.hand, chest):
            t_start = clock()
            step = pred.update(t, x, c)
            times.append(clock() - t_start)
            predicting.append(step.phase in (Phase.FIXATION, Phase.BLENDING))
    arr = np.array(times) / 1e6
    busy = arr[np.array(predicting)] if any(predicting) else arr
    key = "predictor_update_ms" if config_name == "paper" else f"predictor_{config_name}_ms"
    return {f"{key}_median": float(np.median(arr)), f"{key}_p95": float(np.percentile(arr, 95)),
            f"{key}_predicting_median": float(np.median(busy)), f"{key}_predicting_p95": float(np.percentile(busy, 95))}


def eval_throughput(motions: list[Motion]) -> dict[str, float]:
    """Motions per second through ``evaluate`` with every configuration."""
    configs = list(CONFIGS.values())
    t_start = time.perf_counter()
    evaluate(motions, configs)
    elapsed = time.perf_counter() - t_start
    return {"eval_motions_per_s": len(motions) / elapsed, "eval_configs": len(configs), "eval_seconds": elapsed}


def _reach_frames(intr, n: int = 45):
    """Pre-rendered analytic frames of a hand reaching at about 1.5 m/s (camera frame)."""
    from otpviz.sources.analytic import depth_frame, person_scene

    start, end = np.array([0.35, 0.05, 1.3]), np.array([-0.1, 0.12, 0.7])
    frames = []
    for k in range(n):
        hand = start + (end - start) * min(1.0, k / (n / 2))  # reach, then hold
        frames.append(depth_frame(person_scene(hand, hand_radius_m=0.04).render(intr), intr, k / 30, k))
    return frames


def tracker_figures(repeats: int = 5) -> dict[str, float]:
    """Tracker ms/frame (fast path at 640x480 and 424x240, reference path at 640x480) and the
    steady-state delay from frame arrival to observation."""
    from otpviz.geometry import CameraMount, Intrinsics
    from otpviz.tracking.hand import TrackerConfig, locate_hand_reference
    from otpviz.tracking.tracker import HandTracker

    out: dict[str, float] = {}
    delays = []
    for w, h in ((640, 480), (424, 240)):
        intr = Intrinsics.d435_depth(w, h)
        frames = _reach_frames(intr)
        times = []
        for _ in range(repeats):
            tracker = HandTracker(mount=CameraMount())
            for f in frames:
                f.arrival_s = time.perf_counter()
                for obs in tracker.process(f):
                    if obs.status.value == "tracking":
                        times.append(obs.processing_ms)
                        delays.append(obs.delay_ms)
        out[f"tracker_ms_{w}x{h}_median"] = float(np.median(times))
        out[f"tracker_ms_{w}x{h}_p95"] = float(np.percentile(times, 95))
        if w == 640:
            ref = []
            tracker = HandTracker(mount=CameraMount())
            prev = None
            for f in frames[:10]:
                if prev is not None:
                    t_start = time.perf_counter()
                    locate_hand_reference(f.depth, f.depth_scale, intr, prev, TrackerConfig())
                    ref.append((time.perf_counter() - t_start) * 1000)
                prev = next((o.position for o in tracker.process(f) if o.position is not None), prev)
            out["reference_ms_640x480_median"] = float(np.median(ref))
    out["delay_ms_median"] = float(np.median(delays))
    return out


def pipeline_figures(repeats: int = 3) -> dict[str, float]:
    """Body tracker and body + hand tracker ms per frame at 640x480 on a rendered walk-up-and-
    reach (the whole per-frame tracking cost, re-anchoring frames included)."""
    from otpviz.geometry import Intrinsics
    from otpviz.sources.synthetic import DEPTH_SCALE, NoiseModel, Renderer, body_mesh, scenario_motion
    from otpviz.tracking.body import BodyTracker
    from otpviz.tracking.init import DepthInitializer
    from otpviz.tracking.tracker import HandTracker
    from otpviz.types import Frame

    intr = Intrinsics.d435_depth(640, 480)
    m = scenario_motion("normal", 30.0, 0)
    renderer, rng = Renderer(intr, m.mount), np.random.default_rng(0)
    frames = []
    for k in range(0, len(m.t), 2):
        clean, _ = renderer.render(body_mesh(m.joints[k]))
        units = np.clip(np.round(NoiseModel().apply(clean, intr.fx, rng) / DEPTH_SCALE), 0, 65535).astype(np.uint16)
        frames.append(Frame(units, DEPTH_SCALE, intr, float(m.t[k]), k, 0.0))
    body_ms, total_ms = [], []
    for _ in range(repeats):
        body = BodyTracker(m.mount, chest_height_m=float(m.joints[0, 2, 2]))
        tracker = HandTracker(initializer=DepthInitializer(m.mount), mount=m.mount)
        hand = None
        for f in frames:
            f.arrival_s = time.perf_counter()
            est = body.update(f.depth, f.depth_scale, f.intrinsics, f.timestamp_s, hand)
            for obs in tracker.process(f, est):
                hand = obs.position_robot
                if obs.status.value != "lost":
                    body_ms.append(est.processing_ms)
                    total_ms.append(est.processing_ms + obs.processing_ms)
    return {
        "body_ms_640x480_median": float(np.median(body_ms)),
        "tracker_total_ms_640x480_median": float(np.median(total_ms)),
        "tracker_total_ms_640x480_p95": float(np.percentile(total_ms, 95)),
    }


def scale_figures(motions: list[Motion], workdir: Path) -> dict[str, float]:
    """Speed-up of the Dask fan-out, 2 local workers against 1, as a whole (cluster start-up
    included): eval of the motions with every configuration, and the paper's synth suite (19 recordings)."""
    from otpviz.evaluation.parallel import render_all
    from otpviz.geometry import Intrinsics
    from otpviz.sources.synthetic import plan_renders

    out: dict[str, float] = {}
    configs = list(CONFIGS.values())
    seconds = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        evaluate(motions, configs, workers=workers)
        seconds[workers] = time.perf_counter() - t0
    out["scale_eval_2_workers"] = seconds[1] / seconds[2]
    for workers in (1, 2):
        jobs = plan_renders(workdir / f"suite{workers}", 30.0, 0, suite="paper")
        (workdir / f"suite{workers}").mkdir()
        t0 = time.perf_counter()
        render_all(jobs, Intrinsics.d435_depth(424, 240), 30.0, 0, workers=workers)
        seconds[workers] = time.perf_counter() - t0
    out["scale_synth_2_workers"] = seconds[1] / seconds[2]
    return out


def source_figures(workdir: Path) -> dict[str, float]:
    """Synth speed at 424x240, playback frames/s at both resolutions, MB per second recorded."""
    from otpviz.geometry import Intrinsics
    from otpviz.sources.realsense import RecordingSource
    from otpviz.sources.synthetic import scenario_motion, synth_speed, write_recording

    out: dict[str, float] = {"synth_render_fps_424x240": synth_speed(Intrinsics.d435_depth(424, 240))}
    for w, h in ((424, 240), (640, 480)):
        path = workdir / f"bench_{w}x{h}.db3"
        m = scenario_motion("standing", 30.0, 0)
        t0 = time.perf_counter()
        write_recording(m, path, Intrinsics.d435_depth(w, h), 30, seed=0)
        if w == 424:
            out["synth_write_fps_424x240"] = len(m.t) / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        with RecordingSource(path) as src:
            n = sum(1 for _ in src)
        out[f"playback_fps_{w}x{h}"] = n / (time.perf_counter() - t0)
        out[f"recording_mb_per_s_{w}x{h}"] = path.stat().st_size / 1e6 / (n / 30.0)
    return out


def export_figures(recording: Path, workdir: Path) -> dict[str, float]:
    """Export of a recording with the paper's configuration: speed as a multiple of real time."""
    from otpviz.prediction.configs import resolve_configs
    from otpviz.sources.recorded import look_at
    from otpviz.viz.app import export

    out_path = workdir / "bench_export.rrd"
    t0 = time.perf_counter()
    frames = export(look_at(recording), out_path, resolve_configs(["paper"])).logged.frames
    elapsed = time.perf_counter() - t0
    return {"export_x_realtime": frames / 30.0 / elapsed, "export_rrd_mb": out_path.stat().st_size / 1e6}


#: otpviz export's last line, "wrote F: N frames, ... (M MB; took S s)": the frames and the export's own
#: seconds, without the process's start-up
EXPORT_LINE = re.compile(r": (\d+) frames, .*took ([\d.]+) s\)")

#: the synthetic suite's longest scenario (5.4 s): the export targets are for recordings of 5 s or more
EXPORT_SCENARIO = "wave"


def long_export_figures(workdir: Path) -> dict[str, float]:
    """Export of a rendered 5.4 s handover as a user runs it, ``otpviz export`` in a new process
    (start-up included): at 424x240 with the paper's configuration, at 640x480 with every
    configuration; multiples of real time and MB per recorded second, also without start-up
    (the process's own count of its export time)."""
    from otpviz.geometry import Intrinsics
    from otpviz.sources.synthetic import scenario_motion, write_recording

    out: dict[str, float] = {}
    m = scenario_motion(EXPORT_SCENARIO, 30.0, 0)
    for (w, h), names in (((424, 240), ["paper"]), ((640, 480), ["all"])):
        rec, rrd = workdir / f"long_{w}x{h}.db3", workdir / f"long_{w}x{h}.rrd"
        write_recording(m, rec, Intrinsics.d435_depth(w, h), 30, seed=0)
        cmd = [sys.executable, "-m", "otpviz", "export", str(rec), "-o", str(rrd), *(a for n in names for a in ("-c", n))]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, CI="1"))
        elapsed = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"otpviz export failed: {proc.stderr.strip().splitlines()[-1:]}")
        found = EXPORT_LINE.search(proc.stdout)
        if found is None:
            raise RuntimeError(f"otpviz export printed no 'N frames, ... took S s' line: {proc.stdout.strip().splitlines()[-1:]}")
        frames, inner = found.groups()
        seconds = int(frames) / 30.0
        key = f"{w}x{h}_{names[0]}"
        out[f"export_x_realtime_{key}"] = seconds / elapsed
        out[f"export_x_realtime_{key}_no_startup"] = seconds / max(float(inner), 1e-3)
        out[f"export_mb_per_s_{key}"] = rrd.stat().st_size / 1e6 / seconds
    return out


#: the modes ``otpviz live --playback`` is measured at, 90 fps (a D435's fastest)
LIVE_MODES, LIVE_FPS = ((424, 240), (640, 480), (848, 480)), 90


def live_figures(workdir: Path) -> dict[str, float]:
    """``otpviz live --playback`` as a user runs it, every configuration, the sink writing an
    .rrd: a 5.4 s handover rendered at LIVE_FPS, played as a camera at each of LIVE_MODES. Read
    back from the .rrd: the share of the recording's frames tracked and logged (hand, OTPs,
    states), the depth images logged per second of recording (live logs them at most
    ``LIVE_HEAVY_HZ`` a second), and the delay from a frame's arrival to its observation
    (median, p95, ms)."""
    from otpviz.geometry import Intrinsics
    from otpviz.sources.synthetic import scenario_motion, write_recording

    out: dict[str, float] = {}
    m = scenario_motion(EXPORT_SCENARIO, float(LIVE_FPS), 0)
    for w, h in LIVE_MODES:
        write_recording(m, workdir / f"live_{w}x{h}.db3", Intrinsics.d435_depth(w, h), LIVE_FPS, seed=0)
    os.sync()  # a recording as a user has it, on disk: not half a gigabyte being written back while it plays
    for w, h in LIVE_MODES:
        rec, rrd = workdir / f"live_{w}x{h}.db3", workdir / f"live_{w}x{h}.rrd"
        cmd = [sys.executable, "-m", "otpviz", "live", "--playback", str(rec), "-c", "all", "--save", str(rrd)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, CI="1"))
        if proc.returncode != 0:
            raise RuntimeError(f"otpviz live --playback failed: {proc.stderr.strip().splitlines()[-1:]}")
        rows = _rows_by_entity(rrd, ("/world/hand/position", "/world/camera/depth", "/plots/delay_ms"))
        delays = np.array([v for v in rows["/plots/delay_ms"]])
        key = f"live_{w}x{h}_{LIVE_FPS}fps"
        out[f"{key}_tracked_share"] = len(rows["/world/hand/position"]) / len(m.t)
        out[f"{key}_depth_logged_fps"] = len(rows["/world/camera/depth"]) / (len(m.t) / LIVE_FPS)
        out[f"{key}_delay_ms_median"] = float(np.median(delays))
        out[f"{key}_delay_ms_p95"] = float(np.percentile(delays, 95))
    return out


def _rows_by_entity(rrd: Path, entities) -> dict[str, list]:
    """Each entity's per-frame rows in an .rrd (delay_ms: its scalar values)."""
    from rerun.chunk import RrdReader

    rows: dict[str, list] = {e: [] for e in entities}
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.entity_path in rows and not chunk.is_static:
            batch = chunk.to_record_batch()
            if chunk.entity_path == "/plots/delay_ms":
                rows[chunk.entity_path] += [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
            else:
                rows[chunk.entity_path] += batch.column("frame").to_pylist()
    return rows


def run(dataset: Path | None = DEV_SET, echo=print, warn=print) -> dict[str, float]:
    motions, label = bench_motions(dataset)
    if dataset is None or not dataset.is_dir():
        warn(f"otpviz: warning: no dataset at {dataset}; the predictor figures use {label}")
    echo(f"predictor benchmarks on {label}: {len(motions)} motions, {sum(len(m.t) for m in motions)} frames")
    out: dict[str, float] = {}
    for name, key, target in (("paper", "predictor_update_ms", "<= 0.05 ms"),
                              ("learned", "predictor_learned_ms", "<= 0.1 ms, <= 0.5 ms")):
        out.update(predictor_update_ms(motions, name))
        echo(
            f"  predictor update ({name}): median {out[f'{key}_median']:.4f} ms, p95 {out[f'{key}_p95']:.4f} ms   "
            f"(target {target}); while predicting: median {out[f'{key}_predicting_median']:.4f} ms, "
            f"p95 {out[f'{key}_predicting_p95']:.4f} ms"
        )
    out.update(eval_throughput(motions))
    echo(
        f"  eval, all {out['eval_configs']} configs: {out['eval_motions_per_s']:.1f} motions/s "
        f"({out['eval_seconds']:.1f} s for {len(motions)} motions)"
    )
    out.update(tracker_figures())
    echo("tracker benchmarks on analytic reach scenes (hand at 0.5-1.3 m):")
    for res in ("640x480", "424x240"):
        echo(
            f"  tracker {res}: median {out[f'tracker_ms_{res}_median']:.2f} ms, "
            f"p95 {out[f'tracker_ms_{res}_p95']:.2f} ms per frame" + ("   (target <= 1.0 ms)" if res == "640x480" else "")
        )
    echo(f"  reference path (open3d, full cloud) 640x480: median {out['reference_ms_640x480_median']:.1f} ms per frame")
    echo(f"  steady-state delay, frame arrival to observation: median {out['delay_ms_median']:.2f} ms")
    out.update(pipeline_figures())
    echo("body and hand tracking on a rendered walk-up-and-reach at 640x480:")
    echo(f"  body tracker: median {out['body_ms_640x480_median']:.2f} ms; body + hand: median "
         f"{out['tracker_total_ms_640x480_median']:.2f} ms, p95 {out['tracker_total_ms_640x480_p95']:.2f} ms"
         "   (target <= 1.5 ms median, <= 5 ms p95)")
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out.update(source_figures(Path(tmp)))
        echo("source benchmarks (synthetic standing handover, 3 s):")
        echo(f"  synth 424x240: render {out['synth_render_fps_424x240']:.0f} fps, with .db3 writing "
             f"{out['synth_write_fps_424x240']:.0f} fps   (target > 30 fps)")
        for res in ("424x240", "640x480"):
            echo(f"  playback {res}: {out[f'playback_fps_{res}']:.0f} frames/s, {out[f'recording_mb_per_s_{res}']:.1f} MB per second recorded")
        out.update(scale_figures(motions, Path(tmp)))
        echo(f"Dask fan-out, 2 local workers against 1 (start-up included): eval {out['scale_eval_2_workers']:.2f}x, "
             f"synth --suite paper {out['scale_synth_2_workers']:.2f}x   (targets >= 1.5x, >= 1.7x)")
        if BUNDLED_RECORDING.exists():
            out.update(export_figures(BUNDLED_RECORDING, Path(tmp)))
            echo(f"  export of the bundled recording (paper config): {out['export_x_realtime']:.1f}x real time, "
                 f"{out['export_rrd_mb']:.1f} MB .rrd   (target >= 4x, <= 30 MB)")
        out.update(long_export_figures(Path(tmp)))
        echo(f"  otpviz export of a {EXPORT_SCENARIO!r} handover (5.4 s, the whole process; without start-up): 424x240 paper "
             f"{out['export_x_realtime_424x240_paper']:.1f}x real time ({out['export_x_realtime_424x240_paper_no_startup']:.1f}x), "
             f"{out['export_mb_per_s_424x240_paper']:.1f} MB/s; 640x480 every config {out['export_x_realtime_640x480_all']:.1f}x "
             f"({out['export_x_realtime_640x480_all_no_startup']:.1f}x), {out['export_mb_per_s_640x480_all']:.1f} MB/s"
             "   (targets >= 4x, <= 1.0 MB/s; >= 2x, <= 2.5 MB/s)")
        out.update(live_figures(Path(tmp)))
        echo(f"otpviz live --playback of the {EXPORT_SCENARIO!r} handover at {LIVE_FPS} fps, every config, into an .rrd:")
        for w, h in LIVE_MODES:
            key = f"live_{w}x{h}_{LIVE_FPS}fps"
            echo(f"  {w}x{h}: {100 * out[f'{key}_tracked_share']:.1f} % of frames tracked and logged, "
                 f"depth at {out[f'{key}_depth_logged_fps']:.1f} fps, delay median {out[f'{key}_delay_ms_median']:.1f} ms, "
                 f"p95 {out[f'{key}_delay_ms_p95']:.1f} ms   (targets >= 99 %, >= 30 fps, p95 <= 11 ms)")
    return out


if __name__ == "__main__":
    run()
