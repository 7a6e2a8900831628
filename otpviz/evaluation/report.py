"""The eval table (configurations as rows, like the paper's) and the CSV of per-motion rows."""

from __future__ import annotations

import csv
import io

from otpviz.evaluation.metrics import END_ON_TIME_S, summarize
from otpviz.evaluation.runner import EvalResult


def _pct(v: float | None) -> str:
    return "  -" if v is None else f"{100 * v:3.0f}"


def format_table(result: EvalResult) -> str:
    """Percent of motions per figure; convergence as the median fraction of the movement."""
    summary = result.to_json()["configs"]
    width = max([len("config"), *(len(n) for n in summary)])
    lines = _config_table(summary, width)
    lines.append(
        f"{result.n_motions} motion{'' if result.n_motions == 1 else 's'} ({result.n_skipped} skipped as invalid). Figures: % of motions; "
        "convergence median: % of the movement (never = 100)."
    )
    lines += [f"when the prediction ended (% of motions: within {END_ON_TIME_S:g} s of the transfer, earlier, later, never; "
              "the median of end - transfer; withdrawn: an earlier prediction was withdrawn as the person went away, the "
              "scored one started after it)", *_timing_rows(summary, width)]
    for folder, group in result.by_folder().items():  # walk-by and hesitant motions apart, where both are here
        part = group.to_json()["configs"]
        lines += ["", f"{folder}: {group.n_motions} of them", *_config_table(part, width), *_timing_rows(part, width)]
    if result.groups:
        lines.append("")
    return "\n".join(lines + _details(result, summary))


def _config_table(summary: dict, width: int) -> list[str]:
    """The boxes, the end, convergence and lead lines, one row per configuration."""
    head1 = (
        f"{'':{width}}  {'coarse box':^15}  {'end':^7}  {'converged 10cm':^14}  {'converged 15cm':^14}"
        f"  {'lead 0.2s':^9}  {'lead 0.5s':^9}"
    )
    head2 = (
        f"{'config':{width}}    x   y   z all   10  15     n%  median      n%  median"
        f"    10  15    10  15"
    )
    lines = [head1, head2, "-" * len(head2)]
    for name, s in summary.items():
        cb, lead = s["coarse_box"], s["lead"]
        lines.append(
            f"{name:{width}}  {_pct(cb['x'])} {_pct(cb['y'])} {_pct(cb['z'])} {_pct(cb['all'])}"
            f"  {_pct(s['end_10cm'])} {_pct(s['end_15cm'])}"
            f"    {_pct(s['converged_10cm'])}    {_pct(s['convergence_10cm_median'])}"
            f"     {_pct(s['converged_15cm'])}    {_pct(s['convergence_15cm_median'])}"
            f"   {_pct(lead['0.2']['in_10cm'])} {_pct(lead['0.2']['in_15cm'])}"
            f"   {_pct(lead['0.5']['in_10cm'])} {_pct(lead['0.5']['in_15cm'])}"
        )
    return lines


def _timing_rows(summary: dict, width: int) -> list[str]:
    lines = [f"  {'config':{width}}  on time  early  late  never  median  withdrawn"]
    for name, s in summary.items():
        et = s["end_timing"]
        lag = "-" if et["lag_median_s"] is None else f"{et['lag_median_s']:+.2f} s"
        lines.append(f"  {name:{width}}  {_pct(et['on_time']):>7}  {_pct(et['early']):>5}  {_pct(et['late']):>4}"
                     f"  {_pct(et['never']):>5}  {lag:>6}  {_pct(et['withdrawn']):>9}")
    return lines


