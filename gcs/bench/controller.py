"""``gcs bench controller``: model_based against the paper's laws on vehicles that lag.

Three measurements, each a set of in-process mock runs (any vehicle profile; ``arducopter`` is
fitted to real ArduCopter SITL):

1. **The step from 25 m**: ``coverage-loop.yaml`` (the two-copter geometry flown on real SITL,
   ``sim_backend/data/arducopter-sitl/``), both UAVs starting about 25 m from their centroids:
   when the largest error is below 1 m for good, and how far each UAV overshoots its target
   along the direction it came from (percent of its initial error).
2. **The gusts**: the paper's geometry (``examples/fleet-mavlink-realistic.yaml``: fleet.yaml's
   region, density, USV and schedule, eight UAVs launched from the boat) with every UAV on the
   profile, in 2 m/s gusts of period 10 s: the settled rms of model_based with the gains its
   model chooses, of FATII as the SITL examples flew it (k = 4), and of the proportional law
   over a sweep of k, the best of which is the bar (model_based at most 0.6 of it). The same
   from fleet.yaml's scattered starts, 30 to 55 m from the centroids, for reference.
3. **The paper's case** (fleet.yaml, ideal vehicles): model_based against FATII.
4. **What a wrong model costs**: the step and the gusts again with the mock's vehicles changed
   (delay, acceleration and jerk limits, velocity loop gains, drag, attitude lag) while
   model_based still plans with the profile as fitted: a real autopilot is never its model.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.bench.profile import below_from
from gcs.config import load_fleet
from sim_backend.fit import DATA

ROOT = Path(__file__).resolve().parents[2]  # the repository: gcs/bench/ is two below it
STEP_FLEET = DATA / "coverage-loop.yaml"
GUST_FLEET = ROOT / "examples" / "fleet-mavlink-realistic.yaml"
PAPER_FLEET = ROOT / "fleet.yaml"
SWEEP_GAINS = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
RATIO_BAR = 0.6  # model_based's settled rms at most this fraction of the best proportional gain's
GUST_BAR_M = 0.5  # and at most this, m
STEP_BAR_S = 20.0  # the step: within 1 m by then
OVERSHOOT_BAR = 0.2  # and no overshoot beyond this fraction of the initial error
OLD_FATII = ("controller.kind=fatii", "controller.k=4", "controller.basis.amplitude=0.3")  # the SITL examples
# The vehicles' profile scaled by these, the model not (4.).
MISMATCHES: tuple[tuple[tuple[str, float], ...], ...] = (
    (("delay_s", 2.0),),
    (("accel_max", 0.8),),
    (("jerk_max", 0.6),),
    (("vel_p", 0.6), ("vel_i", 0.6)),
    (("drag", 2.0),),
    (("attitude_tau_s", 3.0),),
)


@dataclass(frozen=True)
class Case:
    """One mock run: a fleet file, overrides, and a label for the report."""

    label: str
    fleet: Path
    overrides: tuple[str, ...]
    group: str = ""
    gain: float | None = None
    plant: tuple[tuple[str, float], ...] = ()  # the mock's vehicles' numbers scaled by these (4.)


def _scaled_plant(scale: tuple[tuple[str, float], ...]) -> Any:
    """``fleet_profiles`` for the mock's vehicles only, with their profile's numbers scaled: the
    controller's model (``gcs.vehicles.models.fleet_models``) still sees the profile as it is."""
    from gcs.vehicles.models import fleet_profiles

    def profiles(config: Any, names: list[str] | None = None) -> list[Any]:
        out = fleet_profiles(config, names)
        return [p if p.ideal else p.replace(**{k: getattr(p, k) * f for k, f in scale}) for p in out]

    return profiles


