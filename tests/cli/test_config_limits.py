"""Configs, scenes and result files that used to be accepted, run out of memory or fail
late: each refused up front with one line naming the key."""

from __future__ import annotations

import json

import pytest

from erti.errors import ErtiError
from erti.inference.settings import ReconstructionSettings, load_settings, setting_changes
from erti.reconstruction import Reconstruction
from erti.simulate import load_scene_file


@pytest.mark.parametrize(
    "text, key",
    [
        ("range_step_m: 1e-9", "range_step_m"),
        ("range_step_m: .inf", "range_step_m"),
        ("max_range_m: 1e6", "max_range_m"),
        ("min_range_m: -5", "min_range_m"),
        ("min_range_m: 3\nmax_range_m: 2", "max_range_m"),
        ("area_interaction: .inf", "area_interaction"),
        ("min_height_m: .inf", "min_height_m"),
        ("width_factor: .inf", "width_factor"),
        ("thin: 1000000000", "thin"),
        ("chains: 1000000", "chains"),
        ("iterations: 1000000000000", "iterations"),
        ("irf_fwhm_s: .inf", "irf_fwhm_s"),
        ("move_weights: {mark: .inf}", "move_weights.mark"),
        ("log_albedo_mean: .nan", "log_albedo_mean"),
        ("log_albedo_std: 1e-300", "log_albedo_std"),
        ("log_height_step_std: 1.0e-7", "log_height_step_std"),
        ("orientation_std: 5e-7", "orientation_std"),
        ("hard_core_m: " + "9" * 400, "hard_core_m"),
    ],
)
def test_impossible_settings_are_refused(tmp_path, text, key):
    path = tmp_path / "c.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ErtiError) as info:
        load_settings(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}") and "\n" not in message and len(message) < 200


def test_duplicate_setting_is_refused(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("chains: 1\nchains: 4\n")
    with pytest.raises(ErtiError, match="duplicate key 'chains'"):
        load_settings(path)


def test_defaults_and_reasonable_values_still_pass():
    ReconstructionSettings()
    ReconstructionSettings.from_mapping(
        {"iterations": 2, "thin": 2, "range_step_m": 1e-3, "min_range_m": 0.5,
         "max_range_m": 6.0, "width_factor": 2.0, "chains": 8}
    )  # fmt: skip


def _scene(tmp_path, text: str):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return load_scene_file(path)


WALL = "walls: [{p0: [-1, 0.5], p1: [1, 0.5], height_m: %s, albedo: %s}]\n"


@pytest.mark.parametrize(
    "text, words",
    [
        (WALL % (1, "1e20"), "walls[0].albedo"),
        (WALL % ("1e300", 1), "walls[0].height_m"),
        ("walls: 5\n", "walls must be a list"),
        ("cylinders: 7\n", "cylinders must be a list"),
        (WALL % (1, 1) + "acquisition: {num_bins: 1000000000}\n", "acquisition.num_bins"),
        (
            WALL % (1, 1) + "acquisition: {num_spots: 1000000}\n",
            "1000000 spots x 3124 bins would need",
        ),
        (WALL % (1, 1) + "acquisition: {spot_span_rad: 1.0e-6}\n", "acquisition.spot_span_rad"),
    ],
)
def test_impossible_scenes_are_refused(tmp_path, text, words):
    with pytest.raises(ErtiError) as info:
        _scene(tmp_path, text)
    assert words in str(info.value) and "\n" not in str(info.value)


def _result() -> dict:
    return {
        "format": "erti-reconstruction",
        "version": 1,
        "input": "m.h5",
        "wedges": [
            {"index": 0, "theta_min_rad": 3.0, "theta_max_rad": 3.1},
            {"index": 1, "theta_min_rad": 2.9, "theta_max_rad": 3.0},
        ],
        "ceiling": {"height_m": 2.5, "albedo": 1.0},
        "facets": [
            {
                "wedge": 1, "distance_m": 1.5, "height_m": 2.0, "albedo": 0.9,
                "orientation_rad": 0.1, "p0": [-1.4, 0.3], "p1": [-1.5, 0.2],
                "existence_probability": 0.9,
            }
        ],
    }  # fmt: skip


def _with(path: tuple, value) -> dict:
    d = _result()
    target = d
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "path, value, words",
    [
        (("version",), True, "version True"),
        (("facets", 0, "distance_m"), "1.5", "facets[0].distance_m must be a number"),
        (("facets", 0, "wedge"), 1.7, "facets[0].wedge must be an integer"),
        (("facets", 0, "height_m"), -2.0, "facets[0].height_m must lie in"),
        (("facets", 0, "albedo"), -0.1, "facets[0].albedo must lie in"),
        (("facets", 0, "existence_probability"), 7, "existence_probability must lie in [0, 1]"),
        (("facets", 0, "p0"), [-1.4, -0.3], "facets[0].p0[1] must lie in"),
        (("facets", 0, "p1"), [1e300, 0.2], "facets[0].p1[0] must lie in"),
        (("ceiling", "height_m"), -2.5, "ceiling.height_m must lie in"),
        (("wedges", 0, "theta_min_rad"), 3.12, "theta_min_rad 3.12 must be below"),
        (("settings",), [1, 2], "settings must be an object"),
        (("model",), {"spots_left_out": "abc"}, "model.spots_left_out must be a list"),
        (("model",), {"irf_from_measurement": "yes"}, "irf_from_measurement must be true/false"),
        (
            ("wedges",),
            [
                {"index": 0, "theta_min_rad": 2.9, "theta_max_rad": 3.0},
                {"index": 1, "theta_min_rad": 3.0, "theta_max_rad": 3.1},
            ],
            "out of order",
        ),
        (("diagnostics",), {"x": [[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]}, "nested"),
    ],
)
def test_invalid_results_are_refused(path, value, words):
    Reconstruction.from_dict(_result())  # the base is valid
    with pytest.raises(ErtiError) as info:
        Reconstruction.from_dict(_with(path, value), source="r.json")
    assert words in str(info.value), str(info.value)


def test_deeply_nested_result_file_is_one_line(tmp_path):
    from erti.reconstruction import load_reconstruction

    path = tmp_path / "r.json"
    path.write_text(json.dumps(_result())[:-1] + ', "model": ' + "[" * 100000 + "]" * 100000 + "}")
    with pytest.raises(ErtiError, match="nested too deeply"):
        load_reconstruction(path)


@pytest.mark.parametrize(
    ("items", "words"),
    [
        (["iterations"], "expected KEY=VALUE"),
        (["nokey=1"], "unknown setting 'nokey'"),
        (["iterations=[1"], "malformed YAML"),
        (["anneal_temperature=.inf"], "anneal_temperature must be"),
        (["visible_facets_only=3"], "visible_facets_only must be true or false"),
    ],
)
def test_set_items_are_refused_in_one_line(items, words):
    with pytest.raises(ErtiError, match=words) as err:
        setting_changes(items)
    assert "\n" not in str(err.value)


def test_set_items_become_setting_changes():
    assert setting_changes(["iterations=500", "move_weights={turn: 0.1}"]) == {
        "iterations": 500,
        "move_weights": {"turn": 0.1},
    }
