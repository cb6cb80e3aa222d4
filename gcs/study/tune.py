"""``gcs tune``: an Optuna study over a controller's gains, its trials flown on Dask (docs/sweeps.md).

A tune file names the base fleet file, the keys to tune and their ranges, the figure of the
summary to minimise (or maximise), the floods (``run.seed``) every trial is flown on and the
held-out floods the best gains are checked on (never tuned on). Each trial's runs go to the
same Dask cluster as a sweep's; as many trials are in flight as the cluster has workers. The
study is kept in SQLite next to the tune file, so a tune stopped and started again goes on
where it stopped; the best gains are written as a fleet-file fragment.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from gcs.config import ConfigError, FleetConfig, load_fleet
from gcs.study.sweep import ERROR_COLUMN, _check_versions, _connect, load_spec, run_point


class Param(BaseModel):
    """A key to tune: a number in [low, high] (log-scaled, or integer), or one of ``choices``."""

    model_config = ConfigDict(extra="forbid")
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _range(self) -> Param:
        if self.choices is not None:
            if not self.choices or self.low is not None or self.high is not None:
                raise ValueError("either choices or low and high")
            return self
        if self.low is None or self.high is None or not self.high > self.low:
            raise ValueError("low < high needed (or choices)")
        if self.log and self.low <= 0:
            raise ValueError("log needs low > 0")
        return self


class TuneSpec(BaseModel):
    """A tune file (docs/sweeps.md)."""

    model_config = ConfigDict(extra="forbid")
    base: str
    set: dict[str, Any] = Field(default_factory=dict)
    params: dict[str, Param] = Field(min_length=1)
    objective: str = "tracking_error_m.settled_rms"
    maximise: bool = False
    seeds: list[int] = Field(default_factory=lambda: [0, 1, 2], min_length=1)
    held_out: list[int] = Field(default_factory=lambda: [100, 101, 102])
    trials: int = Field(default=100, ge=1, le=100_000)
    storage: str = "tune.db"
    study: str | None = None
    out: str = "best.yaml"
    time_limit_s: float = Field(default=600.0, gt=0)
    sampler_seed: int = 0
    # The gains the best is compared with, on the tuning floods and the held-out ones (keys of
    # params; what is left out keeps the base file's value): hand-tuned ones, say.
    reference: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _apart(self) -> TuneSpec:
        if set(self.seeds) & set(self.held_out):
            raise ValueError("held_out floods must not be tuned on (seeds and held_out share a seed)")
        for key in self.params:
            if key in self.set:
                raise ValueError(f"{key} is both tuned and in set")
        for key in self.reference:
            if key not in self.params:
                raise ValueError(f"reference: {key} is not one of params")
        return self


def load_tune(path: str | Path) -> TuneSpec:
    """Read and check a tune file."""
    return load_spec(path, TuneSpec, "base:, params:, ...")


def suggest(trial: Any, params: dict[str, Param]) -> dict[str, Any]:
    """One trial's values of the tuned keys."""
    values: dict[str, Any] = {}
    for key, p in params.items():
        if p.choices is not None:
            values[key] = trial.suggest_categorical(key, p.choices)
        elif p.integer:
            values[key] = trial.suggest_int(key, int(p.low), int(p.high), log=p.log)
        else:
            values[key] = trial.suggest_float(key, p.low, p.high, log=p.log)
    return values


def score(rows: Sequence[dict[str, Any]], objective: str) -> float:
    """The objective over a trial's runs: the mean of the figure; NaN if any run has none (it
    failed, or never settled), which makes the trial a failure, not a good score."""
    values = []
    for row in rows:
        value = row.get(objective)
        if row.get(ERROR_COLUMN) is not None or not isinstance(value, int | float) or not math.isfinite(value):
            return math.nan
        values.append(float(value))
    return sum(values) / len(values)


