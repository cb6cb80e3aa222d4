"""A vehicle profile against measured velocity responses: replay, figures, fit.

Each measured profile has its own measurement (``DATASETS``): ``arducopter`` real ArduCopter
SITL's GUIDED response (``sim_backend/data/arducopter-sitl/guided-velocity-response.csv``),
``px4`` real PX4 SITL's OFFBOARD response (``sim_backend/data/px4-sitl/``, two runs of one flight);
their READMEs say how they were taken. Each is a trace of velocity setpoints sent to a real
autopilot and the velocity it reported. ``replay`` sends the same setpoints, at the same
instants, to the plant with a profile; ``compare`` gives the figures of both side by side (each
step's t10 / t63 / t90, each sine's gain and phase, the RMS velocity error over the whole trace),
computed by the same functions (``steps``, ``sines``) from the data and from the model; ``fit``
searches the numbers of the dataset's ``fitted`` that make them agree (scipy's differential
evolution, one plant row per candidate, so that a whole population is replayed at once).

    python -m sim_backend.fit                         # the arducopter profile against its data
    python -m sim_backend.fit --profile px4           # the px4 profile against PX4 SITL's
    python -m sim_backend.fit --profile px4 --repeat  # against the second run (not fitted to)
    python -m sim_backend.fit --profile px4 --refit   # search the numbers again (a few minutes)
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
from sim_backend.profiles import profile as profile_named

DATA_ROOT = Path(__file__).resolve().parent / "data"
DATA = DATA_ROOT / "arducopter-sitl"  # also the coverage loop's SITL runs (gcs.bench)
RESPONSE_CSV = DATA / "guided-velocity-response.csv"
PX4_DATA = DATA_ROOT / "px4-sitl"
SINE_PERIODS_S = (8.0, 4.0, 2.0, 1.0)  # the traces' sines, in order, 3 cycles each (their READMEs)
SINE_CYCLES = 3
CHECKED_PERIODS_S = (8.0, 4.0, 2.0)  # 1 s is below what the loops follow well (gain 0.15, 0.23)
HELD_S = 0.3  # a step is a change after the setpoint was held this long; v0 is the mean over it
TOLERANCE = 0.15  # a step's times, relative: what the tests allow (and the fit's unit)
END_SHARE_TOLERANCE = 0.05  # the share reached at a step's segment's end (Dataset.end_share; the
# data's two runs differ by up to 0.04)


@dataclass(frozen=True)
class Dataset:
    """A measured velocity response, and what of a profile the fit searches on it."""

    profile: str  # the profile fitted to it
    csv: Path
    repeat: Path | None  # a second run of the same flight: a check, not fitted to
    fitted: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    label: str  # who flew it (the figures' legends)
    mode: str  # in which mode it took velocity setpoints
    # Each step's 10 / 63 / 90 % between what: "setpoint", the one before and the new one (the
    # velocity reaches its setpoints); "velocity", the velocity at the change (the mean of the
    # HELD_S before) and the new setpoint (PX4's stops 10-13 % short, so that "setpoint" would put
    # the 10 % of every step back to 0 at the change itself, t10 = 0).
    levels: str = "setpoint"
    send_period_s: float = 0.0  # its setpoints went out on this clock, before their rows (0: at their rows)
    times: tuple[str, ...] = ("t10", "t63", "t90")  # the step times fitted and tested
    end_share: bool = False  # also the share of each step reached at its segment's end (a creep)
    generations: int = 60
    popsize: int = 6


# What the arducopter fit searches. The position and velocity loops' gains keep ArduPilot's
# defaults (PSC_POSXY_P 1, PSC_VELXY_P 2, PSC_VELXY_I 1): the trace cannot tell them from the tilt
# lag and the delay (a fit with them free finds 1.77 and 0.60 for a 0.054 instead of 0.064 m/s
# error), and the integrator is what holds a copter's lean when it sits on the ground (the land
# detector).
ARDUCOPTER_DATA = Dataset(
    profile="arducopter",
    csv=RESPONSE_CSV,
    repeat=None,
    fitted=("delay_s", "jerk_max", "accel_max", "attitude_tau_s", "drag", "lean_accel_max"),
    bounds=((0.0, 0.4), (2.0, 15.0), (1.5, 4.5), (0.02, 0.6), (0.0, 0.1), (3.0, 9.8)),
    label="ArduCopter SITL",
    mode="GUIDED",
)
# PX4's: P and I keep PX4's defaults (MPC_XY_VEL_P_ACC 1.8, MPC_XY_VEL_I_ACC 0.4, read from the
# vehicle; with them the fit finds SIH's own drag, SIH_KDV / SIH_MASS = 1 /s, to 1 %), and so does
# the tilt limit (MPC_TILTMAX_AIR 45 deg: the data's tilt peaked at 44.2-44.8 deg; free, the fit
# takes 45-47 deg for under 1 % less cost). The D is fitted: at PX4's 0.2 the steps back to zero
# brake 5-16 % late (t63) and the cost is 50-60 % higher. The trace cannot tell the D from the P
# (all free from PX4's defaults: P 2.3, I 0.44, D 0.39, drag 1.12 for 4 % less cost), so P and I
# keep PX4's and the D gives; the model's D acts on its own acceleration, in a loop with no delay
# inside it, where PX4's acts on the EKF's estimate, late by the loop's latency. SIH's drag is
# linear: the quadratic one stays 0.
PX4_SITL_DATA = Dataset(
    profile="px4",
    csv=PX4_DATA / "offboard-velocity-response.csv",
    repeat=PX4_DATA / "offboard-velocity-response-repeat.csv",
    fitted=("delay_s", "attitude_tau_s", "drag_linear", "vel_d"),
    bounds=((0.0, 0.3), (0.01, 0.4), (0.5, 1.5), (0.0, 0.4)),
    label="PX4 SITL (SIH)",
    mode="OFFBOARD",
    levels="velocity",
    send_period_s=0.05,  # a fixed 20 Hz clock, t = 0.05 n, at most 3.4 ms late (its README)
    # Not t90: the 90 % level lies in the integrator's slow creep, at 1-2 % of the step per second,
    # where the velocity's noise and wander (0.02-0.06 m/s) move the crossing by a second: over
    # three runs 3.5-5.9 s for the same 10 -> 0 step (its README). The share at the segment's end
    # says what t90 stood for, how close the loop gets.
    times=("t10", "t63"),
    end_share=True,
    generations=60,
    popsize=8,
)
DATASETS: dict[str, Dataset] = {d.profile: d for d in (ARDUCOPTER_DATA, PX4_SITL_DATA)}


def dataset_for(profile_name: str) -> Dataset:
    """The measurement a profile is held to: its own, or (ideal, a user's own) ArduCopter SITL's."""
    return DATASETS.get(profile_name, ARDUCOPTER_DATA)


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


def replay(
    trace: Trace, profiles: list[VehicleProfile], physics_hz: float = 100.0, send_period_s: float = 0.0
) -> NDArray[np.float64]:
    """The velocities (m, n, 2) of m vehicles, one per profile, fed the trace's setpoints: each at
    its row's time, or where the setpoints went out on a clock of ``send_period_s``, at the tick of
    that clock it was sent on (the row that first shows one comes up to a telemetry period later)."""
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
            sent = float(t[k]) if send_period_s <= 0.0 else math.floor(t[k] / send_period_s) * send_period_s
            for i in range(m):
                plant.command_velocity(i, setpoint[k], sent)
        if k + 1 < t.size:
            plant.advance(float(t[k]), float(t[k + 1] - t[k]), float(t[k]))
    return out


@dataclass(frozen=True)
class Step:
    """A step of the setpoint on one axis, ``start`` to ``end``, and the time to 10, 63 and 90 % of
    it (nan: not within its segment, ``window_s``), counted from ``v0`` (``Dataset.levels``) to
    ``end``; ``at_end``: the share reached at the segment's end (the mean of its last HELD_S)."""

    axis: str
    at_s: float
    start: float
    end: float
    t10: float
    t63: float
    t90: float
    overshoot: float
    v0: float
    window_s: float
    at_end: float


def steps(
    trace: Trace, velocity: NDArray[np.float64] | None = None, min_step: float = 0.5, levels: str = "setpoint"
) -> list[Step]:
    """Every setpoint step of at least min_step m/s after a hold of HELD_S (so not a sine's
    samples), with the response until the next change; levels as ``Dataset.levels``."""
    velocity = trace.velocity if velocity is None else velocity
    t = trace.t
    out = []
    for axis, name in enumerate(("east", "north")):
        sp, v = trace.setpoint[:, axis], velocity[:, axis]
        changes = np.flatnonzero(np.diff(sp) != 0) + 1
        for n, k in enumerate(changes):
            a, b = sp[k - 1], sp[k]
            held = t[k] - (t[changes[n - 1]] if n else -math.inf)
            if abs(b - a) < min_step or held < HELD_S:
                continue
            before = (t >= t[k] - HELD_S) & (t < t[k])
            v0 = float(v[before].mean()) if levels == "velocity" else float(a)
            end = t[changes[n + 1]] if n + 1 < changes.size else t[-1] + 1.0
            window = (t >= t[k]) & (t < end)
            since, frac = t[window] - t[k], (v[window] - v0) / (b - v0)
            reach = [since[np.argmax(frac >= p)] if (frac >= p).any() else math.nan for p in (0.1, 0.63, 0.9)]
            span = float(min(end, t[-1]) - t[k])
            at_end = float(frac[since >= span - HELD_S].mean())
            overshoot = float(max(0.0, frac.max() - 1))
            out.append(Step(name, float(t[k]), float(a), float(b), *map(float, reach), overshoot, v0, span, at_end))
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
    profile: VehicleProfile = ARDUCOPTER,
    trace: Trace | Path | None = None,
    physics_hz: float = 100.0,
    data: Dataset | None = None,
) -> dict[str, Any]:
    """The measured and the modelled figures side by side (and the modelled trace): the profile
    against ``data`` (default: its own, ``dataset_for``), on its csv or on ``trace`` (a Trace, or
    the path of another run of the same flight, such as ``data.repeat``)."""
    data = data or dataset_for(profile.name)
    path = trace if isinstance(trace, Path) else data.csv if trace is None else None
    trace = load_trace(path) if path is not None else trace
    model = replay(trace, [profile], physics_hz, data.send_period_s)[0]
    err = model - trace.velocity
    pairs = zip(steps(trace, levels=data.levels), steps(trace, model, levels=data.levels), strict=True)
    return {
        "profile": profile.name,
        "measurement": path.name if path is not None else "a trace",
        "physics_hz": physics_hz,
        "rms_velocity_error_mps": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "steps": [{"data": asdict(d), "model": asdict(m)} for d, m in pairs],
        "sines": [
            {"data": asdict(d), "model": asdict(m)} for d, m in zip(sines(trace), sines(trace, model), strict=True)
        ],
        "model_velocity": model,
    }


