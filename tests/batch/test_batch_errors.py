"""Bad manifests and an unreachable scheduler: one line ``erti: error: ...``, exit 2,
nothing written over an earlier batch's files."""

from __future__ import annotations

import contextlib
import io
import socket
import time

import pytest
from batch_helpers import write_manifest

from erti.batch.manifest import Manifest, plan_runs, sweep_tag
from erti.cli import main
from erti.errors import ErtiError


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture()
def earlier(tmp_path):
    """An output folder holding an earlier batch's (stand-in) files."""
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    files = {out / "runs" / "x.s0.json": b'{"kept": 1}\n', out / "summary.csv": b"input\nx\n"}
    for path, data in files.items():
        path.write_bytes(data)
    return out, files


CASES = {
    "not YAML": ("inputs: [a.h5\nseeds: [0", "malformed YAML"),
    "duplicate key": ("inputs: ['{box}']\nseeds: [0]\nseeds: [1]\n", "duplicate key 'seeds'"),
    "recursive alias": ("inputs: &x ['{box}', *x]\n", "contains itself"),
    "not a mapping": ("- a.h5\n", "must be a mapping"),
    "no inputs": ("seeds: [0]\n", "'inputs' must list"),
    "empty inputs": ("inputs: []\n", "'inputs' must list"),
    "glob matching nothing": ("inputs: ['nothing_here/*.mat']\n", "matches no file"),
    "missing file": ("inputs: ['absent.h5']\n", "no such file"),
    "input is a folder": ("inputs: ['{folder}']\n", "is a folder, not a measurement file"),
    "unknown settings key": (
        "inputs: ['{box}']\nsettings: {{iteration: 10}}\n",
        "unknown setting 'iteration'",
    ),
    "impossible setting": ("inputs: ['{box}']\nsettings: {{chains: 0}}\n", "chains"),
    "negative seed": ("inputs: ['{box}']\nseeds: [0, -1]\n", "seeds must be integers >= 0"),
    "non-integer seed": ("inputs: ['{box}']\nseeds: [1.5]\n", "seeds must be integers"),
    "unknown top-level key": ("inputs: ['{box}']\nseed: [1]\n", "unknown key 'seed'"),
    "bad sweep value": ("inputs: ['{box}']\nsweep: {{iterations: [10, -3]}}\n", "iterations"),
    "unknown sweep key": ("inputs: ['{box}']\nsweep: {{nope: [1]}}\n", "unknown setting 'nope'"),
    "unknown dataset": ("inputs: ['erti2020:no_such_scene']\n", "unknown dataset"),
    "dataset glob matching nothing": ("inputs: ['erti2020:zzz_*']\n", "no dataset matches"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_manifest_is_one_line_and_touches_nothing(case, inputs, earlier, tmp_path):
    text, message = CASES[case]
    manifest = write_manifest(tmp_path, text.format(box=inputs / "box_a.h5", folder=inputs))
    out, files = earlier
    rc, stdout, stderr = _run(["batch", str(manifest), "-o", str(out)])
    assert rc == 2
    assert stderr.startswith("erti: error: ") and stderr.count("\n") == 1, stderr
    assert message in stderr
    assert "Traceback" not in stderr
    assert {p: p.read_bytes() for p in files} == files


def test_manifest_not_utf8_is_one_line(tmp_path):
    manifest = tmp_path / "m.yaml"
    manifest.write_bytes(b"inputs: ['\xff\xfe.h5']\n")
    rc, _, stderr = _run(["batch", str(manifest), "-o", str(tmp_path / "o")])
    assert rc == 2 and stderr.count("\n") == 1 and "not UTF-8 text" in stderr, stderr


def test_manifest_that_is_a_folder_is_one_line(tmp_path):
    rc, _, stderr = _run(["batch", str(tmp_path), "-o", str(tmp_path / "o")])
    assert rc == 2 and stderr.count("\n") == 1 and "is a directory" in stderr, stderr


def test_missing_manifest(tmp_path):
    rc, _, stderr = _run(["batch", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "o")])
    assert rc == 2 and "no such manifest file" in stderr


def test_unreachable_scheduler_fails_fast_in_one_line(inputs, earlier, tmp_path):
    with socket.socket() as s:  # a free port with nothing listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    manifest = write_manifest(tmp_path, f"inputs: ['{inputs}/box_a.h5']\n")
    out, files = earlier
    t0 = time.monotonic()
    rc, _, stderr = _run(
        ["batch", str(manifest), "-o", str(out), "--scheduler", f"tcp://127.0.0.1:{port}"]
    )
    elapsed = time.monotonic() - t0
    assert rc == 2
    assert stderr.startswith("erti: error: cannot reach the Dask scheduler")
    assert stderr.count("\n") == 1
    assert elapsed < 20  # the connection timeout is 5 s: no hang
    assert {p: p.read_bytes() for p in files} == files


def test_the_sweep_is_crossed_with_inputs_and_seeds(inputs):
    m = Manifest.from_mapping(
        {
            "inputs": ["box_*.h5"],
            "seeds": [0, 1],
            "settings": {"iterations": 20},
            "sweep": {"irf_fwhm_s": [1.0e-10, 1.25e-10], "chains": [1, 2]},
        },
        base_dir=inputs,
    )
    runs = plan_runs(m)
    assert len(runs) == 2 * 2 * 2 * 2
    names = {r.output_name for r in runs}
    assert len(names) == len(runs)
    assert "box_a.s1.irf_fwhm_s=1.25e-10,chains=2.json" in names
    for r in runs:
        s = r.settings
        assert s.iterations == 20
        assert (s.irf_fwhm_s, s.chains) == (r.sweep["irf_fwhm_s"], r.sweep["chains"])
    assert sweep_tag({}) == ""


def test_two_inputs_with_one_name_are_refused(inputs, tmp_path):
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "box_a.h5").write_bytes((inputs / "box_a.h5").read_bytes())
    m = Manifest.from_mapping({"inputs": [str(inputs / "box_a.h5"), str(other / "box_a.h5")]})
    with pytest.raises(ErtiError, match="same name"):
        plan_runs(m)


def test_dataset_names_and_patterns_expand():
    m = Manifest.from_mapping({"inputs": ["erti2020:*_60s", "erti2020:staircase_60s"]})
    scenes = ("big_empty_room", "board", "empty_room", "mannequin", "mannequins", "staircase")
    assert m.inputs == tuple(f"erti2020:{s}_60s" for s in scenes)  # sorted, no duplicate
    assert [r.output_name for r in plan_runs(m)][-1] == "staircase_60s.s0.json"
