"""The coverage engine: Voronoi cells of a fleet in a (moving) region, their masses and centroids.

    from gcs.coverage import Gaussian, cvt
    result = cvt(points, region, Gaussian(mean=(x, y), sigma=(sx, sy)))
    result.cells, result.mass, result.centroid

Pure numpy/shapely, no I/O; the fleet manager uses this same function.

- ``density``: the Gaussian of eq. (17); ``region``: the moving flood D(t) and its repair;
  ``voronoi``: the cells of eq. (2) as oriented boundary segments; ``integrals``: their masses
  and moments (eq. 4); ``cvt``: the coverage step; ``derivatives``: dc/dt and dc/dp;
  ``motion``: c_dot per UAV; ``geojson``: outlines in lat/lon and timed outlines;
  ``reference``: a slow, independent reference for the tests.

Part of the core: imports numpy, scipy, shapely, numba and gcs.geodesy (and the outline's size
limits, gcs.outline_limits), nothing else of gcs.
"""

from gcs.coverage.cvt import CVTResult, cvt
from gcs.coverage.density import Gaussian

__all__ = ["CVTResult", "Gaussian", "cvt"]
