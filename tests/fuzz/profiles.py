"""The two fuzz profiles as decorators: ``fast`` (default run) and ``slow`` (CI)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, seed, settings

_COMMON = dict(
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def fast(max_examples: int):
    """Deterministic (derandomised) profile of the default test run."""
    return settings(max_examples=max_examples, derandomize=True, **_COMMON)


def slow(max_examples: int, random_seed: int):
    """Longer profile, other draws (its own seed), marked slow (runs in CI)."""

    def decorate(test):
        return pytest.mark.slow(
            seed(random_seed)(settings(max_examples=max_examples, **_COMMON)(test))
        )

    return decorate
