"""What a link's delay does to a velocity loop, and when to say so (a pure rule, no I/O).

u = -k e through a loop delay tau (the setpoint's way out plus the position's way back: the
round trip) is p' = -k p(t - tau): stable only while k tau < pi / 2, and ringing well before
that; the paper's k = 40 through a 0.2 s round trip (k tau = 8) oscillates. model_based plans
with the delay it is given (``controller.latency_s``, added to each vehicle's model), so it only
needs the right one, and a gain it chooses itself: k = 1 / (rise + dt / 0.8) with the delay in
the rise, k tau < 1. A gain set by hand above that counts on the prediction being exact: the
paper's k = 40 through 0.2 s rang at 60 m/s after every reconfiguration (docs/reliability.md).
"""

from __future__ import annotations

import math

MODEL_K_DELAY = 1.0  # model_based: k tau of its own choice of gain, at most (the delay is in its rise)
WELL_DAMPED_K_DELAY = 0.5  # k tau of u = -k e through a delay: above this the loop rings (pi/2: unstable)
LATENCY_TOLERANCE = 0.3  # model_based: a planned round trip within this share of the measured is fine


def latency_warning(kind: str, k: float | None, latency_s: float, round_trip_s: float | None, dt: float) -> str | None:
    """What to tell the operator about the links' measured round trip, or None (nothing to
    say). ``k``: the gain (None: model_based chooses its own from its models)."""
    if round_trip_s is None or not math.isfinite(round_trip_s) or round_trip_s <= 2.0 * dt:
        return None  # within a tick or two: what every loop over MAVLink has
    delay = round_trip_s
    if kind == "model_based":
        if abs(delay - latency_s) > max(2.0 * dt, LATENCY_TOLERANCE * delay):
            return (
                f"the links' round trip is {delay:.3f} s but model_based plans with controller.latency_s"
                f" {latency_s:g} s: set controller.latency_s: {delay:.2f}"
            )
        if k is not None and k * delay > MODEL_K_DELAY:
            return (
                f"the links' round trip is {delay:.3f} s: model_based with k = {k:g} (k x delay = {k * delay:.2g})"
                f" will ring after every reconfiguration; leave controller.k unset (model_based then"
                f" chooses k <= {MODEL_K_DELAY / delay:.2g} for this delay)"
            )
        return None
    if k is None:
        raise ValueError(f"{kind}: a gain is needed")
    if k * delay <= WELL_DAMPED_K_DELAY:
        return None
    return (
        f"the links' round trip is {delay:.3f} s: {kind} with k = {k:g} (k x delay = {k * delay:.2g};"
        f" above {math.pi / 2:.2f} the loop is unstable, above {WELL_DAMPED_K_DELAY} it rings) will oscillate;"
        f" use k <= {WELL_DAMPED_K_DELAY / delay:.2g},"
        f" or controller.kind model_based with controller.latency_s: {delay:.2f}"
    )
