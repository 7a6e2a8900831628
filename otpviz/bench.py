"""Benchmarks: printed figures, never assertions. ``otpviz bench`` or ``python -m otpviz.bench``."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from otpviz.evaluation.datasets import Motion, find_motion_files, load_motion
from otpviz.evaluation.runner import evaluate
from otpviz.evaluation.synthetic import static_handover_set
from otpviz.prediction.configs import CONFIGS, make_predictor, resolve_configs

DEFAULT_DATASET = Path("../shared/datasets/dynamic-handover/dev")


def bench_motions(dataset: Path | None) -> tuple[list[Motion], str]:
    """The dev motions if the dataset is there, else 300 synthetic static handovers."""
    if dataset is not None and dataset.is_dir():
        return [load_motion(f) for f in find_motion_files([dataset])], str(dataset)
    return static_handover_set(300, seed=0), "300 synthetic static handovers (dataset not found)"


def predictor_update_ms(motions: list[Motion], config_name: str = "paper") -> dict[str, float]:
    """Median and p95 wall time of one ``update`` call, ms."""
    cfg = resolve_configs([config_name])[0]
    times = []
    clock = time.perf_counter_ns
    for m in motions:
        pred = make_predictor(cfg, m.robot_position, m.human_position)
        chest = m.chest if m.chest is not None else [None] * len(m.t)
        for t, x, c in zip(m.t.tolist(), m.hand, chest):
            t_start = clock()
            pred.update(t, x, c)
            times.append(clock() - t_start)
    arr = np.array(times) / 1e6
    return {"predictor_update_ms_median": float(np.median(arr)), "predictor_update_ms_p95": float(np.percentile(arr, 95))}


def eval_throughput(motions: list[Motion]) -> dict[str, float]:
    """Motions per second through ``evaluate`` with every configuration."""
    configs = list(CONFIGS.values())
    t_start = time.perf_counter()
    evaluate(motions, configs)
    elapsed = time.perf_counter() - t_start
    return {"eval_motions_per_s": len(motions) / elapsed, "eval_configs": len(configs), "eval_seconds": elapsed}


def run(dataset: Path | None = DEFAULT_DATASET, echo=print) -> dict[str, float]:
    motions, label = bench_motions(dataset)
    echo(f"predictor benchmarks on {label}: {len(motions)} motions, {sum(len(m.t) for m in motions)} frames")
    out: dict[str, float] = {}
    out.update(predictor_update_ms(motions))
    echo(
        f"  predictor update (paper): median {out['predictor_update_ms_median']:.4f} ms, "
        f"p95 {out['predictor_update_ms_p95']:.4f} ms   (target <= 0.05 ms)"
    )
    out.update(eval_throughput(motions))
    echo(
        f"  eval, all {out['eval_configs']} configs: {out['eval_motions_per_s']:.1f} motions/s "
        f"({out['eval_seconds']:.1f} s for {len(motions)} motions)"
    )
    return out


if __name__ == "__main__":
    run()
