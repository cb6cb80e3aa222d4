"""A MAVLink vehicle's lifecycle stages as the fleet manager sees them, its timings, and the
shape of its tasks (generators resumed once per tick until they return)."""

from __future__ import annotations

import enum
from collections.abc import Callable, Generator
from dataclasses import dataclass

from gcs.vehicles.base import Flight

# A task yields nothing: it is resumed on every update until it returns.
Task = Generator[None, None, None]
EventSink = Callable[[str, str, str], None]  # (uav id, kind, detail)


class Stage(enum.Enum):
    CONNECTING = "connecting"  # no HEARTBEAT yet
    GROUND = "ground"
    TAKEOFF = "takeoff"
    FLYING = "flying"  # airborne in the velocity-control mode, taking setpoints
    LANDING = "landing"
    HOLDING = "holding"  # told to hold (on exit): no more setpoints


FLIGHT = {  # what the fleet manager is told each stage is
    Stage.CONNECTING: Flight.LANDED,
    Stage.GROUND: Flight.LANDED,
    Stage.TAKEOFF: Flight.TAKING_OFF,
    Stage.FLYING: Flight.FLYING,
    Stage.LANDING: Flight.LANDING,
    Stage.HOLDING: Flight.FLYING,
}


class CommandFailed(Exception):
    """A command the autopilot refused, or never acknowledged."""


@dataclass
class MavlinkTimings:
    command_timeout_s: float = 1.0  # wait this long for a COMMAND_ACK, then resend
    command_retries: int = 3  # resends after the first try (each waiting twice as long)
    retry_after_s: float = 2.0  # a refused step of a lifecycle is tried again after this
    link_timeout_s: float = 3.0  # silent this long: the link is lost
    stream_before_offboard_s: float = 1.0  # PX4: setpoints streamed before asking for OFFBOARD
    final_descent_m: float = 1.5  # below this a landing UAV switches to the autopilot's LAND
    descent_speed: float = 1.5  # m/s while descending onto the USV under gcs's control (transit.descent_rate)
    land_radius: float = 1.0  # m: LAND takes over only this close over the pad (transit.land_radius)
    altitude_gain: float = 1.0  # 1/s: vertical speed per metre of altitude error


def step(task: Task | None) -> Task | None:
    """Resume a task once; None when it has finished."""
    if task is None:
        return None
    try:
        next(task)
    except StopIteration:
        return None
    return task
