"""Vehicles: the interface the fleet manager drives, and its backends."""

from gcs.vehicles.base import Backend, FleetTelemetry, Flight, UavTelemetry, UsvTelemetry, Vehicle

__all__ = ["Backend", "FleetTelemetry", "Flight", "UavTelemetry", "UsvTelemetry", "Vehicle"]
