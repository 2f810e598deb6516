"""``erti plot``: writes the figures; bad input is one error line, exit 2, nothing touched."""

from __future__ import annotations

import json

import pytest

from erti.cli import main
from erti.io.reference2020 import read_reference_reconstruction


@pytest.fixture(scope="module")
def ref(data_dir):
    return read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")


def test_plot_without_measurement(ref, tmp_path, capsys):
    result = tmp_path / "result.json"
    data = ref.to_dict()
    data["input"] = ""  # no measurement to find
    result.write_text(json.dumps(data))
    out = tmp_path / "figs"
    assert main(["plot", str(result), "-o", str(out), "--svg"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["plan_view.png", "plan_view.svg", "scene_3d.png", "scene_3d.svg"]
    assert all(p.stat().st_size > 10_000 for p in out.iterdir())
    assert "wrote" in capsys.readouterr().out


def test_plot_uses_the_results_input(ref, tmp_path, data_dir):
    # The reference result's input is the staircase measurement beside it.
    result = tmp_path / "result.json"
    ref.save_json(result)
    out = tmp_path / "figs"
    assert main(["plot", str(result), "-o", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fit.png", "measurement.png", "plan_view.png", "scene_3d.png"]


def test_plot_bad_input_leaves_outputs(ref, tmp_path, capsys, data_dir):
    out = tmp_path / "figs"
    out.mkdir()
    keep = out / "plan_view.png"
    keep.write_bytes(b"old")
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({**ref.to_dict(), "format": "erti-measurement"}))
    good = tmp_path / "good.json"
    ref.save_json(good)
    cases = [
        [str(tmp_path / "missing.json")],
        [str(bad)],
        [str(wrong)],
        [str(good), "--measurement", str(tmp_path / "missing.mat")],
    ]
    for argv in cases:
        assert main(["plot", *argv, "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("erti: error: ") and err.count("\n") == 1, err
        assert keep.read_bytes() == b"old"
        assert sorted(p.name for p in out.iterdir()) == ["plan_view.png"]
