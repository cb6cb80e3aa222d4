"""Sweeps: many runs of the in-process mock over the values of some fleet-file keys (docs/sweeps.md).

The core is pure: a sweep file (``SweepSpec``), the runs it asks for (``sweep_points``: every
combination of the axes' values, times the seeds), and a run's summary flattened to one row
(``flatten_summary``). ``run_point`` flies one of them; ``run_sweep`` is the adapter that hands
them to a Dask cluster (a ``LocalCluster`` on this machine's cores by default, or an existing
scheduler) and writes the rows to one Parquet file as they come back, so that a sweep
interrupted and started again runs only what is not in it yet.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO, TypeVar

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from gcs import __version__
from gcs.config import ConfigError, FleetConfig, load_fleet

Spec = TypeVar("Spec", bound=BaseModel)
KEY_COLUMN = "run_key"  # a run's identity: its axes' values and its seed (what a restart skips)
BASE_COLUMN = "sweep_base"  # what every run shares: the base file's text and the `set` values
ERROR_COLUMN = "error"  # None, or why the run gave no summary (it raised, or ran out of time)
WRITE_EVERY_S = 2.0  # the results file is rewritten at most this often while runs come back
# Summary entries that are not figures of the run: its geometry and where its recording went.
NOT_FIGURES = frozenset({"fence.polygon", "rrd"})
# Figures that differ between two runs of the same seed (the machine's, not the run's).
WALL_COLUMNS = ("wall_time_s", "run_wall_s", "late_ticks", "skipped_ticks")


class RangeAxis(BaseModel):
    """start, start + step, ... up to stop (included when it falls on a step)."""

    model_config = ConfigDict(extra="forbid")
    range: list[float] = Field(min_length=3, max_length=3, description="[start, stop, step]")

    @model_validator(mode="after")
    def _steps(self) -> RangeAxis:
        start, stop, step = self.range
        if step == 0 or (stop - start) / step < 0:
            raise ValueError(f"[start, stop, step] = {self.range} never reaches stop")
        if (stop - start) / step > 10_000:
            raise ValueError(f"{self.range} has more than 10000 values")
        return self

    def values(self) -> list[Any]:
        start, stop, step = self.range
        count = math.floor((stop - start) / step + 1e-9) + 1
        out = [start + k * step for k in range(count)]
        return [int(v) if all(float(x).is_integer() for x in self.range) else round(v, 12) for v in out]


class RandomAxis(BaseModel):
    """n draws, uniform in [low, high] (or log-uniform), from their own seed: the same every time."""

    model_config = ConfigDict(extra="forbid")
    random: RandomDraws

    def values(self) -> list[Any]:
        r = self.random
        rng = np.random.default_rng(r.seed)
        if r.log:
            drawn = np.exp(rng.uniform(math.log(r.low), math.log(r.high), r.n))
        else:
            drawn = rng.uniform(r.low, r.high, r.n)
        if r.integer:
            return [int(v) for v in np.floor(drawn)]
        return [float(v) for v in drawn]


class RandomDraws(BaseModel):
    model_config = ConfigDict(extra="forbid")
    low: float
    high: float
    n: int = Field(ge=1, le=10_000)
    seed: int = 0
    log: bool = False
    integer: bool = False

    @model_validator(mode="after")
    def _bounds(self) -> RandomDraws:
        if not self.high > self.low:
            raise ValueError(f"high ({self.high}) must be above low ({self.low})")
        if self.log and self.low <= 0:
            raise ValueError("log draws need low > 0")
        return self


RandomAxis.model_rebuild()


class SweepSpec(BaseModel):
    """A sweep file (docs/sweeps.md)."""

    model_config = ConfigDict(extra="forbid")
    base: str = Field(description="the fleet file every run starts from, relative to the sweep file")
    set: dict[str, Any] = Field(default_factory=dict, description="fleet keys set for every run")
    seeds: int | list[int] = Field(default=1, description="n (run.seed = 0 .. n - 1) or the seeds themselves")
    axes: dict[str, list[Any] | RangeAxis | RandomAxis] = Field(default_factory=dict)
    out: str = Field(default="results.parquet", description="the results, relative to the sweep file")
    time_limit_s: float = Field(default=600.0, gt=0, description="wall seconds a run may take")
    record: bool = Field(default=False, description="write each run's recording next to the results")

    @model_validator(mode="after")
    def _sizes(self) -> SweepSpec:
        if isinstance(self.seeds, int) and not 1 <= self.seeds <= 10_000:
            raise ValueError(f"seeds: {self.seeds}: between 1 and 10000")
        if isinstance(self.seeds, list) and (not self.seeds or len(set(self.seeds)) != len(self.seeds)):
            raise ValueError("seeds: a list of distinct seeds, at least one")
        for key, axis in self.axes.items():
            if isinstance(axis, list) and not axis:
                raise ValueError(f"axes.{key}: no values")
            if key in self.set:
                raise ValueError(f"{key} is both an axis and in set")
        if "run.seed" in self.axes or "run.seed" in self.set:
            raise ValueError("run.seed is the sweep's own (seeds:)")
        return self

    def seed_list(self) -> list[int]:
        return list(range(self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)

    def axis_values(self) -> dict[str, list[Any]]:
        return {key: axis if isinstance(axis, list) else axis.values() for key, axis in self.axes.items()}


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: its axes' values and its seed."""

    values: dict[str, Any]
    seed: int

    @property
    def key(self) -> str:
        text = json.dumps({"values": self.values, "seed": self.seed}, sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def overrides(self, common: dict[str, Any]) -> list[str]:
        """The ``--set`` lines of this run (JSON is YAML: lists, strings and null come through)."""
        pairs = {**common, **self.values, "run.seed": self.seed}
        return [f"{key}={json.dumps(value)}" for key, value in pairs.items()]


def sweep_points(spec: SweepSpec) -> list[SweepPoint]:
    """Every combination of the axes' values (in the order the file gives them), for every seed."""
    axes = spec.axis_values()
    keys = list(axes)
    combos = itertools.product(*(axes[k] for k in keys)) if keys else [()]
    return [SweepPoint(dict(zip(keys, combo, strict=True)), seed) for combo in combos for seed in spec.seed_list()]


def load_spec(path: str | Path, model: type[Spec], expected: str) -> Spec:
    """Read and check a sweep's or a tune's file as ``model``; every problem is a ``ConfigError``
    naming the key (``expected``: what the file should hold, for one that is not a mapping)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(str(path), None, f"cannot read it: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), None, f"not YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), None, f"expected a mapping with {expected}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        error = exc.errors(include_url=False)[0]
        key = ".".join(str(part) for part in error["loc"])
        raise ConfigError(str(path), key or None, error["msg"]) from None


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file."""
    return load_spec(path, SweepSpec, "base:, axes:, ...")


def flatten_summary(summary: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A run's summary as one row: nested figures by dotted name (``tracking_error_m.settled_rms``),
    lists as JSON text, and the events as a count per kind (``events.landed``)."""
    row: dict[str, Any] = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if name in NOT_FIGURES:
            continue
        if key == "events" and not prefix and isinstance(value, list):
            for kind in sorted({str(e.get("kind")) for e in value}):
                row[f"events.{kind}"] = sum(1 for e in value if e.get("kind") == kind)
        elif isinstance(value, dict):
            row.update(flatten_summary(value, f"{name}."))
        elif isinstance(value, list | tuple):
            row[name] = json.dumps(value)
        else:
            row[name] = value
    return row


class RunTimeLimit(Exception):
    """A run that took longer than the sweep's time limit."""


def run_point(
    config: FleetConfig, values: dict[str, Any], seed: int, time_limit_s: float, rrd: str | None = None
) -> dict[str, Any]:
    """Fly one run of a sweep on the in-process mock; its row (the values, the seed, its summary
    flattened, or its error). Never raises for the run's own failures: a sweep goes on."""
    from gcs.run import RunOptions, run_fleet

    row: dict[str, Any] = {**values, "seed": seed, ERROR_COLUMN: None}
    started = time.perf_counter()

    def watch(_record: object) -> None:
        if time.perf_counter() - started > time_limit_s:
            raise RunTimeLimit(f"over its time limit of {time_limit_s:g} s")

    try:
        options = RunOptions(mock=True, quiet=True, rrd=Path(rrd) if rrd else None, record=rrd is not None)
        summary, status = run_fleet(config, options, out=io.StringIO(), on_tick=watch)
        row.update(flatten_summary(summary))
        row["status"] = status
    except Exception as exc:  # the sweep's record of it, not the end of the sweep
        row[ERROR_COLUMN] = f"{type(exc).__name__}: {exc}"
    row["run_wall_s"] = time.perf_counter() - started
    return row


def _worker_version() -> str:
    import gcs

    return gcs.__version__


@dataclass
class SweepResult:
    total: int
    skipped: int
    ran: int
    failed: int
    out: Path


def read_results(path: Path) -> list[dict[str, Any]]:
    """The rows of a results file (none if it does not exist yet)."""
    if not path.exists():
        return []
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


AXES_METADATA = b"gcs_sweep_axes"  # the sweep's axis keys, in the file's schema metadata


def write_results(path: Path, rows: Sequence[dict[str, Any]], axes: Sequence[str] = ()) -> None:
    """All the rows to one Parquet file, replaced whole (a kill never leaves half a file); the
    sweep's axis keys go into the file's metadata (``gcs sweep report`` groups by them)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    arrays = {}
    for column in columns:
        values = [row.get(column) for row in rows]
        try:
            arrays[column] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types across runs: kept as text
            arrays[column] = pa.array([None if v is None else json.dumps(v, default=str) for v in values])
    table = pa.table(arrays).replace_schema_metadata({AXES_METADATA: json.dumps(list(axes)).encode()})
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    pq.write_table(table, partial)
    os.replace(partial, path)


def _base_identity(spec: SweepSpec, base: Path) -> str:
    text = base.read_bytes() + json.dumps(spec.set, sort_keys=True, default=str).encode()
    return hashlib.sha1(text).hexdigest()[:16]


def run_sweep(
    path: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    out: TextIO = sys.stderr,
    client: Any = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run a sweep file's runs not yet in its results, on Dask; rows written as they come back.

    ``client``: a ``distributed.Client`` to use as it is (tests); else one on ``scheduler`` or on
    a new LocalCluster of ``workers`` processes (default: this machine's cores)."""
    path = Path(path)
    spec = load_sweep(path)
    base = (path.parent / spec.base).resolve()
    results = (path.parent / spec.out).resolve()
    if not base.is_file():
        raise ConfigError(str(path), "base", f"no fleet file {base}")
    identity = _base_identity(spec, base)
    rows = read_results(results)
    other = {row.get(BASE_COLUMN) for row in rows} - {identity}
    if other:
        raise ConfigError(
            str(path),
            "out",
            f"{results} holds runs of another base fleet file or `set` (it changed since):"
            " give the sweep another `out`, or remove the file",
        )
    if retry_failed:
        rows = [row for row in rows if row.get(ERROR_COLUMN) is None]
    done = {row[KEY_COLUMN] for row in rows}
    points = sweep_points(spec)
    todo = [p for p in points if p.key not in done]
    # Every run's fleet file is loaded and checked here, before anything is sent: a bad axis
    # value is one clear error now, not a thousand failed rows later.
    configs = []
    for point in todo:
        try:
            configs.append(load_fleet(base, point.overrides(spec.set)))
        except ConfigError as exc:
            raise ConfigError(str(path), None, f"the run {point.values} (seed {point.seed}): {exc}") from None
    print(
        f"gcs sweep: {len(points)} runs, {len(points) - len(todo)} in {results.name} already, {len(todo)} to run",
        file=out,
        flush=True,
    )
    result = SweepResult(len(points), len(points) - len(todo), 0, 0, results)
    if not todo:
        return result
    record_dir = results.with_suffix("") if spec.record else None
    own_cluster = None
    if client is None:
        client, own_cluster = _connect(workers, scheduler)
    try:
        _check_versions(client)
        futures = {}
        for point, config in zip(todo, configs, strict=True):
            rrd = str(record_dir / f"{point.key}.rrd") if record_dir is not None else None
            key = f"gcs-run-{point.key}"
            futures[key] = (
                client.submit(run_point, config, point.values, point.seed, spec.time_limit_s, rrd, key=key),
                point,
            )
        result = _collect(futures, list(spec.axes), rows, identity, results, result, out, on_row)
    finally:
        if own_cluster is not None:
            client.close()
            own_cluster.close()
    return result


def _connect(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise ConfigError("--scheduler", None, f"no Dask scheduler at {scheduler}: {exc}") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
    )
    return Client(cluster), cluster


def _check_versions(client: Any) -> None:
    """Every worker runs the gcs of the client, or the rows would mix two programs."""
    seen = client.run(_worker_version)
    wrong = {worker: version for worker, version in seen.items() if version != __version__}
    if wrong:
        listed = ", ".join(f"{w} has {v}" for w, v in sorted(wrong.items()))
        raise ConfigError("--scheduler", None, f"workers run another gcs than this one ({__version__}): {listed}")
    if not seen:
        raise ConfigError("--scheduler", None, "the Dask cluster has no workers")


def _collect(
    futures: dict[str, tuple[Any, SweepPoint]],
    axes: Sequence[str],
    rows: list[dict[str, Any]],
    identity: str,
    results: Path,
    result: SweepResult,
    out: TextIO,
    on_row: Callable[[dict[str, Any]], None] | None,
) -> SweepResult:
    from distributed import as_completed

    view = SweepView(out, len(futures))
    written = time.monotonic()
    try:
        for future in as_completed([future for future, _ in futures.values()]):
            point = futures[future.key][1]
            try:
                row = future.result()
            except Exception as exc:  # the worker died under it too often, or the task was lost
                row = {**point.values, "seed": point.seed, ERROR_COLUMN: f"{type(exc).__name__}: {exc}"}
            row[KEY_COLUMN] = point.key
            row[BASE_COLUMN] = identity
            rows.append(row)
            result.ran += 1
            result.failed += row.get(ERROR_COLUMN) is not None
            view.update(result.ran, result.failed)
            if on_row is not None:
                on_row(row)
            if time.monotonic() - written > WRITE_EVERY_S:
                write_results(results, rows, axes)
                written = time.monotonic()
    finally:
        write_results(results, rows, axes)  # what came back is kept, whatever stopped the sweep
        view.done()
    return result


class SweepView:
    """Runs done, failed and the time left: a live bar on a terminal, else a line every tenth."""

    def __init__(self, out: TextIO, total: int) -> None:
        self.out, self.total, self.started = out, total, time.monotonic()
        self._bar = None
        self._said = 0
        if out.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("runs"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed"),
                TimeRemainingColumn(),
                console=Console(file=out),
            )
            self._task = self._bar.add_task("runs", total=total, failed=0)
            self._bar.start()

    def update(self, done: int, failed: int) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=done, failed=failed)
            return
        if done * 10 // self.total > self._said or done == self.total:
            self._said = done * 10 // self.total
            elapsed = time.monotonic() - self.started
            left = elapsed / done * (self.total - done)
            print(
                f"gcs sweep: {done}/{self.total} runs, {failed} failed, about {left:.0f} s left",
                file=self.out,
                flush=True,
            )

    def done(self) -> None:
        if self._bar is not None:
            self._bar.stop()


def comparable(rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Rows by run key without the figures the machine decides (wall times): what two sweeps of
    the same seeds must agree on, whatever their number of workers."""
    return {row[KEY_COLUMN]: {k: v for k, v in row.items() if k not in WALL_COLUMNS} for row in rows}


__all__ = [
    "SweepPoint",
    "SweepSpec",
    "comparable",
    "flatten_summary",
    "load_sweep",
    "read_results",
    "run_point",
    "run_sweep",
    "sweep_points",
    "write_results",
]
