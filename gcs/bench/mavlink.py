"""``gcs bench mavlink``: how many MAVLink mock vehicles one gcs serves in time."""

from __future__ import annotations

import io
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission import TickRecord
from gcs.run import RunOptions, run_fleet


def _percentiles_ms(values: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    at = {"p50": 50, "p99": 99, "max": 100}
    return {name: float(np.percentile(values, at[name]) * 1e3) for name in names}


def _mavlink_fleet(n: int, rate_hz: float, duration: float, per_endpoint: int) -> dict[str, Any]:
    """A fleet file for n MAVLink mock vehicles, per_endpoint of them sharing each UDP port."""
    import socket

    side = int(np.ceil(np.sqrt(n)))
    spacing = 40.0
    extent = spacing * (side + 1)
    ports: list[int] = []
    uavs = []
    for i in range(n):
        if i % per_endpoint == 0:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("127.0.0.1", 0))
                ports.append(s.getsockname()[1])
        uavs.append(
            {
                "id": f"uav{i + 1}",
                "start": [spacing * (1 + i % side), spacing * (1 + i // side)],
                "autopilot": "px4" if i % 2 else "ardupilot",
                "endpoint": f"udpin:127.0.0.1:{ports[-1]}",
                "sysid": i % 250 + 1,
                "altitude": 10.0,
            }
        )
    return {
        "region": {"polygon": [[0, 0], [extent, 0], [extent, extent], [0, extent]], "vertex_speed": [0.0, 0.0]},
        "density": {"sigma": [extent / 4, extent / 4]},
        "usv": {"start": [extent / 2, extent / 2], "velocity": [0.0, 0.0]},
        "controller": {"kind": "proportional", "k": 0.5},
        "run": {"duration": duration, "rate_hz": rate_hz},
        "mavlink": {"telemetry_hz": rate_hz, "ready_timeout_s": 120.0},
        "sim": {"vehicle": "ideal", "fast": True, "climb_rate": 20.0, "physics_hz": rate_hz},
        "uav_defaults": {"max_speed": 5.0},
        "uavs": uavs,
    }


def bench_mavlink(counts: list[int], rate_hz: float, duration: float, per_endpoint: int, json_out: Path | None) -> int:
    """How many MAVLink mock vehicles one gcs serves at rate_hz with the period's p99 within 10 %."""
    import os
    import signal
    import subprocess
    import sys

    import yaml

    from gcs.config import validate

    nominal = 1.0 / rate_hz
    rows = []
    for n in counts:
        data = _mavlink_fleet(n, rate_hz, duration, per_endpoint)
        with tempfile.TemporaryDirectory() as tmp:
            fleet = Path(tmp) / "fleet.yaml"
            fleet.write_text(yaml.safe_dump(data))
            env = dict(os.environ, RERUN_ANALYTICS="0")
            command = [sys.executable, "-m", "gcs.cli", "sim", "--fleet", str(fleet), "--fast", "--quiet"]
            sim = subprocess.Popen(command, env=env)
            starts: list[float] = []
            tick_s: list[float] = []

            def clock(record: TickRecord, starts: list[float] = starts, tick_s: list[float] = tick_s) -> None:
                starts.append(record.started)
                tick_s.append(record.tick_s)

            try:
                config = validate(data, str(fleet))
                summary, _ = run_fleet(
                    config,
                    RunOptions(mock=False, rrd=Path(tmp) / "b.rrd", quiet=True, source=str(fleet)),
                    out=io.StringIO(),
                    on_tick=clock,
                )
            finally:
                sim.send_signal(signal.SIGINT)
                sim.wait(timeout=30)
        periods = np.diff(starts)  # between tick starts: the loop's period
        sends = np.diff(np.array(starts) + np.array(tick_s))  # between the ticks' setpoints
        lost = sum(1 for e in summary["events"] if e["kind"] == "lost")
        row = {
            "vehicles": n,
            "endpoints": -(-n // per_endpoint),
            "period_ms": _percentiles_ms(periods, ("p50", "p99", "max")),
            "tick_compute_ms": _percentiles_ms(np.array(tick_s), ("p50", "p99")),
            "setpoint_interval_ms": _percentiles_ms(sends, ("p50", "p99")),
            "lost": lost,
        }
        row["ok"] = row["period_ms"]["p99"] <= 1.1 * nominal * 1e3 and lost == 0
        rows.append(row)
        period, compute, sends_ms = row["period_ms"], row["tick_compute_ms"], row["setpoint_interval_ms"]
        print(
            f"  {n:4d} vehicles on {row['endpoints']} endpoints: period p50 {period['p50']:.1f} ms,"
            f" p99 {period['p99']:.1f} ms, max {period['max']:.1f} ms (nominal {nominal * 1e3:.0f});"
            f" tick compute p50 {compute['p50']:.1f} ms, p99 {compute['p99']:.1f} ms,"
            f" setpoints every {sends_ms['p50']:.1f} ms (p99 {sends_ms['p99']:.1f}); lost {lost}"
            f"  {'ok' if row['ok'] else 'OVER'}",
            flush=True,
        )
    served = max((r["vehicles"] for r in rows if r["ok"]), default=0)
    print(f"gcs bench mavlink: {served} vehicles served at {rate_hz:g} Hz with the period's p99 within 10 %")
    if json_out is not None:
        result = {
            "rate_hz": rate_hz,
            "duration_s": duration,
            "per_endpoint": per_endpoint,
            "rows": rows,
            "served": served,
        }
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    return 0
