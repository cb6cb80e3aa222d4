"""The px4 profile held to what real PX4 SITL (SIH) did with velocity setpoints in OFFBOARD.

``sim_backend/data/px4-sitl/offboard-velocity-response.csv`` (the fit's) and its ``-repeat`` (a
second run of the same flight, not fitted to) are replayed through the plant with the profile and
held to the arducopter profile's tests (tests/sim/test_profile_fit.py): every step's t10 and t63
within 15 % of the data's, each sine's gain within 0.1 and phase within 20 deg at 8, 4 and 2 s, and
the RMS velocity error over the whole trace.

t90 is held only as far as the data defines it. PX4's velocity reaches 90 % of a step only in its
integrator's slow creep (1-2 % of the step per second), so on several steps the data does not
reach it within the step's segment (nan); where it does, its t90 is when the noise first crosses
the level (3.5-5.9 s over three runs for the same 10 -> 0 step, the data's README), and the
model's after the steps back to zero is 4.3-6 s or beyond. So: where the data's t90 lies beyond
its segment, the model's must too, or fall in the segment's last 15 % (``time_gap``); and every
step's share at the end of its segment, what t90 stood for, within 0.05 of the data's.
"""

from __future__ import annotations

import math

import pytest

from sim_backend.fit import (
    CHECKED_PERIODS_S,
    END_SHARE_TOLERANCE,
    PX4_SITL_DATA,
    TOLERANCE,
    compare,
    load_trace,
    sines,
    steps,
    time_gap,
)
from sim_backend.profiles import PX4, G

RUNS = {"run": PX4_SITL_DATA.csv, "repeat": PX4_SITL_DATA.repeat}


@pytest.fixture(scope="module", params=sorted(RUNS))
def report(request):
    return compare(PX4, RUNS[request.param])


def test_the_data_gives_the_figures_its_readme_states():
    """Its README's table, from the same functions (times counted from the first row showing the
    new setpoint, up to 20 ms after its send; the phase against the held setpoint, so 25 ms of
    the 20 Hz hold less than the README's, against the continuous sine)."""
    trace = load_trace(PX4_SITL_DATA.csv)
    east = {(s.start, s.end): s for s in steps(trace, levels="velocity") if s.axis == "east"}
    readme = {(0.0, 5.0): (0.30, 1.03, 7.9), (5.0, 0.0): (0.25, 0.78, 4.5), (-5.0, 0.0): (0.25, 0.77, 4.0)}
    for change, times in readme.items():
        s = east[change]
        assert (s.t10, s.t63, s.t90) == pytest.approx(times, abs=0.06)
    assert math.isnan(east[(0.0, -5.0)].t90) and math.isnan(east[(0.0, 10.0)].t90)  # "> 8 s"
    assert east[(0.0, 10.0)].t63 == pytest.approx(1.47, abs=0.02)
    assert east[(0.0, 5.0)].at_end == pytest.approx(0.89, abs=0.01)  # "89 %"
    ten = east[(0.0, 10.0)]
    assert ten.v0 + ten.at_end * (10.0 - ten.v0) == pytest.approx(8.8, abs=0.05)  # "8.78 m/s" at the end
    table = {8.0: (0.69, -28.0), 4.0: (0.62, -53.0), 2.0: (0.46, -91.0), 1.0: (0.23, -158.0)}
    for sine in sines(trace):
        gain, phase = table[sine.period_s]
        hold = 360.0 * 0.025 / sine.period_s
        assert sine.gain == pytest.approx(gain, abs=0.01)
        assert sine.phase_deg == pytest.approx(phase + hold, abs=1.0)


def test_the_fit_finds_sih_s_own_drag_and_keeps_px4_s_gains_and_tilt():
    """The drag is fitted; it comes out as SIH_KDV / SIH_MASS (1 /s), which the profile's top speed
    follows from (the README: about 9.8 m/s at the 45 deg limit)."""
    assert PX4.measured and "02e73e3b" in PX4.source
    assert PX4.drag_linear == pytest.approx(1.0, abs=0.02) and PX4.drag == 0.0
    assert (PX4.vel_p, PX4.vel_i, PX4.lean_accel_max) == pytest.approx((1.8, 0.4, G))
    assert PX4.top_speed == pytest.approx(9.8, abs=0.15)


@pytest.mark.slow(seconds=5)
def test_every_step_reaches_10_and_63_percent_within_15_percent_of_sitl(report):
    assert len(report["steps"]) == 8  # 0 -> 5 -> 0 -> -5 -> 0 -> 10 -> 0 east, 0 -> 2 -> 0 north
    for row in report["steps"]:
        data, model = row["data"], row["model"]
        for key in ("t10", "t63"):
            assert math.isfinite(model[key])
            assert abs(model[key] - data[key]) <= TOLERANCE * data[key], (
                f"{data['axis']} {data['start']} -> {data['end']}: {key} {model[key]:.2f} s, SITL {data[key]:.2f} s"
            )


@pytest.mark.slow(seconds=5)
def test_where_sitl_does_not_reach_90_percent_the_model_does_not_either_before_the_last_15_percent(report):
    censored = [row for row in report["steps"] if math.isnan(row["data"]["t90"])]
    assert len(censored) >= 3  # 0 -> -5, 0 -> 10, north 0 -> 2 in both runs
    for row in censored:
        data, model = row["data"], row["model"]
        gap = time_gap(data["t90"], model["t90"], data["window_s"])
        assert gap <= TOLERANCE, f"{data['axis']} {data['start']} -> {data['end']}: t90 {model['t90']:.2f} s"


@pytest.mark.slow(seconds=5)
def test_every_step_ends_its_segment_within_5_points_of_sitl_s_share(report):
    for row in report["steps"]:
        data, model = row["data"], row["model"]
        assert abs(model["at_end"] - data["at_end"]) <= END_SHARE_TOLERANCE, (
            f"{data['axis']} {data['start']} -> {data['end']}: {model['at_end']:.0%}, SITL {data['at_end']:.0%}"
        )


@pytest.mark.slow(seconds=5)
def test_each_sine_s_gain_within_0_1_and_phase_within_20_degrees(report):
    checked = [row for row in report["sines"] if row["data"]["period_s"] in CHECKED_PERIODS_S]
    assert [row["data"]["period_s"] for row in checked] == [8.0, 4.0, 2.0]
    for row in checked:
        data, model = row["data"], row["model"]
        phase_gap = (model["phase_deg"] - data["phase_deg"] + 180.0) % 360.0 - 180.0
        assert abs(model["gain"] - data["gain"]) <= 0.1, f"{data['period_s']} s: gain {model['gain']:.2f}"
        assert abs(phase_gap) <= 20.0, f"{data['period_s']} s: phase {model['phase_deg']:.0f} deg"


@pytest.mark.slow(seconds=5)
def test_the_velocity_error_over_the_whole_trace(report, capsys):
    rms = report["rms_velocity_error_mps"]
    with capsys.disabled():
        print(f"\n  px4 profile against {report['measurement']}: RMS velocity error {rms:.3f} m/s")
    # The fit gives 0.133 m/s (the repeat 0.144; PX4's own velocity noise at hover is 0.02-0.06
    # m/s); the guessed profile it replaced, 0.79.
    assert rms < 0.16
