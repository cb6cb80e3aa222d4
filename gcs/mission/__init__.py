"""The mission: the fleet manager and its control tick, stage by stage (docs/design.md).

- ``manager``: ``FleetManager.tick``, the stages in order: the telemetry gate, ``phases``,
  ``column`` (the scheduler's decisions through the boat's column), ``targets`` (who is
  controlled, the CVT and the transit waypoints), control, ``guards`` (separation and fence),
  commands, ``outcome`` (the ``TickRecord``).
- ``state``: the per-UAV arrays the stages share; ``codes``: phases and flight states as ints;
  ``kernels``: the stages' compiled passes; ``records``: ``Event`` and ``TickRecord``.
- ``regions``: the fleet file's flood and fence as the mission moves them.

May import the core (gcs.coverage, gcs.control, gcs.battery, gcs.safety), the fleet file's schema
(gcs.config) and the vehicle interface (gcs.vehicles.base); never a backend, a socket, the
recording or the command line.
"""

from gcs.mission.manager import FleetManager
from gcs.mission.records import Event, TickRecord

__all__ = ["Event", "FleetManager", "TickRecord"]