def fly(case: Case) -> dict[str, Any]:
    """Run a case on the in-process mock; its summary and what the report needs of its ticks."""
    import gcs.vehicles.mock as mock
    from gcs.run import RunOptions, run_fleet
    from gcs.run.build import build_controller

    config = load_fleet(case.fleet, list(case.overrides))
    original = mock.fleet_profiles
    t: list[float] = []
    worst: list[float] = []
    offsets: list[np.ndarray] = []

    def tick(record: Any) -> None:
        t.append(record.t)
        finite = np.isfinite(record.error)
        worst.append(float(record.error[finite].max()) if finite.any() else math.nan)
        offsets.append(record.position - record.target)

    try:
        if case.plant:
            mock.fleet_profiles = _scaled_plant(case.plant)
        with tempfile.TemporaryDirectory() as tmp:
            options = RunOptions(mock=True, rrd=Path(tmp) / "bench.rrd", quiet=True)
            summary, _ = run_fleet(config, options, out=io.StringIO(), on_tick=tick)
    finally:
        mock.fleet_profiles = original
    times, largest = np.array(t), np.array(worst)
    e = np.array(offsets)  # (ticks, n, 2): p - c
    start = np.hypot(e[0, :, 0], e[0, :, 1])
    along = np.einsum("tnk,nk->tn", e, e[0] / np.where(start > 0, start, 1.0)[:, None])
    overshoot = np.nanmax(np.clip(-along, 0.0, None), axis=0) / np.where(start > 0, start, np.nan)
    out: dict[str, Any] = {
        "label": case.label,
        "group": case.group,
        "gain": case.gain,
        "settled_rms_m": summary["tracking_error_m"]["settled_rms"],
        "settled_max_m": summary["tracking_error_m"]["settled_max"],
        "final_max_m": summary["tracking_error_m"]["final_max"],
        "initial_error_m": [float(x) for x in start],
        "below_1m_from_s": below_from(times, np.nan_to_num(largest, nan=np.inf)),
        "overshoot": [float(x) for x in overshoot],
        "curve": (times.tolist(), largest.tolist()),
    }
    if config.controller.kind == "model_based":
        controller = build_controller(config, 1.0 / config.run.rate_hz, mavlink=False)
        out["gains"] = {u.id: [controller.gain(u.id), controller.command_accel(u.id)] for u in config.uavs[:1]}
    return out


def cases(vehicle: str, gains: tuple[float, ...]) -> list[Case]:
    every = tuple(f"uavs.{i}.vehicle={vehicle}" for i in range(len(load_fleet(GUST_FLEET).uavs)))
    paper = load_fleet(PAPER_FLEET)
    scattered = tuple(f"uavs.{i}.start=[{u.start[0]:g}, {u.start[1]:g}]" for i, u in enumerate(paper.uavs))
    step = (f"sim.vehicle={vehicle}",)
    out = [
        Case("model_based", STEP_FLEET, (*step, "controller.kind=model_based", "controller.k=null"), "step"),
        Case("proportional k = 1.5", STEP_FLEET, (*step, "controller.kind=proportional"), "step"),
        Case("fatii k = 1.5", STEP_FLEET, (*step, "controller.kind=fatii"), "step"),
        Case("model_based", GUST_FLEET, every, "gusts"),
        Case("fatii k = 4", GUST_FLEET, (*every, *OLD_FATII), "gusts"),
    ]
    out += [
        Case(f"proportional k = {k:g}", GUST_FLEET, (*every, "controller.kind=proportional", f"controller.k={k}"),
             "gusts", gain=k)
        for k in gains
    ]  # fmt: skip
    out += [
        Case("model_based", GUST_FLEET, (*every, *scattered), "scattered"),
        Case("fatii k = 4", GUST_FLEET, (*every, *scattered, *OLD_FATII), "scattered"),
    ]
    out += [
        Case(f"proportional k = {k:g}", GUST_FLEET,
             (*every, *scattered, "controller.kind=proportional", f"controller.k={k}"), "scattered", gain=k)
        for k in gains
    ]  # fmt: skip
    out += [
        Case("model_based", PAPER_FLEET, ("controller.kind=model_based", "controller.k=null"), "paper"),
        Case("fatii", PAPER_FLEET, (), "paper"),
    ]
    for scale in MISMATCHES:
        label = ", ".join(f"{name} x{f:g}" for name, f in scale)
        out.append(Case(label, STEP_FLEET, out[0].overrides, "mismatch-step", plant=scale))
        out.append(Case(label, GUST_FLEET, every, "mismatch-gusts", plant=scale))
    return out


