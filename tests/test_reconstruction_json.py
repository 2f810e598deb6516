"""The reconstruction's JSON form: the documented keys, exact round trips, one-line errors."""

from __future__ import annotations

import json

import pytest

from erti.errors import ErtiError
from erti.reconstruction import (
    CeilingEstimate,
    FacetEstimate,
    Reconstruction,
    WedgeInfo,
    load_reconstruction,
)

STD_KEYS = {"distance_m", "height_m", "albedo", "orientation_rad"}


def _example() -> Reconstruction:
    std = {"distance_m": 0.01, "height_m": 0.05, "albedo": 0.1, "orientation_rad": 0.02}
    return Reconstruction(
        input="room.h5",
        wedges=(WedgeInfo(0, 3.0, 3.1), WedgeInfo(1, 2.9, 3.0)),
        ceiling=CeilingEstimate(2.8, 1.1, 0.01, 0.05),
        facets=(
            FacetEstimate(0, 1.5, 2.0, 0.9, 0.1, (-1.4, 0.2), (-1.5, 0.05), 0.97, std, dict(std)),
            FacetEstimate(1, 2.25, 0.7, 1.3, -0.3, (-2.2, 0.5), (-2.3, 0.3), 0.6, std, {}),
        ),
        runtime_s=3.25,
        settings={"seed": 0, "iterations": 10, "chains": 2, "move_weights": {"shift": 1.0}},
        model={"gain": 1.0e5, "irf_fwhm_s": None},
        diagnostics={"rhat": {"num_facets": 1.01}, "notes": []},
    )


def test_documented_keys():
    d = _example().to_dict()
    assert set(d) == {
        "format",
        "version",
        "input",
        "input_sha256",
        "frame",
        "wedges",
        "ceiling",
        "facets",
        "runtime_s",
        "settings",
        "model",
        "diagnostics",
    }
    assert d["format"] == "erti-reconstruction" and d["version"] == 1
    assert "y=0" in d["frame"] and "z up" in d["frame"]
    assert set(d["wedges"][0]) == {"index", "theta_min_rad", "theta_max_rad"}
    assert set(d["ceiling"]) >= {"height_m", "albedo", "height_std_m"}
    f = d["facets"][0]
    assert set(f) >= {
        "wedge",
        "distance_m",
        "height_m",
        "albedo",
        "orientation_rad",
        "p0",
        "p1",
        "existence_probability",
        "std",
    }
    assert set(f["std"]) == STD_KEYS


def test_round_trip_in_memory_and_through_a_file(tmp_path):
    r = _example()
    assert Reconstruction.from_dict(r.to_dict()) == r
    path = tmp_path / "r.json"
    r.save_json(path)
    assert load_reconstruction(path) == r
    assert json.loads(path.read_text()) == r.to_dict()
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # no temporary left behind


def test_no_ceiling_round_trips():
    r = Reconstruction("x.mat", (WedgeInfo(0, 3.0, 3.1),), None, (), 0.0)
    assert Reconstruction.from_dict(json.loads(json.dumps(r.to_dict()))) == r


def test_first_wedge_left_out_round_trips(tmp_path):
    """When ``reconstruct`` leaves out a corrupted first wedge, the result lists wedges
    1..L-1 (original numbering) and its facets use those indices: its own JSON must load."""
    wedges = (WedgeInfo(1, 3.0, 3.1), WedgeInfo(2, 2.9, 3.0), WedgeInfo(3, 2.8, 2.9))
    facets = (FacetEstimate(3, 1.5, 2.0, 0.9, 0.0, (-1.4, 0.4), (-1.4, 0.3)),)
    r = Reconstruction("mannequins_30s.mat", wedges, None, facets, 1.0)
    assert Reconstruction.from_dict(r.to_dict()) == r
    r.save_json(tmp_path / "r.json")
    assert load_reconstruction(tmp_path / "r.json") == r


def test_facet_in_an_unlisted_wedge_is_an_error():
    d = _example().to_dict()
    d["facets"][1]["wedge"] = 7
    with pytest.raises(ErtiError, match="wedge 7"):
        Reconstruction.from_dict(d, source="r.json")


def _broken(change):
    d = _example().to_dict()
    change(d)
    return d


@pytest.mark.parametrize(
    "d, words",
    [
        ([1, 2], "not an erti reconstruction"),
        (_broken(lambda d: d.update(format="something")), "format"),
        (_broken(lambda d: d.update(version=99)), "version 99"),
        (_broken(lambda d: d.pop("wedges")), "wedges"),
        (_broken(lambda d: d["facets"][0].pop("distance_m")), "distance_m"),
        (_broken(lambda d: d["facets"][0].update(height_m="tall")), "malformed"),
        (_broken(lambda d: d["ceiling"].update(height_m=float("nan"))), "non-finite"),
    ],
)
def test_malformed_forms_are_one_line_errors(d, words):
    with pytest.raises(ErtiError) as info:
        Reconstruction.from_dict(d, source="r.json")
    message = str(info.value)
    assert message.startswith("r.json: ") and "\n" not in message
    assert words in message


def test_bad_files(tmp_path):
    with pytest.raises(ErtiError, match="no such file"):
        load_reconstruction(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ErtiError, match="malformed JSON"):
        load_reconstruction(bad)
