"""Shared test setup: no rerun analytics, and the repository's fleet file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ["RERUN_ANALYTICS"] = "0"

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def fleet_file() -> Path:
    return ROOT / "fleet.yaml"
