"""gcs tune (gcs.study.tune): the tune file, the objective over a trial's runs, the fragment, and a
small study on a LocalCluster that is stopped and resumed from its SQLite storage."""

from __future__ import annotations

import io
import math
from pathlib import Path

import pytest
import yaml

from gcs.config import ConfigError
from gcs.study.sweep import ERROR_COLUMN
from gcs.study.tune import fragment, load_tune, run_tune, score

ROOT = Path(__file__).resolve().parents[1]


def tune_file(tmp_path: Path, **changes) -> Path:
    data = {
        "base": str(ROOT / "fleet.yaml"),
        "set": {"run.duration": 3, "run.settle_s": 1},
        "params": {"controller.k": {"low": 2, "high": 60, "log": True}},
        "seeds": [0],
        "held_out": [1],
        "trials": 3,
    }
    data.update(changes)
    path = tmp_path / "tune.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_objective_is_the_mean_and_a_run_without_it_fails_the_trial():
    rows = [{"x": 1.0, ERROR_COLUMN: None}, {"x": 3.0, ERROR_COLUMN: None}]
    assert score(rows, "x") == 2.0
    assert math.isnan(score([*rows, {"x": None, ERROR_COLUMN: None}], "x"))  # never settled
    assert math.isnan(score([*rows, {ERROR_COLUMN: "RunTimeLimit: ..."}], "x"))


def test_the_best_gains_as_a_fleet_file_fragment():
    assert fragment({"controller.k": 2.0, "controller.basis.period": 8.0, "controller.kind": "fatii"}) == {
        "controller": {"k": 2.0, "basis": {"period": 8.0}, "kind": "fatii"}
    }


@pytest.mark.parametrize(
    "changes",
    [
        {"held_out": [0]},  # tuned on what it is checked on
        {"params": {"controller.k": {"low": 5, "high": 1}}},
        {"params": {}},
        {"set": {"controller.k": 3}},
        {"reference": {"controller.kind": "fatii"}},  # compared on a key that is not tuned
    ],
)
def test_a_bad_tune_file_is_one_clear_error(tmp_path, changes):
    with pytest.raises(ConfigError):
        load_tune(tune_file(tmp_path, **changes))


def test_a_tuned_key_the_fleet_file_does_not_have_is_refused_before_anything_runs(tmp_path):
    path = tune_file(tmp_path, params={"controller.gain": {"low": 1, "high": 2}})
    with pytest.raises(ConfigError, match=r"controller\.gain"):
        run_tune(path, out=io.StringIO(), client=object())


@pytest.mark.slow(seconds=9)
def test_a_small_study_runs_on_dask_and_resumes_from_its_storage(tmp_path):
    from distributed import Client, LocalCluster

    path = tune_file(tmp_path, reference={"controller.k": 4.0})
    with (
        LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        first = run_tune(path, out=io.StringIO(), client=client)
        said = io.StringIO()
        again = run_tune(path, trials=4, out=said, client=client)
    assert (first.trials_run, again.trials_run) == (3, 1)  # the 3 kept count: one more makes 4
    assert "4 trials, 3 in tune.db already, 1 to run" in said.getvalue()
    assert 2.0 <= again.best["controller.k"] <= 60.0 and again.best_value <= first.best_value
    assert again.held_out is not None and again.held_out_base is not None  # said, on floods never tuned on
    assert again.reference_value is not None and again.reference_value > 0.0  # k = 4 on the tuning floods
    text = (tmp_path / "best.yaml").read_text()
    assert "# the reference {'controller.k': 4.0} on the same floods:" in text
    best = yaml.safe_load(text)
    assert best == {"controller": {"k": again.best["controller.k"]}}
    assert (tmp_path / "tune.db").exists()


def test_the_shipped_tune_files_are_valid():
    """The tune files of examples/tune/ (docs/sweeps.md's results) load, and their base files exist."""
    shipped = sorted((ROOT / "examples" / "tune").glob("*.yaml"))
    assert shipped
    for path in shipped:
        spec = load_tune(path)
        assert (path.parent / spec.base).is_file(), path
        assert spec.reference and set(spec.reference) <= set(spec.params)
