"""``gcs sweep report``: what a sweep's results say, per controller and per axis value.

``figure_table`` is pure (rows in, a table out): for each group of runs (a controller, and a
value of one axis), the median, the 90th percentile and the worst of each figure; the worst is
the largest, except for figures where more is better (the closest approach, the lowest charge,
how many covered). ``report`` reads the Parquet file and writes the tables (Markdown) and the
plots (PNG, like ``gcs plot``): box plots of each figure per controller, and a figure per axis.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.config import ConfigError
from gcs.study.sweep import AXES_METADATA, ERROR_COLUMN

DEFAULT_FIGURES = (
    "tracking_error_m.settled_rms",
    "tracking_error_m.settled_max",
    "separation.breach_ticks",
    "separation.closest_m",
    "covering.mean",
    "coverage_cost.mean",
    "battery.min_soc_airborne",
    "fence.time_outside_s",
    "run_wall_s",
)
# Figures where more is better: their worst is the smallest.
HIGHER_IS_BETTER = frozenset(
    {
        "separation.closest_m",
        "min_separation_m",
        "battery.min_soc_airborne",
        "covering.mean",
        "covering.min",
        "airborne.mean",
        "airborne.min",
    }
)
DPI = 110


@dataclass(frozen=True)
class GroupFigures:
    """One group of runs and one figure: how many runs had it, its median, p90 and worst."""

    group: str
    figure: str
    runs: int
    median: float
    p90: float
    worst: float


def _numbers(rows: Sequence[dict[str, Any]], figure: str) -> np.ndarray:
    values = [row.get(figure) for row in rows]
    return np.array([float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)], dtype=float)


def _stats(group: str, figure: str, values: np.ndarray) -> GroupFigures:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return GroupFigures(group, figure, 0, math.nan, math.nan, math.nan)
    higher = figure in HIGHER_IS_BETTER
    # p90 of the bad side: the value 90 % of the runs do better than.
    p90 = float(np.percentile(values, 10.0 if higher else 90.0))
    worst = float(values.min() if higher else values.max())
    return GroupFigures(group, figure, int(values.size), float(np.median(values)), p90, worst)


def groups_of(rows: Sequence[dict[str, Any]], axes: Sequence[str]) -> dict[str, list[dict[str, Any]]]:
    """The runs by controller, and by controller and the value of each other axis."""
    out: dict[str, list[dict[str, Any]]] = {}
    ok = [row for row in rows if row.get(ERROR_COLUMN) is None]
    for row in ok:
        out.setdefault(str(row.get("controller")), []).append(row)
    for axis in axes:
        if axis == "controller.kind":
            continue
        for row in ok:
            out.setdefault(f"{row.get('controller')}, {axis} = {_label(row.get(axis))}", []).append(row)
    return out


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def figure_table(
    rows: Sequence[dict[str, Any]], axes: Sequence[str], figures: Sequence[str] = DEFAULT_FIGURES
) -> list[GroupFigures]:
    """Every group (``groups_of``) and figure: n, median, p90 and worst."""
    table = []
    for group, members in groups_of(rows, axes).items():
        for figure in figures:
            table.append(_stats(group, figure, _numbers(members, figure)))
    return table


def markdown(table: Sequence[GroupFigures], failed: int, total: int) -> str:
    """The table as Markdown: one section per figure, a row per group."""
    lines = [f"{total} runs, {failed} without a summary (their `error` column says why)", ""]
    figures = list(dict.fromkeys(entry.figure for entry in table))
    for figure in figures:
        if not any(entry.runs for entry in table if entry.figure == figure):
            continue  # no run has it (a figure of another sweep, or a run too short to settle)
        worst = "lowest" if figure in HIGHER_IS_BETTER else "highest"
        lines += [f"## {figure}", "", f"| runs of | n | median | p90 | worst ({worst}) |", "|---|---|---|---|---|"]
        for entry in table:
            if entry.figure == figure and entry.runs:
                lines.append(
                    f"| {entry.group} | {entry.runs} | {entry.median:.4g} | {entry.p90:.4g} | {entry.worst:.4g} |"
                )
        lines.append("")
    return "\n".join(lines)


def read_sweep(path: str | Path) -> tuple[list[dict[str, Any]], list[str]]:
    """A results file's rows and its sweep's axes."""
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(str(path), None, f"not a results file of gcs sweep: {exc}") from None
    meta = table.schema.metadata or {}
    axes = json.loads(meta[AXES_METADATA]) if AXES_METADATA in meta else []
    return table.to_pylist(), axes


def report(
    path: str | Path, out_dir: str | Path | None = None, figures: Sequence[str] = DEFAULT_FIGURES
) -> tuple[str, list[Path]]:
    """The Markdown tables of a results file, and the PNGs written to ``out_dir`` (default: the
    results file's name without .parquet, and -report)."""
    rows, axes = read_sweep(path)
    if not rows:
        raise ConfigError(str(path), None, "no runs in it")
    path = Path(path)
    out = Path(out_dir) if out_dir is not None else path.with_name(f"{path.stem}-report")
    failed = sum(1 for row in rows if row.get(ERROR_COLUMN) is not None)
    text = markdown(figure_table(rows, axes, figures), failed, len(rows))
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(text + "\n")
    return text, _plots(rows, axes, figures, out)


def _plots(rows: Sequence[dict[str, Any]], axes: Sequence[str], figures: Sequence[str], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [row for row in rows if row.get(ERROR_COLUMN) is None]
    controllers = sorted({str(row.get("controller")) for row in ok})
    written = []
    present = [f for f in figures if _numbers(ok, f).size]
    if present:  # box plots of each figure, per controller
        cols = min(3, len(present))
        rows_n = math.ceil(len(present) / cols)
        fig, grid = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 3.2 * rows_n), squeeze=False)
        for ax, figure in zip(grid.flat, present, strict=False):
            data = [_numbers([r for r in ok if str(r.get("controller")) == c], figure) for c in controllers]
            ax.boxplot([d if d.size else np.array([np.nan]) for d in data], tick_labels=controllers)
            ax.set_title(figure, fontsize=9)
            ax.tick_params(labelsize=8)
        for ax in list(grid.flat)[len(present) :]:
            ax.set_visible(False)
        fig.tight_layout()
        target = out / "by-controller.png"
        fig.savefig(target, dpi=DPI)
        plt.close(fig)
        written.append(target)
    for axis in axes:  # a figure per axis: each figure's median against the axis' values, per controller
        if axis == "controller.kind" or not present:
            continue
        values = sorted({row.get(axis) for row in ok if row.get(axis) is not None}, key=_sort_key)
        cols = min(3, len(present))
        rows_n = math.ceil(len(present) / cols)
        fig, grid = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 3.2 * rows_n), squeeze=False)
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        where = values if numeric else list(range(len(values)))
        for ax, figure in zip(grid.flat, present, strict=False):
            for controller in controllers:
                medians = []
                for value in values:
                    got = _numbers(
                        [r for r in ok if str(r.get("controller")) == controller and r.get(axis) == value], figure
                    )
                    medians.append(float(np.median(got)) if got.size else np.nan)
                ax.plot(where, medians, marker="o", label=controller)
            if not numeric:
                ax.set_xticks(where, [_label(v) for v in values], fontsize=7)
            ax.set_title(figure, fontsize=9)
            ax.set_xlabel(axis, fontsize=8)
            ax.tick_params(labelsize=8)
        grid.flat[0].legend(fontsize=7)
        for ax in list(grid.flat)[len(present) :]:
            ax.set_visible(False)
        fig.tight_layout()
        target = out / f"axis-{axis.replace('/', '_')}.png"
        fig.savefig(target, dpi=DPI)
        plt.close(fig)
        written.append(target)
    return written


def _sort_key(value: Any) -> tuple[int, Any]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (0, value)
    return (1, str(value))
