"""A real boat whose position is older than the link timeout: nobody lands on it (issue 29).

With a ``usv.endpoint``, the USV is the boat heard, or nothing: where it was last heard, not
fresh, once older than the link timeout. The mission says so (``usv_lost``, ``usv_heard``), and
UAVs sent home wait in their layers near where it was; the landings resume once it is heard.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.config import load_fleet
from gcs.mission import FleetManager
from gcs.vehicles.base import UsvTelemetry

ROOT = Path(__file__).resolve().parents[1]


def _fleet(backend_stale: list[bool]):
    from gcs.config.regions import build_region
    from gcs.run.build import build_controller, make_backend, make_scheduler, stopping_of

    config = load_fleet(ROOT / "fleet.yaml", ["battery.schedule=[{at: 1, leave: 1}]", "run.duration=60"])
    dt = 1.0 / config.run.rate_hz
    backend = make_backend(config, mock=True)
    real_usv = backend.usv
    heard: dict[str, UsvTelemetry] = {}

    def usv() -> UsvTelemetry:  # the boat as a MAVLink backend gives it: silent while stale
        now = real_usv()
        if backend_stale[0]:
            last = heard["last"]
            return UsvTelemetry(last.position.copy(), np.zeros(2), fresh=False, age_s=5.0)
        heard["last"] = now
        return now

    backend.usv = usv  # type: ignore[method-assign]
    fleet = FleetManager(
        config, backend, build_controller(config, dt, mavlink=False), make_scheduler(config),
        build_region(config, 10.0), stopping_of(config, dt, mavlink=False),
    )  # fmt: skip
    return fleet, backend, dt


def test_nobody_lands_on_a_boat_not_heard_and_landings_resume_once_it_is():
    stale = [False]
    fleet, backend, dt = _fleet(stale)
    kinds: list[tuple[float, str, str]] = []
    lost_at = None
    for k in range(int(40.0 / dt)):
        t = k * dt
        if k == int(0.5 / dt):
            stale[0] = True  # lost before the UAV sent home at 1 s gets there
        if k == int(25.0 / dt):
            stale[0] = False
        record = fleet.tick(t, dt)
        kinds += [(e.t, e.uav, e.kind) for e in record.events]
        if stale[0] and lost_at is None and any(e.kind == "usv_lost" for e in record.events):
            lost_at = record.usv.copy()
        backend.advance_to((k + 1) * dt)
        if stale[0] and t > 20.0:  # waiting near where it was, up in its layer
            row = fleet.state.row[next(uav for _, uav, kind in kinds if kind == "leave")]
            assert np.hypot(*(backend.telemetry().position[row] - lost_at)) < 15.0
            assert backend.telemetry().altitude[row] > 5.0
    landed = [t for t, uav, kind in kinds if kind == "landed"]
    assert [kind for _, _, kind in kinds if kind.startswith("usv_")] == ["usv_lost", "usv_heard"]
    assert not [t for t in landed if t < 25.0]  # none while the boat was not heard
    assert landed and landed[0] > 25.0  # and the one sent home landed once it was


def test_a_uav_is_cleared_to_land_only_if_it_can_stop_over_the_pad():
    """Cleared as it flew through the land radius at 8.6 m/s (real ArduCopter, after the UAV ahead
    of it was lost), a UAV overshot the pad by 17 m and held the covering UAVs off their
    centroids for 15 s. Whoever can stop against the boat within the radius is cleared (a vehicle
    with no acceleration limit at once: the paper's case is unchanged)."""
    from gcs.mission.column import BoatColumn
    from gcs.vehicles.base import FleetTelemetry

    boat = UsvTelemetry(np.array([100.0, 100.0]), np.array([2.0, 2.0]))
    column = BoatColumn.__new__(BoatColumn)  # the check alone: no fleet needed
    column.land_radius = 3.0

    def tel(velocity: list[float]) -> FleetTelemetry:
        here, up = np.array([[101.0, 100.0]]), np.array([10.0])
        return FleetTelemetry(here, np.array([velocity]), up, np.array([0]), np.array([1.0]), np.array([True]))

    column.accel = np.array([2.5])  # ArduCopter's WPNAV_ACCEL
    assert column._stops_over_pad(0, tel([5.0, 2.0]), boat)  # 3 m/s against it: stops in 1.8 m
    assert not column._stops_over_pad(0, tel([-6.0, -4.0]), boat)  # passing through: 28 m
    column.accel = np.array([np.inf])  # the ideal vehicle stops at once
    assert column._stops_over_pad(0, tel([-6.0, -4.0]), boat)
