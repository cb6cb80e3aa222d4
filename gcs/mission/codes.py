"""The mission's phases and the vehicles' flight states as plain ints, for the hot path (an enum
member lookup costs as much as the comparison itself), and fast tests of membership."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.battery import Phase
from gcs.vehicles.base import Flight

COVERING, RETURNING, WAITING, LANDING, CHARGING, READY, LAUNCHING, DOWN = (int(p) for p in Phase)
FLYING, LANDED, DESCENDING = int(Flight.FLYING), int(Flight.LANDED), int(Flight.LANDING)
_PHASE_TABLES: dict[tuple[int, ...], NDArray[np.bool_]] = {}


def in_phases(phase: NDArray[np.int_], *codes: int) -> NDArray[np.bool_]:
    """phase in codes, elementwise (np.isin costs tens of microseconds; a table lookup one). A
    phase of -1 (not seen yet) is in none."""
    table = _PHASE_TABLES.get(codes)
    if table is None:
        table = np.zeros(len(Phase) + 1, dtype=bool)
        table[list(codes)] = True
        _PHASE_TABLES[codes] = table
    return table[phase]


_PHASE_SETS: dict[int, frozenset[int]] = {}


def phase_set(mask: int) -> frozenset[int]:
    """The Phase codes of a bit mask (kept: a fleet meets few)."""
    phases = _PHASE_SETS.get(mask)
    if phases is None:
        phases = _PHASE_SETS[mask] = frozenset(p for p in range(len(Phase)) if mask >> p & 1)
    return phases
