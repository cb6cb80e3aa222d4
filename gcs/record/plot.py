"""``gcs plot``: figures of a run, from its recording alone (matplotlib, no display needed).

- ``map`` (default): the paper's Fig. 3 for any run: six panels at the run's key moments (the
  start, each reconfiguration of the covering set and just after it, the end), each with the
  region, the Voronoi cells, the density, the USV, the covering UAVs (black) and their
  centroids (red; green in the panels of a reconfiguration), and the UAVs away (grey).
- ``errors``: each UAV's tracking error over time (log scale), how many cover and fly, and every
  UAV's state of charge, with the events marked; ``--vs`` overlays a second run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: no display is needed, or used

import matplotlib.pyplot as plt
import numpy as np
import yaml
from matplotlib.collections import LineCollection
from numpy.typing import NDArray

from gcs.battery import Phase
from gcs.record.inspect import inspect_recording
from gcs.record.reader import MapFrame, RecordedRun, read_maps, read_run

ACTUAL = "black"  # the paper's colours: actual positions black, desired red, after a change green
DESIRED = "#d62728"
DESIRED_AFTER = "#2ca02c"
AWAY = "#7f7f7f"
USV = "#1f5fd6"
REGION = "#2868e6"
PANELS = 6
AFTER_S = 1.0  # "just after" a reconfiguration
DPI = 100
MAP_SIZE = (15.0, 10.0)  # inches: 1500 x 1000 pixels
ERRORS_SIZE = (12.0, 9.0)


@dataclass(frozen=True)
class Panel:
    t: float  # the recorded tick shown
    covering: int
    away: int
    reconfigured: bool  # within settle_s after a change of the covering set: targets in green


def reconfigurations(run: RecordedRun) -> list[float]:
    """When the covering set changed, changes within ``settle_s`` of each other taken as one
    (at the last of them, when the new set is whole)."""
    covering = run.state["covering"].astype(bool)
    changed = np.flatnonzero(np.any(covering[1:] != covering[:-1], axis=1)) + 1
    settle = float(run.info.get("settle_s", 5.0))
    groups: list[float] = []
    last = -np.inf
    for t in run.t[changed]:
        if t - last <= settle and groups:
            groups[-1] = float(t)
        else:
            groups.append(float(t))
        last = t
    return groups


def key_moments(run: RecordedRun, panels: int = PANELS) -> list[float]:
    """The start, each reconfiguration and just after it (as many as fit), the end; if there
    are fewer, the longest gaps are split."""
    start, end = float(run.t[0]), float(run.t[-1])
    moments = [start]
    for t in reconfigurations(run):
        if len(moments) + 3 > panels:
            break
        moments += [t, min(t + AFTER_S, end)]
    moments.append(end)
    while len(moments) < panels:
        gaps = np.diff(moments)
        k = int(np.argmax(gaps))
        moments.insert(k + 1, moments[k] + gaps[k] / 2)
    return moments


def _sigma(config: dict) -> tuple[float, float]:
    sigma = (config.get("density") or {}).get("sigma", [30.0, 30.0])
    return float(sigma[0]), float(sigma[-1])


def plot_map(path: str | Path, out: str | Path, at: Sequence[float] | None = None) -> list[Panel]:
    """The six-panel figure of a run; returns what each panel shows."""
    path = Path(path)
    run = read_run(path)
    moments = list(at) if at else key_moments(run)
    frames = read_maps(path, moments, run)
    config = yaml.safe_load(run.config) if run.config else {}
    sigma = _sigma(config)
    changes = reconfigurations(run)
    settle = float(run.info.get("settle_s", 5.0))
    ids = list(run.info["uavs"])
    cols = 3
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(MAP_SIZE[0], MAP_SIZE[1] * rows / 2), dpi=DPI, squeeze=False)
    # One view for every panel: everything any panel shows.
    every = np.concatenate([np.concatenate(f.region) for f in frames if f.region] + [f.uavs for f in frames])
    lo, hi = every.min(axis=0), every.max(axis=0)
    pad = 0.05 * (hi - lo).max()
    lo, hi = lo - pad, hi + pad
    panels: list[Panel] = []
    for ax, frame in zip(axes.flat, frames, strict=False):
        reconfigured = any(0.0 <= frame.t - c <= settle for c in changes)
        panels.append(_draw_panel(ax, run, frame, ids, sigma, (lo, hi), reconfigured))
    for ax in list(axes.flat)[len(frames) :]:
        ax.axis("off")
    handles, labels = {}, {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
            labels[lab] = lab
    fig.legend(handles.values(), labels.values(), loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    controller = run.info.get("controller", "")
    fig.suptitle(f"{path.name}: {controller}, {len(ids)} UAVs (x, y in m)", fontsize=12)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return panels


def _draw_panel(
    ax: Any,
    run: RecordedRun,
    frame: MapFrame,
    ids: list[str],
    sigma: tuple[float, float],
    view: tuple[NDArray[np.float64], NDArray[np.float64]],
    reconfigured: bool,
) -> Panel:
    """One panel of the map: the density, the flood, the cells, the UAVs, their targets, the USV."""
    (lo, hi), (sx, sy) = view, sigma
    tick = int(np.argmin(np.abs(run.t - frame.t)))
    covering = run.state["covering"][tick].astype(bool)
    airborne_or_home = ~covering
    # the density: shading and its 1, 2 and 3 sigma ellipses around the USV
    if np.all(np.isfinite(frame.usv)):
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 200), np.linspace(lo[1], hi[1], 200))
        u = ((gx - frame.usv[0]) / sx) ** 2 + ((gy - frame.usv[1]) / sy) ** 2
        ax.contourf(gx, gy, np.exp(-0.5 * u), levels=12, cmap="Blues", alpha=0.35, zorder=0)
        ax.contour(gx, gy, u, levels=[1.0, 4.0, 9.0], colors=[USV], linewidths=0.5, alpha=0.6, zorder=1)
    for ring in frame.region:
        ax.plot(ring[:, 0], ring[:, 1], color=REGION, lw=1.6, zorder=2)
    if frame.cells.size:
        ax.add_collection(LineCollection(frame.cells, colors="#444444", linewidths=0.7, zorder=3))
    x, y = run.state["x"][tick], run.state["y"][tick]
    owner = frame.target_owner if frame.target_owner.size == frame.targets.shape[0] else np.arange(0)
    is_centroid = covering[owner] if owner.size else np.zeros(0, bool)
    colour = DESIRED_AFTER if reconfigured else DESIRED
    ax.scatter(
        *frame.targets[is_centroid].T,
        s=40,
        marker="o",
        facecolors="none",
        edgecolors=colour,
        lw=1.6,
        zorder=5,
        label="desired (after a change)" if reconfigured else "desired (centroid)",
    )
    ax.scatter(x[covering], y[covering], s=18, color=ACTUAL, zorder=6, label="actual")
    if airborne_or_home.any():
        _draw_away(ax, run, tick, ids, x, y, airborne_or_home)
    if np.all(np.isfinite(frame.usv)):
        ax.scatter(*frame.usv, s=70, marker="^", color=USV, zorder=7, label="USV")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    title = f"t = {frame.t:.1f} s, {int(covering.sum())} covering"
    if airborne_or_home.any():
        title += f", {int(airborne_or_home.sum())} away"
    ax.set_title(title + (" (reconfigured)" if reconfigured else ""), fontsize=10)
    return Panel(frame.t, int(covering.sum()), int(airborne_or_home.sum()), reconfigured)


def _draw_away(ax: Any, run: RecordedRun, tick: int, ids: list[str], x: Any, y: Any, away: Any) -> None:
    """The UAVs not covering, each labelled with its phase."""
    ax.scatter(
        x[away], y[away], s=30, marker="s", facecolors="none", edgecolors=AWAY, zorder=4, label="away (charging)"
    )
    for row in np.flatnonzero(away):
        phase = Phase(int(run.state["phase"][tick, row])).label
        ax.annotate(
            f"{ids[row]} {phase}", (x[row], y[row]), fontsize=6, color=AWAY, xytext=(3, -8), textcoords="offset points"
        )


_EVENT_STYLE = {
    "leave": ("#d62728", "--"),
    "rejoin": ("#2ca02c", "--"),
    "battery_critical": ("black", "-"),
    "lost": ("black", ":"),
    "recovered": ("#2ca02c", ":"),
}


def _errors(run: RecordedRun) -> NDArray[np.float64]:
    error = run.state["error"].astype(float)
    return np.where(run.state["covering"].astype(bool), error, np.nan)


def plot_errors(path: str | Path, out: str | Path, vs: str | Path | None = None) -> dict[str, float]:
    """Tracking errors, covering and airborne counts, states of charge, events; with ``vs``,
    a second run overlaid. Returns the settled rms of each run (as ``gcs inspect`` has it)."""
    runs = [(Path(path), read_run(path))] + ([(Path(vs), read_run(vs))] if vs is not None else [])
    fig, (ax_e, ax_n, ax_s) = plt.subplots(
        3, 1, figsize=ERRORS_SIZE, dpi=DPI, sharex=True, gridspec_kw={"height_ratios": [3, 1.2, 1.6]}
    )
    styles = ["-", "--"]
    summary: dict[str, float] = {}
    for k, (p, run) in enumerate(runs):
        name = f"{run.info.get('controller', p.stem)} ({p.stem})" if vs is not None else run.info.get("controller", "")
        error = np.maximum(_errors(run), 1e-6)  # log scale: zero is off the axis
        if vs is None:
            ax_e.plot(run.t, error, lw=0.6, alpha=0.8)
            ax_e.plot(run.t, np.nanmax(error, axis=1), color="black", lw=1.0, label="largest")
        else:
            ax_e.plot(run.t, np.nanmax(error, axis=1), ls=styles[k], lw=1.0, label=f"{name}: largest")
            ax_e.plot(run.t, np.sqrt(np.nanmean(error**2, axis=1)), ls=styles[k], lw=1.6, label=f"{name}: rms")
        covering = run.state["covering"].astype(bool).sum(axis=1)
        airborne = run.state["airborne"].astype(bool).sum(axis=1)
        ax_n.step(run.t, covering, where="post", ls=styles[k], color="#1f77b4", label=f"covering {name}".strip())
        ax_n.step(run.t, airborne, where="post", ls=styles[k], color="#ff7f0e", label=f"airborne {name}".strip())
        soc = run.state.get("soc")
        if soc is not None and np.isfinite(soc).any():
            ax_s.plot(run.t, 100 * soc.astype(float), ls=styles[k], lw=0.8)
        if k == 0:
            for event in run.events:
                if event.kind in _EVENT_STYLE:
                    colour, ls = _EVENT_STYLE[event.kind]
                    for ax in (ax_e, ax_n, ax_s):
                        ax.axvline(event.t, color=colour, ls=ls, lw=0.7, alpha=0.6)
        summary[name or p.stem] = inspect_recording(p)["tracking_error_m"]["settled_rms"]
    ax_e.set_yscale("log")
    ax_e.set_ylabel("tracking error |p - c|, m")
    ax_e.legend(fontsize=8, loc="upper right")
    ax_e.grid(True, which="both", alpha=0.3)
    ax_n.set_ylabel("UAVs")
    ax_n.legend(fontsize=8, loc="lower right", ncol=2)
    ax_n.grid(True, alpha=0.3)
    ax_s.set_ylabel("state of charge, %")
    ax_s.set_xlabel("mission time, s (dashed: leave red, rejoin green)")
    ax_s.grid(True, alpha=0.3)
    fig.suptitle(" vs ".join(p.name for p, _ in runs), fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return summary
