"""The recording is written by a thread of its own: a slow or failing writer never holds or kills
the control loop, close() writes everything that was queued, and what had to be dropped is said."""

from __future__ import annotations

import io
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import shapely

from gcs.config import load_fleet
from gcs.mission import Event, TickRecord
from gcs.record.reader import read_run
from gcs.record.writer import Recorder, RecordingWriteError, _Buffer
from gcs.run import RunOptions, run_fleet

WAIT_S = 30.0  # every wait on the writer thread is bounded by this
IDS = ["a", "b", "c"]
DT = 0.02


def record(k: int, events: list[Event] | None = None) -> TickRecord:
    """A small tick of three UAVs in a square flood (what the recorder needs, nothing more)."""
    n = len(IDS)
    position = np.array([[10.0 + k, 10.0], [50.0, 50.0 + k], [80.0, 20.0]])
    return TickRecord(
        t=k * DT,
        ids=IDS,
        phase=np.zeros(n, dtype=int),
        position=position,
        altitude=np.full(n, 10.0),
        airborne=np.ones(n, dtype=bool),
        covering=np.ones(n, dtype=bool),
        target=position + 1.0,
        error=np.full(n, np.sqrt(2.0)),
        command=np.ones((n, 2)),
        soc=np.full(n, 0.9),
        mass=np.ones(n),
        inside=np.ones(n, dtype=bool),
        region=shapely.box(0.0, 0.0, 100.0, 100.0),
        cell_a=np.array([[0.0, 0.0], [50.0, 0.0]]),
        cell_b=np.array([[50.0, 0.0], [50.0, 50.0]]),
        cell_owner=np.array([0, 1]),
        usv=np.array([50.0, 50.0]),
        coverage_cost=100.0 - k,
        events=events or [],
    )


def recorder(path: Path, **kwargs: object) -> Recorder:
    return Recorder(path, {"uavs": IDS, "mode": "mock", "dt": DT}, "uavs: []\n", flush_every=5, **kwargs)


class SlowSink:
    """Holds the writer inside its send until released: the slowest sink there is."""

    def __init__(self, rec: Recorder, monkeypatch: pytest.MonkeyPatch) -> None:
        self.entered = threading.Event()
        self.release = threading.Event()
        self.sent = 0
        send = rec._send

        def slow_send(buf: _Buffer) -> None:
            self.entered.set()
            assert self.release.wait(timeout=WAIT_S), "the test never released the sink"
            send(buf)
            self.sent += 1

        monkeypatch.setattr(rec, "_send", slow_send)


def test_a_slow_sink_does_not_slow_the_loop_and_close_writes_everything(tmp_path, monkeypatch):
    rec = recorder(tmp_path / "slow.rrd")
    sink = SlowSink(rec, monkeypatch)
    for k in range(5):  # the first batch goes to the writer, which stays inside the sink
        rec.add_tick(record(k))
    assert sink.entered.wait(timeout=WAIT_S)
    slowest = 0.0
    for k in range(5, 20):  # three more batches handed over while the sink holds the first
        began = time.perf_counter()
        rec.add_tick(record(k, [Event(k * DT, "b", "leave", "must")] if k == 12 else None))
        slowest = max(slowest, time.perf_counter() - began)
    assert sink.sent == 0  # nothing written yet: the loop did not wait for any of it
    assert slowest < 0.05  # an append and a hand-over, whatever the sink costs
    sink.release.set()
    rec.close({"wall_time_s": 1.0, "ticks": 20, "interrupted": False})
    assert sink.sent == 4
    run = read_run(tmp_path / "slow.rrd")
    np.testing.assert_allclose(run.t, np.arange(20) * DT)
    np.testing.assert_allclose(run.state["x"][:, 0], 10.0 + np.arange(20))
    np.testing.assert_allclose(run.coverage_cost, 100.0 - np.arange(20))
    assert [(e.uav, e.kind, e.detail) for e in run.events] == [("b", "leave", "must")]
    assert run.end["ticks"] == 20 and run.end["dropped_ticks"] == 0


