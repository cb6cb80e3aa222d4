"""The shared ENU frame: round trips to centimetres over 10 km, and known distances."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.geodesy import LocalFrame


@pytest.mark.parametrize(
    "origin",
    [(-35.363261, 149.165230, 584.0), (47.397742, 8.545594, 488.0), (0.0, 0.0, 0.0)],
    ids=["ardupilot-sitl", "px4-sitl", "null-island"],
)
def test_round_trip_is_exact_to_a_centimetre_over_10_km(origin):
    frame = LocalFrame(*origin)
    rng = np.random.default_rng(0)
    east, north = rng.uniform(-10_000, 10_000, (2, 500))
    up = rng.uniform(-50, 500, 500)
    lat, lon, alt = frame.to_geodetic(east, north, up)
    e2, n2, u2 = frame.to_enu(lat, lon, alt)
    assert np.max(np.abs(e2 - east)) < 0.01 and np.max(np.abs(n2 - north)) < 0.01 and np.max(np.abs(u2 - up)) < 0.01
    # And the other way round, from MAVLink's own resolution (1e-7 degrees).
    lat_i = np.round(lat * 1e7) / 1e7
    lon_i = np.round(lon * 1e7) / 1e7
    e3, n3, _ = frame.to_enu(lat_i, lon_i, alt)
    assert np.max(np.hypot(e3 - east, n3 - north)) < 0.02  # 1e-7 deg is about 1.1 cm


def test_the_origin_is_zero_and_north_is_north():
    frame = LocalFrame(-35.363261, 149.165230, 584.0)
    e, n, u = frame.to_enu(-35.363261, 149.165230, 584.0)
    assert abs(e) < 1e-6 and abs(n) < 1e-6 and abs(u) < 1e-6
    # One arc-minute of latitude is about 1852 m (the nautical mile) north, nothing east.
    e, n, _ = frame.to_enu(-35.363261 + 1 / 60, 149.165230, 584.0)
    assert abs(e) < 0.5 and n == pytest.approx(1849.0, abs=5.0)
    e, n, _ = frame.to_enu(-35.363261, 149.165230 + 0.01, 584.0)
    assert e == pytest.approx(0.01 * np.pi / 180 * 6378137 * np.cos(np.radians(35.363261)), rel=2e-3) and abs(n) < 1.0


def test_an_origin_out_of_range_is_refused():
    with pytest.raises(ValueError, match="origin out of range"):
        LocalFrame(95.0, 0.0)
