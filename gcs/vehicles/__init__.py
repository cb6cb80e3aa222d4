"""Vehicles: the one interface the fleet manager drives (``base``), and its two backends.

- ``base``: ``Vehicle``, ``Backend`` and the telemetry they report; the fleet manager knows only
  these.
- ``mock``: the in-process kinematic mock (``gcs run --mock``), over sim_backend's plant.
- ``mavlink``: real autopilots (or ``gcs sim``'s mock vehicles) over MAVLink.
- ``models``: what the fleet file says each vehicle is: its simulated profile, and the model
  model_based plans with.

May import the core, sim_backend and the fleet file's schema; never the mission or the outputs.
"""

from gcs.vehicles.base import Backend, FleetTelemetry, Flight, UavTelemetry, UsvTelemetry, Vehicle

__all__ = ["Backend", "FleetTelemetry", "Flight", "UavTelemetry", "UsvTelemetry", "Vehicle"]
