"""``gcs bench``: benchmarks, measured here, reported for docs/performance.md."""

from __future__ import annotations

import io
import json
import platform
import resource
import statistics
import tempfile
from pathlib import Path
from typing import Any

from gcs.config import load_fleet
from gcs.fleet import TickRecord
from gcs.runner import RunOptions, run_fleet


def bench_run(fleet: Path, repeat: int, overrides: list[str], json_out: Path | None) -> int:
    """Time whole mock runs of a fleet file, recording included; report the median."""
    config = load_fleet(fleet, overrides)
    walls: list[float] = []
    sizes: list[int] = []
    cvt_ms: list[float] = []
    tick_ms: list[float] = []
    summary: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(max(1, repeat)):
            rrd = Path(tmp) / f"bench{i}.rrd"
            spent = {"cvt": 0.0, "tick": 0.0}

            def clock(record: TickRecord, spent: dict[str, float] = spent) -> None:
                spent["cvt"] += record.cvt_s
                spent["tick"] += record.tick_s

            options = RunOptions(mock=True, rrd=rrd, quiet=True, source=str(fleet))
            summary, _ = run_fleet(config, options, out=io.StringIO(), on_tick=clock)
            walls.append(summary["wall_time_s"])
            sizes.append(rrd.stat().st_size)
            cvt_ms.append(1e3 * spent["cvt"] / summary["ticks"])
            tick_ms.append(1e3 * spent["tick"] / summary["ticks"])
    wall = statistics.median(walls)
    per_tick = 1e3 * wall / summary["ticks"]
    breakdown = {
        "coverage_step": statistics.median(cvt_ms),
        "rest_of_tick": statistics.median(tick_ms) - statistics.median(cvt_ms),
        "outside_tick": per_tick - statistics.median(tick_ms),
    }
    result = {
        "fleet": str(fleet),
        "overrides": overrides,
        "repeat": len(walls),
        "sim_time_s": summary["sim_time_s"],
        "ticks": summary["ticks"],
        "uavs": summary["uavs"],
        "wall_time_s": {"median": wall, "min": min(walls), "max": max(walls)},
        "real_time_factor": summary["sim_time_s"] / wall,
        "ms_per_tick": per_tick,
        "ms_per_tick_breakdown": breakdown,
        "recording_bytes": statistics.median(sizes),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine": f"{platform.machine()} {platform.python_implementation()} {platform.python_version()}",
    }
    print(
        f"gcs bench run: {fleet} ({summary['uavs']} UAVs, {summary['ticks']} ticks,"
        f" {summary['sim_time_s']:.0f} s simulated)\n"
        f"  wall time median {wall:.3f} s (min {min(walls):.3f}, max {max(walls):.3f}) over {len(walls)} runs\n"
        f"  {result['real_time_factor']:.1f}x real time, {per_tick:.3f} ms per tick, recording included:\n"
        f"    coverage step {breakdown['coverage_step']:.3f} ms, rest of the tick {breakdown['rest_of_tick']:.3f} ms,"
        f" recording + plant + loop {breakdown['outside_tick']:.3f} ms\n"
        f"  recording {result['recording_bytes'] / 1e6:.1f} MB, peak RSS {result['peak_rss_mib']:.0f} MiB"
    )
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    return 0
