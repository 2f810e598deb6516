"""Reconstruction JSON form: strict JSON even when a diagnostic is not finite."""

from __future__ import annotations

import json
import math

import pytest

from erti.reconstruction import Reconstruction, WedgeInfo, load_reconstruction


def test_non_finite_diagnostics_are_written_as_null(tmp_path):
    # split R-hat is inf when every chain is constant but the chains disagree
    result = Reconstruction(
        input="m.h5",
        wedges=(WedgeInfo(0, 3.0, 3.1),),
        ceiling=None,
        facets=(),
        runtime_s=1.0,
        diagnostics={"rhat": {"ceiling_height_m": math.inf, "x": [1.01, math.nan]}, "n": 3},
    )
    path = tmp_path / "r.json"
    result.save_json(path)
    text = path.read_text()
    d = json.loads(text, parse_constant=pytest.fail)  # no NaN / Infinity tokens
    assert d["diagnostics"] == {"rhat": {"ceiling_height_m": None, "x": [1.01, None]}, "n": 3}
    assert load_reconstruction(path).diagnostics["rhat"]["x"] == [1.01, None]
    assert result.diagnostics["rhat"]["ceiling_height_m"] == math.inf  # object unchanged
