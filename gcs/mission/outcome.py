"""Stage "outcome": what the tick saw, in one compiled pass (gcs.mission.kernels.tick_outcome), and
the ``TickRecord`` that carries it to the recording, the summary and the live view.

Who is airborne, each covering UAV's |p - c| and m_i, who is inside D(t), how far each is outside
the fence and its altitude band, and the pairs closer than the separation; the breach and return
events are written only for what changed.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from gcs.battery import Phase
from gcs.coverage.voronoi import Region, region_rings
from gcs.mission.kernels import tick_outcome
from gcs.mission.records import Event, TickRecord
from gcs.mission.state import MissionState
from gcs.mission.targets import NO_POINTS, Cells, Controlled
from gcs.safety import BREACH_GAP_M
from gcs.safety.fence import Fence, FenceShape, fence_outside
from gcs.vehicles.base import FleetTelemetry


class Outcome:
    def __init__(self, state: MissionState, fence: Fence | None, separation_radius: float) -> None:
        self.state = state
        self.fence = fence
        self.separation_radius = separation_radius
        n = len(state)
        self._breaching: set[tuple[int, int]] = set()  # pairs closer than the separation now
        self._outside = np.zeros(n, dtype=bool)  # outside the fence's polygon now (said once)
        self._out_of_band = np.zeros(n, dtype=bool)  # outside its altitude band now (said once)

    def record(
        self,
        t: float,
        started: float,
        tel: FleetTelemetry,
        usv: NDArray[np.float64],
        region: Region,
        fence_shape: FenceShape | None,
        heard_up: NDArray[np.bool_],
        who: Controlled,
        target: NDArray[np.float64],
        mass: NDArray[np.float64],
        command: NDArray[np.float64],
        cells: Cells,
        events: list[Event],
    ) -> TickRecord:
        """The tick's record; its breach and return events added to ``events``. ``started``: when
        the tick began (time.perf_counter)."""
        s, positions = self.state, tel.position
        fence_on = self.fence is not None and fence_shape is not None
        dense = fence_on and fence_shape.tree is None and fence_shape.a.shape[0] > 0
        # A large fence (a tree of segments) is measured by GEOS; a small one in tick_outcome.
        given = np.zeros(len(s)) if not fence_on or dense else fence_outside(positions, fence_shape, heard_up)
        ra, rb = region_rings(region)
        airborne, error, mass_seen, inside, fence_out, band_out, crossed, first, second, apart = tick_outcome(
            positions, tel.altitude, tel.flight, tel.link_ok, s.phase, who.covering, target, mass,
            np.ascontiguousarray(ra), np.ascontiguousarray(rb),
            fence_shape.a if dense else NO_POINTS, fence_shape.b if dense else NO_POINTS, given,
            self.fence.low if fence_on else 0.0, self.fence.high if fence_on else 0.0,
            2.0 * self.separation_radius, BREACH_GAP_M, self._outside, self._out_of_band,
        )  # fmt: skip
        if self.separation_radius > 0.0 and (first.size or self._breaching):
            self._breaches(t, first, second, apart, events)
        if not fence_on:
            fence_out = band_out = None
        elif crossed:
            self._fence_breaches(t, tel.altitude, fence_out, band_out, events)
        return TickRecord(
            t=t,
            ids=s.ids,
            phase=s.phase.copy(),
            position=positions,
            altitude=tel.altitude,
            airborne=airborne,
            covering=who.covering,
            target=target,
            error=error,
            command=command,
            soc=tel.battery,
            mass=mass_seen,
            inside=inside,
            region=region,
            cell_a=cells.a,
            cell_b=cells.b,
            cell_owner=cells.owner,
            usv=usv.copy(),
            coverage_cost=cells.cost,
            events=events,
            cvt_s=cells.cvt_s,
            tick_s=time.perf_counter() - started,
            started=started,
            link_ok=tel.link_ok,
            modes=tel.modes,
            fence_out=fence_out,
            band_out=band_out,
        )

    def _breaches(
        self,
        t: float,
        first: NDArray[np.intp],
        second: NDArray[np.intp],
        apart: NDArray[np.float64],
        events: list[Event],
    ) -> None:
        """The pairs (``first``, ``second``: rows; ``apart``: m in the plane) of airborne UAVs
        closer than the separation and within BREACH_GAP_M in altitude: an event when one
        begins (and not again until it has ended)."""
        s = self.state
        now: set[tuple[int, int]] = set()
        for i, j, gap in zip(first.tolist(), second.tolist(), apart.tolist(), strict=True):
            now.add((i, j))
            if (i, j) not in self._breaching:
                phases = f"{Phase(int(s.phase[i])).label}/{Phase(int(s.phase[j])).label}"
                detail = f"{s.ids[i]} and {s.ids[j]} {gap:.1f} m apart ({phases})"
                events.append(Event(t, "", "separation_breach", detail))
        self._breaching = now

    def _fence_breaches(
        self,
        t: float,
        altitude: NDArray[np.float64],
        out: NDArray[np.float64],
        band: NDArray[np.float64],
        events: list[Event],
    ) -> None:
        """How far each airborne UAV is outside the fence's polygon (``out``), and each UAV held
        to its altitude outside the band (``band``), m, against the tick before: an event when it
        goes out and when it is back (``fence_breach``/``fence_return``, ``altitude_breach``/
        ``altitude_return``). Called when some UAV crossed (``tick_outcome``)."""
        s = self.state
        for now, before, far, kind, what in (
            (out > 0.0, self._outside, out, "fence", "outside the fence"),
            (band > 0.0, self._out_of_band, band, "altitude", "outside the altitude band"),
        ):
            for row in np.flatnonzero(now != before):
                phase = Phase(int(s.phase[row])).label
                if now[row]:
                    detail = f"{far[row]:.2f} m {what} ({phase}); brought back"
                    if kind == "altitude":
                        detail = f"at {altitude[row]:.1f} m, {far[row]:.2f} m {what} ({phase}); brought back"
                    events.append(Event(t, s.ids[row], f"{kind}_breach", detail))
                else:
                    events.append(Event(t, s.ids[row], f"{kind}_return", f"back inside ({phase})"))
            before[:] = now
