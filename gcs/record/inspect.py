"""``gcs inspect``: the run summary, recomputed from a recording alone."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from gcs.record.reader import read_run
from gcs.record.summary import RunArrays, summarize


def inspect_recording(path: str | Path) -> dict[str, Any]:
    """The same summary ``gcs run`` printed, from the per-tick values in the recording."""
    run = read_run(path)
    info, state = run.info, run.state
    arrays = RunArrays(
        t=run.t,
        covering=state["covering"].astype(bool),
        airborne=state["airborne"].astype(bool),
        error=state["error"].astype(float),
        position=np.stack([state["x"], state["y"]], axis=2).astype(float),
        command_speed=state["command_speed"].astype(float),
        inside=state["inside"].astype(bool),
        coverage_cost=run.coverage_cost,
        soc=state["soc"].astype(float) if "soc" in state else np.full(state["x"].shape, np.nan),
        altitude=state["altitude"].astype(float) if "altitude" in state else None,
        phase=state["phase"].astype(np.int64) if "phase" in state else None,
        fence_out=state["fence_out"].astype(float) if "fence_out" in state else None,
        band_out=state["band_out"].astype(float) if "band_out" in state else None,
    )
    wall = float(run.end["wall_time_s"]) if "wall_time_s" in run.end else run.wall_span_s
    summary = summarize(
        arrays,
        float(info["settle_s"]),
        float(info["dt"]),
        float(info.get("arrival_m", 5.0)),
        float(info.get("min_separation_m", 5.0)),
        ids=list(info["uavs"]),
        mode=info.get("mode"),
        controller=info.get("controller"),
        uavs=len(info["uavs"]),
        events=[e.as_dict() for e in run.events],
        wall_time_s=wall,
        rrd=str(path),
        interrupted=bool(run.end.get("interrupted", not run.end)),
        late_ticks=run.end.get("late_ticks"),
        skipped_ticks=run.end.get("skipped_ticks"),
        battery_base=json.loads(info["battery_base"]) if info.get("battery_base") else None,
        fence=json.loads(info["fence"]) if info.get("fence") else None,
    )
    if run.end.get("links"):  # over MAVLink: what the links dropped, as the run's summary said
        summary["links"] = json.loads(run.end["links"])
    return summary
