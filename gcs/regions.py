"""The fleet file's flood, as the fleet manager moves it: the paper's randomly drifting polygon,
a GeoJSON outline, or timed GeoJSON outlines interpolated (the I/O lives here, the geometry in
``gcs.coverage``)."""

from __future__ import annotations

import math

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from gcs.config import ConfigError, FleetConfig
from gcs.coverage.geojson import FramedRegion, GeoJsonError, StaticRegion, load_geojson
from gcs.coverage.region import MovingPolygon, RegionMotion
from gcs.coverage.voronoi import Region, as_geometry
from gcs.fence import FenceShape, fence_polygon
from gcs.geodesy import LocalFrame


def build_region(config: FleetConfig, horizon_s: float, source: str = "fleet file") -> RegionMotion:
    """D(t) for the whole run; a bad GeoJSON file is a ``ConfigError`` naming its key."""
    region = config.region
    if region.polygon is not None:
        vertices = np.array(region.polygon, dtype=float)
        if region.reshape is not None:
            vertices = reshaped_polygon(vertices, region.reshape.jitter_m, region.reshape.seed, source)
        return MovingPolygon.random(
            vertices,
            speed_range=(region.vertex_speed[0], region.vertex_speed[1]),
            redraw_s=region.redraw_s,
            horizon_s=horizon_s + region.redraw_s,
            seed=config.run.seed,
        )
    frame = LocalFrame(config.origin.lat, config.origin.lon, config.origin.alt)
    if region.geojson is not None:
        try:
            return StaticRegion(load_geojson(region.geojson, frame))
        except GeoJsonError as err:
            raise ConfigError(source, "region.geojson", f"{region.geojson}: {err}") from None
    outlines = []
    for index, item in enumerate(region.frames or []):
        try:
            outlines.append(load_geojson(item.geojson, frame))
        except GeoJsonError as err:
            raise ConfigError(source, f"region.frames.{index}.geojson", f"{item.geojson}: {err}") from None
    try:
        return FramedRegion([item.t for item in region.frames or []], outlines)
    except GeoJsonError as err:
        raise ConfigError(source, "region.frames", str(err)) from None


RESHAPE_TRIES = 1000  # draws of a reshaped flood before giving up on a valid one


def reshaped_polygon(
    vertices: NDArray[np.float64], jitter_m: float, seed: int, source: str = "fleet file"
) -> NDArray[np.float64]:
    """``region.reshape``: the polygon with every vertex moved by a random offset, uniform in a
    disc of radius ``jitter_m``, drawn from ``seed``; drawn again (the same generator's next draws)
    until the polygon is valid (no crossing or touching edges), so that a seed is one flood."""
    rng = np.random.default_rng(seed)
    for _ in range(RESHAPE_TRIES):
        radius = jitter_m * np.sqrt(rng.uniform(0.0, 1.0, len(vertices)))
        angle = rng.uniform(0.0, 2.0 * math.pi, len(vertices))
        moved = vertices + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        polygon = shapely.polygons(moved)
        if shapely.is_valid(polygon) and polygon.area > 1e-9 * polygon.length**2:
            return moved
    raise ConfigError(
        source, "region.reshape", f"no valid polygon in {RESHAPE_TRIES} draws: jitter_m {jitter_m:g} is too large"
    )


FENCE_REFRESH_S = 0.5


class Fence:
    """The fence at any time: the flood region grown by the margin (it moves with the flood),
    or a fixed polygon; and the altitude band (gcs.fence)."""

    def __init__(self, fixed: BaseGeometry | None, margin_m: float, low: float, high: float) -> None:
        self.fixed = fixed
        self.margin_m = margin_m
        self.low, self.high = low, high
        self._shape = FenceShape.of(fixed) if fixed is not None else None
        self._around: Region | None = None  # the region the shape was grown from
        self._built = -math.inf  # and when

    def shape_at(self, region: Region, t: float) -> FenceShape:
        """The fence around this tick's flood polygon: grown again when the flood has changed and
        FENCE_REFRESH_S has passed (a flood's edge moves a metre or two in that time, a tenth of
        the margin; growing it takes a tenth of a millisecond, every tick)."""
        stale = region is not self._around and (t - self._built >= FENCE_REFRESH_S or t < self._built)
        if self.fixed is None and (self._shape is None or stale):
            self._shape = FenceShape.of(fence_polygon(as_geometry(region), self.margin_m))
            self._around, self._built = region, t
        assert self._shape is not None
        return self._shape

    def describe(self) -> dict[str, object]:
        """What the summary and the recording say of it."""
        return {
            "polygon": "geojson" if self.fixed is not None else f"region + {self.margin_m:g} m",
            "altitude_m": [self.low, None if math.isinf(self.high) else self.high],
        }


def build_fence(config: FleetConfig, source: str = "fleet file") -> Fence | None:
    """The fleet file's fence (None: off); a bad GeoJSON file is a ``ConfigError`` naming its key."""
    fence = config.safety.fence
    if not fence.enabled:
        return None
    fixed = None
    if fence.geojson is not None:
        frame = LocalFrame(config.origin.lat, config.origin.lon, config.origin.alt)
        try:
            fixed = load_geojson(fence.geojson, frame)
        except GeoJsonError as err:
            raise ConfigError(source, "safety.fence.geojson", f"{fence.geojson}: {err}") from None
    high = fence.max_altitude_m if fence.max_altitude_m is not None else math.inf
    return Fence(fixed, fence.margin_m, fence.min_altitude_m, high)
