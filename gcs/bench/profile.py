"""``gcs bench profile``: how close a vehicle profile comes to what real SITL did.

The measurements (``sim_backend/data/*-sitl/``, their READMEs): the velocity response to steps and
sines of ArduCopter SITL in GUIDED and of PX4 SITL (SIH) in OFFBOARD, replayed through the plant
(``sim_backend.fit``), each profile against its own autopilot's (``ideal`` against ArduCopter's),
and PX4's against both its runs; and, for ArduCopter only (PX4 SITL has not flown it), the whole
coverage loop of ``coverage-loop.yaml`` (two copters, k = 1.5, proportional and FATII), flown again
on the in-process mock with the profile, compared by the largest tracking error: where its minima
fall, and from when on it stays below 1 m.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import find_peaks

from gcs.config import load_fleet
from gcs.run import RunOptions, run_fleet
from sim_backend.fit import ARDUCOPTER_DATA, DATA, compare, dataset_for, format_comparison, plot_comparison
from sim_backend.profiles import profile as profile_named

LOOP_FLEET = DATA / "coverage-loop.yaml"
MINIMA_UNTIL_S = 34.0  # the swings the data shows clearly (five for the proportional law)


def sitl_largest_error(kind: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The largest tracking error over the UAVs, per sample, of the SITL run of ``kind``."""
    with open(DATA / f"coverage-loop-{kind}-k1.5.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    t = np.array(sorted({float(r["t_s"]) for r in rows}))
    by_uav: dict[str, dict[float, float]] = {}
    for r in rows:
        by_uav.setdefault(r["uav"], {})[float(r["t_s"])] = float(r["error_m"])
    return t, np.array([[e[x] for x in t] for e in by_uav.values()]).max(axis=0)


def model_largest_error(
    kind: str, vehicle: str = "arducopter", overrides: tuple[str, ...] = ()
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
    """The same on the in-process mock with a vehicle profile, and the run's summary."""
    config = load_fleet(LOOP_FLEET, [f"controller.kind={kind}", f"sim.vehicle={vehicle}", *overrides])
    t: list[float] = []
    worst: list[float] = []

    def tick(record: Any) -> None:
        t.append(record.t)
        worst.append(float(np.nanmax(record.error)))

    with tempfile.TemporaryDirectory() as tmp:
        options = RunOptions(mock=True, rrd=Path(tmp) / "loop.rrd", quiet=True)
        summary, _ = run_fleet(config, options, out=io.StringIO(), on_tick=tick)
    return np.array(t), np.array(worst), summary


def error_minima(t: NDArray[np.float64], error: NDArray[np.float64], until_s: float = MINIMA_UNTIL_S) -> list[float]:
    """When the error's swings bottom out (minima at least 1 m deep), before ``until_s``."""
    found, _ = find_peaks(-error, prominence=1.0)
    return [float(t[i]) for i in found if t[i] < until_s]


def below_from(t: NDArray[np.float64], error: NDArray[np.float64], limit: float = 1.0) -> float:
    """From when on the error stays below ``limit`` (inf: not by the end)."""
    above = np.flatnonzero(error >= limit)
    if not above.size:
        return float(t[0])
    return float(t[above[-1] + 1]) if above[-1] + 1 < t.size else math.inf


def loop_comparison(vehicle: str = "arducopter") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for kind in ("proportional", "fatii"):
        ts, es = sitl_largest_error(kind)
        tm, em, summary = model_largest_error(kind, vehicle)
        out[kind] = {
            "sitl": {"minima_s": error_minima(ts, es), "below_1m_from_s": below_from(ts, es)},
            "model": {
                "minima_s": error_minima(tm, em),
                "below_1m_from_s": below_from(tm, em),
                "settled_rms_m": summary["tracking_error_m"]["settled_rms"],
            },
            "last_5s": {
                "sitl": [float(es[ts >= ts[-1] - 5].min()), float(es[ts >= ts[-1] - 5].max())],
                "model": [float(em[tm >= tm[-1] - 5].min()), float(em[tm >= tm[-1] - 5].max())],
            },
            "curves": {"sitl": (ts, es), "model": (tm, em)},
        }
    return out


def plot_loop(comparison: dict[str, Any], out: Path, vehicle: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(11, 7), constrained_layout=True, sharex=True)
    for ax, kind in zip(axes, ("proportional", "fatii"), strict=True):
        curves = comparison[kind]["curves"]
        ax.plot(*curves["sitl"], color="tab:blue", lw=1.6, label="ArduCopter SITL")
        ax.plot(*curves["model"], color="k", lw=1.0, label=f"in-process mock, {vehicle} profile")
        ax.set_title(f"coverage-loop.yaml, {kind}, k = 1.5: the largest tracking error")
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("mission time, s")
    fig.savefig(out, dpi=90)
    plt.close(fig)


def bench_profile(vehicle: str, plot: Path | None, json_out: Path | None) -> int:
    data = dataset_for(vehicle)
    chosen = profile_named(vehicle)
    report = compare(chosen, data=data)
    print(format_comparison(report))
    figures = {k: v for k, v in report.items() if k != "model_velocity"}
    if data.repeat is not None:  # a second run of the same flight, not fitted to
        repeat = compare(chosen, data.repeat, data=data)
        print(format_comparison(repeat))
        figures["repeat"] = {k: v for k, v in repeat.items() if k != "model_velocity"}
    loop = loop_comparison(vehicle) if data is ARDUCOPTER_DATA else None
    if loop is not None:
        _print_loop(loop, vehicle)
        figures["coverage_loop"] = {k: {n: v for n, v in row.items() if n != "curves"} for k, row in loop.items()}
    if plot is not None:
        plot_comparison(report, plot, data=data)
        written = [plot]
        if loop is not None:
            written.append(plot.with_name(plot.stem + "-loop" + plot.suffix))
            plot_loop(loop, written[-1], vehicle)
        print("figures: " + ", ".join(map(str, written)))
    if json_out is not None:
        json_out.write_text(json.dumps(_nan_as_null(figures), indent=2, default=float) + "\n")
    return 0


def _nan_as_null(value: Any) -> Any:
    """The figures with a level not reached (nan, PX4's t90) as JSON's null: NaN is not JSON."""
    if isinstance(value, dict):
        return {k: _nan_as_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_nan_as_null(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _print_loop(loop: dict[str, Any], vehicle: str) -> None:
    print(f"coverage-loop.yaml on the {vehicle} profile against ArduCopter SITL (the largest error):")
    for kind, row in loop.items():
        sitl, model = row["sitl"], row["model"]
        print(
            f"  {kind:12s} minima SITL {', '.join(f'{x:.1f}' for x in sitl['minima_s'])} s\n"
            f"  {'':12s} minima mock {', '.join(f'{x:.1f}' for x in model['minima_s'])} s\n"
            f"  {'':12s} below 1 m from: SITL {sitl['below_1m_from_s']:.1f} s, mock {model['below_1m_from_s']:.1f} s;"
            f" last 5 s: SITL {row['last_5s']['sitl'][0]:.1f} to {row['last_5s']['sitl'][1]:.1f} m,"
            f" mock {row['last_5s']['model'][0]:.1f} to {row['last_5s']['model'][1]:.1f} m;"
            f" settled rms on the mock {model['settled_rms_m']:.2f} m"
        )
