"""The default Rerun layout, declared in one place and saved into every recording."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb


def default_blueprint(configs: list[str], time_to_transfer: bool = False, live: bool = False) -> rrb.Blueprint:
    """3D scene (depth cloud, hand, body, OTPs, boxes); the phases of each predictor, the tracker
    and the body as state timelines; depth and color; error, weight, speed and delay plots (and the
    estimated time to the transfer, where a configuration makes one: ``time_to_transfer``; the
    frames a live session lost before tracking and logged thinned: ``live``); the event log. The
    time panel starts paused on the ``frame`` timeline."""
    parts = [rr.escape_entity_path_part(c) for c in configs]  # fix+lin+tf is not a plain path part
    # the 3D view shows the first configuration's OTPs and boxes; the others are a click away
    scene = rrb.Spatial3DView(
        name=f"scene (robot frame), OTPs of {configs[0]}",
        origin="world",
        contents=["+ /world/**", *[f"- /world/otp/{p}/**" for p in parts[1:]]],
        # from behind and above the robot's right shoulder, looking at the space between the two
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, position=(0.9, -0.2, 1.5), look_target=(0.0, 0.6, 1.0), eye_up=(0.0, 0.0, 1.0)
        ),
    )
    timing = [rrb.TimeSeriesView(name="time to the transfer (s)", origin="plots/time_to_transfer",
                                 plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop))] if time_to_transfer else []
    if live:
        timing.append(rrb.TimeSeriesView(name="frames lost, thinned", origin="plots/frames",
                                         plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftTop)))
    error_views = [
        rrb.TimeSeriesView(name=f"|error| {c} (m)", origin=f"plots/error/{p}") for c, p in zip(configs, parts)
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                scene,
                rrb.StateTimelineView(name="phases: predictors, tracker, body, truth", origin="states"),
                rrb.TextLogView(name="events", origin="events"),
                row_shares=[5, 3, 1],
            ),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial2DView(name="depth", origin="world/camera", contents=["+ /world/camera/depth"]),
                    rrb.Spatial2DView(name="color", origin="world/color_camera"),
                ),
                rrb.Tabs(*error_views, active_tab=0),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="weight W", origin="plots/weight"),
                    rrb.TimeSeriesView(name="hand speed (m/s)", origin="plots/speed"),
                    rrb.TimeSeriesView(name="tracking delay (ms)", origin="plots/delay_ms"),
                    *timing,
                    column_shares=[1, 1, 1, *[2] * len(timing)],
                ),
                row_shares=[2, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="frame", play_state="paused", expanded=True),
        rrb.SelectionPanel(expanded=False),
        rrb.BlueprintPanel(expanded=False),
        collapse_panels=False,
    )