def time_gap(data: float, model: float, window: float) -> float:
    """How far the model's time to a level is from the data's, relative to the data's (what the
    tests hold within TOLERANCE). A level not reached within its segment (nan) is reached at some
    time beyond the segment's end, ``window``: the gap is then the least it can be, 0 where neither
    reaches it (PX4's slow creep puts its t90 near or beyond the end of an 8 s step)."""
    if math.isfinite(data) and math.isfinite(model):
        return abs(model - data) / data
    if math.isfinite(model):  # the data's is beyond the window
        return max(0.0, (window - model) / window)
    if math.isfinite(data):  # the model's is
        return max(0.0, (window - data) / data)
    return 0.0


def _mismatch(
    trace: Trace, velocity: NDArray[np.float64], ref_steps: list[Step], ref_sines: list[Sine], data: Dataset
) -> float:
    """What the fit minimises: the velocity error, each step's times (and with ``end_share`` its
    share at the end), each sine's gain and phase, each in units of what the tests allow (15 %,
    0.05, 0.1, 20 deg)."""
    rms = float(np.sqrt(np.mean(np.sum((velocity - trace.velocity) ** 2, axis=1))))
    cost = rms / 0.05
    for d, m in zip(ref_steps, steps(trace, velocity, levels=data.levels), strict=True):
        for a, b in ((getattr(d, key), getattr(m, key)) for key in data.times):
            # A model that misses a level the data reaches well inside the segment: a wall.
            missed = not math.isfinite(b) and math.isfinite(a) and (1.0 + TOLERANCE) * a < d.window_s
            cost += 1e3 if missed else (time_gap(a, b, d.window_s) / TOLERANCE) ** 2
        if data.end_share:
            cost += ((m.at_end - d.at_end) / END_SHARE_TOLERANCE) ** 2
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
    data: Dataset | None = None,
) -> VehicleProfile:
    """The numbers of the dataset's ``fitted`` that best reproduce its trace (the rest of ``base``
    is kept); the dataset is the profile's own unless given."""
    from scipy.optimize import differential_evolution

    data = data or dataset_for(base.name)
    trace = trace or load_trace(data.csv)
    ref_steps, ref_sines = steps(trace, levels=data.levels), sines(trace)
    names, bounds = data.fitted, data.bounds

    def cost(x: NDArray[np.float64]) -> NDArray[np.float64]:  # x: (parameters, candidates)
        candidates = [base.replace(**dict(zip(names, map(float, col), strict=True))) for col in x.T]
        velocities = replay(trace, candidates, physics_hz, data.send_period_s)
        return np.array([_mismatch(trace, v, ref_steps, ref_sines, data) for v in velocities])

    start = np.array([getattr(base, name) for name in names])
    result = differential_evolution(
        cost,
        bounds,
        seed=seed,
        maxiter=data.generations,
        popsize=data.popsize,
        tol=1e-7,
        polish=False,
        vectorized=True,
        updating="deferred",
        workers=1,  # the population is already one plant (vectorized); the machine is shared
        x0=np.clip(start, [b[0] for b in bounds], [b[1] for b in bounds]),
    )
    return base.replace(**dict(zip(names, map(float, result.x), strict=True)))


