"""What a recording shows and how it opens: its application id, the phases' names, the viewer's
layout (the blueprint), the colours and which events are warnings."""

from __future__ import annotations

from typing import Any

from gcs.battery import Phase

APPLICATION_ID = "gcs"
PHASE_NAMES = [phase.label for phase in Phase]  # fleet/state "phase" holds indices into this

TRAIL_S = 10.0  # seconds of each UAV's past positions the map shows
TRAIL_EVERY = 5  # ticks between two trail points (and two moves of the density's ellipses)


def run_blueprint() -> Any:
    """The layout every recording opens with: the map on the left (region, cells, density,
    UAVs with their trails, centroids, USV), and on the right the tracking errors, how many
    UAVs cover, their states of charge, and the events."""
    import rerun.blueprint as rrb

    trail = rrb.VisibleTimeRange(
        "sim_time",
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(
                origin="map", name="Map (m, ENU)", overrides={"map/trails": [rrb.VisibleTimeRanges(trail)]}
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="fleet/tracking_error", name="Tracking error |p - c| (m)"),
                rrb.TimeSeriesView(
                    origin="fleet", contents=["fleet/covering", "fleet/airborne"], name="UAVs covering, airborne"
                ),
                rrb.TimeSeriesView(origin="fleet/battery", name="State of charge"),
                rrb.TextLogView(origin="events", name="Events"),
                row_shares=[3, 1.5, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=True,
    )


# Colours: UAVs black, centroids red, the USV blue, the region blue (the paper's Fig. 3).
UAV_COLOR = (20, 20, 20)
CENTROID_COLOR = (220, 30, 30)
USV_COLOR = (30, 90, 220)
REGION_COLOR = (40, 110, 230)
DENSITY_COLOR = (120, 160, 230)
CELL_PALETTE = [  # one colour per UAV's cell (tab10)
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


WARN_EVENTS = (
    "region_repaired",
    "lost",
    "late_ticks",
    "recording_dropped",
    "latency",
    "restarted",
    "grounded",
    "telemetry_rejected",
)  # shown as warnings in the log
