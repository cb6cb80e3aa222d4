"""GeoJSON flood outlines: lat/lon to the fleet's frame and back, and timed outlines interpolated."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from gcs.config import ConfigError, load_fleet
from gcs.config.regions import build_region
from gcs.coverage.geojson import FramedRegion, GeoJsonError, enu_to_geojson, geojson_to_enu, match_outlines
from gcs.geodesy import LocalFrame

ROOT = Path(__file__).resolve().parents[2]
FRAME = LocalFrame(-35.363261, 149.165230, 584.0)
HOLED = shapely.Polygon(
    [(-3000, -2000), (4000, -2500), (5000, 3000), (-2000, 4000)], [[(0, 0), (800, 0), (800, 600), (0, 500)]]
)


def test_round_trip_through_lat_lon_to_the_micrometre_over_kilometres():
    feature = enu_to_geojson(HOLED, FRAME)
    assert feature["geometry"]["type"] == "Polygon"
    lon, lat = feature["geometry"]["coordinates"][0][0]
    assert 149.0 < lon < 149.3 and -35.5 < lat < -35.2  # [longitude, latitude], RFC 7946
    back = geojson_to_enu(json.loads(json.dumps(feature)), FRAME)
    assert len(back.interiors) == 1
    a, b = shapely.get_coordinates(shapely.normalize(HOLED)), shapely.get_coordinates(shapely.normalize(back))
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert back.area == pytest.approx(HOLED.area, rel=1e-9)


def test_feature_collections_and_multipolygons_are_the_union_of_their_polygons():
    two = shapely.MultiPolygon([shapely.box(0, 0, 100, 100), shapely.box(300, 0, 400, 100)])
    collection = {
        "type": "FeatureCollection",
        "features": [
            enu_to_geojson(two, FRAME),
            {"type": "Feature", "geometry": {"type": "Point", "coordinates": [149.1, -35.3]}},
        ],
    }
    region = geojson_to_enu(collection, FRAME)
    assert region.geom_type == "MultiPolygon" and region.area == pytest.approx(20_000, rel=1e-6)


@pytest.mark.parametrize(
    ("obj", "problem"),
    [
        ({"type": "Point", "coordinates": [149.1, -35.3]}, "no Polygon"),
        ({"type": "Polygon", "coordinates": [[[149.1, -35.3], [149.2, -35.3]]]}, "at least 4"),
        (
            {"type": "Polygon", "coordinates": [[[-35.3, 149.1], [-35.3, 149.2], [-35.2, 149.2], [-35.3, 149.1]]]},
            "longitude, latitude",
        ),
        ([1, 2], "not a GeoJSON"),
    ],
)
def test_bad_geojson_is_explained(obj, problem):
    with pytest.raises(GeoJsonError, match=problem):
        geojson_to_enu(obj, FRAME)


def test_outlines_of_different_vertex_counts_keep_their_own_shapes():
    a = np.array([[0, 0], [100, 0], [100, 100], [0, 100]], float)
    b = np.array([[50, 10], [160, 10], [160, 60], [160, 120], [50, 120], [50, 60]], float)  # start elsewhere
    ma, mb = match_outlines(a, b)
    assert ma.shape == mb.shape
    assert shapely.Polygon(ma).equals(shapely.Polygon(a)) and shapely.Polygon(mb).equals(shapely.Polygon(b))
    # partners: a's corner (0, 0) goes to b's corner (50, 10), not across the outline
    np.testing.assert_allclose(mb[np.argmin(np.hypot(*(ma - [0, 0]).T))], [50, 10])


def test_framed_region_interpolates_and_holds_outside_its_times():
    a = shapely.box(0, 0, 100, 100)
    b = shapely.box(20, 10, 140, 130)
    region = FramedRegion([10.0, 30.0], [a, b])
    assert region.polygon_at(0.0)[0].equals(a) and region.polygon_at(10.0)[0].equals(a)
    assert region.polygon_at(30.0)[0].equals(b) and region.polygon_at(99.0)[0].equals(b)
    mid = region.polygon_at(20.0)[0]
    assert mid.equals(shapely.box(10, 5, 120, 115))
    velocity = region.boundary_velocity_at(20.0)
    np.testing.assert_allclose(velocity(np.array([[10.0, 5.0], [120.0, 115.0]])), [[1.0, 0.5], [2.0, 1.5]])
    assert region.boundary_velocity_at(40.0) is None
    with pytest.raises(GeoJsonError, match="holes"):
        FramedRegion([0.0, 1.0], [HOLED, HOLED])


def test_the_example_fleet_file_moves_its_flood_through_the_three_outlines():
    config = load_fleet(ROOT / "examples" / "fleet-geojson.yaml")
    region = build_region(config, 120.0)
    areas = [region.polygon_at(t)[0].area for t in (0.0, 60.0, 120.0)]
    assert areas[0] < areas[1] < areas[2]
    start = shapely.Polygon(load_fleet(ROOT / "fleet.yaml").region.polygon)
    assert region.polygon_at(0.0)[0].hausdorff_distance(start) < 1e-6  # the paper's region at t = 0


def test_fleet_file_errors_name_the_region_key(tmp_path):
    base = (ROOT / "fleet.yaml").read_text()
    both = tmp_path / "both.yaml"
    both.write_text(base.replace("region:\n", "region:\n  geojson: flood.geojson\n", 1))
    with pytest.raises(ConfigError, match="exactly one of polygon, geojson or frames"):
        load_fleet(both)
    missing = tmp_path / "missing.yaml"
    missing.write_text(base)
    with pytest.raises(ConfigError) as err:
        load_fleet(missing, ["region.polygon=null", "region.geojson=nowhere.geojson"])
    assert err.value.key == "region.geojson" and "cannot be read" in str(err.value)
    (tmp_path / "bad.geojson").write_text("{not json")
    with pytest.raises(ConfigError, match="not JSON"):
        load_fleet(missing, ["region.polygon=null", "region.geojson=bad.geojson"])