def test_a_writer_that_falls_behind_drops_whole_batches_and_says_so(tmp_path, monkeypatch):
    rec = recorder(tmp_path / "behind.rrd", queue_batches=1)
    sink = SlowSink(rec, monkeypatch)
    for k in range(5):
        rec.add_tick(record(k))
    assert sink.entered.wait(timeout=WAIT_S)  # batch 1 in the sink
    for k in range(5, 15):  # batch 2 fills the queue; batch 3 finds no room
        rec.add_tick(record(k))
    assert (rec.dropped_ticks, rec.dropped_batches) == (5, 1)
    for k in range(15, 17):  # the rest, short of a batch: written at close, never dropped
        rec.add_tick(record(k))
    sink.release.set()
    rec.close({"wall_time_s": 1.0, "ticks": 17, "interrupted": False})
    run = read_run(tmp_path / "behind.rrd")
    np.testing.assert_allclose(run.t, np.r_[np.arange(10), np.arange(15, 17)] * DT)
    assert run.end["dropped_ticks"] == 5
    dropped = [e for e in run.events if e.kind == "recording_dropped"]
    assert len(dropped) == 1 and "5 ticks in 1 batches" in dropped[0].detail
    assert rec.dropped_event is not None and rec.dropped_event.kind == "recording_dropped"


def test_a_failing_writer_never_reaches_the_loop_and_surfaces_at_close(tmp_path, monkeypatch):
    rec = recorder(tmp_path / "fails.rrd")
    send = rec._send
    failed = threading.Event()

    def send_then_fail(buf: _Buffer) -> None:
        if buf.tick[0] >= 5:
            failed.set()
            raise OSError("disk full")
        send(buf)

    monkeypatch.setattr(rec, "_send", send_then_fail)
    for k in range(10):
        rec.add_tick(record(k))
    assert failed.wait(timeout=WAIT_S)
    for k in range(10, 20):  # the loop goes on: its calls never see the writer's failure
        rec.add_tick(record(k))
    with pytest.raises(RecordingWriteError, match=r"OSError: disk full\); 15 ticks not written"):
        rec.close({"wall_time_s": 1.0, "ticks": 20, "interrupted": False})
    run = read_run(tmp_path / "fails.rrd")  # what was written before the failure, and the end
    np.testing.assert_allclose(run.t, np.arange(5) * DT)
    assert run.end["ticks"] == 20


def test_a_run_whose_recording_fails_still_ends_and_summarises_with_status_1(tmp_path, monkeypatch, capsys):
    def fail(self: Recorder, buf: _Buffer) -> None:
        raise RuntimeError("sink gone")

    monkeypatch.setattr(Recorder, "_send", fail)
    config = load_fleet(Path(__file__).resolve().parents[1] / "fleet.yaml")
    summary_path = tmp_path / "summary.json"
    options = RunOptions(mock=True, duration=3.0, rrd=tmp_path / "failed.rrd", summary=summary_path, quiet=True)
    summary, status = run_fleet(config, options, out=io.StringIO())
    assert status == 1 and summary["ticks"] == 150 and summary_path.exists()
    err = capsys.readouterr().err
    assert "gcs: error:" in err and "RuntimeError: sink gone" in err
    assert summary["late_ticks"] == 0 and summary["skipped_ticks"] == 0


def test_a_loop_that_skips_ticks_still_hands_over_every_flush_every_s_of_mission(tmp_path, monkeypatch):
    rec = Recorder(
        tmp_path / "skips.rrd", {"uavs": IDS, "mode": "mavlink", "dt": DT}, "", flush_every=1000, flush_every_s=0.1
    )
    sink = SlowSink(rec, monkeypatch)
    sink.release.set()
    for k in (0, 3, 6):  # t = 0, 0.06, 0.12: 0.1 s of mission in 3 ticks
        rec.add_tick(record(k))
    assert sink.entered.wait(timeout=WAIT_S)  # handed over by mission time, not by count
    rec.close({"wall_time_s": 0.1, "ticks": 3, "interrupted": False, "skipped_ticks": 4})
    run = read_run(tmp_path / "skips.rrd")
    np.testing.assert_allclose(run.t, [0.0, 0.06, 0.12])
    assert run.end["skipped_ticks"] == 4
