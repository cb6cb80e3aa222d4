"""The flood (``region``) and the density over it (``density``)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, NonNegativeFloat, PositiveFloat, field_validator, model_validator

from gcs.config.base import Point, Sigma, Strict, Velocity, at_least
from gcs.config.limits import MAX_COORDINATE_M, MAX_REGION_FRAMES, MAX_REGION_VERTICES, MAX_SEED, MIN_REDRAW_S


class RegionFrame(Strict):
    t: NonNegativeFloat = Field(description="mission time of this outline, s")
    geojson: str = Field(min_length=1, description="GeoJSON file of the outline (lon/lat), relative to the fleet file")


class RegionReshape(Strict):
    seed: int = Field(ge=0, le=MAX_SEED, description="seed of the draw: one seed, one flood")
    jitter_m: NonNegativeFloat = Field(
        default=25.0, le=MAX_COORDINATE_M, description="each vertex moved by at most this much, m"
    )


class RegionConfig(Strict):
    polygon: list[Point] | None = Field(default=None, description="vertices [x, y] in metres, ENU, of D(0)")
    reshape: RegionReshape | None = Field(
        default=None,
        description="another flood of the same kind: every vertex of polygon moved at random, within jitter_m",
    )
    geojson: str | None = Field(
        default=None, description="the flood as a GeoJSON file (lon/lat, holes allowed), relative to the fleet file"
    )
    frames: list[RegionFrame] | None = Field(
        default=None, description="timed GeoJSON outlines, interpolated in time as the flood's motion"
    )
    vertex_speed: Velocity = Field(default=[0.0, 1.5], description="[min, max] m/s of each vertex's x and y speed")
    redraw_s: Annotated[PositiveFloat, at_least(MIN_REDRAW_S, "s")] = Field(
        default=5.0, description="how long each drawn vertex velocity lasts, s"
    )

    @field_validator("polygon")
    @classmethod
    def _simple_polygon(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is None:
            return v
        if len(v) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}")
        if len(v) > MAX_REGION_VERTICES:
            raise ValueError(f"{len(v)} vertices is more than the limit of {MAX_REGION_VERTICES}")
        import shapely  # here, not above: `gcs --version` and `gcs inspect` import this module too

        polygon = shapely.Polygon(v)
        reason = shapely.is_valid_reason(polygon)  # "Valid Geometry", or e.g. "Self-intersection[x y]"
        area = polygon.area if reason == "Valid Geometry" else shapely.make_valid(polygon).area
        if not area > 1e-9 * polygon.length**2:  # what is left is a line or a point
            raise ValueError("the polygon encloses no area (its vertices are identical or collinear)")
        if reason != "Valid Geometry":  # at t = 0: a mistake (later, the flood's motion is repaired)
            what, _, at = reason.partition("[")
            where = f" at ({', '.join(at.rstrip(']').split())})" if at else ""
            raise ValueError(f"the polygon's edges cross or touch{where} ({what}): give its vertices in order")
        return v

    @field_validator("frames")
    @classmethod
    def _few_frames(cls, v: list[RegionFrame] | None) -> list[RegionFrame] | None:
        if v is not None and len(v) > MAX_REGION_FRAMES:
            raise ValueError(f"{len(v)} outlines is more than the limit of {MAX_REGION_FRAMES}")
        return v

    @model_validator(mode="after")
    def _one_source(self) -> RegionConfig:
        given = [k for k in ("polygon", "geojson", "frames") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "region: give exactly one of polygon, geojson or frames"
                + (f" (got {', '.join(given)})" if given else "")
            )
        if self.frames is not None and not self.frames:
            raise ValueError("region.frames: at least one outline")
        if self.reshape is not None and self.polygon is None:
            raise ValueError("region.reshape moves the vertices of region.polygon: give polygon, not geojson or frames")
        return self

    @field_validator("vertex_speed")
    @classmethod
    def _ordered(cls, v: list[float]) -> list[float]:
        if v[0] > v[1]:
            raise ValueError(f"[min, max] must have min <= max, got {v}")
        return v


class DensityConfig(Strict):
    sigma: Annotated[list[Sigma], Field(min_length=2, max_length=2)] = Field(
        default=[30.0, 30.0], description="[sigma_x, sigma_y] m of the Gaussian centred on the USV"
    )
