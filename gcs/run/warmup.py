"""The warm-up: compile the numeric kernels before a real fleet depends on the loop's timing.

The hot path's compiled passes (numba, ``cache=True``) are compiled on their first call in a
process, or loaded from numba's cache on disk once a run on this machine has compiled them. A
first call that compiles holds the loop for seconds: over MAVLink that is setpoints and
heartbeats not sent, and links timed out for vehicles that are there (seen as ``lost`` events
in a fresh checkout's first MAVLink run). So a MAVLink run first flies a fraction of a second of
its own fleet file on the in-process mock (every UAV started near the boat, no recording, no
output), which takes every kernel of its controller, coverage step, separation and fence through
its first call before any vehicle is connected (``gcs.run.runner.compile_kernels`` flies it).
"""

from __future__ import annotations

import math

from gcs.config import FleetConfig

WARM_UP_S = 0.2  # of simulated mission: a few ticks, enough for each kernel's first call
INTERRUPTED = 130  # run_fleet's status for a run stopped by a signal


def mock_copy(config: FleetConfig, duration_s: float = WARM_UP_S) -> FleetConfig:
    """The same fleet file for the in-process mock: every UAV started in the air on a circle
    round the boat's start (a fleet file for real vehicles needs no start positions, and SITL's
    share one), each at twice the separation from the next, for ``duration_s`` of mission."""
    n = len(config.uavs)
    radius = max(10.0, 2.0 * config.safety.min_separation_m * n / (2.0 * math.pi))
    x0, y0 = config.usv.start
    uavs = [
        uav.model_copy(
            update={
                "start": [
                    x0 + radius * math.cos(2.0 * math.pi * i / n),
                    y0 + radius * math.sin(2.0 * math.pi * i / n),
                ]
            }
        )
        for i, uav in enumerate(config.uavs)
    ]
    run = config.run.model_copy(update={"duration": duration_s})
    return config.model_copy(update={"uavs": uavs, "run": run})
