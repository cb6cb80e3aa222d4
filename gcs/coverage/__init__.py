"""The coverage engine: Voronoi cells of a fleet in a (moving) region, their masses and centroids.

    from gcs.coverage import Gaussian, cvt
    result = cvt(points, region, Gaussian(mean=(x, y), sigma=(sx, sy)))
    result.cells, result.mass, result.centroid

Pure numpy/shapely, no I/O; the fleet manager uses this same function.
"""

from gcs.coverage.cvt import CVTResult, cvt
from gcs.coverage.density import Gaussian

__all__ = ["CVTResult", "Gaussian", "cvt"]