def _details(result: EvalResult, summary: dict) -> list[str]:
    """The spreads, what was fitted on what, the truth replays and the tracking figures."""
    lines = []
    for name, s in summary.items():
        if s["spread_coverage_90"] is not None:
            lines.append(f"{name}: its predicted 90 % region held the reference OTP in {100 * s['spread_coverage_90']:.1f} % of frames")
    by_count: dict[int, list[str]] = {}
    for name, n in result.trained_on.items():
        by_count.setdefault(n, []).append(name)
    for n, names in by_count.items():  # one line for configurations fitted on the same motions
        lines.append(f"{', '.join(names)}: fitted on {n} of these {result.n_motions} (by name), so "
                     f"{'its' if len(names) == 1 else 'their'} figures are optimistic; "
                     "scripts/eval_renders_cv.py scores learned on renders with models that did not see them")
    lines += _truth_replay_lines(result)
    tr = result.tracking
    if tr is not None:
        lines.append(
            f"tracking: {tr['frames']} frames, {tr['lost_frames']} lost, {tr.get('reported_hidden_frames', 0)} reported hidden "
            "(its position not fed to predictors), error median "
            f"{100 * tr['error_median_m']:.1f} cm, p95 {100 * tr['error_p95_m']:.1f} cm, "
            f"delay median {tr['delay_ms_median']:.2f} ms"
        )
        if tr.get("visible_frames"):
            lines.append(f"  hand in view: {tr['visible_frames']} frames, {tr['lost_visible_frames']} lost, "
                         f"{tr.get('visible_reported_hidden_frames', 0)} reported hidden")
            lines += _reason_lines(tr.get("visible_missed_reasons", {}))
        if tr.get("hidden_frames"):
            lines.append(f"  hand hidden: {tr['hidden_frames']} frames, {tr['hidden_tracked_frames']} reported tracked: "
                         f"{tr.get('hidden_tracked_near_frames', 0)} within 15 cm of the hand (part of it in view, mostly), "
                         "the others on something else")
            if starts := tr.get("hidden_tracked_starts"):
                lines.append("    those frames by how their run began: " + ", ".join(f"{n} {how}" for how, n in starts.items()))
        if tr.get("reach_error_median_m") is not None:
            lines.append(
                f"  last 1.0 s before the transfer: {tr['reach_frames']} frames, {tr['reach_lost_frames']} lost, "
                f"error median {100 * tr['reach_error_median_m']:.1f} cm, p95 {100 * tr['reach_error_p95_m']:.1f} cm, "
                f"{tr['reach_wrong_frames']} tracked more than 15 cm off"
            )
        if tr.get("body_error_median_m") is not None:
            lines.append(
                f"  chest: error median {100 * tr['body_error_median_m']:.1f} cm, p95 {100 * tr['body_error_p95_m']:.1f} cm"
            )
        per = {n: r for n, r in tr.get("recordings", {}).items() if r["error_median_m"] is not None}
        if len(per) > 1:  # which recordings track badly, worst first
            width = max(map(len, per))
            for n, r in sorted(per.items(), key=lambda kv: -kv[1]["error_median_m"]):
                lines.append(
                    f"  {n:{width}}  error median {100 * r['error_median_m']:5.1f} cm, p95 "
                    f"{100 * r['error_p95_m']:5.1f} cm, {r['lost_frames']}/{r['frames']} frames lost"
                )
    return lines


#: the reasons eval's text lists for the hand in view not tracked; the rest are summed up
TOP_REASONS = 5


def _reason_lines(reasons: dict[str, int]) -> list[str]:
    """The commonest reasons the tracker gave for the frames the hand was in view but not reported."""
    if not reasons:
        return []
    top = list(reasons.items())[:TOP_REASONS]
    lines = ["    why, by the tracker's reason (frames lost or reported hidden):"]
    lines += [f"    {n:6}  {why}" for why, n in top]
    if rest := list(reasons.values())[TOP_REASONS:]:
        lines.append(f"    {sum(rest):6}  ({len(rest)} other reasons)")
    return lines


#: the columns of the truth replays' table: (heading, the figure in a config's summary)
REPLAY_COLUMNS = (
    ("coarse", lambda s: s["coarse_box"]["all"]),
    ("end 10", lambda s: s["end_10cm"]), ("end 15", lambda s: s["end_15cm"]),
    ("0.2s 10", lambda s: s["lead"]["0.2"]["in_10cm"]), ("0.2s 15", lambda s: s["lead"]["0.2"]["in_15cm"]),
    ("0.5s 10", lambda s: s["lead"]["0.5"]["in_10cm"]), ("0.5s 15", lambda s: s["lead"]["0.5"]["in_15cm"]),
    ("conv 15", lambda s: s["convergence_15cm_median"]),
)