def format_comparison(report: dict[str, Any]) -> str:
    shares = report["profile"] in DATASETS and DATASETS[report["profile"]].end_share
    lines = [
        f"profile {report['profile']} against {report['measurement']} (plant at {report['physics_hz']:g} Hz):"
        f" RMS velocity error {report['rms_velocity_error_mps']:.3f} m/s",
        "  step                 t10 data/model    t63 data/model    t90 data/model" + ("   at end data/model" * shares),
    ]
    for row in report["steps"]:
        d, m = row["data"], row["model"]
        lines.append(
            f"  {d['axis']:5s} {d['start']:+5.1f} -> {d['end']:+5.1f}"
            + "".join(f"   {d[k]:5.2f} / {m[k]:5.2f} s" for k in ("t10", "t63", "t90"))
            + (f"     {d['at_end']:4.0%} / {m['at_end']:4.0%}" if shares else "")
        )
    lines.append("  sine period   gain data/model   phase data/model")
    for row in report["sines"]:
        d, m = row["data"], row["model"]
        lines.append(
            f"  {d['period_s']:5.1f} s       {d['gain']:5.2f} / {m['gain']:5.2f}     "
            f"{d['phase_deg']:7.1f} / {m['phase_deg']:7.1f} deg"
        )
    return "\n".join(lines)


