"""What ``otpviz eval`` scores: the paths a user names, resolved into motion files or depth
recordings (never a mix), and scored with every configuration."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from otpviz.evaluation.datasets import find_motion_files, load_motion
from otpviz.evaluation.recordings import evaluate_recordings, find_recordings, is_recording_path
from otpviz.evaluation.parallel import default_workers
from otpviz.evaluation.runner import EvalResult, evaluate
from otpviz.sidecars import DataError


def collect_inputs(paths: list[Path]) -> tuple[str, list, list[Path]]:
    """("recording", recording paths) or ("motion", loaded motions) for the paths given, with
    every file the run reads (sidecars and chest tracks included: no output may be one)."""
    if any(is_recording_path(p) for p in paths):
        if not all(is_recording_path(p) for p in paths):
            raise DataError("give either depth recordings (.db3/.bag) or motion CSVs, not both")
        recordings = find_recordings(paths)
        return "recording", recordings, [f for r in recordings for f in (r, r.with_suffix(".json"))]
    files = find_motion_files(paths)
    read = [f for c in files for f in (c, c.with_suffix(".json"), c.with_name(f"{c.stem}_chest.csv"))]
    return "motion", [load_motion(f) for f in files], read


def evaluate_inputs(kind: str, items: list, configs: list, on_item: Callable[[object], None] | None = None,
                    workers: int | None = None, scheduler: str | None = None) -> EvalResult:
    """Score ``configs`` on the items of :func:`collect_inputs`; ``on_item`` after each one.
    ``workers`` None: :func:`auto_workers`."""
    if workers is None:
        workers = auto_workers(kind, len(items))
    if kind == "recording":
        return evaluate_recordings(items, configs, on_recording=on_item, workers=workers, scheduler=scheduler)
    return evaluate(items, configs, on_motion=on_item, workers=workers, scheduler=scheduler)


#: below this many motion files a local cluster (about 1 s to start) costs more than it saves:
#: scoring a motion with every configuration takes some 40 ms
MIN_MOTIONS_FOR_CLUSTER = 100


def auto_workers(kind: str, n_items: int) -> int:
    """Every core for batches worth a cluster: two or more recordings (a second or more each),
    or at least MIN_MOTIONS_FOR_CLUSTER motion files; else this process alone."""
    if n_items < 2 or (kind == "motion" and n_items < MIN_MOTIONS_FOR_CLUSTER):
        return 1
    return default_workers()
