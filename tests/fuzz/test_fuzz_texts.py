"""Property-based fuzzing of the text inputs: scene files, configs and result JSON.

Each strategy draws one defect to apply to a valid document (a wrong type, a value out
of range, an unknown or duplicate key, an alias bomb, deep nesting, broken syntax,
bytes that are not UTF-8) and runs the command that reads it: ``simulate`` for scenes,
``reconstruct --config`` for configs, ``plot``/``report``/``export`` for results.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from harness import check_refused
from hypothesis import given
from hypothesis import strategies as st
from profiles import fast, slow
from test_fuzz_files import _measurement, _valid_result, case_folder

from erti.io.hdf5 import write_measurement

# A value no numeric field accepts, as YAML text.
_NOT_A_NUMBER_YAML = [".inf", "-.inf", ".nan", "'3'", "true", "[1, 2]", "{a: 1}", "9" * 400]

_ALIAS_BOMB = "\n".join(
    ["a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    + [
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]"
        for i in range(7)
    ]
)


def _text_defect(draw, valid_yaml: str) -> str | bytes:
    """One of the defects every YAML document can have."""
    kind = draw(st.sampled_from(["bomb", "duplicate", "nested", "syntax", "bytes", "list"]))
    if kind == "bomb":
        return _ALIAS_BOMB + "\n"
    if kind == "duplicate":
        first = valid_yaml.splitlines()[0]
        return valid_yaml + first + "\n"
    if kind == "nested":
        depth = draw(st.integers(2000, 50000))
        return "x: " + "[" * depth + "]" * depth + "\n"
    if kind == "syntax":
        return valid_yaml + draw(st.sampled_from(["walls: [\n", "  - : :\n", "\tbad: tab\n"]))
    if kind == "bytes":
        return valid_yaml.encode() + draw(st.binary(max_size=20)) + b"\xff\xfe"
    return "- " + "\n- ".join(valid_yaml.splitlines()) + "\n"


# --- scene files -----------------------------------------------------------------------
_SCENE = {
    "name": "fuzz",
    "walls": [{"p0": [-1.0, 0.5], "p1": [1.0, 1.5], "height_m": 1.5, "albedo": 0.8}],
    "cylinders": [{"center": [0.3, 1.0], "radius_m": 0.2, "height_m": 1.0}],
    "ceiling": {"height_m": 2.0, "albedo": 1.0},
    "acquisition": {"num_spots": 4, "num_bins": 300, "dwell_s": 1.0},
}

_BAD_SCENE_VALUES = {
    ("walls",): [5, "x", {"a": 1}, True],
    ("cylinders",): [7, "y", 2.5],
    ("walls", 0, "height_m"): [-1, 0, 1e300, 1e6, "tall", True, None],
    ("walls", 0, "albedo"): [1e20, -1, 1e3],
    ("walls", 0, "p0"): [[1.0], [1.0, 2.0, 3.0], "a", [0.0, -1.0], [1e300, 1.0]],
    ("walls", 0, "colour"): ["red"],
    ("cylinders", 0, "radius_m"): [0, -0.1, 1e9],
    ("cylinders", 0, "center"): [[0.0, 0.1], [0.0]],
    ("ceiling",): [5, "high", [1]],
    ("ceiling", "height_m"): [0, -2, 1e300],
    ("acquisition", "num_bins"): [10**9, 0, -1, 2.5, "x"],
    ("acquisition", "num_spots"): [10**6, 1, 0, True],
    ("acquisition", "bin_width_s"): [1, 1e-30, 0, -1e-12],
    ("acquisition", "dwell_s"): [-1, 1e30, 0, 1e-30],
    ("acquisition", "spot_span_rad"): [1e-6, 4, 0],
    ("acquisition", "irf_fwhm_s"): [-1, 1, 0],
    ("acquisition", "gain"): [-1, 1e300],
    ("acquisition", "warp"): [9],
    ("acquisition",): [3, "fast"],
    ("colour",): ["red"],
    ("name",): [3, ["a"]],
}


def _set(d: dict, path: tuple, value) -> dict:
    d = json.loads(json.dumps(d))
    target = d
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return d


@st.composite
def scene_cases(draw):
    """(file suffix, file content) of an invalid scene."""
    suffix = draw(st.sampled_from([".yaml", ".json"]))
    if draw(st.integers(0, 4)) == 0 and suffix == ".yaml":
        return suffix, _text_defect(draw, yaml.safe_dump(_SCENE, sort_keys=False))
    path = draw(st.sampled_from(sorted(_BAD_SCENE_VALUES, key=str)))
    value = draw(st.sampled_from(_BAD_SCENE_VALUES[path]))
    d = _set(_SCENE, path, value)
    if suffix == ".json":
        return suffix, json.dumps(d)
    return suffix, yaml.safe_dump(d, sort_keys=False)


def _check_scene(case) -> None:
    suffix, content = case
    with case_folder() as folder:
        scene = folder / f"scene{suffix}"
        if isinstance(content, bytes):
            scene.write_bytes(content)
        else:
            scene.write_text(content, encoding="utf-8")
        argv = ["simulate", str(scene), "-o", str(folder / "out.h5"), "--seed", "1"]
        check_refused(argv, folder, "scene")


@fast(60)
@given(scene_cases())
def test_scene_files_fast(case):
    _check_scene(case)


@slow(200, 303)
@given(scene_cases())
def test_scene_files_slow(case):
    _check_scene(case)


# --- configs ---------------------------------------------------------------------------
_BAD_SETTINGS = {
    "range_step_m": ["1e-9", ".inf", "0", "-1"],
    "max_range_m": ["1e6", ".inf", "-3"],
    "min_range_m": ["-5", ".nan", "2e3"],
    "width_factor": [".inf", "20", "0", "-1"],
    "area_interaction": [".inf", "-1"],
    "min_height_m": [".inf", "-0.5"],
    "thin": ["1000000000", "0", "2.5"],
    "chains": ["1000000", "0", "-2", "1.5"],
    "iterations": ["1000000000000", "1", "0", "many"],
    "time_rebin": ["0", "100000"],
    "burn_in_fraction": ["1.0", "-0.1", ".nan"],
    "likelihood": ["poisson", "3"],
    "levels": ["3", "0"],
    "irf_fwhm_s": ["-1", "1.0", ".inf"],
    "move_weights": ["{warp: 1}", "{shift: -1}", "[1, 2]", "{birth_death: 0, dilate_erode: 0, "
                     "shift: 0, mark: 0, ceiling: 0}", "{mark: .inf}"],
    "drop_corrupted_first_wedge": ["3", "'yes'"],
    "hard_core_m": [".inf", "0", "-1", "1.0e+300"],
    "box_half_range_m": ["1.0e+300", "0"],
    "neighbour_range_m": ["1.0e+300", "-1"],
    "log_albedo_mean": ["1000000000", ".nan"],
    "log_albedo_std": ["1000000000", "0", "1e-300"],
    "log_height_std": ["1e-300", "-1"],
    "orientation_step_std": ["1.0e-9", ".nan"],
    "log_albedo_step_std": ["1.0e+300", "-1"],
    "mark_step_std": ["1000000000", "0"],
    "relay_band_prior_std": ["1.0e-300", "1.0e+300"],
    "interreflection_prior_std": ["1.0e-300", "0"],
    "soft_core_m": [".inf", "-0.1", "1e300", "'near'"],
    "soft_core_penalty": [".nan", "-1", "1e300"],
    "dilate_offset_m": ["1.0e+300", "0", "-0.1", ".inf"],
    "twin_offset_m": ["1.0e+300", "0", "-0.1", ".nan"],
    "warp_speed": ["9"],
}  # fmt: skip


@st.composite
def config_cases(draw):
    """(suffix, content) of an invalid config."""
    valid = "iterations: 20\nchains: 1\n"
    if draw(st.integers(0, 4)) == 0:
        return ".yaml", _text_defect(draw, valid)
    key = draw(st.sampled_from(sorted(_BAD_SETTINGS)))
    if draw(st.booleans()) and key not in ("likelihood", "move_weights", "warp_speed"):
        value = draw(st.sampled_from(_NOT_A_NUMBER_YAML))
        if key == "drop_corrupted_first_wedge" and value == "true":
            value = "'true'"
    else:
        value = draw(st.sampled_from(_BAD_SETTINGS[key]))
    text = valid + f"{key}: {value}\n"
    data = yaml.safe_load(text)
    suffix = draw(st.sampled_from([".yaml", ".json", ".toml"]))
    if suffix == ".json":
        try:
            return suffix, json.dumps(data, allow_nan=False)
        except (ValueError, OverflowError):
            return ".yaml", text
    if suffix == ".toml":
        return suffix, _toml(data) or text
    return suffix, text


def _toml(data: dict) -> str | None:
    """TOML for flat scalars (None if the data cannot be written simply)."""
    lines = []
    for key, value in data.items():
        if isinstance(value, bool):
            lines.append(f"{key} = {'true' if value else 'false'}")
        elif isinstance(value, float):
            text = "inf" if value == math.inf else "-inf" if value == -math.inf else repr(value)
            lines.append(f"{key} = {'nan' if value != value else text}")
        elif isinstance(value, int) and abs(value) < 2**63:
            lines.append(f"{key} = {value}")
        elif isinstance(value, str):
            lines.append(f"{key} = {json.dumps(value)}")
        else:
            return None
    return "\n".join(lines) + "\n"


def _check_config(case, measurement_file: Path) -> None:
    suffix, content = case
    with case_folder() as folder:
        config = folder / f"settings{suffix}"
        if isinstance(content, bytes):
            config.write_bytes(content)
        else:
            config.write_text(content, encoding="utf-8")
        argv = ["reconstruct", str(measurement_file), "--config", str(config)]
        check_refused([*argv, "-o", str(folder / "out.json"), "--quiet"], folder, "config")


@pytest.fixture(scope="module")
def measurement_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("valid") / "m.h5"
    write_measurement(_measurement(), path)
    return path


@fast(60)
@given(config_cases())
def test_configs_fast(measurement_file, case):
    _check_config(case, measurement_file)


@slow(200, 404)
@given(config_cases())
def test_configs_slow(measurement_file, case):
    _check_config(case, measurement_file)


# --- result JSON -----------------------------------------------------------------------
_BAD_RESULT = {
    ("version",): [True, 2, "1", 1.0, None],
    ("format",): ["erti-measurement", 3, None],
    ("input",): [3, ["a"]],
    ("input_sha256",): ["abc", 5],
    ("wedges",): [{}, "x", 3, [[1, 2]]],
    ("wedges", 0, "index"): [1.7, "0", -1, True, 1],
    ("wedges", 0, "theta_min_rad"): ["3.0", 3.2, -0.1, 1e300, 3.1],
    ("wedges", 1, "theta_max_rad"): [2.8, 4.0, None],
    ("ceiling",): [[1, 2], "low", 3],
    ("ceiling", "height_m"): [-2.5, 0, "2.5", 1e300],
    ("ceiling", "albedo"): [-1, 1e300],
    ("facets",): [{}, 5],
    ("facets", 0, "wedge"): [1.7, "0", 7, None, True],
    ("facets", 0, "height_m"): [-1.0, "2", 1e300],
    ("facets", 0, "albedo"): [-0.5, 1e300, [1]],
    ("facets", 0, "distance_m"): [-1, 1e300, "far"],
    ("facets", 0, "orientation_rad"): [2.0, -7],
    ("facets", 0, "existence_probability"): [7, -0.1, "likely"],
    ("facets", 0, "p0"): [[1.0, -0.5], [1e300, 1.0], [1.0], "a", [1.0, "2"]],
    ("facets", 0, "p1"): [[-1.0, -2.0], [None, 1.0]],
    ("facets", 0, "std"): [[1], "x"],
    ("facets", 0, "std", "height_m"): [-0.1, "0.1"],
    ("facets", 0, "map"): [3],
    ("facets", 0, "diagnostics"): ["x", {"rhat": "x"}, {"rhat": {"distance_m": "1"}}],
    ("runtime_s",): ["fast", -1],
    ("settings",): [[1, 2], "x", 3],
    ("model",): [[1], "x"],
    ("model", "gain"): ["x", [1]],
    ("model", "time_rebin"): [0, 2.5, "4", 10**6],
    ("model", "width_factor"): [-1, 1e300],
    ("model", "bin_width_s"): [0, -1, "x"],
    ("model", "spots_left_out"): ["abc", [1.5], True, [-1]],
    ("model", "likelihood"): [3],
    ("model", "irf_from_measurement"): ["yes"],
    ("diagnostics",): [[1], 7],
    ("diagnostics", "rhat"): [[1.0, 2.0], "x"],
}


@st.composite
def result_cases(draw):
    """(content bytes, command) of an invalid result file."""
    command = draw(st.sampled_from(["plot", "report", "export.ply", "export.glb", "export.npz"]))
    kind = draw(st.integers(0, 6))
    if kind == 0:
        special = draw(st.sampled_from(["deep", "nan", "truncated", "list", "bytes", "deep_ok"]))
        valid = json.dumps(_valid_result())
        if special == "deep":
            depth = draw(st.integers(1000, 100000))
            text = valid[:-1] + ', "diagnostics": ' + "[" * depth + "]" * depth + "}"
        elif special == "deep_ok":  # parses, but nested deeper than the 20 levels allowed
            depth = draw(st.integers(25, 200))
            text = valid[:-1] + ', "settings": {"a": ' + "[" * depth + "]" * depth + "}}"
        elif special == "nan":
            text = valid.replace('"runtime_s": 1.0', '"runtime_s": NaN')
        elif special == "truncated":
            text = valid[: draw(st.integers(0, len(valid) - 1))]
        elif special == "list":
            text = "[" + valid + "]"
        else:
            return valid.encode()[:50] + b"\xff\xfe" + valid.encode()[50:], command
        return text.encode(), command
    path = draw(st.sampled_from(sorted(_BAD_RESULT, key=str)))
    value = draw(st.sampled_from(_BAD_RESULT[path]))
    d = _set(_valid_result(), path, value)
    if path == ("wedges", 0, "index") and value == 1:  # a duplicate index
        pass
    if path == ("wedges", 0, "theta_min_rad") and value == 3.1:  # reversed: min == max
        d["wedges"][0]["theta_max_rad"] = 3.0
    return json.dumps(d).encode(), command


def _check_result(case) -> None:
    content, command = case
    with case_folder() as folder:
        result = folder / "r.json"
        result.write_bytes(content)
        if command == "plot":
            argv = ["plot", str(result), "-o", str(folder / "figures")]
        elif command == "report":
            argv = ["report", str(result), "-o", str(folder / "r.html")]
        else:
            argv = ["export", str(result), "-o", str(folder / f"room{command[6:]}")]
        check_refused(argv, folder, "result")


@fast(60)
@given(result_cases())
def test_result_files_fast(case):
    _check_result(case)


@slow(200, 505)
@given(result_cases())
def test_result_files_slow(case):
    _check_result(case)


def test_the_valid_bases_are_valid(tmp_path):
    """Negative control: the documents the defects are applied to are accepted."""
    from erti.inference.settings import ReconstructionSettings
    from erti.io.structured import parse_yaml
    from erti.reconstruction import Reconstruction
    from erti.simulate import _parse_scene_dict

    Reconstruction.from_dict(_valid_result())
    _parse_scene_dict(parse_yaml(yaml.safe_dump(_SCENE), "s"), "s", "s")
    ReconstructionSettings.from_mapping(parse_yaml("iterations: 20\nchains: 1\n", "c"))
    assert np.isfinite(_measurement().counts).all()
    with tempfile.TemporaryDirectory() as tmp:
        assert Path(tmp).is_dir()
