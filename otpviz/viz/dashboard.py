"""``otpviz eval --rrd F.rrd``: the run as a Rerun dashboard, the paper's figures with every
configuration side by side.

- ``movement`` timeline (0-100 % of the movement from t_0 to the transfer): per axis, the median
  and quartiles over motions of the error in force, and the share of motions inside the 10 / 15 cm
  box (the paper's convergence figures);
- bar charts against lead time (0-1000 ms before the transfer): the share inside the boxes;
- ``motion`` timeline: one row per motion and configuration with its figures (a table), and
  the motion itself in 3D: the hand the predictors were fed, the reference OTP with the coarse
  and fine boxes, each configuration's integrated OTP over the motion and where it ended.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from otpviz.evaluation.metrics import FINE_BOXES_M, LEAD_CURVE_S, MOVEMENT_PCT
from otpviz.evaluation.report import REPLAY_COLUMNS, folders_markdown, truth_replay_rows
from otpviz.evaluation.runner import EvalResult
from otpviz.viz.rerun_sink import BOXES
from otpviz.viz.rrd_file import saved_rrd


DASHBOARD_APP = "otpviz-eval"


def write_dashboard(result: EvalResult, path: Path, title: str) -> None:
    """Write the dashboard of ``result`` to ``path`` (an .rrd with its blueprint, see
    :func:`saved_rrd`)."""
    parts = {c: rr.escape_entity_path_part(c) for c in result.configs}
    # its own application: the viewer keeps one blueprint per application, and a session's
    # recording opened after a dashboard would otherwise show the dashboard's layout
    rec = rr.RecordingStream(DASHBOARD_APP, recording_id=f"otpviz-eval-{title}")
    blueprint = dashboard_blueprint(list(parts.values()), result.tracking is not None, bool(result.truth_replays),
                                    bool(result.groups))
    with saved_rrd(rec, path, blueprint):
        for name, part in parts.items():
            scores = result.scores[name]
            _movement(rec, part, scores)
            _lead(rec, part, scores)
            _table(rec, part, scores)
        _browse(rec, parts, result)
        if result.tracking is not None:
            rec.log("tracking", rr.TextDocument(tracking_markdown(result.tracking), media_type=rr.MediaType.MARKDOWN),
                    static=True)
        if result.groups:  # walk-by and hesitant motions apart
            rec.log("folders", rr.TextDocument("\n".join(folders_markdown(result)).strip(), media_type=rr.MediaType.MARKDOWN),
                    static=True)
        if result.truth_replays:
            rec.log("replays", rr.TextDocument(replays_markdown(result), media_type=rr.MediaType.MARKDOWN), static=True)


def _movement(rec, part: str, scores) -> None:
    errors = np.array([s.movement_error for s in scores if s.movement_error is not None])  # (M, F, 3)
    if errors.size == 0:
        return
    index = [rr.TimeColumn("movement", sequence=MOVEMENT_PCT.tolist())]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: no motion had an output yet
        q25, q50, q75 = (np.nanpercentile(errors, q, axis=0) for q in (25, 50, 75))
    for i, axis in enumerate("xyz"):
        for label, q in (("median", q50), ("q25", q25), ("q75", q75)):
            rec.send_columns(f"movement/error/{part}/{axis}_{label}", indexes=index,
                             columns=rr.Scalars.columns(scalars=q[:, i]))
    for b in FINE_BOXES_M:
        inside = np.all(np.nan_to_num(errors, nan=np.inf) <= b, axis=2).mean(axis=0)  # no output: outside
        rec.send_columns(f"movement/inside/{part}/{round(b * 100)}cm", indexes=index,
                         columns=rr.Scalars.columns(scalars=inside))


def _lead(rec, part: str, scores) -> None:
    """Bars: the share inside each box at every lead time (ms before the transfer)."""
    hits = np.array([s.lead_hits for s in scores if s.lead_hits is not None])  # (M, L, 2)
    if hits.size == 0:
        return
    for j, b in enumerate(FINE_BOXES_M):
        rec.log(f"lead/{round(b * 100)}cm/{part}", rr.BarChart(hits[:, :, j].mean(axis=0),
                                                                abscissa=(1000 * LEAD_CURVE_S).astype(np.float64), widths=40.0),
                static=True)


def _table(rec, part: str, scores) -> None:
    for k, s in enumerate(scores):
        rec.set_time("motion", sequence=k)
        end = [np.nan] * 3 if s.end_error is None else [float(v) for v in s.end_error]
        rec.log(f"motions/{part}", rr.AnyValues(
            name=s.name, end_lag_s=np.nan if s.end_lag_s is None else s.end_lag_s,
            end_error_x_m=end[0], end_error_y_m=end[1], end_error_z_m=end[2], in_coarse=s.in_coarse,
            end_10cm=s.end_inside(0.10), end_15cm=s.end_inside(0.15),
            convergence_15cm=np.nan if s.convergence[0.15] is None else s.convergence[0.15],
            lead_0_2_in_15cm=s.lead[0.2][0.15], lead_0_5_in_15cm=s.lead[0.5][0.15]))


#: a colour per configuration in the motion view, in the order of the run's configurations
CONFIG_COLORS = ((255, 255, 255), (255, 170, 0), (80, 200, 255), (255, 90, 200), (150, 255, 120), (200, 160, 255),
                 (255, 230, 90), (120, 160, 255), (255, 120, 90))


def _browse(rec, parts: dict[str, str], result: EvalResult) -> None:
    """Each motion at its step of the ``motion`` timeline, in the robot frame (m)."""
    first = result.scores[result.configs[0]] if result.configs else []
    for k, s in enumerate(first):
        rec.set_time("motion", sequence=k)
        rec.log("motion/hand", rr.LineStrips3D(_strips(s.hand), colors=(200, 200, 200), radii=0.004))
        if s.reference_otp is not None:
            rec.log("motion/reference", rr.Points3D([s.reference_otp], colors=(255, 0, 255), radii=0.02, labels="reference OTP"))
            for label, half in BOXES:
                rec.log(f"motion/box/{label}", rr.Boxes3D(centers=[s.reference_otp], half_sizes=[half],
                                                          radii=0.003 if label == "coarse" else 0.005, colors=(150, 150, 150)))
        lines = [f"**{s.name}** (motion {k})", "",
                 "| configuration | end - transfer (s) | end error x / y / z (cm) | end in 10 / 15 cm | 0.2 s before in 15 cm |",
                 "|---|---|---|---|---|"]
        for j, (name, part) in enumerate(parts.items()):
            m = result.scores[name][k]
            color = CONFIG_COLORS[j % len(CONFIG_COLORS)]
            trace = m.trace
            rec.log(f"motion/otp/{part}/integrated", rr.LineStrips3D(_strips(None if trace is None else trace.integrated),
                                                                    colors=color, radii=0.006))
            end = None if trace is None or trace.end is None else trace.integrated[trace.end]
            rec.log(f"motion/otp/{part}/end", rr.Points3D(np.zeros((0, 3)) if end is None else [end], colors=color, radii=0.02,
                                                         labels=f"end ({name})"))
            runs = [(name, m)] + [(f"{name}, {inputs}", per[name][k]) for inputs, per in result.truth_replays.items()]
            for label, score in runs:
                err = "-" if score.end_error is None else " / ".join(f"{100 * e:.1f}" for e in score.end_error)
                lag = "never" if score.end_lag_s is None else f"{score.end_lag_s:+.2f}"
                lines.append(f"| {label} | {lag} | {err} | {_yes(score.end_inside(0.10))} / {_yes(score.end_inside(0.15))} "
                             f"| {_yes(score.lead[0.2][0.15])} |")
        rec.log("motion/figures", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))


def _strips(path: np.ndarray | None) -> list[np.ndarray]:
    """A (N, 3) path as line strips, broken where it is NaN (no output, a lost hand)."""
    if path is None or len(path) == 0:
        return []
    ok = np.isfinite(path).all(axis=1)
    cuts = np.flatnonzero(np.diff(ok.astype(np.int8))) + 1
    return [seg for seg, good in zip(np.split(path, cuts), np.split(ok, cuts)) if good[0] and len(seg) > 1]


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def tracking_markdown(tracking: dict) -> str:
    """The end-to-end run's tracking figures, overall and per recording, as a markdown table;
    then, over all recordings, why the hand in view was not tracked and how the runs of hidden
    but tracked frames began."""
    keys = [k for k, v in tracking.items() if k != "recordings" and v is not None and not isinstance(v, dict)]

    def cell(k, v):
        return "-" if v is None else (f"{100 * v:.1f} cm" if k.endswith("_m") else f"{v:.2f}" if isinstance(v, float) else str(v))

    lines = ["| recording | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|",
             "| **all** | " + " | ".join(cell(k, tracking[k]) for k in keys) + " |"]
    for name, fig in tracking.get("recordings", {}).items():
        lines.append(f"| {name} | " + " | ".join(cell(k, fig.get(k)) for k in keys) + " |")
    for key, heading in (("visible_missed_reasons", "hand in view, not tracked: the tracker's reason"),
                         ("hidden_tracked_starts", "hand hidden, tracked: how the run began")):
        if counts := tracking.get(key):
            lines += ["", f"| {heading} | frames |", "|---|---|", *(f"| {why} | {n} |" for why, n in counts.items())]
    return "\n".join(lines)


def replays_markdown(result: EvalResult) -> str:
    """The truth replays' figures (``report.truth_replay_rows``) as a markdown table."""
    lines = ["Each configuration end to end, then replayed with the recordings' ground truth in place of the "
             "trackers' output (% of motions; conv 15: converged into 15 cm, median % of the movement).", "",
             "| configuration | inputs | " + " | ".join(h for h, _ in REPLAY_COLUMNS) + " |", "|---" * (len(REPLAY_COLUMNS) + 2) + "|"]
    lines += [f"| {config} | {inputs} | " + " | ".join(values) + " |" for config, inputs, values in truth_replay_rows(result)]
    return "\n".join(lines)


