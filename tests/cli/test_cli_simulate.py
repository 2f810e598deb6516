"""``erti simulate``: built-in scenes round-trip through HDF5; errors leave outputs alone."""

from __future__ import annotations

import numpy as np
import pytest

from erti.cli import main
from erti.io.read import read_measurement
from erti.simulate import builtin_scenes, load_scene, simulate


def test_list_prints_every_builtin(capsys):
    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == sorted(builtin_scenes())
    assert all(len(line.split()) > 2 for line in out)  # each with a description


@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_builtin_scene_round_trip(tmp_path, capsys, name):
    out = tmp_path / f"{name}.h5"
    assert main(["simulate", name, "-o", str(out), "--seed", "5"]) == 0
    summary = capsys.readouterr().out
    assert name in summary and str(out) in summary and "SNR" in summary
    back = read_measurement(out)
    scene, acq = load_scene(name)
    direct = simulate(scene, acq, rng=5)
    np.testing.assert_array_equal(back.counts, direct.counts)
    np.testing.assert_array_equal(back.spot_angles_rad, direct.spot_angles_rad)
    np.testing.assert_array_equal(back.irf, direct.irf)
    assert back.bin_width_s == direct.bin_width_s
    assert back.dwell_s == direct.dwell_s
    assert back.first_bin_s == direct.first_bin_s
    assert back.truth == scene
    assert back.provenance.format == direct.provenance.format == "simulated"
    # the CLI records the noise seed it used
    assert back.provenance.notes == direct.provenance.notes + "\nnoise seed: 5"


def test_scene_file_path(tmp_path, capsys):
    scene_file = tmp_path / "box.yaml"
    scene_file.write_text(
        "walls:\n  - {p0: [-1.0, 0.0], p1: [-1.0, 2.0], height_m: 2.5}\n"
        "  - {p0: [-1.0, 2.0], p1: [1.0, 2.0], height_m: 2.5}\n"
        "acquisition: {num_spots: 5, num_bins: 800}\n"
    )
    out = tmp_path / "box.h5"
    assert main(["simulate", str(scene_file), "-o", str(out), "--seed", "1"]) == 0
    back = read_measurement(out)
    assert back.counts.shape == (5, 800)
    assert back.truth.name == "box"


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "no_such_room", "-o", "{out}"],
        ["simulate", "{bad}", "-o", "{out}"],
        ["simulate", "staircase"],
        ["simulate", "-o", "{out}"],
    ],
)
def test_errors_are_one_line_and_leave_the_output_alone(tmp_path, capsys, argv):
    out = tmp_path / "existing.h5"
    out.write_bytes(b"precious bytes \x00\x01")
    bad = tmp_path / "bad.yaml"
    bad.write_text("walls: [{p0: [0, 1], p1: [0, 1], height_m: 1}]\n")
    argv = [a.format(out=out, bad=bad) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("erti: error: ") and err.count("\n") == 1
    assert out.read_bytes() == b"precious bytes \x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "existing.h5"]
