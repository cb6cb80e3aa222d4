"""A vehicle profile against measured velocity responses: replay, figures, fit.

The measurement (``sim_backend/data/arducopter-sitl/guided-velocity-response.csv``, its README
says how it was taken) is a trace of velocity setpoints sent to a real autopilot and the velocity
it reported. ``replay`` sends the same setpoints, at the same instants, to the plant with a
profile; ``compare`` gives the figures of both side by side (each step's t10 / t63 / t90, each
sine's gain and phase, the RMS velocity error over the whole trace); ``fit`` searches the
profile's numbers that make them agree (scipy's differential evolution, one plant row per
candidate, so that a whole population is replayed at once).

    python -m sim_backend.fit              # the figures of the arducopter profile against the data
    python -m sim_backend.fit --refit      # search the numbers again (a few minutes)
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sim_backend.disturbance import RotatingWind
from sim_backend.plant import Law, VehiclePlant
from sim_backend.profiles import ARDUCOPTER, VehicleProfile

DATA = Path(__file__).resolve().parent / "data" / "arducopter-sitl"
RESPONSE_CSV = DATA / "guided-velocity-response.csv"
SINE_PERIODS_S = (8.0, 4.0, 2.0, 1.0)  # the trace's sines, in order, 3 cycles each (its README)
SINE_CYCLES = 3
CHECKED_PERIODS_S = (8.0, 4.0, 2.0)  # 1 s is below what the loop follows at all (gain 0.15)
# What the fit searches. The position and velocity loops' gains keep ArduPilot's defaults
# (PSC_POSXY_P 1, PSC_VELXY_P 2, PSC_VELXY_I 1): the trace cannot tell them from the tilt lag and
# the delay (a fit with them free finds 1.77 and 0.60 for a 0.054 instead of 0.064 m/s error),
# and the integrator is what holds a copter's lean when it sits on the ground (the land detector).
FITTED = ("delay_s", "jerk_max", "accel_max", "attitude_tau_s", "drag", "lean_accel_max")
BOUNDS = ((0.0, 0.4), (2.0, 15.0), (1.5, 4.5), (0.02, 0.6), (0.0, 0.1), (3.0, 9.8))


@dataclass(frozen=True)
class Trace:
    """Setpoints in effect and velocities reported, (n, 2) ENU, at the samples' times t (n,)."""

    t: NDArray[np.float64]
    setpoint: NDArray[np.float64]
    velocity: NDArray[np.float64]


def load_trace(path: Path = RESPONSE_CSV) -> Trace:
    data = np.genfromtxt(path, delimiter=",", names=True)
    return Trace(
        t=np.asarray(data["t_s"], dtype=float),
        setpoint=np.column_stack([data["setpoint_east_mps"], data["setpoint_north_mps"]]),
        velocity=np.column_stack([data["velocity_east_mps"], data["velocity_north_mps"]]),
    )


def replay(trace: Trace, profiles: list[VehicleProfile], physics_hz: float = 100.0) -> NDArray[np.float64]:
    """The velocities (m, n, 2) of m vehicles, one per profile, fed the trace's setpoints."""
    m = len(profiles)
    plant = VehiclePlant(np.tile([0.0, 0.0, 10.0], (m, 1)), profiles, RotatingWind(0.0, 0.0), physics_hz)
    for i in range(m):
        plant.set_law(i, Law.VELOCITY)
    plant.target_altitude[:] = 10.0
    t, setpoint = trace.t, trace.setpoint
    out = np.zeros((m, t.size, 2))
    for k in range(t.size):
        out[:, k] = plant.velocity[:, :2]
        if k == 0 or np.any(setpoint[k] != setpoint[k - 1]):
            for i in range(m):
                plant.command_velocity(i, setpoint[k], float(t[k]))
        if k + 1 < t.size:
            plant.advance(float(t[k]), float(t[k + 1] - t[k]), float(t[k]))
    return out


@dataclass(frozen=True)
class Step:
    """A step of the setpoint on one axis and the time to 10, 63 and 90 % of it."""

    axis: str
    at_s: float
    start: float
    end: float
    t10: float
    t63: float
    t90: float
    overshoot: float


