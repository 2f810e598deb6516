"""Reading integer settings: integral floats (``1e4``) are integers, others are refused."""

from __future__ import annotations

import pytest

from erti.errors import ErtiError
from erti.inference.settings import ReconstructionSettings, setting_changes
from erti.io.structured import parse_yaml


@pytest.mark.parametrize(
    ("text", "expected"),
    [("1e4", 10000), ("2.5e3", 2500), ("3000.0", 3000), ("120", 120)],
)
def test_integral_float_is_taken_as_the_integer(text: str, expected: int) -> None:
    s = ReconstructionSettings.from_mapping(parse_yaml(f"iterations: {text}\n", "c"))
    assert s.iterations == expected
    assert type(s.iterations) is int


def test_integral_float_from_set_option() -> None:
    changes = setting_changes(["iterations=1e3", "chains=2.0"])
    s = ReconstructionSettings.from_mapping(changes)
    assert (s.iterations, s.chains) == (1000, 2)
    assert type(s.chains) is int


@pytest.mark.parametrize("text", ["2.5", "1e-3", ".nan", ".inf", "-.inf", "true", "1e300", "'7'"])
def test_non_integral_values_are_refused(text: str) -> None:
    with pytest.raises(ErtiError, match=r"^settings: iterations must be an integer, got "):
        ReconstructionSettings.from_mapping(parse_yaml(f"iterations: {text}\n", "c"))


def test_integral_float_still_meets_the_bounds() -> None:
    # 0.0 is an integer, and iterations must still be positive.
    with pytest.raises(ErtiError, match="iterations"):
        ReconstructionSettings.from_mapping({"iterations": 0.0})
