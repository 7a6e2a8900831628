"""What ``otpviz eval`` scores: the paths a user names, resolved into motion files or depth
recordings (never a mix), each file once, and scored with every configuration. A path that does
not exist or holds nothing to score stops the run before any work; a file that cannot be read
is a failure of its own, named, and the others are scored."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from otpviz.evaluation.datasets import find_motion_files, load_motion
from otpviz.evaluation.parallel import Failure, default_workers
from otpviz.evaluation.recordings import evaluate_recordings, find_recordings, is_recording_path
from otpviz.evaluation.runner import EvalResult, evaluate
from otpviz.outputs import check_input, resolved
from otpviz.sidecars import DataError


@dataclass
class Inputs:
    """What a batch scores: ``kind`` "motion" (loaded motions) or "recording" (paths)."""

    kind: str
    items: list
    reads: list[Path]  # every file the run reads, sidecars and chest tracks included: no output may be one
    failures: list[Failure] = field(default_factory=list)  # motion files that could not be read
    #: files named again after their first time (a folder and a file in it): each scored once
    repeated: list[Path] = field(default_factory=list)
    no_chest: list[str] = field(default_factory=list)  # motions without a <name>_chest.csv
    folders: list[tuple[str, str]] = field(default_factory=list)  # (item name, the name of its file's folder)


def collect_inputs(paths: list[Path]) -> Inputs:
    """The items the paths name, each file once (by its resolved path, in the order first named)."""
    for p in paths:
        check_input(p)
    if any(is_recording_path(p) for p in paths):
        if not all(is_recording_path(p) for p in paths):
            raise DataError("give either depth recordings (.db3/.bag, or .rrd reports otpviz wrote) or motion CSVs, not both")
        files, repeated = _once(find_recordings(paths))
        return Inputs("recording", files, [f for r in files for f in (r, r.with_suffix(".json"))], repeated=repeated,
                      folders=[(f.stem, f.parent.name) for f in files])
    files, repeated = _once(find_motion_files(paths))
    reads = [f for c in files for f in (c, c.with_suffix(".json"), c.with_name(f"{c.stem}_chest.csv"))]
    motions, failures = [], []
    for f in files:
        try:
            motions.append(load_motion(f))
        except DataError as exc:
            failures.append(Failure(len(failures), f.stem, str(exc)))
    return Inputs("motion", motions, reads, failures, repeated, [m.name for m in motions if m.chest is None],
                  [(f.stem, f.parent.name) for f in files])


def _once(files: list[Path]) -> tuple[list[Path], list[Path]]:
    """(``files`` without repeats, the repeats) by resolved path: ``sm sm/a.csv ./sm`` is each motion once."""
    seen, out, repeated = set(), [], []
    for f in files:
        real = resolved(f)
        (repeated if real in seen else out).append(f)
        seen.add(real)
    return out, repeated


def evaluate_inputs(inputs: Inputs, configs: list, on_item: Callable[[object], None] | None = None,
                    workers: int | None = None, scheduler: str | None = None) -> EvalResult:
    """Score ``configs`` on ``inputs``; ``on_item`` after each one. ``workers`` None:
    :func:`auto_workers`. The inputs' failures come first among the result's."""
    if workers is None:
        workers = auto_workers(inputs.kind, len(inputs.items))
    if inputs.kind == "recording":
        result = evaluate_recordings(inputs.items, configs, on_recording=on_item, workers=workers, scheduler=scheduler)
    else:
        result = evaluate(inputs.items, configs, on_motion=on_item, workers=workers, scheduler=scheduler)
    result.failures = [*inputs.failures, *result.failures]
    groups: dict[str, list[str]] = {}
    for name, folder in inputs.folders:
        groups.setdefault(folder, []).append(name)
    names = [n for n, _ in inputs.folders]
    if len(groups) > 1 and len(set(names)) == len(names):  # by name: two folders' motion_0 could not be told apart
        result.groups = groups
    return result


#: below this many motion files a local cluster (about 1 s to start) costs more than it saves:
#: scoring a motion with every configuration takes some 40 ms
MIN_MOTIONS_FOR_CLUSTER = 100


def auto_workers(kind: str, n_items: int) -> int:
    """Every core for batches worth a cluster: two or more recordings (a second or more each),
    or at least MIN_MOTIONS_FOR_CLUSTER motion files; else this process alone."""
    if n_items < 2 or (kind == "motion" and n_items < MIN_MOTIONS_FOR_CLUSTER):
        return 1
    return default_workers()
