"""The scheduler policies: who leaves, who lands, who flies again, and who cannot get home."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.battery import (
    BasePlan,
    ChargeModel,
    NaiveScheduler,
    Phase,
    PowerModel,
    SocScheduler,
    UavStatus,
    UsvState,
    sustained_airborne,
)

PLAN = BasePlan(
    power=PowerModel(capacity_wh=60.0, hover_w=360.0, drag=0.002),
    charge=ChargeModel(charge_time_s=300.0),
    pads=2,
    reserve=0.2,
    margin=0.05,
    transit_speed=10.0,
    descent_rate=2.0,
)
USV = UsvState(position=np.zeros(2), velocity=np.zeros(2))


def uav(i: int, soc: float, phase: Phase = Phase.COVERING, at=(100.0, 0.0), since: float = 0.0) -> UavStatus:
    return UavStatus(f"uav{i}", int(phase), np.array(at, dtype=float), since, soc, 20.0)


def test_need_is_the_trip_home_plus_reserve_and_margin():
    scheduler = SocScheduler(PLAN, min_airborne=1)
    # 100 m at 10 m/s (1.2 Wh) and 20 m down at 2 m/s (1.0 Wh), of 60 Wh; then 20 % + 5 %
    assert scheduler.need_soc(uav(1, 0.5), USV) == pytest.approx(2.2 / 60 + 0.25)


def test_need_counts_the_boat_running_away():
    scheduler = SocScheduler(PLAN)
    away = UsvState(position=np.zeros(2), velocity=np.array([-5.0, 0.0]))
    assert scheduler.need_soc(uav(1, 0.5), away) > scheduler.need_soc(uav(1, 0.5), USV)


def test_a_uav_leaves_when_its_charge_falls_to_what_it_needs():
    scheduler = SocScheduler(PLAN, min_airborne=1, target_airborne=8)
    need = scheduler.need_soc(uav(1, 0.5), USV)
    fleet = [uav(1, need + 0.01), uav(2, 0.9), uav(3, 0.9)]
    assert scheduler.decide(0.0, fleet, USV).leave == []
    fleet[0] = uav(1, need - 0.001)
    decisions = scheduler.decide(1.0, fleet, USV)
    assert decisions.leave == ["uav1"] and decisions.why["uav1"].startswith("must")


def test_when_two_must_go_the_lower_goes_first():
    scheduler = SocScheduler(PLAN, min_airborne=2, target_airborne=8)
    need = scheduler.need_soc(uav(1, 0.5), USV)
    fleet = [uav(1, need - 0.001), uav(2, need - 0.005), uav(3, 0.9)]
    assert scheduler.decide(0.0, fleet, USV).leave == ["uav2"]  # only one may go: two must cover


def test_min_airborne_holds_a_uav_for_half_the_margin_and_calls_a_relief():
    scheduler = SocScheduler(PLAN, min_airborne=2, target_airborne=2)
    need = scheduler.need_soc(uav(1, 0.5), USV)
    on_board = uav(3, 0.7, Phase.CHARGING, at=(0.0, 0.0))
    held = scheduler.decide(0.0, [uav(1, need - 0.01), uav(2, 0.9), on_board], USV)
    assert held.leave == []
    assert held.launch == ["uav3"]  # charged enough to relieve it, though not full
    # past half the margin it goes, min_airborne or not: the reserve is not for covering
    gone = scheduler.decide(1.0, [uav(1, need - PLAN.margin / 2 - 0.001), uav(2, 0.9), on_board], USV)
    assert gone.leave == ["uav1"]


def test_surplus_cover_sends_the_emptiest_home():
    scheduler = SocScheduler(PLAN, min_airborne=1, target_airborne=2)
    decisions = scheduler.decide(0.0, [uav(1, 0.9), uav(2, 0.7), uav(3, 0.8)], USV)
    assert decisions.leave == ["uav2"] and decisions.why["uav2"].startswith("surplus")


def test_early_departure_only_when_the_pads_are_short_and_one_is_free():
    # 8 UAVs but the pads sustain 4: an idle pad takes the emptiest below early_soc
    scheduler = SocScheduler(PLAN, min_airborne=2, early_soc=0.6)
    assert scheduler.target_airborne == 4
    fleet = [uav(1, 0.55), uav(2, 0.9), uav(3, 0.9), uav(4, 0.9)] + [
        uav(i, 1.0, Phase.READY, at=(0.0, 0.0)) for i in range(5, 9)
    ]
    decisions = scheduler.decide(0.0, fleet, USV)
    assert decisions.leave == ["uav1"] and decisions.why["uav1"].startswith("early")
    # both pads busy with long charges: it would only queue on board, so it keeps covering
    busy = fleet[:4] + [uav(i, 0.2, Phase.CHARGING, at=(0.0, 0.0)) for i in (5, 6)] + fleet[6:]
    assert SocScheduler(PLAN, min_airborne=2, early_soc=0.6).decide(0.0, busy, USV).leave == []
    # above early_soc nobody goes early
    fleet[0] = uav(1, 0.65)
    assert SocScheduler(PLAN, min_airborne=2, early_soc=0.6).decide(0.0, fleet, USV).leave == []


def test_launches_the_fullest_while_fewer_than_the_target_cover():
    scheduler = SocScheduler(PLAN, min_airborne=1, target_airborne=3)
    fleet = [
        uav(1, 0.9),
        uav(2, 0.97, Phase.READY, at=(0, 0)),
        uav(3, 1.0, Phase.READY, at=(0, 0)),
        uav(4, 0.99, Phase.CHARGING, at=(0, 0)),  # charged now: ready too
    ]
    decisions = scheduler.decide(0.0, fleet, USV)
    assert decisions.charged == ["uav4"]
    assert decisions.launch == ["uav3", "uav4"]


def test_landing_one_per_pad_emptiest_first():
    scheduler = SocScheduler(PLAN)
    waiting = [uav(i, soc, Phase.WAITING, at=(0, 0)) for i, soc in ((1, 0.3), (2, 0.25), (3, 0.28))]
    assert scheduler.decide(0.0, waiting, USV).land == ["uav2", "uav3"]
    landing = [uav(4, 0.3, Phase.LANDING, at=(0, 0))]
    assert scheduler.decide(0.0, waiting + landing, USV).land == ["uav2"]


def test_critical_when_the_bare_trip_home_is_more_than_what_is_left():
    scheduler = SocScheduler(PLAN)
    far = uav(1, 0.05, at=(5000.0, 0.0))  # 500 s at 432 W is 60 Wh: the whole battery
    near = uav(2, 0.05, at=(10.0, 0.0))
    assert scheduler.decide(0.0, [far, near], USV).critical == ["uav1"]


def test_sustained_airborne_is_pads_times_endurance_over_charge_time():
    assert sustained_airborne(PLAN) == 4  # 2 x 600 / 300
    slow = BasePlan(power=PLAN.power, charge=ChargeModel(charge_time_s=500.0), pads=2)
    assert sustained_airborne(slow) == 3  # 2.4, rounded up
    swap = BasePlan(power=PLAN.power, charge=ChargeModel(swap_time_s=60.0), pads=1, reserve=0.2)
    assert sustained_airborne(swap) == 8  # 480 s of flight per 60 s swap


def test_min_airborne_above_what_the_pads_sustain_is_warned_and_capped():
    scheduler = SocScheduler(PLAN, min_airborne=6)
    assert scheduler.min_airborne == 4
    assert scheduler.warnings and "min_airborne" in scheduler.warnings[0]


def test_naive_leaves_at_a_fixed_threshold_and_flies_to_the_boat_as_it_is():
    scheduler = NaiveScheduler(PLAN, threshold=0.3)
    assert not scheduler.aim_at_intercept
    decisions = scheduler.decide(0.0, [uav(1, 0.31), uav(2, 0.3), uav(3, 0.29)], USV)
    assert decisions.leave == ["uav2", "uav3"]  # all at once: no staggering


def test_the_schedule_is_idle_only_when_deciding_would_decide_nothing():
    """Random schedules and fleets, tick after tick: whenever ``idle`` says so, ``decide`` (on a
    copy, in the same state) decides nothing and moves the schedule on by nothing; the fleet
    manager skips it then."""
    import copy

    from gcs.battery import ScheduleScheduler
    from gcs.config import ScheduledEvent

    rng = np.random.default_rng(11)
    idle_seen = busy_seen = 0
    for _ in range(60):
        events = []
        for _ in range(int(rng.integers(1, 5))):
            at = float(rng.uniform(0.0, 10.0))
            if rng.random() < 0.5:
                events.append(ScheduledEvent(at=at, leave=int(rng.integers(1, 3))))
            else:
                events.append(ScheduledEvent.model_validate({"at": at, "return": int(rng.integers(1, 3))}))
        scheduler = ScheduleScheduler(events, PLAN)
        for k in range(40):
            t = 0.25 * k
            fleet = [uav(i, 1.0, Phase(int(rng.choice([0, 0, 0, 1, 2, 3, 4, 5, 7]))), since=float(i)) for i in range(6)]
            phases = {u.phase for u in fleet}
            if scheduler.idle(t, phases):
                idle_seen += 1
                trial = copy.deepcopy(scheduler)
                decided = trial.decide(t, fleet, USV)
                assert (decided.leave, decided.land, decided.charged, decided.launch, decided.critical) == ([],) * 5
                assert (trial._next, trial._returns_owed) == (scheduler._next, scheduler._returns_owed)
            else:
                busy_seen += 1
            scheduler.decide(t, fleet, USV)
    assert idle_seen > 100 and busy_seen > 100  # both sides were tried
