"""The 30-minute endurance watch on the mock: the soc scheduler against the naive one."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from gcs.config import load_fleet
from gcs.record.reader import read_run
from gcs.record.summary import format_summary
from gcs.run import RunOptions, run_fleet

pytestmark = pytest.mark.slow(seconds=40)

ENDURANCE = Path(__file__).resolve().parents[1] / "examples" / "fleet-endurance.yaml"


@pytest.fixture(scope="module")
def watches(tmp_path_factory):
    out = tmp_path_factory.mktemp("endurance")
    runs = {}
    for policy in ("soc", "naive"):
        config = load_fleet(ENDURANCE, [f"battery.policy={policy}"])
        rrd = out / f"{policy}.rrd"
        summary, status = run_fleet(config, RunOptions(mock=True, rrd=rrd, quiet=True), out=io.StringIO())
        assert status == 0
        runs[policy] = (config, summary, read_run(rrd))
    return runs


def covering_after_first_leave(summary, run) -> np.ndarray:
    first = min(e["t"] for e in summary["events"] if e["kind"] == "leave")
    return run.state["covering"][run.t >= first].sum(axis=1)


def soc_while_airborne(run) -> np.ndarray:
    return run.state["soc"][run.state["airborne"].astype(bool)]


def test_soc_policy_keeps_the_reserve_and_min_airborne(watches):
    config, summary, run = watches["soc"]
    assert summary["sim_time_s"] == pytest.approx(1800.0)
    assert summary["battery"]["critical"] == 0
    assert not [e for e in summary["events"] if e["kind"] == "battery_critical"]
    assert soc_while_airborne(run).min() >= config.battery.reserve
    assert summary["battery"]["min_soc_airborne"] >= config.battery.reserve
    assert covering_after_first_leave(summary, run).min() >= config.battery.min_airborne


def test_soc_policy_covers_within_ten_percent_of_the_bound(watches):
    _, summary, _ = watches["soc"]
    bound = summary["battery"]["bound"]
    # min(n T_f / (T_f + T_c + T_t), P T_f / T_c): 2 pads x 480 s / 240 s = 4 UAVs
    assert bound["flight_s"] == pytest.approx(480.0) and bound["charge_s"] == pytest.approx(240.0)
    n = summary["uavs"]
    expected = min(
        n * bound["flight_s"] / (bound["flight_s"] + bound["charge_s"] + bound["transit_s"]),
        bound["pads"] * bound["flight_s"] / bound["charge_s"],
    )
    assert bound["covering"] == pytest.approx(expected)
    assert summary["covering"]["mean"] >= 0.9 * bound["covering"]
    assert "of bound" in format_summary(summary)


def test_every_cycle_goes_leave_landed_charged_launch_rejoin(watches):
    _, summary, _ = watches["soc"]
    order = ["leave", "landed", "charged", "launch", "rejoin"]
    cycles = 0
    for uav in {e["uav"] for e in summary["events"] if e["kind"] == "leave"}:
        kinds = [e["kind"] for e in summary["events"] if e["uav"] == uav and e["kind"] in order]
        for i, kind in enumerate(kinds):  # each step follows the one before it; a run may end mid-cycle
            assert kind == order[i % len(order)], (uav, kinds)
        cycles += kinds.count("rejoin")
    assert cycles >= 8  # a battery per UAV, at least, in 30 minutes of 10-minute batteries


def test_the_recording_holds_every_uavs_charge_over_time(watches):
    _, summary, run = watches["soc"]
    soc = run.state["soc"]
    assert soc.shape == (run.t.size, summary["uavs"]) and np.isfinite(soc).all()
    assert soc.min() < 0.4 and soc.max() == pytest.approx(1.0)  # drained and recharged


def test_the_naive_policy_is_worse(watches):
    config, soc_summary, soc_run = watches["soc"]
    _, naive_summary, naive_run = watches["naive"]
    naive_low = covering_after_first_leave(naive_summary, naive_run).min()
    soc_low = covering_after_first_leave(soc_summary, soc_run).min()
    # leaving together at 30 %, the naive fleet leaves the flood with less than min_airborne
    assert naive_low < config.battery.min_airborne <= soc_low
