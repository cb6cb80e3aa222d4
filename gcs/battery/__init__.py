"""Batteries: the power model, the USV's pads, and the scheduler policies (pure, no I/O).

- ``energy``: the power model, the intercept of the moving boat, the energy a UAV needs home.
- ``pads``: the pads' queue and charge model.
- ``policies``: ``Scheduler`` (schedule, soc, naive): who leaves, lands, is charged, launches.

Part of the core: imports numpy and nothing else of gcs.
"""

from __future__ import annotations

from gcs.battery.energy import PowerModel, ReturnPlan, intercept, plan_return
from gcs.battery.pads import ChargeModel, pad_waits
from gcs.battery.policies import (
    BasePlan,
    Decisions,
    NaiveScheduler,
    Phase,
    Scheduler,
    ScheduleScheduler,
    SocScheduler,
    UavStatus,
    UsvState,
    sustained_airborne,
)

__all__ = [
    "BasePlan",
    "ChargeModel",
    "Decisions",
    "NaiveScheduler",
    "Phase",
    "PowerModel",
    "ReturnPlan",
    "ScheduleScheduler",
    "Scheduler",
    "SocScheduler",
    "UavStatus",
    "UsvState",
    "intercept",
    "pad_waits",
    "plan_return",
    "sustained_airborne",
]
