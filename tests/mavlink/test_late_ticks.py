"""A loop that runs late over MAVLink skips to the next deadline and ends on time; the ticks it
was late for and skipped are counted; a rate it cannot keep is said once. The mock never skips."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from gcs.config import load_fleet
from gcs.mission import TickRecord
from gcs.record.inspect import inspect_recording
from gcs.record.summary import RunArrays, format_summary, summarize
from gcs.run import RunOptions, run_fleet
from gcs.vehicles.mavlink.backend import MavlinkBackend

from .env import ROOT, fleet_file, free_port, mock_vehicles

DT = 0.02  # fleet_file's run.rate_hz: 50


class FakeClock:
    """The backend's clock and sleep: time moves only when a tick spends it or the pacing waits."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


def one_uav() -> list[dict]:
    return [{"id": "u", "start": [50, 50], "autopilot": "px4", "endpoint": f"udpin:127.0.0.1:{free_port()}"}]


@pytest.fixture
def paced(tmp_path):
    """A MAVLink backend with nobody on its link, on a fake clock: only its pacing is used."""
    clock = FakeClock()
    backend = MavlinkBackend(load_fleet(fleet_file(tmp_path, one_uav())), clock=clock)
    backend.sleep = clock.sleep
    backend.start_mission()
    yield backend, clock
    backend.close()


def fly(
    backend: MavlinkBackend, clock: FakeClock, costs: dict[int, float], ticks: int, usual: float = 0.2
) -> tuple[dict[int, float], int]:
    """run_fleet's loop on the fake clock: tick k costs costs.get(k, usual) periods. Returns
    when each tick that ran started (mission s) and how many were skipped."""
    started: dict[int, float] = {}
    skipped = k = 0
    t0 = clock.now
    while k < ticks:
        started[k] = clock.now - t0
        clock.now += costs.get(k, usual) * DT
        following = backend.next_tick(k + 1)
        skipped += min(following, ticks) - (k + 1)
        backend.advance_to(min(following, ticks) * DT)
        k = following
    return started, skipped


def test_a_tick_that_overruns_skips_the_ticks_it_missed(paced):
    backend, clock = paced
    # tick 3 costs 5.5 periods: it ends at 8.5 periods, so 4..8 are skipped and 9 starts on time;
    # tick 12 costs 1.3 (13 starts 0.3 late: not late), tick 20 costs 1.7 (21 starts 0.7 late).
    started, skipped = fly(backend, clock, {3: 5.5, 12: 1.3, 20: 1.7}, ticks=30)
    assert sorted(started) == [0, 1, 2, 3, *range(9, 30)]
    assert skipped == 5
    assert started[9] == pytest.approx(9 * DT)  # on its own deadline, not late
    assert started[13] == pytest.approx(13.3 * DT) and started[21] == pytest.approx(21.7 * DT)
    assert backend.late_ticks == 1  # only tick 21 began more than half a period late
    assert clock.now - 1000.0 == pytest.approx(30 * DT)  # the mission ended on time
    assert not [e for e in backend.drain_events() if e[1] == "late_ticks"]  # the rate itself is fine


def test_a_loop_slower_than_its_period_ends_on_time_and_says_the_rate_once(paced):
    backend, clock = paced
    started, skipped = fly(backend, clock, {}, ticks=150, usual=2.5)  # 3 s at 50 Hz, 50 ms a tick
    assert len(started) + skipped == 150
    assert 45 <= len(started) <= 70  # about the 20 Hz the loop can keep
    assert clock.now - 1000.0 <= 150 * DT + 2.5 * DT  # on time, give or take the last tick
    said = [e for e in backend.drain_events() if e[1] == "late_ticks"]
    assert len(said) == 1
    assert "run.rate_hz 50 cannot be kept" in said[0][2] and "about 20 Hz can be" in said[0][2]


@pytest.mark.slow(seconds=8)
def test_a_slow_run_over_mavlink_ends_on_time_and_reports_its_skipped_ticks(tmp_path, capsys):
    """A real run over UDP to the mock vehicles, whose every tick takes 1.6 periods."""
    duration = 3.0
    path = fleet_file(tmp_path, one_uav(), run={"duration": duration})
    starts: list[float] = []

    def slow(record: TickRecord) -> None:
        starts.append(time.perf_counter())
        time.sleep(1.6 * DT)  # the artificially slow tick (not a wait for anything)

    with mock_vehicles(path):
        summary, status = run_fleet(
            load_fleet(path),
            RunOptions(mock=False, rrd=tmp_path / "slow.rrd", quiet=True),
            out=io.StringIO(),
            on_tick=slow,
        )
    assert status == 0 and summary["mode"] == "mavlink"
    assert summary["skipped_ticks"] > 0 and summary["late_ticks"] > 0
    assert summary["ticks"] + summary["skipped_ticks"] == round(duration / DT)
    assert starts[-1] - starts[0] <= duration + 0.3  # the last tick started on time...
    assert summary["wall_time_s"] <= duration + 2.5  # ...and the run ended (the hold's wait included)
    assert [e["kind"] for e in summary["events"]].count("late_ticks") == 1
    assert "gcs: warning: run.rate_hz 50 cannot be kept" in capsys.readouterr().err
    assert "skipped ticks" in format_summary(summary)
    # From the recording alone: the gaps in its ticks (not those after the last tick that ran).
    again = inspect_recording(tmp_path / "slow.rrd")["skipped_ticks"]
    assert summary["skipped_ticks"] - 3 <= again <= summary["skipped_ticks"]


def test_a_summary_counts_skipped_ticks_from_the_gaps_when_not_told():
    t = np.array([0, 1, 2, 5, 6, 9], dtype=float) * DT  # 3, 4, 7 and 8 were skipped
    n = 2
    run = RunArrays(
        t=t,
        covering=np.ones((t.size, n), dtype=bool),
        airborne=np.ones((t.size, n), dtype=bool),
        error=np.ones((t.size, n)),
        position=np.zeros((t.size, n, 2)),
        command_speed=np.zeros((t.size, n)),
        inside=np.ones((t.size, n), dtype=bool),
        coverage_cost=np.zeros(t.size),
        soc=np.ones((t.size, n)),
    )
    assert summarize(run, settle_s=0.0, dt=DT)["skipped_ticks"] == 4
    assert summarize(run, settle_s=0.0, dt=DT)["late_ticks"] is None  # not known from the ticks
    told = summarize(run, settle_s=0.0, dt=DT, skipped_ticks=5, late_ticks=2)
    assert (told["skipped_ticks"], told["late_ticks"]) == (5, 2)


def test_the_mock_never_skips_a_tick_however_slow_the_loop(tmp_path):
    config = load_fleet(ROOT / "fleet.yaml")
    summary, status = run_fleet(
        config,
        RunOptions(mock=True, duration=0.5, rrd=tmp_path / "mock.rrd", quiet=True),
        out=io.StringIO(),
        on_tick=lambda record: time.sleep(2 * DT),
    )
    assert status == 0
    assert summary["ticks"] == 25 and summary["skipped_ticks"] == 0 and summary["late_ticks"] == 0
    assert "pacing" not in format_summary(summary)
