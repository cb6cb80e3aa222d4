"""``gcs bench run``: whole mock runs timed, without and with a recording, against a baseline commit."""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from gcs.config import ConfigError, load_fleet

# One checkout's runs, for `gcs bench run`: self-contained (it also runs against an older commit's
# code, with --baseline), so it uses only what every commit has: load_fleet, RunOptions, run_fleet
# (from gcs.run, or gcs.runner before the packages by role).
# argv: fleet, overrides (JSON), repeat. Prints one JSON line: per kind ("plain", "recorded"),
# the wall time of each run in seconds, and the runs' ticks and simulated seconds.
RUNS_SCRIPT = r"""
import io, json, sys, tempfile, time
from pathlib import Path
from gcs.config import load_fleet
try:
    from gcs.run import RunOptions, run_fleet
except ImportError:  # a commit from before gcs.run
    from gcs.runner import RunOptions, run_fleet

fleet, overrides, repeat = Path(sys.argv[1]), json.loads(sys.argv[2]), int(sys.argv[3])
config = load_fleet(fleet, overrides)


def options(record, rrd, duration=None):
    try:
        return RunOptions(mock=True, quiet=True, rrd=rrd, source=str(fleet), record=record, duration=duration)
    except TypeError:  # a commit from before RunOptions.record: its runs always record
        return None if not record else RunOptions(mock=True, quiet=True, rrd=rrd, source=str(fleet), duration=duration)


out = {"plain": [], "recorded": [], "ticks": 0, "sim_time_s": 0.0, "recording_bytes": 0, "settled_rms": None}
with tempfile.TemporaryDirectory() as tmp:
    rrd = Path(tmp) / "bench.rrd"
    run_fleet(config, options(True, rrd, 1.0), out=io.StringIO())  # warm: imports, caches, compiled code
    for _ in range(repeat):
        for kind, record in (("plain", False), ("recorded", True)):
            chosen = options(record, rrd)
            if chosen is None:
                continue
            spent = {"cvt": 0.0, "tick": 0.0}

            def clock(record, spent=spent):
                spent["cvt"] += record.cvt_s
                spent["tick"] += record.tick_s

            started = time.perf_counter()
            summary, _ = run_fleet(config, chosen, out=io.StringIO(), on_tick=clock)
            out[kind].append(time.perf_counter() - started)
            out.setdefault(kind + "_cvt_s", []).append(spent["cvt"])
            out.setdefault(kind + "_tick_s", []).append(spent["tick"])
            out["ticks"], out["sim_time_s"] = summary["ticks"], summary["sim_time_s"]
            out["settled_rms"] = summary["tracking_error_m"]["settled_rms"]
            if record:
                out["recording_bytes"] = rrd.stat().st_size
print(json.dumps(out))
"""


def bench_run(
    fleet: Path, repeat: int, overrides: list[str], json_out: Path | None, baseline: str | None = None
) -> int:
    """Time whole mock runs of a fleet file, without a recording and with one, alternated; with
    ``baseline`` (a git revision) also that commit's code, alternated with this one's in the same
    minutes (this machine's speed moves by more than most changes do). Medians are reported."""
    load_fleet(fleet, overrides)  # a bad file or --set: one clear error, before anything runs
    fleet = fleet.resolve()
    here = Path(__file__).resolve().parents[2]
    variants = {"this checkout": here}
    with tempfile.TemporaryDirectory() as tmp:
        if baseline is not None:
            variants[f"baseline {baseline}"] = _worktree(here, baseline, Path(tmp) / "baseline")
        runs: dict[str, list[dict[str, Any]]] = {name: [] for name in variants}
        try:
            for _ in range(max(1, repeat)):
                for name, root in variants.items():
                    runs[name].append(_runs_of(root, fleet, overrides))
        finally:
            if baseline is not None:
                subprocess.run(
                    ["git", "-C", str(here), "worktree", "remove", "--force", str(Path(tmp) / "baseline")],
                    capture_output=True,
                    check=False,
                )
    results = {name: _medians(found) for name, found in runs.items()}
    first = runs["this checkout"][0]
    result = {
        "fleet": str(fleet),
        "overrides": overrides,
        "repeat": max(1, repeat),
        "sim_time_s": first["sim_time_s"],
        "ticks": first["ticks"],
        "variants": results,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
        "machine": f"{platform.machine()} {platform.python_implementation()} {platform.python_version()}",
    }
    print(
        f"gcs bench run: {fleet.name} ({first['ticks']} ticks, {first['sim_time_s']:.0f} s simulated),"
        f" {max(1, repeat)} runs of each, alternated; medians (and the best run: this machine's speed moves"
        " from minute to minute, and the best is the least disturbed)"
    )
    for name, r in results.items():
        plain, recorded = r.get("plain"), r.get("recorded")
        line = f"  {name}:"
        if plain:
            line += (
                f" no recording {plain['ms_per_tick']:.3f} ms a tick ({plain['real_time_factor']:.1f}x real time;"
                f" best {plain['best_ms_per_tick']:.3f} ms, {plain['best_real_time_factor']:.1f}x);"
            )
        if recorded:
            line += (
                f" recording {recorded['ms_per_tick']:.3f} ms ({recorded['real_time_factor']:.1f}x;"
                f" best {recorded['best_ms_per_tick']:.3f} ms, {recorded['best_real_time_factor']:.1f}x)"
            )
        if plain and recorded:
            line += (
                f", +{100 * r['recording_cost']:.0f} % (best against best +{100 * r['best_recording_cost']:.0f} %;"
                f" each round's pair, median +{100 * r['paired_recording_cost']:.0f} %)"
            )
        print(line)
        if plain:
            print(
                f"    a tick without recording: coverage step {plain['coverage_step_ms']:.3f} ms, rest of the tick"
                f" {plain['rest_of_tick_ms']:.3f} ms, plant + loop {plain['outside_tick_ms']:.3f} ms"
            )
    if baseline is not None:
        now, then = results["this checkout"], results[f"baseline {baseline}"]
        for kind in ("plain", "recorded"):
            if kind in now and kind in then:
                label = "without a recording" if kind == "plain" else "with a recording"
                print(f"  {then[kind]['ms_per_tick'] / now[kind]['ms_per_tick']:.2f}x faster than {baseline} {label}")
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


