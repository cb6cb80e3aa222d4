"""Reference runs: fly a fixed set of fleet files on the mock and digest what each gave.

    python tools/reference_runs.py OUT.json [--only NAME ...]
    python tools/reference_runs.py --compare BEFORE.json AFTER.json

Each run goes through the command line only (``gcs run --mock --summary --rrd``, then ``gcs
inspect --json``), so the same script digests any revision of gcs, whatever its layout: check out
the old revision in a worktree, run this there and here, and compare. A run's digest is its
summary and its inspection (wall times left out) and a hash of every chunk of its recording but
the wall-clock ones (``/fleet/compute_ms``, ``/run/end``, rerun's row ids). A change that is meant
to leave behaviour alone (a refactor, an optimisation) must leave every digest as it was.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# name -> (fleet file, overrides): the paper's case on every profile and controller, in wind, the
# endurance watch (pads, charges, launches), the GeoJSON flood, the SITL and MAVLink fleets' files.
CONTROLLERS = ("fatii", "proportional", "tvd", "fatii_ff", "model_based")
PROFILES = ("ideal", "arducopter", "px4")
RUNS: dict[str, tuple[str, list[str]]] = {}
for _profile in PROFILES:
    for _kind in CONTROLLERS:
        RUNS[f"paper-{_profile}-{_kind}"] = ("fleet.yaml", [f"sim.vehicle={_profile}", f"controller.kind={_kind}"])
RUNS["paper-no-separation"] = ("fleet.yaml", ["safety.min_separation_m=0"])
RUNS["paper-wind"] = (
    "fleet.yaml",
    ["sim.vehicle=arducopter", "controller.kind=model_based", "disturbance.amplitude=5"],
)
RUNS["endurance"] = ("examples/fleet-endurance.yaml", [])
RUNS["endurance-arducopter"] = ("examples/fleet-endurance.yaml", ["sim.vehicle=arducopter", "run.duration=700"])
RUNS["geojson"] = ("examples/fleet-geojson.yaml", [])
RUNS["ardupilot-sitl-file"] = ("examples/fleet-ardupilot-sitl.yaml", [])
RUNS["px4-sitl-file"] = ("examples/fleet-px4-sitl.yaml", [])
RUNS["mavlink-file"] = ("examples/fleet-mavlink.yaml", [])
RUNS["mavlink-realistic-file"] = ("examples/fleet-mavlink-realistic.yaml", [])
# Take-off turns and transit layers: every UAV on one spot, all bound to one altitude.
_ONE_SPOT = [f"uavs.{i}.start=[120, 160]" for i in range(8)] + ["uav_defaults.altitude=20"]
RUNS["one-spot-ideal"] = ("fleet.yaml", _ONE_SPOT)
RUNS["one-spot-px4"] = ("fleet.yaml", [*_ONE_SPOT, "sim.vehicle=px4", "run.duration=70"])
RUNS["endurance-naive"] = ("examples/fleet-endurance.yaml", ["battery.policy=naive"])
RUNS["altitude-band"] = ("fleet.yaml", ["safety.fence.max_altitude_m=40", "uavs.2.altitude=38"])
RUNS["no-fence"] = ("fleet.yaml", ["safety.fence.enabled=false", "controller.kind=model_based"])
# A fleet of 30 (the coverage engine's qhull path above 24), started on a grid inside the flood.
_GRID = [[float(x), float(y)] for y in (120, 170, 220, 270, 320) for x in (120, 170, 220, 270, 320, 370)]
RUNS["fleet-30"] = (
    "fleet.yaml",
    [
        "uavs=[" + ", ".join(f"{{id: u{i}, start: [{x}, {y}]}}" for i, (x, y) in enumerate(_GRID)) + "]",
        "battery.schedule=[{at: 10, leave: 3}, {at: 20, return: 3}]",
        "run.duration=30",
    ],
)

SKIPPED_ENTITIES = {"/__properties", "/fleet/compute_ms", "/run/end"}
WALL_KEYS = {"wall_time_s"}


def _without_wall(value: object) -> object:
    if isinstance(value, dict):
        return {k: _without_wall(v) for k, v in value.items() if k not in WALL_KEYS}
    if isinstance(value, list):
        return [_without_wall(v) for v in value]
    return value


def recording_digest(rrd: Path) -> dict[str, str]:
    """A hash per entity of every chunk's data, in the order written (row ids left out)."""
    from rerun.chunk import RrdReader

    hashes: dict[str, hashlib._Hash] = {}
    for chunk in RrdReader(rrd).stream():
        entity = str(chunk.entity_path)
        if entity in SKIPPED_ENTITIES:
            continue
        batch = chunk.to_record_batch()
        h = hashes.setdefault(entity, hashlib.sha256())
        for name, column in zip(batch.schema.names, batch.columns, strict=True):
            if "RowId" in name or "row_id" in name or "log_time" in name:
                continue
            h.update(name.encode())
            for buffer in column.buffers():
                if buffer is not None:
                    h.update(buffer.to_pybytes())
    return {entity: h.hexdigest() for entity, h in sorted(hashes.items())}


