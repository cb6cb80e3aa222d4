"""``gcs bench``: the benchmarks, one module each, measured here and reported in docs/performance.md.

- ``run``: whole mock runs, without and with a recording, against a baseline commit.
- ``mavlink``: how many MAVLink mock vehicles one gcs serves in time.
- ``coverage``: the coverage engine from 8 to 2048 UAVs against qhull and a reference.
- ``profile``: a vehicle profile against the real autopilot's measured responses.
- ``controller``: model_based against the paper's laws on vehicles that lag.
- ``soak``: hours of the endurance watch, its memory sampled.
- ``sweep``: what Dask buys a sweep on this machine.
- ``sitl``: fleet files flown on real ArduCopter, PX4 SIH and ArduRover SITL beside their
  ``--mock`` predictions; ``sitl_processes`` starts and ends those autopilots (tests/sitl too).

Benchmarks sit on top of everything (they fly whole runs); nothing imports them but the CLI and
the tests of their figures.
"""
