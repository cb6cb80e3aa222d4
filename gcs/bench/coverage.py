"""``gcs bench coverage``: the coverage engine's speed and accuracy at fleet sizes, on one core.

For each n: the median time of one full evaluation (``cvt``: the clipped cells' boundaries,
masses and centroids), of one with the derivatives too (dc/dt and dc/dp), of qhull's Delaunay
triangulation of the same points (the floor: any exact Voronoi method needs at least that),
and the largest centroid and relative mass errors against ``gcs.coverage.reference`` (GEOS
cells and a different quadrature) in the same run. Then the exponent of time against n fitted
from 128 up.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml
from scipy.spatial import Delaunay
from shapely.geometry.base import BaseGeometry

from gcs.config import ConfigError
from gcs.coverage import Gaussian, cvt
from gcs.coverage.reference import bench_scene, points_in, reference_moments

SQUARE = "square"


def load_polygon(spec: str | None) -> tuple[BaseGeometry, str]:
    """The benchmark's region: the built-in non-convex scene (None), a 300 m square
    (``square``), or a polygon from a file (GeoJSON geometry or feature in metres, or a YAML or
    JSON list of [x, y] vertices) or given inline as such a list."""
    if spec is None:
        return bench_scene(), "non-convex 40-vertex scene, 39,000 m2 in a 300 m box"
    if spec == SQUARE:
        return shapely.box(0.0, 0.0, 300.0, 300.0), "300 m square"
    text = Path(spec).read_text() if Path(spec).is_file() else spec
    try:
        data = yaml.safe_load(text)
        if isinstance(data, dict):
            geometry = shapely.geometry.shape(data.get("geometry", data))
        else:
            geometry = shapely.Polygon(np.asarray(data, dtype=float))
    except Exception as err:  # any parse failure is the same bad input
        raise ConfigError("--polygon", None, f"not a polygon: {err}") from None
    if geometry.is_empty or not geometry.is_valid or geometry.area <= 0:
        raise ConfigError("--polygon", None, "the polygon must be valid, with a positive area")
    return geometry, f"polygon of {spec if Path(spec).is_file() else 'the command line'}"


def _median_ms(work: Callable[[], object], budget_s: float = 0.5, most: int = 2000) -> float:
    """Median wall time of work(), repeated for about budget_s (at least 5 times)."""
    times: list[float] = []
    spent = 0.0
    while len(times) < 5 or (spent < budget_s and len(times) < most):
        started = time.perf_counter()
        work()
        elapsed = time.perf_counter() - started
        times.append(elapsed)
        spent += elapsed
    return 1e3 * statistics.median(times)


def bench_coverage(
    sizes: Sequence[int],
    polygon: str | None,
    sigma: tuple[float, float],
    mean: tuple[float, float] | None,
    seed: int,
    json_out: Path | None,
    one_core: bool = True,
) -> int:
    if one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    region, name = load_polygon(polygon)
    centre = region.centroid
    density = Gaussian(mean if mean is not None else (centre.x, centre.y), sigma)
    where = "one core" if one_core else "all cores"
    print(f"gcs bench coverage: {name}, area {region.area:,.0f} m2, {density}, seed {seed}, {where}")
    print(
        f"  {'n':>5} {'cvt ms':>9} {'+deriv ms':>10} {'qhull ms':>9} {'cvt/qhull':>10}"
        f" {'centroid err m':>15} {'mass rel err':>13}"
    )
    rows: list[dict[str, Any]] = []
    for n in sizes:
        points = points_in(region, n, seed=seed + n)
        cvt_ms = _median_ms(lambda points=points: cvt(points, region, density))
        deriv_ms = _median_ms(lambda points=points: cvt(points, region, density).derivatives((1.0, 0.5)))
        floor_ms = _median_ms(lambda points=points: Delaunay(points))
        result = cvt(points, region, density)
        mass, centroid = reference_moments(points, region, density)
        has = mass > 0
        centroid_err = float(np.max(np.hypot(*(result.raw_centroid[has] - centroid[has]).T), initial=0.0))
        mass_err = float(np.max(np.abs(result.mass[has] - mass[has]) / mass[has], initial=0.0))
        row = {
            "n": n,
            "cvt_ms": cvt_ms,
            "derivatives_ms": deriv_ms,
            "delaunay_ms": floor_ms,
            "cvt_over_delaunay": cvt_ms / floor_ms,
            "derivatives_over_delaunay": deriv_ms / floor_ms,
            "max_centroid_error_m": centroid_err,
            "max_relative_mass_error": mass_err,
            "mass_sum_error": float(abs(result.mass.sum() - mass.sum())),
        }
        rows.append(row)
        print(
            f"  {n:>5} {cvt_ms:>9.3f} {deriv_ms:>10.3f} {floor_ms:>9.3f} {cvt_ms / floor_ms:>9.1f}x"
            f" {centroid_err:>15.2e} {mass_err:>13.2e}",
            flush=True,
        )
    large = [r for r in rows if r["n"] >= 128]
    exponent = None
    if len(large) >= 2:
        ns = np.array([r["n"] for r in large], dtype=float)
        exponent = float(np.polyfit(np.log(ns), np.log([r["cvt_ms"] for r in large]), 1)[0])
        n_log_n = float(np.polyfit(np.log(ns), np.log(ns * np.log(ns)), 1)[0])
        print(
            f"  time ~ n^{exponent:.2f} from n = {large[0]['n']} to {large[-1]['n']}"
            f" (n log n would be n^{n_log_n:.2f} there)"
        )
    if json_out is not None:
        out = {
            "region": name,
            "area_m2": region.area,
            "sigma": list(sigma),
            "mean": list(density.mean),
            "seed": seed,
            "one_core": one_core,
            "rows": rows,
            "fitted_exponent_from_128": exponent,
            "machine": f"{platform.machine()} {platform.python_implementation()} {platform.python_version()}",
        }
        json_out.write_text(json.dumps(out, indent=2) + "\n")
    return 0