def fly(name: str, root: Path, work: Path) -> dict[str, object]:
    fleet, overrides = RUNS[name]
    rrd, summary = work / f"{name}.rrd", work / f"{name}.json"
    env = dict(os.environ, RERUN_ANALYTICS="0")
    args = [sys.executable, "-m", "gcs.cli", "run", "--fleet", fleet, "--mock", "--quiet"]
    args += ["--rrd", str(rrd), "--summary", str(summary)]
    for o in overrides:
        args += ["--set", o]
    started = time.perf_counter()
    run = subprocess.run(args, cwd=root, env=env, capture_output=True, text=True, timeout=3600, check=False)
    took = time.perf_counter() - started
    inspect = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "inspect", str(rrd), "--json"],
        cwd=root, env=env, capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    out: dict[str, object] = {"status": run.returncode, "wall_s": round(took, 1)}
    if summary.exists():
        out["summary"] = _without_wall(json.loads(summary.read_text()) | {"rrd": None})
    if inspect.returncode == 0:
        out["inspect"] = _without_wall(json.loads(inspect.stdout) | {"rrd": None})
    else:
        out["inspect_error"] = inspect.stderr[-500:]
    if rrd.exists():
        out["recording"] = recording_digest(rrd)
    if run.returncode != 0:
        out["stderr"] = run.stderr[-2000:]
    return out


def compare(before: dict, after: dict) -> int:
    bad = 0
    for name in sorted(set(before) | set(after)):
        a, b = before.get(name), after.get(name)
        if a is None or b is None:
            print(f"{name}: only in {'after' if a is None else 'before'}")
            bad += 1
            continue
        diffs = [key for key in ("status", "summary", "inspect", "recording") if a.get(key) != b.get(key)]
        if diffs:
            bad += 1
            print(f"{name}: DIFFERENT in {', '.join(diffs)}")
            for key in ("recording",):
                if key in diffs:
                    ra, rb = a.get(key) or {}, b.get(key) or {}
                    print("   entities:", sorted(e for e in set(ra) | set(rb) if ra.get(e) != rb.get(e)))
        else:
            print(f"{name}: identical ({a.get('wall_s')} s -> {b.get('wall_s')} s)")
    print(f"{len(set(before) | set(after)) - bad} identical, {bad} different")
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("out", nargs="?", type=Path)
    parser.add_argument("--only", nargs="*", default=None)
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        before, after = (json.loads(p.read_text()) for p in args.compare)
        return compare(before, after)
    if args.out is None:
        parser.error("give OUT.json, or --compare BEFORE AFTER")
    names = args.only or list(RUNS)
    results: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            results[name] = fly(name, args.root.resolve(), Path(tmp))
            print(f"{name}: status {results[name]['status']}, {results[name]['wall_s']} s", flush=True)
            args.out.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