def dashboard_blueprint(parts: list[str], tracking: bool = False, replays: bool = False,
                        folders: bool = False) -> rrb.Blueprint:
    """Per-axis error over the movement (a tab per configuration), the share inside the boxes over
    the movement and against lead time, the per-motion table, for a run over several folders each
    folder's figures, and for recordings the tracking figures and where the chain loses (the truth
    replays)."""
    error_tabs = [rrb.TimeSeriesView(name=f"|error| over the movement: {p} (m)", origin=f"movement/error/{p}")
                  for p in parts]
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Tabs(*error_tabs, active_tab=0),
                rrb.TimeSeriesView(name="share inside 10 / 15 cm over the movement", origin="movement/inside"),
                rrb.Vertical(*[rrb.BarChartView(name=f"share inside {round(b * 100)} cm against ms before the transfer",
                                                origin=f"lead/{round(b * 100)}cm") for b in FINE_BOXES_M]),
            ),
            rrb.Horizontal(
                rrb.DataframeView(name="motions (one row per motion, every configuration)", origin="motions",
                                  query=rrb.archetypes.DataframeQuery(timeline="motion")),
                rrb.Tabs(
                    rrb.Spatial3DView(name="the motion (step the motion timeline)", origin="motion"),
                    rrb.TextDocumentView(name="its figures", origin="motion/figures"),
                    *([rrb.TextDocumentView(name="by folder", origin="folders")] if folders else []),
                    *([rrb.TextDocumentView(name="tracking", origin="tracking")] if tracking else []),
                    *([rrb.TextDocumentView(name="where the chain loses", origin="replays")] if replays else []),
                ),
                column_shares=[3, 2],
            ),
            row_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="movement", play_state="paused", expanded=False),
        rrb.SelectionPanel(expanded=False),
        rrb.BlueprintPanel(expanded=False),
        collapse_panels=False,
    )
