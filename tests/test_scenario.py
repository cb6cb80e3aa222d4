"""The paper's Fig. 3 case on the kinematic mock: FATII against the proportional baseline."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from gcs.config import load_fleet
from gcs.coverage.region import MovingPolygon
from gcs.record.inspect import inspect_recording


def test_fatii_converges_through_both_reconfigurations(paper_runs):
    """The paper's law as published (no separation kept: the paper has none)."""
    error = paper_runs["paper"][0]["tracking_error_m"]
    assert error["settled_max"] < 0.25
    assert error["settled_rms"] < 0.12


def test_the_separation_is_kept_at_little_cost(paper_runs):
    """By default no two airborne UAVs come within 5 m in the plane unless 3 m apart in altitude
    (before: 0.0 m, two landing on the boat at once), for at most 1.5 times the paper's settled rms
    (a covering UAV under the landing column makes way for a few seconds)."""
    summary = paper_runs["fatii"][0]
    separation = summary["separation"]
    assert separation["breach_ticks"] == 0 and separation["closest_m"] >= 5.0
    assert not [e for e in summary["events"] if e["kind"] == "separation_breach"]
    paper = paper_runs["paper"][0]["tracking_error_m"]["settled_rms"]
    assert summary["tracking_error_m"]["settled_rms"] <= 1.5 * paper
    assert summary["tracking_error_m"]["settled_max"] < 1.5  # the making way, at most
    assert paper_runs["paper"][0]["separation"]["closest_m"] < 1.0  # what it was without
    for pair in separation["pairs"].values():
        assert all(d >= 5.0 for d in pair.values())


def test_proportional_keeps_an_error_of_about_xi_over_k(paper_runs):
    error = paper_runs["proportional"][0]["tracking_error_m"]
    assert error["settled_rms"] > 0.4  # |xi| / k = 20 / 40 = 0.5 m
    assert error["settled_rms"] < 0.6


def test_model_based_on_the_ideal_vehicle_does_no_worse_than_one_and_a_half_fatii(paper_runs):
    """model_based is for lagging vehicles; on the paper's own p' = u it must not cost accuracy."""
    fatii = paper_runs["fatii"][0]["tracking_error_m"]["settled_rms"]
    model_based = paper_runs["model_based"][0]["tracking_error_m"]
    assert model_based["settled_rms"] <= 1.5 * fatii
    assert model_based["settled_max"] < 1.5  # a covering UAV making way for a landing one, at most


def test_two_leave_at_30_s_and_rejoin_near_60_s(paper_runs):
    summary = paper_runs["fatii"][0]
    assert summary["airborne"]["min"] >= 6 and summary["airborne"]["max"] == 8
    events = summary["events"]
    leaves = [e for e in events if e["kind"] == "leave"]
    rejoins = [e for e in events if e["kind"] == "rejoin"]
    assert [e["t"] for e in leaves] == [30.0, 30.0]
    assert len(rejoins) == 2 and all(60.0 < e["t"] < 65.0 for e in rejoins)
    assert {e["uav"] for e in leaves} == {e["uav"] for e in rejoins}
    for uav in {e["uav"] for e in leaves}:  # each goes through the whole cycle in order
        kinds = [e["kind"] for e in events if e["uav"] == uav]
        assert kinds == ["leave", "landed", "charged", "launch", "rejoin"]
    assert summary["time_outside_region_s"] == 0.0
    assert summary["sim_time_s"] == pytest.approx(100.0) and summary["ticks"] == 5000


def test_the_summary_file_has_the_contract_keys(paper_runs):
    data = json.loads(paper_runs["fatii"][2].read_text())
    for key in (
        "mode",
        "controller",
        "sim_time_s",
        "wall_time_s",
        "ticks",
        "uavs",
        "events",
        "tracking_error_m",
        "airborne",
        "coverage_cost",
        "min_separation_m",
        "max_command_speed_mps",
        "time_outside_region_s",
        "rrd",
    ):
        assert key in data
    assert data["mode"] == "mock" and data["controller"] == "fatii" and data["uavs"] == 8


@pytest.mark.parametrize("kind", ["fatii", "proportional"])
def test_inspect_reproduces_the_summary_from_the_recording(paper_runs, kind):
    summary, rrd, _ = paper_runs[kind]
    again = inspect_recording(rrd)
    assert again["tracking_error_m"] == summary["tracking_error_m"]
    for key in (
        "events",
        "fence",
        "airborne",
        "covering",
        "coverage_cost",
        "min_separation_m",
        "max_command_speed_mps",
        "time_outside_region_s",
        "ticks",
        "sim_time_s",
        "mode",
        "controller",
        "uavs",
    ):
        assert again[key] == summary[key], key


def test_the_usv_stays_inside_the_flood_for_any_seed(fleet_file):
    config = load_fleet(fleet_file)
    worst = np.inf
    for seed in range(40):
        region = MovingPolygon.random(
            config.region.polygon, tuple(config.region.vertex_speed), config.region.redraw_s, 100.0, seed
        )
        for t in np.arange(0.0, 100.01, 1.0):
            polygon, _ = region.polygon_at(t)
            usv = np.array(config.usv.start) + np.array(config.usv.velocity) * t
            assert polygon.contains(shapely.Point(usv)), (seed, t)
            worst = min(worst, polygon.exterior.distance(shapely.Point(usv)))
    assert worst > config.density.sigma[0]  # a sigma or more of water around the boat, always
