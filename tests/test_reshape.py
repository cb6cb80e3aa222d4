"""region.reshape: another flood of the same kind, one per seed (what a sweep's floods are)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

import gcs.config.regions as regions
from gcs.config import ConfigError, load_fleet
from gcs.config.regions import build_region, reshaped_polygon

PAPER = np.array(  # fleet.yaml's flood
    [
        [0, 60], [150, 20], [300, 70], [430, 140], [470, 300], [440, 450],
        [330, 520], [200, 500], [90, 430], [30, 330], [80, 240],
    ],
    dtype=float,
)  # fmt: skip


@pytest.mark.parametrize("jitter", [5.0, 25.0, 60.0])
def test_a_seed_is_one_valid_flood_within_the_jitter_of_the_polygon(jitter):
    floods = [reshaped_polygon(PAPER, jitter, seed) for seed in range(20)]
    for seed, flood in enumerate(floods):
        np.testing.assert_array_equal(flood, reshaped_polygon(PAPER, jitter, seed))  # the same, every time
        assert np.all(np.hypot(*(flood - PAPER).T) <= jitter + 1e-9)
        assert shapely.is_valid(shapely.polygons(flood))
    distinct = {flood.tobytes() for flood in floods}
    assert len(distinct) == len(floods)


def test_no_jitter_is_the_polygon_itself():
    np.testing.assert_array_equal(reshaped_polygon(PAPER, 0.0, 7), PAPER)


def test_a_jitter_that_never_gives_a_valid_polygon_is_a_config_error(monkeypatch):
    monkeypatch.setattr(regions, "RESHAPE_TRIES", 1)
    # The first seed whose first draw crosses its own edges (found, not assumed).
    seed = next(s for s in range(1000) if not shapely.is_valid(shapely.polygons(PAPER + _first_draw(s, 400.0))))
    with pytest.raises(ConfigError, match=r"region\.reshape"):
        reshaped_polygon(PAPER, 400.0, seed)


def _first_draw(seed: int, jitter: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    radius = jitter * np.sqrt(rng.uniform(0.0, 1.0, len(PAPER)))
    angle = rng.uniform(0.0, 2.0 * np.pi, len(PAPER))
    return radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def test_the_flood_is_the_reshape_seed_and_its_motion_the_run_seed(fleet_file: Path):
    def outline(*overrides: str, t: float = 0.0) -> np.ndarray:
        config = load_fleet(fleet_file, list(overrides))
        return shapely.get_coordinates(build_region(config, 10.0).polygon_at(t)[0])

    base = outline()
    shape_3 = outline("region.reshape.seed=3")
    assert not np.allclose(shape_3, base)
    # Another run seed moves the same flood differently, from the same D(0).
    np.testing.assert_array_equal(outline("region.reshape.seed=3", "run.seed=9"), shape_3)
    assert not np.allclose(
        outline("region.reshape.seed=3", "run.seed=9", t=10.0), outline("region.reshape.seed=3", t=10.0)
    )
    assert not np.allclose(outline("region.reshape.seed=4"), shape_3)


def test_reshape_needs_a_polygon(tmp_path: Path):
    path = tmp_path / "fleet.yaml"
    path.write_text("region:\n  geojson: flood.geojson\n  reshape: {seed: 1}\nuavs:\n  - {id: a, start: [0, 0]}\n")
    (tmp_path / "flood.geojson").write_text(
        '{"type": "Polygon", "coordinates": [[[0, 0], [0.001, 0], [0.001, 0.001], [0, 0.001], [0, 0]]]}'
    )
    with pytest.raises(ConfigError, match=r"region\.reshape moves the vertices of region\.polygon"):
        load_fleet(path)
