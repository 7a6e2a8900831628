"""A report's own predictions beside a re-run's: what a change did, at a glance.

A re-run of a report (an .rrd otpviz wrote) copies every entity of the report's configurations
(OTPs, 90 % regions, boxes, error and weight plots, time to the transfer, phases) into the new
recording under ``<name> (report)``, on the same timelines, so that the report's ``paper`` and
the re-run's ``paper:peak_drop_ratio=0.7`` sit side by side.
"""

from __future__ import annotations

from pathlib import Path

import rerun as rr

from otpviz.sources.recorded import Recorded

#: the name a report's configuration gets beside the re-run's
REPORT_SUFFIX = " (report)"
#: where a configuration's entities sit: its escaped name is the path part after one of these
CONFIG_ROOTS = ("/world/otp/", "/plots/error/", "/plots/weight/", "/plots/time_to_transfer/", "/states/predictor/")


def beside_names(recorded: Recorded) -> list[str]:
    """The names a report's configurations take beside a re-run ([] for a recording)."""
    return [name + REPORT_SUFFIX for name in recorded.report_configs]


def copy_report_predictions(report: Path, names: list[str], rec: rr.RecordingStream) -> int:
    """Send the chunks of the configurations ``names`` of ``report`` into ``rec`` under their
    names beside a re-run; returns the number of chunks sent."""
    from rerun.chunk import RrdReader

    renamed = {rr.escape_entity_path_part(n): rr.escape_entity_path_part(n + REPORT_SUFFIX) for n in names}
    chunks = []
    for chunk in RrdReader(str(report)).stream():
        path = chunk.entity_path
        root = next((r for r in CONFIG_ROOTS if path.startswith(r)), None)
        if root is None:
            continue
        part, slash, rest = path[len(root):].partition("/")
        if part in renamed:
            chunks.append(chunk.with_entity_path(f"{root}{renamed[part]}{slash}{rest}"))
    if chunks:
        rec.send_chunks(chunks)
    return len(chunks)
