"""The USV's landing pads, as the boat itself handles them (the plant side of the battery model).

A UAV lands on the boat and charges on one of its ``pads``. When every pad is taken it waits on
the deck, without charging, in the order it landed; a pad that is free, or whose UAV's charge
is done (that one moves to the deck, charged, to wait for its next flight), takes the next UAV
in that queue. Both mocks (the kinematic one and the MAVLink vehicles) use this; gcs only
decides who lands and who takes off.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FULL = 1.0 - 1e-9


@dataclass
class ChargingPads:
    pads: int
    holders: list[int] = field(default_factory=list)  # rows on a pad
    queue: list[int] = field(default_factory=list)  # rows on the deck waiting for a pad, first come first

    def allocate(
        self, aboard: NDArray[np.bool_], soc: NDArray[np.float64], arrived: NDArray[np.bool_]
    ) -> NDArray[np.bool_]:
        """Which rows are on a pad now: ``aboard`` are the UAVs landed on the boat, ``arrived``
        those that have just touched down on it."""
        self.holders = [row for row in self.holders if aboard[row]]
        self.queue = [row for row in self.queue if aboard[row] and soc[row] < FULL]
        known = set(self.holders) | set(self.queue)
        for row in np.flatnonzero(aboard & (arrived | (soc < FULL))):  # landed now, or aboard from the start
            if int(row) not in known and soc[row] < FULL:
                self.queue.append(int(row))
                known.add(int(row))
        while self.queue:
            if len(self.holders) >= self.pads:
                done = [r for r in self.holders if soc[r] >= FULL]
                if not done:
                    break
                self.holders.remove(done[0])
            self.holders.append(self.queue.pop(0))
        on_pad = np.zeros(aboard.shape[0], dtype=bool)
        on_pad[self.holders] = True
        return on_pad
