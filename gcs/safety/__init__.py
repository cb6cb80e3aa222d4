"""Keeping the fleet apart and inside, as geometry over arrays (docs/safety.md); no I/O.

- ``separation``: buffered Voronoi cells on the UAVs' stopping points: each covering UAV's
  command keeps it inside its cell, so that no two come closer than the separation.
- ``fence``: the fence's walls at the stopping points, and how far each UAV is outside it.
- ``takeoff``: take-off turns for vehicles that start on one spot, and the transit layers of
  UAVs that share an altitude.

``ALTITUDE_GAP_M``: two UAVs at least this far apart in altitude are apart, whatever the plane
says; the fleet manager and the take-off turns keep separation by it. ``BREACH_GAP_M``: what the
run's breach count and closest approach use, ``ALTITUDE_HOLD_ERROR_M`` less: UAVs flown a layer
apart are not counted together for an altitude hold's error (PX4 SIH's copters, stacked 3 m
apart, began the mission with one 0.5 m short of its layer and were counted in breach).

Imports only numpy, numba, shapely and the coverage engine's geometry.
"""

ALTITUDE_GAP_M = 3.0  # two UAVs at least this far apart in altitude are apart, whatever the plane says
ALTITUDE_HOLD_ERROR_M = 1.0  # how far from its layer a UAV may be (a climb's last 0.5 m, EKF height noise)
BREACH_GAP_M = ALTITUDE_GAP_M - ALTITUDE_HOLD_ERROR_M  # closer in altitude (and in the plane): a breach