def steps(trace: Trace, velocity: NDArray[np.float64] | None = None, min_step: float = 0.5) -> list[Step]:
    """Every setpoint step of at least min_step m/s, with the response until the next change."""
    velocity = trace.velocity if velocity is None else velocity
    t = trace.t
    out = []
    for axis, name in enumerate(("east", "north")):
        sp, v = trace.setpoint[:, axis], velocity[:, axis]
        changes = np.flatnonzero(np.diff(sp) != 0) + 1
        for n, k in enumerate(changes):
            a, b = sp[k - 1], sp[k]
            if abs(b - a) < min_step:
                continue
            end = t[changes[n + 1]] if n + 1 < changes.size else t[-1] + 1.0
            window = (t >= t[k]) & (t < end)
            since, frac = t[window] - t[k], (v[window] - a) / (b - a)
            reach = [since[np.argmax(frac >= p)] if (frac >= p).any() else math.nan for p in (0.1, 0.63, 0.9)]
            out.append(Step(name, float(t[k]), float(a), float(b), *map(float, reach), float(max(0.0, frac.max() - 1))))
    return out


@dataclass(frozen=True)
class Sine:
    period_s: float
    gain: float
    phase_deg: float


def _sine_start(trace: Trace) -> float:
    """The first sample of the sines: where the east setpoint starts to change by small amounts."""
    sp = trace.setpoint[:, 0]
    small = np.flatnonzero((np.diff(sp) != 0) & (np.abs(np.diff(sp)) < 0.5))
    return float(trace.t[small[0]]) if small.size else math.nan


def sines(trace: Trace, velocity: NDArray[np.float64] | None = None) -> list[Sine]:
    """Gain and phase of the response to each sine, fitted over its cycles after the first."""
    velocity = trace.velocity if velocity is None else velocity
    t, start = trace.t, _sine_start(trace)
    out = []
    for period in SINE_PERIODS_S:
        w = 2 * math.pi / period
        window = (t >= start + period) & (t < start + SINE_CYCLES * period)
        basis = np.column_stack(
            [np.sin(w * (t[window] - start)), np.cos(w * (t[window] - start)), np.ones(window.sum())]
        )
        (cs, cc, _), *_ = np.linalg.lstsq(basis, trace.setpoint[window, 0], rcond=None)
        (vs, vc, _), *_ = np.linalg.lstsq(basis, velocity[window, 0], rcond=None)
        phase = math.degrees(math.atan2(vc, vs) - math.atan2(cc, cs))
        out.append(Sine(period, float(math.hypot(vs, vc) / math.hypot(cs, cc)), (phase + 180.0) % 360.0 - 180.0))
        start += SINE_CYCLES * period
    return out


def compare(
    profile: VehicleProfile = ARDUCOPTER, trace: Trace | None = None, physics_hz: float = 100.0
) -> dict[str, Any]:
    """The measured and the modelled figures side by side (and the modelled trace)."""
    trace = trace or load_trace()
    model = replay(trace, [profile], physics_hz)[0]
    err = model - trace.velocity
    return {
        "profile": profile.name,
        "physics_hz": physics_hz,
        "rms_velocity_error_mps": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "steps": [
            {"data": asdict(d), "model": asdict(m)} for d, m in zip(steps(trace), steps(trace, model), strict=True)
        ],
        "sines": [
            {"data": asdict(d), "model": asdict(m)} for d, m in zip(sines(trace), sines(trace, model), strict=True)
        ],
        "model_velocity": model,
    }


def _mismatch(trace: Trace, velocity: NDArray[np.float64], ref_steps: list[Step], ref_sines: list[Sine]) -> float:
    """What the fit minimises: the velocity error, each step's times, each sine's gain and phase,
    each in units of what the tests allow (15 %, 0.1, 20 deg)."""
    rms = float(np.sqrt(np.mean(np.sum((velocity - trace.velocity) ** 2, axis=1))))
    cost = rms / 0.05
    for d, m in zip(ref_steps, steps(trace, velocity), strict=True):
        for a, b in ((d.t10, m.t10), (d.t63, m.t63), (d.t90, m.t90)):
            cost += ((b - a) / a / 0.15) ** 2 if math.isfinite(b) else 1e3
    for d, m in zip(ref_sines, sines(trace, velocity), strict=True):
        if d.period_s in CHECKED_PERIODS_S:
            phase = (m.phase_deg - d.phase_deg + 180.0) % 360.0 - 180.0
            cost += ((m.gain - d.gain) / 0.1) ** 2 + (phase / 20.0) ** 2
    return cost