def truth_replay_rows(result: EvalResult) -> list[tuple[str, str, list[str]]]:
    """(config, inputs, each REPLAY_COLUMNS figure in %) for each configuration end to end and
    then replayed with the recordings' ground truth (``result.truth_replays``); [] without."""
    if not result.truth_replays:
        return []
    runs = [("end to end", result.scores)] + list(result.truth_replays.items())
    rows = []
    for config in result.configs:
        for name, per in runs:
            summary = summarize(per[config])
            rows.append((config, name, [_pct(f(summary)).strip() for _, f in REPLAY_COLUMNS]))
    return rows


def _truth_replay_lines(result: EvalResult) -> list[str]:
    rows = truth_replay_rows(result)
    if not rows:
        return []
    width = max(len(name) for _, name, _ in rows)
    cw = max(len(c) for c, _, _ in rows)
    lines = ["where the chain loses: the predictors replayed with the recordings' ground truth in place of "
             "the trackers' output (% of motions; conv 15: converged into 15 cm, median % of the movement)",
             f"  {'config':{cw}}  {'inputs':{width}}  " + "  ".join(h for h, _ in REPLAY_COLUMNS)]
    for config, name, values in rows:
        lines.append(f"  {config:{cw}}  {name:{width}}  " + "  ".join(f"{v:>{len(h)}}" for v, (h, _) in zip(values, REPLAY_COLUMNS)))
    return lines


