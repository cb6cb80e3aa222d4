"""The flood outline's size limits, which the GeoJSON conversion (gcs.coverage.geojson) enforces
and the fleet file's schema names (gcs.config.limits): every tick clips to the outline, so its
size is bounded. A module of its own, of plain numbers: the schema reads them without loading the
coverage engine."""

MAX_REGION_VERTICES = 100_000  # the flood's outline (all of region.frames' together): every tick clips to it
MAX_FRAME_VERTICES = 10_000  # one outline of region.frames: pairing two outlines costs their product
