"""Simulated vehicles: the one plant both mocks move their vehicles with, and the MAVLink mock
vehicles of ``gcs sim``.

- ``plant`` (with ``laws`` and ``plant_kernels``): n vehicles, each with a profile
  (``profiles``: ideal, arducopter, px4) and a motion law; eq. (1) for the ideal profile.
- ``disturbance``: the wind xi of eq. (16); ``battery``, ``boat``: drain, charge, the pads.
- ``kinematic``: the in-process mock's fleet and USV (gcs.vehicles.mock drives it).
- ``autopilots`` and ``personalities``: what ArduCopter, PX4 and an ArduRover boat say and
  accept over MAVLink (``px4_events``: PX4's events, as it sends them); ``server``: ``gcs sim``,
  serving them on sockets; ``faults``: what it injects; ``spec``: the fleet it serves, as plain
  values.
- ``response``, ``fit``: a profile's linear response (model_based's model) and its fit to the
  measured SITL data (``data/``).

Depends on plain values and the core's small classes (gcs.battery's power model, gcs.geodesy's
frame, gcs.control.response), never on gcs.config: ``gcs sim`` turns a fleet file into a
``SimSpec`` (gcs.run.serve).
"""
