"""Keeping the fleet apart and inside, as geometry over arrays (docs/safety.md); no I/O.

- ``separation``: buffered Voronoi cells on the UAVs' stopping points: each covering UAV's
  command keeps it inside its cell, so that no two come closer than the separation.
- ``fence``: the fence's walls at the stopping points, and how far each UAV is outside it.
- ``takeoff``: take-off turns for vehicles that start on one spot, and the transit layers of
  UAVs that share an altitude.

``ALTITUDE_GAP_M``: two UAVs at least this far apart in altitude are apart, whatever the plane
says; the fleet manager, the take-off turns and the run summary all count separation by it.

Imports only numpy, numba, shapely and the coverage engine's geometry.
"""

ALTITUDE_GAP_M = 3.0  # two UAVs at least this far apart in altitude are apart, whatever the plane says
