"""The fleet file's flood and fence as the core's objects: the paper's randomly drifting polygon,
a GeoJSON outline, or timed GeoJSON outlines interpolated (gcs.coverage); the fence grown from the
flood, or a fixed GeoJSON polygon, and its altitude band (gcs.safety.fence). The files are read
here, and a bad one is a ``ConfigError`` naming its key."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from gcs.config.base import ConfigError
from gcs.config.fleet import FleetConfig
from gcs.config.limits import MAX_GEOJSON_BYTES
from gcs.coverage.geojson import FramedRegion, GeoJsonError, StaticRegion, geojson_to_enu
from gcs.coverage.region import MovingPolygon, RegionMotion
from gcs.geodesy import LocalFrame
from gcs.safety.fence import Fence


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


def read_limited(path: str | Path, max_bytes: int = MAX_GEOJSON_BYTES) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (reading at most one more): a
    device or a pipe (/dev/zero took 15 GB) or a huge file is a ``GeoJsonError``."""
    try:
        # O_NONBLOCK: a FIFO opens at once (to be refused) instead of waiting for a writer.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except (OSError, ValueError) as err:  # ValueError: a NUL in the path
        raise GeoJsonError(f"cannot be read: {getattr(err, 'strerror', None) or err}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        what = "is a directory" if stat.S_ISDIR(mode) else "not a regular file (a device, a pipe or a socket)"
        raise GeoJsonError(f"cannot be read: {what}")
    with os.fdopen(fd, "rb") as stream:
        try:
            data = stream.read(max_bytes + 1)
        except OSError as err:
            raise GeoJsonError(f"cannot be read: {err.strerror or err}") from None
    if len(data) > max_bytes:
        raise GeoJsonError(f"larger than the limit of {max_bytes >> 20} MiB for a GeoJSON file")
    return data


def load_geojson(path: str | Path, frame: LocalFrame) -> BaseGeometry:
    data = read_limited(path)
    try:
        obj = json.loads(data)
    except RecursionError:
        raise GeoJsonError("not JSON this program can read: nested too deep") from None
    except ValueError as err:  # JSONDecodeError, not UTF-8, an integer of 5000 digits
        raise GeoJsonError(f"not JSON: {str(err).split(';')[0]}") from None
    try:
        return geojson_to_enu(obj, frame)
    except RecursionError:  # collections in collections, hundreds deep
        raise GeoJsonError("GeometryCollections or Features nested too deep") from None
