"""The whole loop on the arducopter profile against the whole loop on real ArduCopter SITL.

``coverage-loop.yaml`` (two copters, a square flood, a moving density, no wind, k = 1.5) was flown
on SITL with the proportional law and with FATII (``coverage-loop-*.csv``). The in-process mock
with the arducopter profile must show what the real copters showed: the proportional law's
largest error swings with a period that shrinks as the swing decays (the vehicle is
acceleration limited), its minima where SITL's were, and it settles below 1 m at about the same
time; FATII's does not settle by the end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.bench.profile import below_from, error_minima, model_largest_error, sitl_largest_error

SITL_MINIMA_S = (5.0, 12.9, 19.8, 26.1, 31.9)  # the proportional law's largest error, on SITL
SITL_BELOW_1M_FROM_S = 53.3


def test_the_recorded_sitl_run_has_the_figures_the_issue_gives():
    t, error = sitl_largest_error("proportional")
    assert error_minima(t, error) == pytest.approx(SITL_MINIMA_S, abs=0.06)
    assert below_from(t, error) == pytest.approx(SITL_BELOW_1M_FROM_S, abs=0.1)


def test_proportional_swings_as_sitl_did_and_settles_about_when_it_did():
    t, error, _ = model_largest_error("proportional")
    found = error_minima(t, error)
    assert len(found) == len(SITL_MINIMA_S), found
    for ours, sitl in zip(found, SITL_MINIMA_S, strict=True):
        assert abs(ours - sitl) <= 1.5, f"a minimum at {ours:.2f} s, SITL's at {sitl} s"
    periods = np.diff(found)
    assert periods[-1] < periods[0]  # the swing's period shrinks as it decays: acceleration limited
    settled = below_from(t, error)
    assert abs(settled - SITL_BELOW_1M_FROM_S) <= 10.0, f"below 1 m from {settled:.1f} s, SITL from 53.3 s"
    assert error[-1] == pytest.approx(1.0 / 1.5, abs=0.05)  # then the lag floor |c_dot| / k, as on SITL


def test_fatii_at_the_same_gain_never_settles():
    """SITL: FATII's largest error still swings by metres over the last seconds (2 to 8 m)."""
    t, error, _ = model_largest_error("fatii")
    last5, last10 = error[t >= t[-1] - 5.0], error[t >= t[-1] - 10.0]
    assert last5.min() < 3.0 and last5.max() > 4.0
    assert last10.max() > 6.0
    assert below_from(t, error) == math.inf  # never below 1 m for good
