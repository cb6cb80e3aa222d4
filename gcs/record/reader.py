"""A run's rerun recording read back, with rerun's own reader: ``read_run`` (what ``gcs inspect``
recomputes the summary from), ``read_maps`` (the map at chosen ticks, for ``gcs plot``), and the
file's footer added afterwards (``add_footer``)."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from gcs.mission import Event


class RecordingError(Exception):
    """The file is not a gcs recording, or cannot be read at all."""


@dataclass
class RecordedRun:
    info: dict[str, Any]
    end: dict[str, Any]
    t: NDArray[np.float64]  # (ticks,)
    state: dict[str, NDArray[Any]]  # each (ticks, n)
    coverage_cost: NDArray[np.float64]  # (ticks,)
    events: list[Event]
    wall_span_s: float  # wall-clock span of the log, for runs that never wrote their end
    config: str = ""  # the effective fleet file (run/config), YAML


def _first(values: pa.Array) -> Any:
    item = values[0].as_py()
    if isinstance(item, list) and len(item) == 1:
        return item[0]
    return item


def _durations_s(column: pa.Array) -> NDArray[np.float64]:
    return column.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9


def _stream_chunks(path: Path) -> Iterator[Any]:
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer" is expected of an interrupted recording
        try:
            stream = RrdReader(path).stream()
        except (RuntimeError, ValueError) as first_error:
            stream = None
            repaired = _repair_copy(path, first_error)
        if stream is not None:
            yield from stream
            return
        try:
            yield from RrdReader(repaired).stream()
        except (RuntimeError, ValueError) as error:
            raise RecordingError(f"{path}: not a readable rerun recording ({error})") from None
        finally:
            repaired.unlink(missing_ok=True)


def _rerun_cli(args: Sequence[str], timeout_s: float) -> subprocess.CompletedProcess[str]:
    """rerun's own command line (the binary of the ``rerun-cli`` package, without importing rerun)."""
    cmd = [sys.executable, "-m", "rerun_cli", *args]
    env = dict(os.environ, RERUN_ANALYTICS="0", RUST_LOG="error")
    return subprocess.run(
        cmd, capture_output=True, text=True, env=env, timeout=timeout_s, check=False, stdin=subprocess.DEVNULL
    )


def add_footer(path: Path) -> str | None:
    """Give a recording written without a footer its footer (the manifest of its chunks, for
    random access): ``rerun rrd merge`` into a copy, which replaces the file. None when done,
    else why not (the file is left as it was: whole, readable, without a footer).

    Why afterwards: rerun's file sink keeps every chunk's manifest entry in memory until the file
    is closed, so a recording written with its footer grows the process by a few KB per chunk
    for as long as the run lasts (docs/reliability.md, the soak); this takes them in a child
    process, for the few seconds it lasts, at the end.
    """
    tmp = path.with_name(f".{path.name}.footer.rrd")
    timeout_s = 60.0 + path.stat().st_size / 2**20  # about 25 MB/s measured; generous
    try:
        proc = _rerun_cli(["rrd", "merge", "-o", str(tmp), str(path)], timeout_s)
        if proc.returncode != 0 or not tmp.is_file() or tmp.stat().st_size == 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [f"exit {proc.returncode}"]
            return f"rerun rrd merge failed: {tail[0]}"
        os.replace(tmp, path)
        return None
    except (OSError, subprocess.SubprocessError) as exc:
        return f"{type(exc).__name__}: {exc}"
    finally:
        tmp.unlink(missing_ok=True)


def _repair_copy(path: Path, error: Exception) -> Path:
    """A readable copy of a recording whose tail was cut mid-message (the writer was killed).

    rerun's own ``rrd merge --continue-on-error`` keeps every complete message.
    """
    fd, name = tempfile.mkstemp(suffix=".rrd")
    os.close(fd)
    out = Path(name)
    proc = _rerun_cli(["rrd", "merge", "--continue-on-error", "-o", str(out), str(path)], 600.0)
    if proc.returncode != 0 or out.stat().st_size == 0:
        out.unlink(missing_ok=True)
        raise RecordingError(f"{path}: not a readable rerun recording ({error})")
    return out