def plot_comparison(report: dict[str, Any], out: Path, trace: Trace | None = None, data: Dataset | None = None) -> None:
    """Recorded against modelled velocity over the whole trace, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = data or dataset_for(report["profile"])
    trace = trace or load_trace(data.csv)
    model = report["model_velocity"]
    spans = [(0.0, 31.0), (31.0, 51.0), (51.0, 75.0), (75.0, trace.t[-1])]
    fig, axes = plt.subplots(len(spans), 1, figsize=(11, 11), constrained_layout=True)
    for ax, (lo, hi) in zip(axes, spans, strict=True):
        w = (trace.t >= lo) & (trace.t <= hi)
        for axis, (name, colour) in enumerate((("east", "tab:blue"), ("north", "tab:red"))):
            if np.ptp(trace.setpoint[w, axis]) == 0 and np.ptp(trace.velocity[w, axis]) < 0.3:
                continue
            ax.plot(trace.t[w], trace.setpoint[w, axis], "--", color="0.4", lw=1, label=f"setpoint {name}")
            ax.plot(trace.t[w], trace.velocity[w, axis], color=colour, lw=1.6, label=f"{data.label} {name}")
            ax.plot(trace.t[w], model[w, axis], color="k", lw=1, label=f"{report['profile']} profile {name}")
        ax.set_ylabel("m/s")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time, s")
    fig.suptitle(
        f"{data.mode} velocity response: SITL against the {report['profile']} profile"
        f" (RMS error {report['rms_velocity_error_mps']:.3f} m/s)"
    )
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim_backend.fit", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="arducopter", choices=sorted(DATASETS), help="the profile and its data")
    parser.add_argument("--repeat", action="store_true", help="against the data's second run (px4)")
    parser.add_argument("--refit", action="store_true", help="search the profile's numbers again")
    parser.add_argument("--physics-hz", type=float, default=100.0)
    parser.add_argument("--plot", type=Path, help="write recorded against modelled velocity here (PNG)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)
    data = DATASETS[args.profile]
    if args.repeat and data.repeat is None:
        parser.error(f"{args.profile}'s data has no second run")
    profile = profile_named(args.profile)
    if args.refit:
        profile = fit(profile, physics_hz=args.physics_hz, data=data)
        print("fitted: " + ", ".join(f"{name}={getattr(profile, name):.4g}" for name in data.fitted))
    csv = data.repeat if args.repeat else data.csv
    report = compare(profile, csv, physics_hz=args.physics_hz, data=data)
    print(format_comparison(report))
    if args.plot:
        plot_comparison(report, args.plot, load_trace(csv), data)
    if args.json:
        figures = {k: v for k, v in report.items() if k != "model_velocity"}
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
