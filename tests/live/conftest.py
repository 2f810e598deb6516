"""Fixtures of the live tests."""

from __future__ import annotations

import pytest
from live_helpers import box_measurement_9


@pytest.fixture(scope="session")
def box_measurement():
    """9 spots, 1100 bins of a simulated box (seeded)."""
    return box_measurement_9()