def _event_field(batch: pa.RecordBatch, name: str) -> list[Any]:
    if name not in batch.schema.names:
        return [""] * batch.num_rows
    return [value[0] if value else "" for value in batch.column(name).to_pylist()]


@dataclass
class _RunParts:
    """What the chunks of a recording hold, gathered in stream order (rerun's tools may split an
    entity's components across chunks, or write a tick twice)."""

    info: dict[str, Any] = field(default_factory=dict)
    end: dict[str, Any] = field(default_factory=dict)
    state_parts: dict[str, list[tuple[NDArray[np.int64], Any]]] = field(default_factory=dict)
    cost_t: list[NDArray[np.float64]] = field(default_factory=list)
    cost_v: list[NDArray[np.float64]] = field(default_factory=list)
    state_t: dict[int, float] = field(default_factory=dict)  # tick -> sim_time
    events: list[tuple[float, Event]] = field(default_factory=list)
    log_times: list[int] = field(default_factory=list)
    config: str = ""

    def add(self, chunk: Any) -> None:
        entity = chunk.entity_path
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "log_time" in names:
            lt = batch.column("log_time").cast(pa.int64()).to_numpy(zero_copy_only=False)
            if lt.size:
                self.log_times += [int(lt.min()), int(lt.max())]
        if entity == "/run/info":
            self.info = {name: _first(batch.column(name)) for name in names if not name.startswith("rerun.")}
        elif entity == "/run/config":
            text = batch.column("TextDocument:text")[0].as_py()
            self.config = text[0] if isinstance(text, list) else str(text)
        elif entity == "/run/end":
            self.end = {name: _first(batch.column(name)) for name in names if not name.startswith("rerun.")}
        elif entity == "/fleet/state":
            # Each component with its chunk's ticks: rerun's tools may split them across chunks.
            ticks = batch.column("tick").cast(pa.int64()).to_numpy(zero_copy_only=False)
            sim_t = _durations_s(batch.column("sim_time"))
            for tick, x in zip(ticks.tolist(), sim_t.tolist(), strict=True):
                self.state_t[tick] = x
            for name in names:
                if name.startswith("rerun.") or name in ("sim_time", "tick", "log_time"):
                    continue
                self.state_parts.setdefault(name, []).append((ticks, batch.column(name)))
        elif entity == "/fleet/coverage_cost":
            self.cost_t.append(_durations_s(batch.column("sim_time")))
            self.cost_v.append(batch.column("Scalars:scalars").flatten().to_numpy(zero_copy_only=False))
        elif entity == "/events":
            # Each value is a one-item list; rerun leaves out a component that was an empty string.
            fields = {
                name: _event_field(batch, name) for name in ("event_t", "event_uav", "event_kind", "event_detail")
            }
            for row in range(batch.num_rows):
                ev = Event(
                    float(fields["event_t"][row]),
                    *(str(fields[k][row]) for k in ("event_uav", "event_kind", "event_detail")),
                )
                self.events.append((ev.t, ev))

    def state(self, n: int) -> tuple[NDArray[np.float64], dict[str, NDArray[Any]]]:
        """The ticks every component has (all of them, unless a kill cut a batch), in order: their
        times, and each component's rows (ticks, n) at them."""
        common = set(self.state_t)
        for parts in self.state_parts.values():
            common &= set(np.concatenate([ticks for ticks, _ in parts]).tolist())
        tick_order = np.array(sorted(common), dtype=np.int64)
        t_sorted = np.array([self.state_t[k] for k in tick_order.tolist()], dtype=float)
        state: dict[str, NDArray[Any]] = {}
        for name, parts in self.state_parts.items():
            ticks = np.concatenate([ticks for ticks, _ in parts])
            rows = np.concatenate([c.flatten().to_numpy(zero_copy_only=False) for _, c in parts]).reshape(-1, n)
            last = {tick: i for i, tick in enumerate(ticks.tolist())}  # a tick written twice: its last row
            state[name] = rows[np.array([last[k] for k in tick_order.tolist()], dtype=np.intp)]
        if not self.state_t:  # stopped before the mission's first tick: a run of no tick, its events kept
            names = ("x", "y", "altitude", "error", "covering", "airborne", "inside", "command_speed", "mass", "soc")
            state = {name: np.zeros((0, n)) for name in (*names, "phase")}
        return t_sorted, state

    def coverage_cost(self, t_sorted: NDArray[np.float64]) -> NDArray[np.float64]:
        ct = np.concatenate(self.cost_t) if self.cost_t else np.zeros(0)
        cv = np.concatenate(self.cost_v) if self.cost_v else np.zeros(0)
        cost = np.zeros(t_sorted.size)
        if ct.size:
            lookup = dict(zip(ct.tolist(), cv.tolist(), strict=True))
            cost = np.array([lookup.get(x, 0.0) for x in t_sorted.tolist()])
        return cost


