"""gcs: a ground-control bridge that flies a UAV fleet over a moving flood with a USV as its base."""

__version__ = "0.1.0"
