"""`gcs bench run`'s figures from its rounds: medians, the best runs, and each round's pair."""

import pytest

from gcs.bench.run import _medians


def test_the_recording_cost_of_the_medians_of_the_best_runs_and_of_each_rounds_pair():
    # Three rounds in minutes of different speeds: the medians of the rounds pair one minute's
    # run without a recording with another's with one; each round's pair is of one minute.
    walls = [(1.0, 1.5), (2.0, 2.2), (1.9, 2.3)]
    rounds = [
        {"plain": [p], "recorded": [r], "ticks": 100, "sim_time_s": 2.0, "settled_rms": 0.5, "recording_bytes": 9}
        for p, r in walls
    ]
    out = _medians(rounds)
    assert out["plain"]["ms_per_tick"] == pytest.approx(19.0)  # median 1.9 s over 100 ticks
    assert out["recording_cost"] == pytest.approx(2.2 / 1.9 - 1.0)
    assert out["best_recording_cost"] == pytest.approx(1.5 / 1.0 - 1.0)
    assert out["paired_recording_costs"] == pytest.approx([0.5, 0.1, 2.3 / 1.9 - 1.0])
    assert out["paired_recording_cost"] == pytest.approx(2.3 / 1.9 - 1.0)


def test_the_benches_find_the_repositorys_fleet_files():
    """Their default fleet files, named from where each bench module lives (moved once, from gcs/
    to gcs/bench/, its paths pointed into the package)."""
    import gcs.bench.controller
    import gcs.bench.sweep

    for path in (
        gcs.bench.controller.GUST_FLEET,
        gcs.bench.controller.PAPER_FLEET,
        gcs.bench.sweep.ROOT / "fleet.yaml",
    ):
        assert path.is_file(), path
