"""Shared test setup: no rerun analytics, seeded hypothesis, and the repository's fleet file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

os.environ["RERUN_ANALYTICS"] = "0"

# Seeded like everything else: the same examples on every run and every machine.
settings.register_profile("seeded", derandomize=True)
settings.load_profile("seeded")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def fleet_file() -> Path:
    return ROOT / "fleet.yaml"
