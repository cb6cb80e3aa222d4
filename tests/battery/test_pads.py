"""The USV's pads: the boat's first-come queue, and the scheduler's prediction of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.battery import ChargeModel, pad_waits
from sim_backend.boat import ChargingPads


def test_charge_by_rate_and_by_swap():
    rate = ChargeModel(charge_time_s=300.0)
    assert rate.time_to_full(0.2) == pytest.approx(240.0)
    assert rate.soc_after(0.2, 60.0) == pytest.approx(0.4)
    assert rate.soc_after(0.9, 60.0) == 1.0
    swap = ChargeModel(swap_time_s=60.0)
    assert swap.time_to_full(0.2) == 60.0
    assert swap.soc_after(0.2, 59.0) == 0.2 and swap.soc_after(0.2, 60.0) == 1.0


def test_pad_waits_first_come_first_served():
    charge = ChargeModel(charge_time_s=300.0)
    # two pads: the first two charge at once (240 s each); the third waits for the first pad
    waits = pad_waits(2, 0.0, [(0.0, 0.2), (0.0, 0.2), (10.0, 0.2)], charge)
    assert waits == pytest.approx([0.0, 0.0, 230.0])
    # a late arrival finds a pad free
    assert pad_waits(2, 0.0, [(0.0, 0.2), (0.0, 0.2), (300.0, 0.2)], charge)[-1] == 0.0
    assert pad_waits(0, 0.0, [(0.0, 0.2)], charge) == [math.inf]


def test_pad_waits_a_nearly_full_uav_frees_its_pad_soon():
    charge = ChargeModel(charge_time_s=300.0)
    waits = pad_waits(1, 0.0, [(0.0, 0.9), (0.0, 0.2)], charge)
    assert waits == pytest.approx([0.0, 30.0])


def step(pads, aboard, soc, arrived):
    return list(np.flatnonzero(pads.allocate(np.array(aboard), np.array(soc), np.array(arrived))))


def test_boat_pads_queue_on_deck_in_landing_order():
    pads = ChargingPads(1)
    assert step(pads, [True, False, False], [0.3, 0.5, 0.5], [True, False, False]) == [0]
    assert step(pads, [True, False, True], [0.4, 0.5, 0.2], [False, False, True]) == [0]  # row 2 waits on deck
    assert step(pads, [True, True, True], [0.5, 0.1, 0.2], [False, True, False]) == [0]
    assert pads.queue == [2, 1]  # first landed, first served, not the emptiest
    # row 0 is full: it moves to the deck and the first in the queue takes the pad
    assert step(pads, [True, True, True], [1.0, 0.1, 0.2], [False, False, False]) == [2]
    # a UAV that takes off leaves its pad to the next
    assert step(pads, [True, True, False], [1.0, 0.1, 0.3], [False, False, False]) == [1]


def test_boat_pads_all_charge_when_there_are_enough():
    pads = ChargingPads(3)
    on = step(pads, [True, True, True, False], [0.2, 0.3, 1.0, 0.5], [True, True, True, False])
    assert on == [0, 1]  # a full battery needs no pad
