"""The plant's vocabulary: the motion laws a vehicle's autopilot sets (``Law``), as plain ints for
the compiled loops, and the columns of a row's velocity-loop state."""

from __future__ import annotations

import enum

INTEGRAL_MAX = 10.0  # m/s^2, ArduPilot's PSC_NE_VEL_IMAX


class Law(enum.IntEnum):
    """How a vehicle moves: what its autopilot's current mode makes of it."""

    GROUND = 0  # disarmed on the ground (or a pad): not moving on its own
    VELOCITY = 1  # follow the velocity setpoint (GUIDED, OFFBOARD, the mock in flight)
    HOLD = 2  # brake to a stop and hold position and altitude (BRAKE, Hold)
    CLIMB = 3  # take-off: up to the target altitude, holding position
    DESCEND = 4  # LAND: down to the ground, braking and holding position; then the land detector
    CRUISE = 5  # a boat on its mission: a constant velocity


# Plain ints for the per-row loop (an enum member lookup costs as much as the comparison).
_GROUND, _VELOCITY, _HOLD, _CLIMB, _DESCEND, _CRUISE = (int(law) for law in Law)


# A row's velocity loop state (complex x + iy, VehiclePlant._state): the shaper's velocity and
# acceleration (vd, ad), the position reference (p_ref, integrating vd), where the autopilot thinks
# it is (p_own: the wind's drift unseen), the PI's integral, the tilt's horizontal acceleration
# (thrust), the own velocity v; ArduPilot's anti-windup direction (``limit``: while the tilt limits
# the request, the reference and the integral do not advance along it; a unit vector, or 0) and the
# last position and velocity errors; LAND's entry velocity. And its clocks (VehiclePlant._clock):
# seconds on the ground with the land detector's conditions met, on the ground in LAND, since LAND began.
_VD, _AD, _P_REF, _P_OWN, _INTEGRAL, _THRUST, _V, _LIMIT, _LAST_POS, _LAST_V, _LAND_V0 = range(11)
_GROUND_S, _ON_GROUND_S, _LAND_ELAPSED = range(3)