def _best_proportional(rows: list[dict[str, Any]], group: str) -> dict[str, Any]:
    sweep = [r for r in rows if r["group"] == group and r["gain"] is not None and r["settled_rms_m"] is not None]
    return min(sweep, key=lambda r: r["settled_rms_m"])


def _row(rows: list[dict[str, Any]], group: str, label: str) -> dict[str, Any]:
    return next(r for r in rows if r["group"] == group and r["label"] == label)


def report(rows: list[dict[str, Any]], vehicle: str) -> dict[str, Any]:
    """The figures of the three measurements, and whether each bar is met."""
    step = _row(rows, "step", "model_based")
    gust = _row(rows, "gusts", "model_based")
    best = _best_proportional(rows, "gusts")
    paper, fatii = _row(rows, "paper", "model_based"), _row(rows, "paper", "fatii")
    figures = {
        "vehicle": vehicle,
        "step": {
            "below_1m_from_s": step["below_1m_from_s"],
            "overshoot_max": max(step["overshoot"]),
            "initial_error_m": step["initial_error_m"],
            "meets_bar": step["below_1m_from_s"] <= STEP_BAR_S and max(step["overshoot"]) <= OVERSHOOT_BAR,
        },
        "gusts": {
            "model_based_settled_rms_m": gust["settled_rms_m"],
            "best_proportional": {"k": best["gain"], "settled_rms_m": best["settled_rms_m"]},
            "ratio": gust["settled_rms_m"] / best["settled_rms_m"],
            "fatii_k4_settled_rms_m": _row(rows, "gusts", "fatii k = 4")["settled_rms_m"],
        },
        "paper": {
            "model_based_settled_rms_m": paper["settled_rms_m"],
            "fatii_settled_rms_m": fatii["settled_rms_m"],
            "ratio": paper["settled_rms_m"] / fatii["settled_rms_m"],
        },
        "gains": gust.get("gains", {}),
        "mismatch": [
            {
                "plant": step_row["label"],
                "step_below_1m_from_s": step_row["below_1m_from_s"],
                "step_overshoot_max": max(step_row["overshoot"]),
                "gusts_settled_rms_m": gust_row["settled_rms_m"],
            }
            for step_row, gust_row in zip(
                [r for r in rows if r["group"] == "mismatch-step"],
                [r for r in rows if r["group"] == "mismatch-gusts"],
                strict=True,
            )
        ],
        "runs": [{k: v for k, v in r.items() if k != "curve"} for r in rows],
    }
    g = figures["gusts"]
    g["meets_bar"] = g["model_based_settled_rms_m"] <= GUST_BAR_M and g["ratio"] <= RATIO_BAR
    figures["paper"]["meets_bar"] = figures["paper"]["ratio"] <= 1.5
    return figures


def _m(x: float | None) -> str:
    return "   n/a" if x is None else f"{x:6.3f}"


