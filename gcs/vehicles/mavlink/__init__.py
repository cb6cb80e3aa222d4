"""The MAVLink backend: ArduPilot and PX4 vehicles (and an ArduRover boat) over UDP or TCP.

- ``link``: one ``Link`` per endpoint (pymavlink as transport only, MAVLink 2 signing), read by
  one thread (``LinkHub``) that hands every message to the vehicle whose system id sent it.
- ``vehicle``: ``MavlinkVehicle``, one vehicle behind the ``Vehicle`` interface, with its
  ``telemetry`` (what its messages say, believed or not) and its ``lifecycle`` (take-off,
  landing, holding, as tasks); ``stages``: its stages and timings.
- ``autopilots``: the dialects (ArduPilot GUIDED, PX4 OFFBOARD): modes, type masks, take-off
  conventions. Dialect differences live there and nowhere else; ``px4_events``: PX4's events
  (which of its checks fail, for which modes), read from their frames.
- ``repeats``: a repeated event said once, then with its count.
- ``backend``: ``MavlinkBackend``, the fleet of them paced by the wall clock.

May import the core, the vehicle interface and the fleet file's schema; never the mission.
"""
