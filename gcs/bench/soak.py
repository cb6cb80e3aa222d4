"""``gcs bench soak``: a long watch on the in-process mock, its memory sampled as it goes.

A ground station runs for hours: whatever it keeps per tick must be bounded or flat. This flies
a fleet file (by default the endurance watch, soc scheduler, every UAV the ``arducopter``
profile under model_based) for hours of mission and samples the process's resident memory
(RSS, from /proc) every few minutes of mission, with the recording written as in any run.
"""

from __future__ import annotations

import io
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from gcs.config import load_fleet
from gcs.mission import TickRecord
from gcs.run import RunOptions, run_fleet

SOAK_SET = ("sim.vehicle=arducopter", "controller.kind=model_based", "controller.k=null")


def rss_mib() -> float:
    """The resident memory of this process now, MiB (Linux /proc; NaN elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def rss_slope_mib_per_h(samples: list[dict[str, float]], from_t_s: float) -> float | None:
    """The least-squares slope of RSS over mission time from ``from_t_s`` on, MiB per hour of
    mission: what a longer run would add (None with fewer than three samples there)."""
    late = [(s["t_s"], s["rss_mib"]) for s in samples if s["t_s"] >= from_t_s]
    if len(late) < 3:
        return None
    t, rss = np.array(late).T
    return round(float(np.polyfit(t / 3600.0, rss, 1)[0]), 2)


def bench_soak(fleet: Path, hours: float, every_s: float, overrides: list[str], json_out: Path | None) -> int:
    """Fly ``hours`` of mission; print and return RSS every ``every_s`` of mission."""
    config = load_fleet(fleet, [*SOAK_SET, f"run.duration={hours * 3600.0:g}", *overrides])
    samples: list[dict[str, float]] = []
    started = time.perf_counter()
    next_at = [0.0]

    def sample(record: TickRecord) -> None:
        if record.t + 1e-9 >= next_at[0]:
            next_at[0] += every_s
            samples.append({"t_s": round(record.t, 3), "wall_s": round(time.perf_counter() - started, 3),
                            "rss_mib": round(rss_mib(), 2)})  # fmt: skip
            print(f"  {record.t / 60:7.1f} min   RSS {samples[-1]['rss_mib']:8.1f} MiB", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "soak.rrd"
        options = RunOptions(mock=True, rrd=rrd, quiet=True, source=str(fleet))
        summary, status = run_fleet(config, options, out=io.StringIO(), on_tick=sample)
        size = rrd.stat().st_size
    after_warm = [s["rss_mib"] for s in samples if s["t_s"] >= 600.0] or [s["rss_mib"] for s in samples]
    result: dict[str, Any] = {
        "fleet": str(fleet),
        "overrides": [*SOAK_SET, *overrides],
        "hours": hours,
        "ticks": summary["ticks"],
        "wall_time_s": summary["wall_time_s"],
        "recording_mib": round(size / 2**20, 2),
        "rss_mib": samples,
        "rss_growth_after_10_min_mib": round(max(after_warm) - min(after_warm), 2) if after_warm else None,
        "rss_slope_second_half_mib_per_h": rss_slope_mib_per_h(samples, hours * 1800.0),
        "tracking_error_m": summary["tracking_error_m"],
        "covering": summary["covering"],
        "battery": {k: summary["battery"].get(k) for k in ("policy", "min_soc_airborne", "critical")},
    }
    print(
        f"gcs bench soak: {hours:g} h of mission in {summary['wall_time_s']:.0f} s,"
        f" RSS {samples[0]['rss_mib']:.0f} -> {samples[-1]['rss_mib']:.0f} MiB"
        f" (from 10 min on: {result['rss_growth_after_10_min_mib']} MiB of growth;"
        f" over the second half: {result['rss_slope_second_half_mib_per_h']} MiB/h),"
        f" recording {result['recording_mib']} MiB"
    )
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    return status
