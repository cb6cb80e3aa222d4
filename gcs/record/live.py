"""What ``gcs run`` shows while it flies: a live table on a terminal (rich), plain lines elsewhere.

On a terminal (and without ``--quiet``): a panel redrawn a few times a second with the mission
time, a progress bar for mock runs, one row per UAV (phase, flight, battery, tracking error,
and for MAVLink the autopilot's mode and the link), and the latest events; the events are also
printed above it as they happen, so they stay in the scrollback. Anywhere else (a pipe, a CI
log): one plain line per event and per preflight step, nothing redrawn.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TextIO

import numpy as np
from rich.console import Console, Group
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from gcs.battery import Phase
from gcs.mission import Event, TickRecord

REFRESH_S = 0.25
EVENTS_SHOWN = 6


def event_line(event: Event) -> str:
    who = event.uav or "fleet"
    detail = f"  ({event.detail})" if event.detail else ""
    return f"  t={event.t:7.2f}s  {who:<8} {event.kind}{detail}"


class RunView:
    """The run's terminal output: ``note`` (preflight), ``event``, ``update`` (each tick), ``done``."""

    def __init__(
        self, out: TextIO, total_ticks: int, duration_s: float, mode: str, enabled: bool, live: bool | None = None
    ) -> None:
        self.out, self.total, self.duration, self.mode, self.enabled = out, total_ticks, duration_s, mode, enabled
        terminal = out.isatty() if hasattr(out, "isatty") else False
        self.live_enabled = enabled and (terminal if live is None else live)
        self._events: deque[str] = deque(maxlen=EVENTS_SHOWN)
        self._last = 0.0
        self._started = time.perf_counter()
        self._live: Live | None = None
        if self.live_enabled:
            self.console = Console(file=out, force_terminal=True)
            self._live = Live(console=self.console, auto_refresh=False, transient=False, redirect_stdout=False)
            self._live.start()

    def note(self, text: str) -> None:
        """A line of what is going on before the mission (connecting, taking off)."""
        if not self.enabled:
            return
        if self._live is not None:
            self._live.console.print(f"  {text}", highlight=False)
        else:
            print(f"  {text}", file=self.out, flush=True)

    def waiting(self, waits: dict[str, str]) -> None:
        """Before the mission, on a terminal: what each vehicle waits for (plain output has the notes)."""
        if self._live is None:
            return
        now = time.perf_counter()
        if now - self._last < REFRESH_S:
            return
        self._last = now
        table = Table(box=None, pad_edge=False, header_style="bold")
        table.add_column("UAV")
        table.add_column("waiting for")
        for uav, what in waits.items():
            table.add_row(uav, what)
        wall = now - self._started
        self._live.update(Group(Text(f"gcs run ({self.mode})  getting ready, {wall:6.1f} s"), table), refresh=True)

    def event(self, event: Event) -> None:
        if not self.enabled:
            return
        line = event_line(event)
        self._events.append(line.strip())
        if self._live is not None:
            self._live.console.print(line, highlight=False, markup=False)
        else:
            print(line, file=self.out, flush=True)

    def update(self, done: int, record: TickRecord) -> None:
        if self._live is None:
            return
        now = time.perf_counter()
        if now - self._last < REFRESH_S and done < self.total:
            return
        self._last = now
        self._live.update(self.render(done, record), refresh=True)

    def render(self, done: int, record: TickRecord) -> Group:
        wall = time.perf_counter() - self._started
        head = Text(
            f"gcs run ({self.mode})  t = {record.t:7.1f} s of {self.duration:.0f} s   wall {wall:6.1f} s   "
            f"{int(record.covering.sum())} covering, {int(record.airborne.sum())} airborne"
        )
        parts: list = [head]
        if self.mode == "mock":
            bar = Table.grid(padding=(0, 1))
            bar.add_row(
                ProgressBar(total=max(1, self.total), completed=done, width=50),
                Text(f"{100 * done / max(1, self.total):5.1f}%"),
            )
            parts.append(bar)
        table = Table(box=None, pad_edge=False, header_style="bold")
        for name in ("UAV", "phase", "in air", "battery", "error m"):
            table.add_column(name, justify="right" if name in ("battery", "error m") else "left")
        mavlink = bool(record.modes) and any(record.modes)
        if mavlink:
            table.add_column("mode")
            table.add_column("link")
        for row, uav in enumerate(record.ids):
            soc = record.soc[row]
            error = record.error[row]
            cells = [
                uav,
                Phase(int(record.phase[row])).label,
                "yes" if record.airborne[row] else "no",
                "?" if np.isnan(soc) else f"{100 * soc:.0f}%",
                "" if np.isnan(error) else f"{error:.3f}",
            ]
            if mavlink:
                ok = record.link_ok is None or bool(record.link_ok[row])
                cells += [record.modes[row] if row < len(record.modes) else "", "ok" if ok else "LOST"]
            table.add_row(*cells)
        parts.append(table)
        if self._events:
            parts.append(Text("latest events:\n" + "\n".join(self._events), style="dim"))
        return Group(*parts)

    def done(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
