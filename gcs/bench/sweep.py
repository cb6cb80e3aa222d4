"""``gcs bench sweep``: what Dask buys a sweep on this machine.

The same runs (the paper's case, shortened, seeds 0..N-1) one after another in this process,
then on LocalClusters of 1, 2, ... and all cores: runs per minute, the speed-up against the
sequential runs (where it stops growing), and Dask's overhead per run (a one-worker cluster
against the same runs in process). A cluster's start-up is timed apart: a sweep pays it once.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

from gcs.config import load_fleet
from gcs.study.sweep import ERROR_COLUMN, run_point

ROOT = Path(__file__).resolve().parents[2]  # the repository: gcs/bench/ is two below it


def _configs(fleet: Path, runs: int, duration: float, overrides: list[str]) -> list[Any]:
    return [load_fleet(fleet, [*overrides, f"run.duration={duration}", f"run.seed={seed}"]) for seed in range(runs)]


def bench_sweep(
    fleet: Path | None, runs: int, duration: float, overrides: list[str], cores: list[int] | None, json_out: Path | None
) -> int:
    from distributed import Client, LocalCluster, wait

    fleet = fleet or ROOT / "fleet.yaml"
    configs = _configs(fleet, runs, duration, overrides)
    all_cores = os.cpu_count() or 1
    counts = sorted(set(cores or [1, 2, all_cores]))
    print(f"gcs bench sweep: {runs} runs of {fleet.name}, {duration:g} s each; {all_cores} cores here", flush=True)

    started = time.perf_counter()
    for config in configs:
        row = run_point(config, {}, 0, 3600.0)
        if row[ERROR_COLUMN] is not None:
            raise RuntimeError(f"a run failed: {row[ERROR_COLUMN]}")
    sequential_s = time.perf_counter() - started
    per_run_s = sequential_s / runs
    print(
        f"  one process, one after another: {sequential_s:7.2f} s  {60.0 * runs / sequential_s:7.1f} runs/min",
        flush=True,
    )

    results: dict[str, Any] = {
        "runs": runs,
        "duration_s": duration,
        "cores": all_cores,
        "sequential_s": round(sequential_s, 3),
        "sequential_runs_per_min": round(60.0 * runs / sequential_s, 2),
        "run_s": round(per_run_s, 4),
        "clusters": [],
    }
    for workers in counts:
        up = time.perf_counter()
        with (
            LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            client.run(lambda: __import__("gcs.run"))  # the imports are the start-up's, not the runs'
            startup_s = time.perf_counter() - up
            began = time.perf_counter()
            futures = [client.submit(run_point, config, {}, 0, 3600.0, pure=False) for config in configs]
            wait(futures)
            failed = sum(1 for f in futures if f.result()[ERROR_COLUMN] is not None)
            took = time.perf_counter() - began
        entry = {
            "workers": workers,
            "startup_s": round(startup_s, 3),
            "wall_s": round(took, 3),
            "runs_per_min": round(60.0 * runs / took, 2),
            "speedup": round(sequential_s / took, 3),
            "failed": failed,
        }
        if workers == 1:  # what Dask adds to each run: scheduling, sending the config, the result back
            entry["overhead_per_run_s"] = round((took - sequential_s) / runs, 4)
            entry["overhead_share"] = round((took - sequential_s) / sequential_s, 4)
        results["clusters"].append(entry)
        extra = f"  overhead {entry['overhead_per_run_s'] * 1000:+.1f} ms/run" if workers == 1 else ""
        label = f"{workers} worker{'s' if workers > 1 else ''}"
        print(
            f"  Dask, {label}: {took:7.2f} s  {entry['runs_per_min']:7.1f} runs/min"
            f"  x{entry['speedup']:.2f}  (cluster start {startup_s:.1f} s){extra}",
            flush=True,
        )
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(results, indent=2) + "\n")
    return 0
