"""The arducopter profile held to what real ArduCopter SITL did with gcs's setpoints.

``sim_backend/data/arducopter-sitl/guided-velocity-response.csv`` is replayed through the plant
with the profile: every step's t10 / t63 / t90 within 15 % of SITL's, each sine's gain within
0.1 and phase within 20 deg at 8, 4 and 2 s (at 1 s the loop hardly follows at all).
tests/sim/test_px4_profile_fit.py holds the px4 profile to PX4 SITL's data the same way.
"""

from __future__ import annotations

import math

import pytest

from sim_backend.fit import CHECKED_PERIODS_S, compare, load_trace, sines, steps
from sim_backend.profiles import ARDUCOPTER


@pytest.fixture(scope="module")
def report():
    return compare(ARDUCOPTER)


def test_the_data_gives_the_figures_its_readme_states():
    """The step and sine figures computed here are the ones the measurement's README gives."""
    trace = load_trace()
    first = {(s.start, s.end): s for s in steps(trace) if s.axis == "east"}
    assert (first[(0.0, 5.0)].t10, first[(0.0, 5.0)].t63, first[(0.0, 5.0)].t90) == pytest.approx(
        (0.56, 1.56, 2.26), abs=0.011
    )
    assert (first[(0.0, 10.0)].t63, first[(0.0, 10.0)].t90) == pytest.approx((2.88, 4.40), abs=0.011)
    readme = {8.0: (0.94, -26.0), 4.0: (0.84, -46.0), 2.0: (0.37, -166.0)}
    for sine in sines(trace):
        if sine.period_s in readme:
            gain, phase = readme[sine.period_s]
            assert sine.gain == pytest.approx(gain, abs=0.01) and sine.phase_deg == pytest.approx(phase, abs=1.0)


@pytest.mark.slow(seconds=5)
def test_every_step_reaches_10_63_and_90_percent_within_15_percent_of_sitl(report):
    assert len(report["steps"]) == 8  # 0 -> 5 -> 0 -> -5 -> 0 -> 10 -> 0 east, 0 -> 2 -> 0 north
    for row in report["steps"]:
        data, model = row["data"], row["model"]
        for key in ("t10", "t63", "t90"):
            assert math.isfinite(model[key])
            assert abs(model[key] - data[key]) <= 0.15 * data[key], (
                f"{data['axis']} {data['start']} -> {data['end']}: {key} {model[key]:.2f} s, SITL {data[key]:.2f} s"
            )


def test_each_sine_s_gain_within_0_1_and_phase_within_20_degrees(report):
    checked = [row for row in report["sines"] if row["data"]["period_s"] in CHECKED_PERIODS_S]
    assert [row["data"]["period_s"] for row in checked] == [8.0, 4.0, 2.0]
    for row in checked:
        data, model = row["data"], row["model"]
        phase_gap = (model["phase_deg"] - data["phase_deg"] + 180.0) % 360.0 - 180.0
        assert abs(model["gain"] - data["gain"]) <= 0.1, f"{data['period_s']} s: gain {model['gain']:.2f}"
        assert abs(phase_gap) <= 20.0, f"{data['period_s']} s: phase {model['phase_deg']:.0f} deg"


def test_the_velocity_error_over_the_whole_trace(report, capsys):
    rms = report["rms_velocity_error_mps"]
    with capsys.disabled():
        print(f"\n  arducopter profile against SITL: RMS velocity error {rms:.3f} m/s over the whole trace")
    assert rms < 0.1  # the fit gives 0.054 m/s (docs/sitl.md); the old mock (0.6 s lag, 0.1 s delay) 1.44