def config_markdown(result: EvalResult) -> list[str]:
    """One Markdown table row per configuration of ``result`` (its pooled figures)."""
    pct = lambda v: _pct(v).strip()  # noqa: E731
    lines = ["| config | coarse box | end 10 / 15 cm | 0.2 s before 10 / 15 cm | 0.5 s before 10 / 15 cm "
             "| converged into 15 cm | ended on time / early / late / never | withdrawn and started again "
             "| 90 % region holds the OTP | fitted on |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in result.to_json()["configs"].items():
        lead, et = s["lead"], s["end_timing"]
        region = "" if s["spread_coverage_90"] is None else f"{100 * s['spread_coverage_90']:.1f} % of frames"
        lines.append(f"| `{name}` | {pct(s['coarse_box']['all'])} | {pct(s['end_10cm'])} / {pct(s['end_15cm'])} "
                     f"| {pct(lead['0.2']['in_10cm'])} / {pct(lead['0.2']['in_15cm'])} "
                     f"| {pct(lead['0.5']['in_10cm'])} / {pct(lead['0.5']['in_15cm'])} | {pct(s['convergence_15cm_median'])} "
                     f"| {pct(et['on_time'])} / {pct(et['early'])} / {pct(et['late'])} / {pct(et['never'])} "
                     f"| {pct(et['withdrawn'])} | {region} "
                     f"| {result.trained_on.get(name, 0) or ''} |")
    return lines


def folders_markdown(result: EvalResult) -> list[str]:
    """For a run over two folders or more: a heading line and a table per folder (walk-by and
    hesitant motions apart); nothing otherwise."""
    lines = []
    for folder, group in result.by_folder().items():
        lines += ["", f"`{folder}`: {group.n_motions} motions ({group.n_skipped} skipped as invalid).", "",
                  *config_markdown(group)]
    return lines


def format_markdown(result: EvalResult, command: str) -> str:
    """The eval's figures as Markdown tables (for docs/results.md): one row per configuration,
    headed by the ``command`` that produced them, so every figure in the docs names its source;
    then, for a run over two folders or more, one table per folder."""
    lines = [f"`{command}`: {result.n_motions} motions ({result.n_skipped} skipped as invalid); % of motions, "
             "convergence as the median % of the movement (never = 100).", "", *config_markdown(result)]
    lines += folders_markdown(result)
    rows = truth_replay_rows(result)
    if rows:
        lines += ["", "Where the chain loses: each configuration replayed with the recordings' ground truth in place of the "
                  "trackers' output.", "",
                  "| config | inputs | " + " | ".join(h for h, _ in REPLAY_COLUMNS) + " |",
                  "|---|---|" + "---|" * len(REPLAY_COLUMNS)]
        lines += [f"| `{c}` | {inputs} | " + " | ".join(values) + " |" for c, inputs, values in rows]
    tr = result.tracking
    if tr is not None:
        lines += ["", f"Tracking: {tr['frames']} frames, {tr['lost_frames']} lost; hand error median "
                      f"{100 * tr['error_median_m']:.1f} cm, p95 {100 * tr['error_p95_m']:.1f} cm; delay median "
                      f"{tr['delay_ms_median']:.2f} ms."]
        if tr.get("visible_frames"):
            lines[-1] += (f" Hand in view: {tr['visible_frames']} frames, {tr['lost_visible_frames']} lost "
                          f"({_share(tr['lost_visible_frames'], tr['visible_frames'])}), "
                          f"{tr.get('visible_reported_hidden_frames', 0)} reported hidden.")
            if reasons := list(tr.get("visible_missed_reasons", {}).items())[:3]:
                lines[-1] += (" The tracker's commonest reasons with the hand in view: "
                              + "; ".join(f"\u201c{why}\u201d ({n} frames)" for why, n in reasons) + ".")
        if tr.get("hidden_frames"):
            lines[-1] += (f" Hand hidden: {tr['hidden_frames']} frames, {tr['hidden_tracked_frames']} reported tracked "
                          f"({_share(tr['hidden_tracked_frames'], tr['hidden_frames'])}; "
                          f"{tr.get('hidden_tracked_near_frames', 0)} of them within 15 cm of the hand).")
            if starts := tr.get("hidden_tracked_starts"):
                lines[-1] += " Those frames by how their run began: " + ", ".join(f"{how} ({n})" for how, n in starts.items())
                lines[-1] += "."
        if tr.get("reach_error_median_m") is not None:
            lines[-1] += (f" Last second before the transfer: error median {100 * tr['reach_error_median_m']:.1f} cm, "
                          f"p95 {100 * tr['reach_error_p95_m']:.1f} cm, {tr['reach_wrong_frames']} of "
                          f"{tr['reach_frames']} frames tracked more than 15 cm off.")
    return "\n".join(lines) + "\n"


def _share(part: int, whole: int) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "-"


CSV_FIELDS = [
    "name", "config", "t0", "end_time", "end_lag_s", "end_error_x", "end_error_y", "end_error_z",
    "max_error_x", "max_error_y", "max_error_z", "in_coarse", "end_10cm", "end_15cm",
    "convergence_10cm", "convergence_15cm",
    "lead_0.2_in_10cm", "lead_0.2_in_15cm", "lead_0.5_in_10cm", "lead_0.5_in_15cm",
]


def format_csv(result: EvalResult) -> str:
    """One row per motion and configuration; errors in m, empty where undefined."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()

    def num(v):
        return "" if v is None else f"{v:.4f}"

    for name in result.configs:
        for s in result.scores[name]:
            row = {
                "name": s.name, "config": s.config, "t0": num(s.t0), "end_time": num(s.end_time), "end_lag_s": num(s.end_lag_s),
                "in_coarse": int(s.in_coarse), "end_10cm": int(s.end_inside(0.10)),
                "end_15cm": int(s.end_inside(0.15)),
                "convergence_10cm": num(s.convergence[0.10]), "convergence_15cm": num(s.convergence[0.15]),
            }
            for i, axis in enumerate("xyz"):
                row[f"end_error_{axis}"] = "" if s.end_error is None else num(s.end_error[i])
                row[f"max_error_{axis}"] = "" if s.max_error is None else num(s.max_error[i])
            for L, boxes in s.lead.items():
                for b, inside in boxes.items():
                    row[f"lead_{L:g}_in_{round(b * 100)}cm"] = int(inside)
            writer.writerow(row)
    return buf.getvalue()