def _worktree(repo: Path, revision: str, where: Path) -> Path:
    """A checkout of ``revision`` of the repository holding this package, at ``where``."""
    done = subprocess.run(
        ["git", "-C", str(repo), "worktree", "add", "--detach", str(where), revision], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise ConfigError(
            "--baseline", revision, f"needs a commit of the git checkout at {repo}: {done.stderr.strip()}"
        )
    return where


def _runs_of(root: Path, fleet: Path, overrides: list[str]) -> dict[str, Any]:
    """One round of runs (without and with a recording) of the code at ``root``, in a process of its own."""
    env = {**os.environ, "PYTHONPATH": str(root), "RERUN_ANALYTICS": os.environ.get("RERUN_ANALYTICS", "0")}
    done = subprocess.run(
        [sys.executable, "-c", RUNS_SCRIPT, str(fleet), json.dumps(overrides), "1"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise RuntimeError(f"the runs of {root} failed:\n{done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _medians(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    ticks, sim = rounds[0]["ticks"], rounds[0]["sim_time_s"]
    out: dict[str, Any] = {"settled_rms": rounds[0]["settled_rms"], "recording_bytes": rounds[0]["recording_bytes"]}
    for kind in ("plain", "recorded"):
        walls = [w for r in rounds for w in r[kind]]
        if not walls:
            continue
        wall = statistics.median(walls)
        cvt = statistics.median([c for r in rounds for c in r.get(kind + "_cvt_s", [])] or [0.0])
        tick = statistics.median([c for r in rounds for c in r.get(kind + "_tick_s", [])] or [0.0])
        out[kind] = {
            "wall_time_s": {"median": wall, "min": min(walls), "max": max(walls)},
            "ms_per_tick": 1e3 * wall / ticks,
            "real_time_factor": sim / wall,
            "best_ms_per_tick": 1e3 * min(walls) / ticks,
            "best_real_time_factor": sim / min(walls),
            "coverage_step_ms": 1e3 * cvt / ticks,
            "rest_of_tick_ms": 1e3 * (tick - cvt) / ticks,
            "outside_tick_ms": 1e3 * (wall - tick) / ticks,
        }
    if "plain" in out and "recorded" in out:
        out["recording_cost"] = out["recorded"]["ms_per_tick"] / out["plain"]["ms_per_tick"] - 1.0
        out["best_recording_cost"] = out["recorded"]["best_ms_per_tick"] / out["plain"]["best_ms_per_tick"] - 1.0
        # Each round's two runs are a minute's pair (one process, one after the other): their
        # ratio leaves out how this machine's speed moves from minute to minute, which the
        # medians of the rounds do not.
        paired = [rec / plain - 1.0 for r in rounds for plain, rec in zip(r["plain"], r["recorded"], strict=False)]
        out["paired_recording_cost"] = statistics.median(paired)
        out["paired_recording_costs"] = paired
    return out