def print_report(rows: list[dict[str, Any]], figures: dict[str, Any]) -> None:
    vehicle = figures["vehicle"]
    gains = ", ".join(f"k = {k:.2f} 1/s, accel {a:.2f} m/s^2" for k, a in figures["gains"].values())
    print(f"gcs bench controller: the {vehicle} profile (model_based's own gains: {gains})")
    print(f"1. the step from 25 m, {STEP_FLEET.name}: below 1 m for good from, overshoot along the approach")
    for r in (r for r in rows if r["group"] == "step"):
        print(
            f"   {r['label']:24s} {r['below_1m_from_s']:6.1f} s   overshoot {100 * max(r['overshoot']):5.1f} %"
            f"   settled rms {_m(r['settled_rms_m'])} m"
            f"   (initial {', '.join(f'{x:.1f}' for x in r['initial_error_m'])} m)"
        )
    s = figures["step"]
    met = "met" if s["meets_bar"] else "NOT met"
    print(f"   bar: within 1 m in {STEP_BAR_S:.0f} s, overshoot <= {100 * OVERSHOOT_BAR:.0f} %: {met}")
    for group, title in (
        ("gusts", f"2. the gusts (2 m/s, 10 s), {GUST_FLEET.name}, every UAV {vehicle}, launched from the boat"),
        ("scattered", "   the same from fleet.yaml's scattered starts (30 to 55 m from the centroids)"),
    ):
        print(title)
        for r in (r for r in rows if r["group"] == group):
            print(
                f"   {r['label']:24s} settled rms {_m(r['settled_rms_m'])} m   max {_m(r['settled_max_m'])} m"
                f"   final max {_m(r['final_max_m'])} m"
            )
        best = _best_proportional(rows, group)
        mb = _row(rows, group, "model_based")
        ratio = mb["settled_rms_m"] / best["settled_rms_m"]
        print(f"   model_based / best proportional (k = {best['gain']:g}): {ratio:.2f}")
    g = figures["gusts"]
    print(
        f"   bar: settled rms <= {GUST_BAR_M} m and <= {RATIO_BAR} x the best proportional:"
        f" {'met' if g['meets_bar'] else 'NOT met'}"
    )
    p = figures["paper"]
    print(
        f"3. the paper's case, fleet.yaml (ideal vehicles): model_based {p['model_based_settled_rms_m']:.4f} m,"
        f" FATII {p['fatii_settled_rms_m']:.4f} m, ratio {p['ratio']:.2f} (bar 1.5):"
        f" {'met' if p['meets_bar'] else 'NOT met'}"
    )
    print(f"4. a wrong model: the vehicles changed, model_based still planning with the {vehicle} profile")
    for m in figures["mismatch"]:
        print(
            f"   {m['plant']:26s} step: below 1 m from {m['step_below_1m_from_s']:5.1f} s,"
            f" overshoot {100 * m['step_overshoot_max']:4.1f} %   gusts: settled rms {m['gusts_settled_rms_m']:.3f} m"
        )


def plot(rows: list[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(11, 7), constrained_layout=True)
    for ax, group, title in (
        (axes[0], "step", "the step from 25 m (coverage-loop.yaml): the largest error"),
        (axes[1], "gusts", "2 m/s gusts, the paper's geometry: the largest error"),
    ):
        best = _best_proportional(rows, group) if group != "step" else None
        picked = [r for r in rows if r["group"] == group and (r["gain"] is None or r is best)]
        for r in picked:
            ax.plot(*r["curve"], lw=1.6 if r["label"] == "model_based" else 1.0, label=r["label"])
        ax.set_title(title)
        ax.set_ylabel("m")
        ax.set_yscale("log")
        ax.set_ylim(1e-3, 100)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("mission time, s")
    fig.savefig(out, dpi=90)
    plt.close(fig)


def bench_controller(
    vehicle: str,
    workers: int | None,
    plot_out: Path | None,
    json_out: Path | None,
    gains: tuple[float, ...] = SWEEP_GAINS,
) -> int:
    todo = cases(vehicle, gains)
    workers = workers or os.cpu_count() or 1
    print(f"gcs bench controller: {len(todo)} mock runs on {workers} worker(s)...", flush=True)
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            rows = list(pool.map(fly, todo))
    else:
        rows = [fly(case) for case in todo]
    figures = report(rows, vehicle)
    print_report(rows, figures)
    if plot_out is not None:
        plot_out.parent.mkdir(parents=True, exist_ok=True)
        plot(rows, plot_out)
        print(f"figure: {plot_out}")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(figures, indent=2, default=float) + "\n")
    return 0