def fit(
    base: VehicleProfile = ARDUCOPTER,
    trace: Trace | None = None,
    physics_hz: float = 100.0,
    seed: int = 1,
    generations: int = 60,
    popsize: int = 6,
) -> VehicleProfile:
    """The numbers of ``FITTED`` that best reproduce the trace (the rest of ``base`` is kept)."""
    from scipy.optimize import differential_evolution

    trace = trace or load_trace()
    ref_steps, ref_sines = steps(trace), sines(trace)

    def cost(x: NDArray[np.float64]) -> NDArray[np.float64]:  # x: (parameters, candidates)
        candidates = [base.replace(**dict(zip(FITTED, map(float, col), strict=True))) for col in x.T]
        velocities = replay(trace, candidates, physics_hz)
        return np.array([_mismatch(trace, v, ref_steps, ref_sines) for v in velocities])

    start = np.array([getattr(base, name) for name in FITTED])
    result = differential_evolution(
        cost,
        BOUNDS,
        seed=seed,
        maxiter=generations,
        popsize=popsize,
        tol=1e-7,
        polish=False,
        vectorized=True,
        updating="deferred",
        x0=np.clip(start, [b[0] for b in BOUNDS], [b[1] for b in BOUNDS]),
    )
    return base.replace(**dict(zip(FITTED, map(float, result.x), strict=True)))


def format_comparison(report: dict[str, Any]) -> str:
    lines = [
        f"profile {report['profile']} against {RESPONSE_CSV.name} (plant at {report['physics_hz']:g} Hz):"
        f" RMS velocity error {report['rms_velocity_error_mps']:.3f} m/s",
        "  step                 t10 data/model    t63 data/model    t90 data/model",
    ]
    for row in report["steps"]:
        d, m = row["data"], row["model"]
        lines.append(
            f"  {d['axis']:5s} {d['start']:+5.1f} -> {d['end']:+5.1f}"
            + "".join(f"   {d[k]:5.2f} / {m[k]:5.2f} s" for k in ("t10", "t63", "t90"))
        )
    lines.append("  sine period   gain data/model   phase data/model")
    for row in report["sines"]:
        d, m = row["data"], row["model"]
        lines.append(
            f"  {d['period_s']:5.1f} s       {d['gain']:5.2f} / {m['gain']:5.2f}     "
            f"{d['phase_deg']:7.1f} / {m['phase_deg']:7.1f} deg"
        )
    return "\n".join(lines)


def plot_comparison(report: dict[str, Any], out: Path, trace: Trace | None = None) -> None:
    """Recorded against modelled velocity over the whole trace, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trace = trace or load_trace()
    model = report["model_velocity"]
    spans = [(0.0, 31.0), (31.0, 51.0), (51.0, 75.0), (75.0, trace.t[-1])]
    fig, axes = plt.subplots(len(spans), 1, figsize=(11, 11), constrained_layout=True)
    for ax, (lo, hi) in zip(axes, spans, strict=True):
        w = (trace.t >= lo) & (trace.t <= hi)
        for axis, (name, colour) in enumerate((("east", "tab:blue"), ("north", "tab:red"))):
            if np.ptp(trace.setpoint[w, axis]) == 0 and np.ptp(trace.velocity[w, axis]) < 0.3:
                continue
            ax.plot(trace.t[w], trace.setpoint[w, axis], "--", color="0.4", lw=1, label=f"setpoint {name}")
            ax.plot(trace.t[w], trace.velocity[w, axis], color=colour, lw=1.6, label=f"ArduCopter SITL {name}")
            ax.plot(trace.t[w], model[w, axis], color="k", lw=1, label=f"{report['profile']} profile {name}")
        ax.set_ylabel("m/s")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time, s")
    fig.suptitle(
        f"GUIDED velocity response: SITL against the {report['profile']} profile"
        f" (RMS error {report['rms_velocity_error_mps']:.3f} m/s)"
    )
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim_backend.fit", description=__doc__.split("\n\n")[0])
    parser.add_argument("--refit", action="store_true", help="search the profile's numbers again")
    parser.add_argument("--physics-hz", type=float, default=100.0)
    parser.add_argument("--plot", type=Path, help="write recorded against modelled velocity here (PNG)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)
    profile = ARDUCOPTER
    if args.refit:
        profile = fit(ARDUCOPTER, physics_hz=args.physics_hz)
        print("fitted: " + ", ".join(f"{name}={getattr(profile, name):.4g}" for name in FITTED))
    report = compare(profile, physics_hz=args.physics_hz)
    print(format_comparison(report))
    if args.plot:
        plot_comparison(report, args.plot)
    if args.json:
        figures = {k: v for k, v in report.items() if k != "model_velocity"}
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
