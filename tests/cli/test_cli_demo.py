"""``erti demo``: the end-to-end command of the README (``make demo``).

One short run (few iterations) is shared by the tests of its outputs. Expected values
are computed here from the written files and the scene's own coordinates, not taken from
the command's code.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from erti.cli import main
from erti.evaluate import evaluate
from erti.io.read import read_measurement
from erti.reconstruction import load_reconstruction
from erti.simulate import load_scene, simulate

ITERATIONS = 30


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """Run ``erti demo`` once (not quiet: stderr is not a TTY under pytest)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("demo") / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(
            ["demo", "--output-dir", str(out), "--iterations", str(ITERATIONS), "--seed", "3"]
        )
    return status, out, stdout.getvalue(), stderr.getvalue()


def test_demo_writes_every_output(demo_run):
    status, out, stdout, stderr = demo_run
    assert status == 0, stderr
    assert stderr == ""  # progress only on a terminal
    for name in ("staircase.h5", "staircase.erti.json", "report.html", "room.glb"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert figures == ["fit.png", "measurement.png", "plan_view.png", "scene_3d.png"]
    for p in (out / "figures").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "room.glb").read_bytes()[:4] == b"glTF"
    html = (out / "report.html").read_text(encoding="utf-8")
    assert html.lstrip().lower().startswith("<!doctype html")
    assert f"open {out / 'report.html'} in a browser" in stdout.lower()


def test_demo_simulates_the_staircase_with_the_given_seed(demo_run):
    _, out, _, _ = demo_run
    scene, acquisition = load_scene("staircase")
    meas = read_measurement(out / "staircase.h5")
    np.testing.assert_array_equal(meas.counts, simulate(scene, acquisition, rng=3).counts)
    assert meas.truth == scene


def test_demo_result_names_its_input_and_budget(demo_run):
    _, out, _, _ = demo_run
    result = load_reconstruction(out / "staircase.erti.json")
    assert result.input == "staircase.h5"
    assert result.settings["iterations"] == ITERATIONS
    assert len(result.wedges) >= 40  # 45 spots; a corrupted first wedge may be left out
    # strict JSON (no NaN/Infinity), so that any reader can load it
    json.loads((out / "staircase.erti.json").read_text(), parse_constant=pytest.fail)
    # 'erti plot' finds the measurement next to the result by that name
    assert main(["plot", str(out / "staircase.erti.json"), "-o", str(out / "again")]) == 0
    assert (out / "again" / "fit.png").is_file()


def _field(stdout: str, label: str) -> str:
    lines = [ln for ln in stdout.splitlines() if ln.startswith(label)]
    assert len(lines) == 1, (label, stdout)
    return lines[0]


def test_demo_summary_matches_the_files(demo_run):
    _, out, stdout, _ = demo_run
    result = load_reconstruction(out / "staircase.erti.json")
    scene, _ = load_scene("staircase")
    acc = evaluate(result, scene)
    line = _field(stdout, "vs truth:")
    assert f"{acc.recovered_fraction:.0%} of the wedges" in line
    assert f"{acc.spurious_fraction:.0%} of the facets spurious" in line
    assert f"{len(result.facets)} facets" in _field(stdout, "found:")
    assert "45 laser spots x 3124 bins of 16 ps" in _field(stdout, "simulated:")
    assert re.search(r"runtime: +\d+ s \(simulation", stdout)

    # step heights, recomputed from the staircase file's step fronts: the wedges whose
    # bisector lies within each front's azimuth span (145-127, 127-110, 110-95 deg),
    # each wedge's nearest facet if nearer than 1.35 m, median height
    fronts = [  # (p0, p1, height) of the three step fronts in staircase.yaml
        ((-0.885, 0.619), (-0.626, 0.828), 0.3),
        ((-0.626, 0.828), (-0.368, 1.036), 0.6),
        ((-0.368, 1.036), (-0.109, 1.245), 0.9),
    ]
    step_lines = [ln for ln in stdout.splitlines() if re.search(r"step \d: true", ln)]
    assert len(step_lines) == 3
    for (p0, p1, height), ln in zip(fronts, step_lines, strict=True):
        a0, a1 = sorted(math.atan2(p[1], p[0]) for p in (p0, p1))
        heights = []
        for w in result.wedges:
            if not a0 <= 0.5 * (w.theta_min_rad + w.theta_max_rad) <= a1:
                continue
            mine = sorted(
                (f for f in result.facets if f.wedge == w.index), key=lambda f: f.distance_m
            )
            if mine and mine[0].distance_m < 1.35:
                heights.append(mine[0].height_m)
        assert f"true {height * 100:.0f} cm" in ln
        if heights:
            assert f"found {np.median(heights) * 100:.0f} cm" in ln, ln
            assert f"{len(heights)} with a facet" in ln
        else:
            assert "found none" in ln


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--scene", "no-such-scene"], "no-such-scene"),
        (["--iterations", "0"], "iterations"),
        (["--seed", "-1"], "invalid seed -1"),
        (["--iterations", "2.5"], "invalid count '2.5': not an integer"),
        (["--iterations", "nan"], "invalid count 'nan': not an integer"),
        (["--iterations", "0e0"], "iterations"),  # an integral float, then the range check
    ],
)
def test_demo_bad_options_give_one_line(tmp_path, capsys, argv, match):
    try:
        rc = main(["demo", "--output-dir", str(tmp_path / "d"), "--quiet", *argv])
    except SystemExit as exc:  # argparse's errors exit
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1, err
    assert match in err
    assert not (tmp_path / "d").exists()


def test_demo_output_dir_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["demo", "--output-dir", str(target), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not a folder" in err and err.count("\n") == 1
    assert target.read_text() == "x"


SMALL_SCENE = (
    "walls: [{p0: [-1, 0.5], p1: [1, 0.5], height_m: 1}]\n"
    "acquisition: {num_spots: 3, num_bins: 200, dwell_s: 1}\n"
)


@pytest.mark.parametrize("name", ["../escaped", "sub/room", ".."])
def test_demo_scene_name_that_is_a_path_is_refused(tmp_path, capsys, name):
    """The demo names its files after the scene: a scene file naming itself '../escaped'
    wrote escaped.h5 and escaped.erti.json outside the output folder."""
    scene = tmp_path / "scene.yaml"
    scene.write_text(f"name: {json.dumps(name)}\n" + SMALL_SCENE)
    out = tmp_path / "a" / "out"
    argv = ["demo", "--scene", str(scene), "--output-dir", str(out), "--quiet"]
    assert main([*argv, "--iterations", "5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: demo: the scene name") and err.count("\n") == 1, err
    assert "not a plain file name" in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["scene.yaml"]


@pytest.mark.parametrize("blocked", ["report.html", "room.glb", "figures", "figures/fit.png"])
def test_demo_outputs_are_checked_before_the_work(tmp_path, capsys, blocked):
    """An unusable output (here a folder where report.html, or a file where figures/,
    belongs) was found only after the simulation and the reconstruction, leaving the
    measurement and the result written; now nothing is written."""
    scene = tmp_path / "room.yaml"
    scene.write_text(SMALL_SCENE)
    out = tmp_path / "out"
    (out / blocked).parent.mkdir(parents=True, exist_ok=True)
    if blocked == "figures":
        (out / blocked).write_text("not a folder")
    else:
        (out / blocked).mkdir()
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    argv = ["demo", "--scene", str(scene), "--output-dir", str(out), "--quiet"]
    assert main([*argv, "--iterations", "5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1, err
    assert blocked.split("/")[0] in err
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
