"""The USV as a base, as the scheduler predicts it: charges, and the queue for the pads.

The boat (``sim_backend/boat.py``, or a real one) has ``pads`` landing pads, each charging the
UAV on it, and a deck: a UAV that lands with every pad taken waits on the deck without
charging, and the pads serve the deck first come, first served; a UAV whose charge is done
leaves its pad to the next. So a UAV coming home waits for a pad on board, not in the air.
What waits in the air, holding near the boat, is a UAV not yet cleared to land because as many
others are landing as there are pads.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class ChargeModel:
    """A charge on a pad: by rate (``charge_time_s`` is empty to full) or a battery swap."""

    charge_time_s: float = 300.0
    swap_time_s: float | None = None

    def time_to_full(self, soc: float) -> float:
        if self.swap_time_s is not None:
            return self.swap_time_s
        return max(0.0, 1.0 - soc) * self.charge_time_s

    def soc_after(self, soc: float, seconds: float) -> float:
        if self.swap_time_s is not None:
            return 1.0 if seconds >= self.swap_time_s else soc
        return min(1.0, soc + seconds / self.charge_time_s)


def pad_waits(pads: int, t: float, arrivals: Sequence[tuple[float, float]], charge: ChargeModel) -> list[float]:
    """How long each UAV would wait on board for a pad to charge on, served in the order given.

    ``arrivals``: (arrival time, state of charge on arrival) of each UAV, the ones already on
    board (arriving at ``t``) first. Every pad is free from ``t``; each UAV takes the pad that
    frees first and holds it for its charge.
    """
    frees = [t] * pads
    heapq.heapify(frees)
    waits = []
    for when, soc in arrivals:
        if not frees:
            waits.append(math.inf)
            continue
        start = max(heapq.heappop(frees), when)
        waits.append(start - when)
        heapq.heappush(frees, start + charge.time_to_full(soc))
    return waits
