"""Parameter sweeps: the grid of a configuration's field values, each point a configuration
override (``paper:peak_drop_ratio=0.7,intent_s=0.1``) scored with the eval protocol. Every point
runs in the same tasks (one per recording, or per chunk of motion files), so the grid costs one
pass over the data per worker."""

from __future__ import annotations

import csv
import io
import itertools

from otpviz.evaluation.runner import EvalResult
from otpviz.prediction.configs import UnknownConfigError

#: the figures a sweep can sort by; True: higher is better
METRICS = {
    "coarse_all": True, "end_10cm": True, "end_15cm": True,
    "lead_0.2_in_10cm": True, "lead_0.2_in_15cm": True, "lead_0.5_in_10cm": True, "lead_0.5_in_15cm": True,
    "converged_10cm": True, "converged_15cm": True,
    "convergence_10cm_median": False, "convergence_15cm_median": False,
}
DEFAULT_METRIC = "lead_0.2_in_15cm"


def grid(base: str, settings: list[str]) -> list[str]:
    """Configuration names for every point of the grid ``FIELD=V1,V2,...`` x ...."""
    axes = []
    for text in settings:
        field, eq, values = text.partition("=")
        if not eq or not field.strip() or not values.strip():
            raise UnknownConfigError(f"--set {text!r}: expected FIELD=V1,V2,...")
        axes.append([f"{field.strip()}={v.strip()}" for v in values.split(",") if v.strip()])
    if not axes:
        raise UnknownConfigError("give at least one --set FIELD=V1,V2,...")
    if ":" in base:
        raise UnknownConfigError(f"-c {base!r}: a sweep takes a configuration name, without overrides")
    return [f"{base}:{','.join(point)}" for point in itertools.product(*axes)]


def flat_figures(summary: dict) -> dict[str, float | None]:
    """The figures of METRICS from one configuration's summary (fractions)."""
    lead = summary["lead"]
    return {
        "coarse_all": summary["coarse_box"]["all"], "end_10cm": summary["end_10cm"], "end_15cm": summary["end_15cm"],
        **{f"lead_{L}_in_{b}": lead[L][f"in_{b}"] for L in ("0.2", "0.5") for b in ("10cm", "15cm")},
        **{k: summary[k] for k in ("converged_10cm", "converged_15cm", "convergence_10cm_median", "convergence_15cm_median")},
    }


def check_metric(metric: str) -> str:
    if metric not in METRICS:
        raise UnknownConfigError(f"--metric {metric!r} is not one of {', '.join(METRICS)}")
    return metric


def ranked(result: EvalResult, metric: str) -> list[tuple[str, dict]]:
    """(point, figures), best first by ``metric``."""
    check_metric(metric)
    summary = result.to_json()["configs"]
    rows = [(name, flat_figures(summary[name])) for name in result.configs]
    sign = -1.0 if METRICS[metric] else 1.0
    return sorted(rows, key=lambda r: (r[1][metric] is None, sign * (r[1][metric] or 0.0)))


def format_sweep(rows: list[tuple[str, dict]], metric: str) -> str:
    width = max(len("point"), *(len(n) for n, _ in rows))
    shown = [metric] + [m for m in ("end_10cm", "end_15cm", "lead_0.2_in_10cm", "lead_0.5_in_15cm", "coarse_all") if m != metric]
    lines = [f"{'point':{width}}  " + "  ".join(f"{m:>16}" for m in shown)]
    for name, fig in rows:
        lines.append(f"{name:{width}}  " + "  ".join(f"{'-' if fig[m] is None else f'{100 * fig[m]:.0f} %':>16}" for m in shown))
    lines.append(f"{len(rows)} points, best first by {metric}. Figures: % of motions (convergence: % of the movement).")
    return "\n".join(lines)


def sweep_json(rows: list[tuple[str, dict]], metric: str, result: EvalResult) -> dict:
    summary = result.to_json()["configs"]
    return {"metric": metric, "n_motions": result.n_motions,
            "points": [{"config": name, "figures": fig, "summary": summary[name]} for name, fig in rows]}


def sweep_csv(rows: list[tuple[str, dict]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["config", *METRICS], lineterminator="\n")
    writer.writeheader()
    for name, fig in rows:
        writer.writerow({"config": name, **{k: "" if v is None else f"{v:.4f}" for k, v in fig.items()}})
    return buf.getvalue()
