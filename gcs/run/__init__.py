"""``gcs run`` as a library: build a fleet from its fleet file, fly it, record it, summarise it.

- ``runner``: ``run_fleet`` and ``RunOptions``: the loop, the signals, the outputs.
- ``build``: the composition root: the fleet file's sections made into a scheduler, a
  controller, the vehicles' stopping models and a backend.
- ``warmup``: the mock copy of a MAVLink fleet that takes the compiled kernels through their
  first call before any vehicle is connected.
- ``serve``: ``gcs sim``: the fleet file's MAVLink mock vehicles (sim_backend) on its endpoints.

It imports every layer below (mission, record, vehicles, config, the core); only the studies,
the benchmarks and the command line import it.
"""

from gcs.run.runner import RunOptions, run_fleet

__all__ = ["RunOptions", "run_fleet"]
