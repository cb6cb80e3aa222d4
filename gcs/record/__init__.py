"""What a run leaves behind, and what is read back from it.

- ``writer``: the rerun recording, written tick by tick from the fleet manager's ``TickRecord``s
  (``columns``: the arrow columns it sends; ``layout``: how a recording opens in the viewer).
- ``reader``: the recording read back (``read_run``, ``read_maps``), by rerun's own reader.
- ``summary``: the run summary of CONTRACT.md, accumulated tick by tick or from a recording,
  and its one screen.
- ``inspect``: ``gcs inspect``, the summary from a recording alone; ``plot``: ``gcs plot``.
- ``live``: what ``gcs run`` shows on a terminal while it flies.

It reads the mission's records (gcs.mission) and the core's types; nothing below it imports it.
"""

import os as _os

_os.environ.setdefault("RERUN_ANALYTICS", "0")  # no telemetry from a flight tool (before rerun is imported)
