"""Sweeps (gcs.study.sweep): the runs a sweep file asks for, a summary as one row, and the whole sweep
on a Dask LocalCluster that loses a worker mid-sweep, restarted, and on another number of workers."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pytest
import yaml

from gcs.config import ConfigError, load_fleet
from gcs.study.sweep import (
    ERROR_COLUMN,
    KEY_COLUMN,
    comparable,
    flatten_summary,
    load_sweep,
    read_results,
    run_sweep,
    sweep_points,
)

ROOT = Path(__file__).resolve().parents[1]
LOCAL = {"threads_per_worker": 1, "processes": True, "dashboard_address": None}


def sweep_file(tmp_path: Path, **changes) -> Path:
    data = {
        "base": str(ROOT / "fleet.yaml"),
        "set": {"run.duration": 20},
        "seeds": 3,
        "axes": {"controller.kind": ["fatii", "proportional"], "disturbance.amplitude": [10, 20]},
        "out": "results.parquet",
    }
    data.update(changes)
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_issues_sweep_is_twelve_runs_with_the_seeds_as_run_seed(tmp_path):
    points = sweep_points(load_sweep(sweep_file(tmp_path)))
    assert len(points) == 12
    assert {(p.values["controller.kind"], p.values["disturbance.amplitude"], p.seed) for p in points} == {
        (kind, amplitude, seed) for kind in ("fatii", "proportional") for amplitude in (10, 20) for seed in (0, 1, 2)
    }
    assert len({p.key for p in points}) == 12  # each run its own identity
    assert points[0].overrides({"run.duration": 20}) == [
        "run.duration=20",
        'controller.kind="fatii"',
        "disturbance.amplitude=10",
        "run.seed=0",
    ]


def test_ranges_and_random_draws():
    from gcs.study.sweep import SweepSpec

    spec = SweepSpec.model_validate(
        {
            "base": "fleet.yaml",
            "axes": {
                "controller.k": {"range": [10, 40, 10]},
                "disturbance.omega": {"random": {"low": 1.0, "high": 4.0, "n": 3, "seed": 5}},
            },
        }
    )
    values = spec.axis_values()
    assert values["controller.k"] == [10, 20, 30, 40]  # stop included when it falls on a step
    again = spec.axis_values()["disturbance.omega"]
    assert values["disturbance.omega"] == again and len(again) == 3  # the same draws every time
    assert all(1.0 <= v <= 4.0 for v in again)
    assert len(sweep_points(spec)) == 12


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"seeds": 0}, None),
        ({"axes": {"controller.k": []}}, None),
        ({"axes": {"run.seed": [1, 2]}}, None),
        ({"axes": {"controller.k": {"range": [10, 0, 5]}}}, "axes.controller.k"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_a_bad_sweep_file_is_one_clear_error(tmp_path, changes, key):
    with pytest.raises(ConfigError) as caught:
        load_sweep(sweep_file(tmp_path, **changes))
    if key is not None:
        assert key in str(caught.value)


def test_a_bad_value_of_an_axis_is_refused_before_anything_runs(tmp_path):
    path = sweep_file(tmp_path, axes={"controller.kind": ["fatii", "telepathy"]})
    with pytest.raises(ConfigError, match="telepathy"):
        run_sweep(path, out=io.StringIO(), client=object())  # never reaches the cluster
    assert not (tmp_path / "results.parquet").exists()


def test_a_summary_flattened_to_one_row_by_hand():
    row = flatten_summary(
        {
            "tracking_error_m": {"settled_rms": 0.07, "final_max": 0.1},
            "battery": {"bound": {"pads": 1}},
            "events": [{"kind": "leave"}, {"kind": "landed"}, {"kind": "leave"}],
            "fence": {"polygon": [[0, 0], [1, 0], [1, 1]], "time_outside_s": 0.0},
            "rrd": "runs/x.rrd",
            "ticks": 5000,
        }
    )
    assert row == {
        "tracking_error_m.settled_rms": 0.07,
        "tracking_error_m.final_max": 0.1,
        "battery.bound.pads": 1,
        "events.landed": 1,
        "events.leave": 2,
        "fence.time_outside_s": 0.0,
        "ticks": 5000,
    }


async def _die() -> None:
    os._exit(1)  # a worker process killed mid-run (its nanny starts another)


@pytest.mark.slow(seconds=15)
def test_a_sweep_on_two_workers_survives_losing_one_restarts_and_agrees_with_one_worker(tmp_path):
    from distributed import Client, LocalCluster

    path = sweep_file(tmp_path, set={"run.duration": 4}, seeds=3)
    total = 12
    with LocalCluster(**LOCAL, n_workers=2) as cluster, Client(cluster) as client:
        killed: list[str] = []

        def kill_one(_row: dict) -> None:
            if not killed:  # mid-sweep: the first run is back, the others are on the workers
                worker = sorted(client.scheduler_info()["workers"])[0]
                killed.append(worker)
                client.run(_die, workers=[worker], wait=False)

        first = run_sweep(path, out=io.StringIO(), client=client, on_row=kill_one)
    assert killed and first.ran == total and first.failed == 0
    rows = read_results(tmp_path / "results.parquet")
    assert sorted(row[KEY_COLUMN] for row in rows) == sorted(p.key for p in sweep_points(load_sweep(path)))
    assert all(row[ERROR_COLUMN] is None for row in rows)
    assert {"controller.kind", "disturbance.amplitude", "seed", "tracking_error_m.settled_rms"} <= set(rows[0])

    said = io.StringIO()
    again = run_sweep(path, out=said, client=object())  # all done: no cluster is even asked
    assert (again.ran, again.skipped) == (0, total)
    assert "12 in results.parquet already, 0 to run" in said.getvalue()

    alone = sweep_file(tmp_path, set={"run.duration": 4}, seeds=3, out="one-worker.parquet")
    with LocalCluster(**LOCAL, n_workers=1) as cluster, Client(cluster) as client:
        run_sweep(alone, out=io.StringIO(), client=client)
    assert comparable(read_results(tmp_path / "one-worker.parquet")) == comparable(rows)


def test_the_report_table_by_hand():
    from gcs.study.report import figure_table, markdown

    rows = [
        {
            "controller": "fatii",
            "disturbance.amplitude": a,
            "tracking_error_m.settled_rms": e,
            "separation.closest_m": c,
            ERROR_COLUMN: None,
        }
        for a, e, c in [(10, 1.0, 6.0), (10, 3.0, 5.5), (20, 2.0, 7.0), (20, 10.0, 5.1)]
    ] + [{"controller": "fatii", ERROR_COLUMN: "RunTimeLimit: over its time limit of 1 s"}]
    figures = ("tracking_error_m.settled_rms", "separation.closest_m")
    table = {(g.group, g.figure): g for g in figure_table(rows, ["disturbance.amplitude"], figures)}
    rms = table[("fatii", "tracking_error_m.settled_rms")]
    assert (rms.runs, rms.median, rms.worst) == (4, 2.5, 10.0)  # the failed run is not in it
    assert table[("fatii", "separation.closest_m")].worst == 5.1  # more is better: the worst is the least
    by_value = table[("fatii, disturbance.amplitude = 20", "tracking_error_m.settled_rms")]
    assert (by_value.runs, by_value.median) == (2, 6.0)
    text = markdown(list(table.values()), failed=1, total=5)
    assert "5 runs, 1 without a summary" in text and "| fatii, disturbance.amplitude = 10 | 2 | 2 | 2.8 | 3 |" in text


def test_gcs_sweep_report_writes_the_tables_and_the_plots(tmp_path):
    from gcs.cli import main
    from gcs.study.sweep import write_results

    rows = [
        {
            "controller": k,
            "controller.kind": k,
            "disturbance.amplitude": a,
            "seed": s,
            "tracking_error_m.settled_rms": 0.1 * a + s,
            ERROR_COLUMN: None,
            KEY_COLUMN: f"{k}{a}{s}",
        }
        for k in ("fatii", "proportional")
        for a in (10, 20)
        for s in (0, 1)
    ]
    results = tmp_path / "results.parquet"
    write_results(results, rows, axes=["controller.kind", "disturbance.amplitude"])
    assert main(["sweep", "report", str(results), "--out", str(tmp_path / "rep")]) == 0
    written = sorted(p.name for p in (tmp_path / "rep").iterdir())
    assert written == ["axis-disturbance.amplitude.png", "by-controller.png", "report.md"]
    assert "## tracking_error_m.settled_rms" in (tmp_path / "rep" / "report.md").read_text()


def test_the_shipped_sweep_files_are_valid():
    """The sweep files of examples/sweeps/ (docs/results.md's) load, and their first and last runs'
    fleet files are valid (the axes' keys and values, the reshaped floods)."""
    shipped = sorted((ROOT / "examples" / "sweeps").glob("*.yaml"))
    assert shipped
    for path in shipped:
        spec = load_sweep(path)
        base = path.parent / spec.base
        assert base.is_file(), path
        points = sweep_points(spec)
        for point in (points[0], points[-1]):
            load_fleet(base, point.overrides(spec.set))
