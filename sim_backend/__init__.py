"""Simulated vehicles for gcs: the kinematic mock plant (and, later, MAVLink mock vehicles)."""
