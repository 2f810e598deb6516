"""``erti.io.structured``: YAML numbers read as YAML 1.2 reads them."""

from __future__ import annotations

import pytest

from erti.io.structured import parse_yaml


@pytest.mark.parametrize(
    "text, value",
    [
        ("1e-5", 1e-5),  # YAML 1.1: the string '1e-5'
        ("2E3", 2000.0),
        ("1.5e5", 150000.0),  # YAML 1.1: no sign in the exponent, a string
        ("-.5e-2", -0.005),
        ("+3e+2", 300.0),
        ("1_000.5e1", 10005.0),
        ("1.0e-300", 1e-300),  # already a float in YAML 1.1
        ("0.25", 0.25),
    ],
)
def test_exponent_forms_are_floats(text, value):
    got = parse_yaml(f"x: {text}\n", "t.yaml")["x"]
    assert isinstance(got, float) and got == value


@pytest.mark.parametrize(
    "text, value",
    [
        ("3", 3),
        ("-7", -7),
        ("'1e-5'", "1e-5"),
        ("e5", "e5"),
        ("1e", "1e"),
        (".", "."),
        ("1.2.3", "1.2.3"),
    ],
)
def test_integers_strings_and_non_numbers_keep_their_type(text, value):
    got = parse_yaml(f"x: {text}\n", "t.yaml")["x"]
    assert type(got) is type(value) and got == value


def test_the_safe_loader_is_left_as_it_was():
    """The resolver is the strict loader's own: PyYAML's SafeLoader still reads YAML 1.1."""
    import yaml

    assert yaml.safe_load("x: 1e-5\n")["x"] == "1e-5"