def read_run(path: str | Path) -> RecordedRun:
    """Everything ``gcs inspect`` needs, from the recording alone, with rerun's reader."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    parts = _RunParts()
    for chunk in _stream_chunks(path):
        parts.add(chunk)
    if not parts.info:
        raise RecordingError(f"{path}: not a gcs run recording (no run/info)")
    t_sorted, state = parts.state(len(parts.info["uavs"]))
    span = (max(parts.log_times) - min(parts.log_times)) / 1e9 if parts.log_times else 0.0
    return RecordedRun(
        info=parts.info,
        end=parts.end,
        t=t_sorted,
        state=state,
        coverage_cost=parts.coverage_cost(t_sorted),
        events=[ev for _, ev in sorted(parts.events, key=lambda item: item[0])],
        wall_span_s=span,
        config=parts.config,
    )


@dataclass
class MapFrame:
    """What the map showed at one tick: region rings, cell segments (with owner rows), UAV
    positions, targets (with their UAV rows) and the USV."""

    t: float
    region: list[NDArray[np.float64]] = field(default_factory=list)
    cells: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2, 2)))
    cell_owner: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    uavs: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    targets: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    target_owner: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    usv: NDArray[np.float64] = field(default_factory=lambda: np.full(2, np.nan))


def read_maps(path: str | Path, times: Sequence[float], run: RecordedRun | None = None) -> list[MapFrame]:
    """The map at the recorded ticks nearest to each of ``times`` (one frame each, in order);
    ``run``: the same file's ``read_run``, if already read."""
    run_t = (run or read_run(path)).t
    picked = [float(run_t[np.argmin(np.abs(run_t - t))]) for t in times]
    wanted = {round(t, 6): MapFrame(t) for t in picked}
    for chunk in _stream_chunks(Path(path)):
        entity = chunk.entity_path
        if not entity.startswith("/map/"):
            continue
        batch = chunk.to_record_batch()
        if "sim_time" not in batch.schema.names:
            continue
        t = _durations_s(batch.column("sim_time"))
        rows = [(r, wanted[round(float(x), 6)]) for r, x in enumerate(t) if round(float(x), 6) in wanted]
        if not rows:
            continue
        columns = {name.split(":")[-1]: batch.column(name) for name in batch.schema.names if ":" in name}
        # A component at a time: rerun's own tools (``rrd optimize``) may put one entity's
        # components in different chunks.
        strips, class_ids, positions = (columns.get(k) for k in ("strips", "class_ids", "positions"))
        for row, frame in rows:
            if entity == "/map/region" and strips is not None:
                frame.region = [np.asarray(s, dtype=float) for s in strips[row].as_py() or []]
            elif entity == "/map/cells":
                if strips is not None:
                    frame.cells = np.asarray(strips[row].as_py() or [], dtype=float).reshape(-1, 2, 2)
                if class_ids is not None:
                    frame.cell_owner = np.asarray(class_ids[row].as_py() or [], dtype=np.intp)
            elif entity in ("/map/uavs", "/map/targets", "/map/usv"):
                if entity == "/map/targets" and class_ids is not None:
                    frame.target_owner = np.asarray(class_ids[row].as_py() or [], dtype=np.intp)
                if positions is None:
                    continue
                xy = np.asarray(positions[row].as_py() or [], dtype=float).reshape(-1, 2)
                if entity == "/map/uavs":
                    frame.uavs = xy
                elif entity == "/map/targets":
                    frame.targets = xy
                else:
                    frame.usv = xy[0] if xy.size else frame.usv
    return [wanted[round(t, 6)] for t in picked]
