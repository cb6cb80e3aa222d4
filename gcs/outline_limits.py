"""The flood outline's size limits, which the GeoJSON reader enforces and the fleet file's schema
names (gcs.config.limits): every tick clips to the outline, so its size is bounded."""

MAX_GEOJSON_BYTES = 16 << 20  # one GeoJSON file (MAX_REGION_VERTICES pretty-printed are ~7 MB)
MAX_REGION_VERTICES = 100_000  # the flood's outline (all of region.frames' together): every tick clips to it
MAX_FRAME_VERTICES = 10_000  # one outline of region.frames: pairing two outlines costs their product
