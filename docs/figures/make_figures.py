"""Draw the tracking-error figure of docs/results.md from two recordings (FATII, proportional).

    gcs run --fleet fleet.yaml --mock --rrd runs/paper-fatii.rrd
    gcs run --fleet fleet.yaml --mock --rrd runs/paper-proportional.rrd --set controller.kind=proportional
    python docs/figures/make_figures.py runs/paper-fatii.rrd runs/paper-proportional.rrd

Needs matplotlib (pip install matplotlib); reads the recordings with gcs.recording.read_run only.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gcs.recording import read_run


def main(fatii_rrd: str, proportional_rrd: str, out: str = "docs/figures/tracking-error.png") -> None:
    fig, ax = plt.subplots(figsize=(9, 4.2), dpi=120)
    for path, colour, label in (
        (fatii_rrd, "tab:red", "FATII, eq. (11)"),
        (proportional_rrd, "tab:blue", "proportional u = -k e"),
    ):
        run = read_run(path)
        error = np.where(run.state["covering"].astype(bool), run.state["error"], np.nan)
        worst = np.nanmax(error, axis=1)
        ax.semilogy(run.t, worst, color=colour, lw=1.0, label=f"{label}: max over covering UAVs")
    for event in read_run(fatii_rrd).events:
        if event.kind in ("leave", "rejoin"):
            ax.axvline(event.t, color="0.6", lw=0.8, ls="--")
    ax.axhline(0.5, color="tab:blue", lw=0.6, ls=":")
    ax.text(1, 0.55, "|xi| / k = 0.5 m", color="tab:blue", fontsize=8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|p_i - c_i| (m)")
    ax.set_ylim(1e-3, 200)
    ax.set_title("The paper's case on the mock: 2 UAVs leave at 30 s and rejoin after 60 s (dashed)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