def fragment(values: dict[str, Any]) -> dict[str, Any]:
    """Dotted keys as the nested mapping of a fleet file: {"controller.k": 2} -> {controller: {k: 2}}."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


@dataclass
class TuneResult:
    best: dict[str, Any]
    best_value: float
    trials_run: int
    trials_total: int
    held_out: float | None
    held_out_base: float | None  # the reference's (or the base file's own gains) on the held-out floods
    out: Path
    reference_value: float | None = None  # the reference on the tuning floods


def _configs(base: Path, common: dict[str, Any], values: dict[str, Any], seeds: Sequence[int]) -> list[FleetConfig]:
    import json

    pairs = {**common, **values}
    return [
        load_fleet(base, [*(f"{k}={json.dumps(v)}" for k, v in pairs.items()), f"run.seed={seed}"]) for seed in seeds
    ]


def run_tune(
    path: str | Path,
    trials: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    out: TextIO = sys.stderr,
    client: Any = None,
) -> TuneResult:
    """Run the tune file's study to its number of trials (those already in its storage count)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    path = Path(path)
    spec = load_tune(path)
    base = (path.parent / spec.base).resolve()
    if not base.is_file():
        raise ConfigError(str(path), "base", f"no fleet file {base}")
    try:  # the base with the tune's own keys at their lows: a bad key is an error now
        _configs(base, spec.set, {k: (p.choices[0] if p.choices else p.low) for k, p in spec.params.items()}, [0])
    except ConfigError as exc:
        raise ConfigError(str(path), None, f"the base with the tuned keys: {exc}") from None
    storage = f"sqlite:///{(path.parent / spec.storage).resolve()}"
    study = optuna.create_study(
        study_name=spec.study or path.stem,
        storage=storage,
        load_if_exists=True,
        direction="maximize" if spec.maximise else "minimize",
        sampler=optuna.samplers.TPESampler(seed=spec.sampler_seed),
    )
    total = trials if trials is not None else spec.trials
    done = sum(1 for t in study.trials if t.state.is_finished())
    todo = max(0, total - done)
    print(f"gcs tune: {total} trials, {done} in {spec.storage} already, {todo} to run", file=out, flush=True)
    own_cluster = None
    if client is None:
        client, own_cluster = _connect(workers, scheduler)
    try:
        _check_versions(client)
        parallel = max(1, len(client.scheduler_info()["workers"]))
        ran = _optimise(client, study, spec, base, todo, parallel, out)
        best = study.best_trial if any(t.state.name == "COMPLETE" for t in study.trials) else None
        held = held_base = reference = None
        if best is not None:
            reference = _evaluate(client, spec, base, spec.reference, spec.seeds)
        if best is not None and spec.held_out:
            held = _evaluate(client, spec, base, best.params, spec.held_out)
            held_base = _evaluate(client, spec, base, spec.reference, spec.held_out)
    finally:
        if own_cluster is not None:
            client.close()
            own_cluster.close()
    if best is None:
        raise ConfigError(str(path), None, f"no trial gave a value of {spec.objective} (see the trials' errors)")
    target = (path.parent / spec.out).resolve()
    _write_best(target, spec, best.params, best.value, held, held_base, reference)
    return TuneResult(dict(best.params), float(best.value), ran, total, held, held_base, target, reference)


def _optimise(client: Any, study: Any, spec: TuneSpec, base: Path, todo: int, parallel: int, out: TextIO) -> int:
    """Ask, fly and tell: ``parallel`` trials in flight, each its seeds' runs."""
    from distributed import as_completed
    from optuna.trial import TrialState

    in_flight: dict[int, tuple[Any, list[Any]]] = {}  # trial number -> (trial, its runs' futures)
    owner: dict[str, int] = {}
    asked = told = 0
    queue = as_completed([])
    finished: dict[int, list[dict[str, Any]]] = {}
    while told < todo:
        while asked < todo and len(in_flight) < parallel:
            trial = study.ask()
            values = suggest(trial, spec.params)
            try:
                configs = _configs(base, spec.set, values, spec.seeds)
            except ConfigError as exc:  # a combination the fleet file refuses: that trial failed
                study.tell(trial, state=TrialState.FAIL)
                print(f"gcs tune: trial {trial.number} refused: {exc}", file=out, flush=True)
                asked += 1
                told += 1
                continue
            futures = [
                client.submit(run_point, c, values, seed, spec.time_limit_s, pure=False)
                for c, seed in zip(configs, spec.seeds, strict=True)
            ]
            in_flight[trial.number] = (trial, futures)
            finished[trial.number] = []
            for future in futures:
                owner[future.key] = trial.number
                queue.add(future)
            asked += 1
        if not in_flight:
            continue
        future = next(queue)
        number = owner.pop(future.key)
        try:
            finished[number].append(future.result())
        except Exception as exc:
            finished[number].append({ERROR_COLUMN: f"{type(exc).__name__}: {exc}"})
        trial, futures = in_flight[number]
        if len(finished[number]) < len(futures):
            continue
        value = score(finished.pop(number), spec.objective)
        del in_flight[number]
        if math.isnan(value):
            study.tell(trial, state=TrialState.FAIL)
        else:
            study.tell(trial, value)
        told += 1
        best = _best_value(study)
        shown = "failed" if math.isnan(value) else f"{value:.4g}"
        print(f"gcs tune: trial {trial.number}: {shown}  (best {best})  [{told}/{todo}]", file=out, flush=True)
    return told


def _best_value(study: Any) -> str:
    try:
        return f"{study.best_value:.4g}"
    except ValueError:
        return "none yet"


def _evaluate(client: Any, spec: TuneSpec, base: Path, values: dict[str, Any], seeds: Sequence[int]) -> float | None:
    configs = _configs(base, spec.set, values, seeds)
    futures = [
        client.submit(run_point, c, values, seed, spec.time_limit_s, pure=False)
        for c, seed in zip(configs, seeds, strict=True)
    ]
    value = score([f.result() for f in futures], spec.objective)
    return None if math.isnan(value) else value


def _write_best(
    target: Path,
    spec: TuneSpec,
    params: dict[str, Any],
    value: float,
    held: float | None,
    held_base: float | None,
    reference: float | None = None,
) -> None:
    against = f"the reference {spec.reference}" if spec.reference else "the base file's own gains"
    lines = [
        f"# gcs tune: the best of the study, {spec.objective} = {value:.6g} over floods {spec.seeds}",
    ]
    if reference is not None:
        lines.append(f"# {against} on the same floods: {reference:.6g}")
    if held is not None:
        base_text = f"{held_base:.6g}" if held_base is not None else "none (a run failed)"
        lines.append(f"# held-out floods {spec.held_out}: {held:.6g} ({against}: {base_text})")
    lines.append(f"# with {spec.base} and set {spec.set}; merge into a fleet file, or pass each as --set")
    text = "\n".join(lines) + "\n" + yaml.safe_dump(fragment(params), sort_keys=False)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text)
