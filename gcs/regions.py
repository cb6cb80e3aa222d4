"""The fleet file's flood, as the fleet manager moves it: the paper's randomly drifting polygon,
a GeoJSON outline, or timed GeoJSON outlines interpolated (the I/O lives here, the geometry in
``gcs.coverage``)."""

from __future__ import annotations

import numpy as np

from gcs.config import ConfigError, FleetConfig
from gcs.coverage.geojson import FramedRegion, GeoJsonError, StaticRegion, load_geojson
from gcs.coverage.region import MovingPolygon, RegionMotion
from gcs.geodesy import LocalFrame


def build_region(config: FleetConfig, horizon_s: float, source: str = "fleet file") -> RegionMotion:
    """D(t) for the whole run; a bad GeoJSON file is a ``ConfigError`` naming its key."""
    region = config.region
    if region.polygon is not None:
        return MovingPolygon.random(
            np.array(region.polygon, dtype=float),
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
