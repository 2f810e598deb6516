"""No output is lost: outputs are checked before the work, inputs are never overwritten;
seeds, help texts and the result's record of its input."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from erti.cli import build_parser, main
from erti.io.hdf5 import write_measurement
from erti.io.read import read_measurement

REPO = Path(__file__).resolve().parents[2]


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def _one_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("erti: error: "), err
    return lines[0]


def _unchanged(folder: Path):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.mark.parametrize(
    "extra, words",
    [
        (["-o", "{m}"], "is the input file"),
        (["-o", "{d}/out.json", "--samples", "{d}/out.json"], "name the same file"),
        (["-o", "{d}/out.json", "--report", "{d}/out.json"], "name the same file"),
        (["-o", "{d}/out.json", "--report", "{d}"], "is a directory"),
        (["-o", "{d}"], "is a directory"),
        (["-o", "{d}/nowhere/out.json"], "does not exist"),
        (["--seed", "-1"], "invalid seed -1"),
    ],
)
def test_reconstruct_refuses_before_any_work(meas_file, extra, words):
    folder = meas_file.parent
    before = _unchanged(folder)
    argv = ["reconstruct", str(meas_file), "--quiet"]
    argv += [a.format(m=meas_file, d=folder) for a in extra]
    rc, out, err = _run(argv)
    assert rc == 2 and words in _one_line(err) and out == ""
    assert _unchanged(folder) == before


def test_simulate_does_not_overwrite_its_scene(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("walls: [{p0: [-1, 0.5], p1: [1, 0.5], height_m: 1}]\n")
    rc, _, err = _run(["simulate", str(scene), "-o", str(scene)])
    assert rc == 2 and "is the input file" in _one_line(err)
    assert scene.read_text().startswith("walls:")


def test_simulate_states_and_records_its_seed(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text(
        "walls: [{p0: [-1, 0.5], p1: [1, 0.5], height_m: 1}]\n"
        "acquisition: {num_spots: 3, num_bins: 200}\n"
    )
    rc, out, _ = _run(["simulate", str(scene), "-o", str(tmp_path / "a.h5")])
    assert rc == 0
    seed = int(next(line for line in out.splitlines() if line.startswith("seed:")).split()[1])
    notes = read_measurement(tmp_path / "a.h5").provenance.notes
    assert f"noise seed: {seed}" in notes
    # the recorded seed reproduces the counts
    assert _run(["simulate", str(scene), "-o", str(tmp_path / "b.h5"), "--seed", str(seed)])[0] == 0
    np.testing.assert_array_equal(
        read_measurement(tmp_path / "a.h5").counts, read_measurement(tmp_path / "b.h5").counts
    )
    help_text = _subparser("simulate").format_help()
    assert "default: a fresh random seed" in " ".join(help_text.split())


def _subparser(name: str):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sub.choices[name]


def test_help_texts():
    report = _subparser("report")
    assert report.description and "self-contained" in report.description
    for name in ("report", "export"):
        out = next(a for a in _subparser(name)._actions if "-o" in a.option_strings)
        assert out.help
    config = next(a for a in _subparser("reconstruct")._actions if a.dest == "config")
    cited = [w for w in config.help.replace(")", " ").split() if w.startswith("docs/")]
    assert cited and all((REPO / w).is_file() for w in cited)


def test_usage_errors_are_one_line():
    rc, _, err = _run(["reconstruct", "--no-such-option"])
    assert _one_line(err) == (
        "erti: error: erti reconstruct: unrecognized arguments: --no-such-option "
        "(see erti reconstruct --help)"
    )
    assert rc == 2
    rc, _, err = _run(["--no-such-option"])
    assert rc == 2
    want = "erti: error: unrecognized arguments: --no-such-option (see erti --help)"
    assert _one_line(err) == want
    rc, _, err = _run(["data", "list", "--no-such-option"])
    assert rc == 2 and _one_line(err).startswith("erti: error: erti data list: unrecognized")
    rc, _, err = _run(["frobnicate"])
    assert rc == 2 and "invalid choice" in _one_line(err)


def test_result_records_the_input_path_and_hash(meas_file, tmp_path):
    out = tmp_path / "r.json"
    rc, _, err = _run(["reconstruct", str(meas_file), "-o", str(out), "--iterations", "20",
                       "--chains", "1", "--quiet"])  # fmt: skip
    assert rc == 0, err
    d = json.loads(out.read_text())
    assert d["input"] == str(meas_file.resolve())
    assert d["input_sha256"] == hashlib.sha256(meas_file.read_bytes()).hexdigest()

    # plot finds it by its recorded path and draws all four figures
    rc, stdout, err = _run(["plot", str(out), "-o", str(tmp_path / "fig")])
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == [
        "fit.png", "measurement.png", "plan_view.png", "scene_3d.png",
    ]  # fmt: skip

    # another file under that name is not used; the skipped figures are named
    meas = read_measurement(meas_file)
    write_measurement(meas.replace(counts=meas.counts + 1), meas_file)
    rc, stdout, err = _run(["plot", str(out), "-o", str(tmp_path / "fig2")])
    assert rc == 0
    assert "SHA-256 differs" in err and "skipped fit.png, measurement.png" in err
    assert sorted(p.name for p in (tmp_path / "fig2").iterdir()) == [
        "plan_view.png", "scene_3d.png",
    ]  # fmt: skip
    # an explicit --measurement that does not match is used, with a warning
    rc, _, err = _run(
        ["plot", str(out), "-o", str(tmp_path / "fig3"), "--measurement", str(meas_file)]
    )
    assert rc == 0 and "erti: warning:" in err and "not the measurement" in err


def test_reconstruct_checks_the_memory_budget_before_sampling(meas_file, monkeypatch):
    # reading the 4 x 300 counts needs ~11 kB; the samples alone of 2 chains x 2 levels x
    # 751 samples x 3 wedges x 64 bytes are ~577 kB: a budget of 100 kB lets the file be
    # read and refuses the reconstruction
    monkeypatch.setenv("ERTI_MEMORY_BUDGET_GIB", str(100_000 / 1024**3))
    folder = meas_file.parent
    before = _unchanged(folder)
    rc, _, err = _run(["reconstruct", str(meas_file), "-o", str(folder / "r.json"), "--quiet"])
    assert rc == 2 and "memory budget of 97.7 KiB" in _one_line(err)
    assert _unchanged(folder) == before


@pytest.mark.parametrize(
    "argv",
    [
        ["convert", "{m}", "--to", "erti", "-o", "{m}"],
        ["convert", "{m}", "--to", "tal", "-o", "{d}"],
        ["live", "--replay", "{m}", "-o", "{m}"],
    ],
)
def test_convert_and_live_do_not_overwrite_their_input(meas_file, argv):
    folder = meas_file.parent
    before = _unchanged(folder)
    rc, _, err = _run([a.format(m=meas_file, d=folder) for a in argv])
    assert rc == 2 and ("is the input file" in err or "is a directory" in err), err
    _one_line(err)
    assert _unchanged(folder) == before


@pytest.mark.parametrize(
    "argv",
    [
        ["convert", "erti2020:board_10s", "--to", "erti", "-o", "{f}"],
        ["convert", "erti2020:board_10s", "--to", "tal", "-o", "{f}"],
        ["reconstruct", "erti2020:board_10s", "-o", "{f}", "--quiet"],
        ["reconstruct", "erti2020:board_10s", "--samples", "{f}", "--quiet"],
        ["live", "--replay", "erti2020:board_10s", "-o", "{f}", "--quiet"],
    ],
)
@pytest.mark.parametrize("where", ["local", "cache"])
def test_a_dataset_name_input_is_not_overwritten(data_dir, tmp_path, monkeypatch, argv, where):
    """An input given by name (erti2020:NAME) was compared with the outputs as the text
    'erti2020:...', so '-o' naming the very file it resolves to (a writable $ERTI_DATA
    copy, or its place in the download cache) replaced the measurement with the output."""
    import shutil

    local, cache = tmp_path / "data", tmp_path / "cache"
    local.mkdir()
    cache.mkdir()
    monkeypatch.setenv("ERTI_DATA", str(local))
    monkeypatch.setenv("ERTI_DATA_CACHE", str(cache))
    monkeypatch.setenv("ERTI_DATA_URL", "http://127.0.0.1:9/")  # no download here
    target = (local if where == "local" else cache) / "board_10s.mat"
    shutil.copyfile(data_dir / "board_10s.mat", target)
    before = target.read_bytes()
    monkeypatch.chdir(tmp_path)
    rc, _, err = _run([a.format(f=target) for a in argv])
    line = _one_line(err)
    assert rc == 2 and "is the input file" in line and "erti2020:board_10s" in line, err
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache", "data"]  # nothing else


def _refused_in_an_empty_folder(argv, meas_file, tmp_path, monkeypatch) -> str:
    """Run ``argv`` ({m}: a measurement, {r}: a result file) in an empty working folder;
    it must fail with exit 2 and one error line, writing nothing there. The line."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    result = tmp_path / "r.json"
    result.write_text("{}")
    rc, _, err = _run([a.format(m=meas_file, r=result) for a in argv])
    assert rc == 2, err
    assert list(work.iterdir()) == []
    return _one_line(err)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "staircase", "-o", ""],
        ["reconstruct", "{m}", "-o", "", "--quiet"],
        ["reconstruct", "{m}", "-o", "r.json", "--config", "", "--quiet"],
        ["reconstruct", "{m}", "-o", "r.json", "--samples", " ", "--quiet"],
        ["reconstruct", "{m}", "-o", "r.json", "--report", "", "--quiet"],
        ["plot", "{r}", "-o", ""],
        ["plot", "{r}", "-o", "figs", "--measurement", ""],
        ["report", "{r}", "-o", ""],
        ["export", "{r}", "-o", ""],
        ["convert", "{m}", "--to", "erti", "-o", ""],
        ["live", "--replay", "{m}", "-o", ""],
        ["live", "--replay", "", "-o", "l.json"],
        ["live", "--replay", "{m}", "-o", "l.json", "--config", ""],
        ["batch", "{r}", "-o", ""],
        ["demo", "--output-dir", ""],
    ],
)
def test_an_empty_path_is_refused(meas_file, tmp_path, monkeypatch, argv):
    """'-o "$OUT"' with OUT unset: reconstruct took -o '' (and --config '') as not given,
    plot and demo wrote their files into the current folder; the others said '-o .: is a
    directory'. An empty path is now a usage error, before any work."""
    assert "empty path" in _refused_in_an_empty_folder(argv, meas_file, tmp_path, monkeypatch)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "staircase", "-o", "out.h5/"],
        ["reconstruct", "{m}", "-o", "r.json/", "--quiet"],
        ["reconstruct", "{m}", "-o", "r.json", "--samples", "s.h5/", "--quiet"],
        ["report", "{r}", "-o", "r.html/"],
        ["export", "{r}", "-o", "room.ply/"],
        ["convert", "{m}", "--to", "erti", "-o", "m2.h5/"],
        ["live", "--replay", "{m}", "-o", "l.json/"],
    ],
)
def test_an_output_file_written_as_a_folder_is_refused(meas_file, tmp_path, monkeypatch, argv):
    """Path() drops a trailing slash, so '-o out.h5/' (a folder to the shell, to cp and to
    the user) was written as the file out.h5."""
    line = _refused_in_an_empty_folder(argv, meas_file, tmp_path, monkeypatch)
    assert "ends with '/', a folder" in line


def test_a_line_break_in_a_message_is_written_as_backslash_n(tmp_path, meas_file):
    """A file name (or a name stored in a file) with a line break made a two-line error."""
    rc, _, err = _run(["info", str(tmp_path / "no\nsuch.mat")])
    assert rc == 2 and "no\\nsuch.mat: no such file" in _one_line(err)
    rc, _, err = _run(["info", str(meas_file), "x\r\ny"])
    assert rc == 2 and "unrecognized arguments: x\\r\\ny" in _one_line(err)
    import h5py

    with h5py.File(meas_file, "a") as f:  # the stored source prefixes later messages
        f["provenance"].attrs["source"] = "first\nsecond"
        counts = f["counts"][()]
        del f["counts"]
        f["counts"] = counts[:, :1]  # 1 bin: too few to rebin
    rc, _, err = _run(["reconstruct", str(meas_file), "-o", str(tmp_path / "r.json"), "--quiet"])
    assert rc == 2 and "first\\nsecond: " in _one_line(err)


@pytest.mark.parametrize("blocked", ["scene_3d.png", "fit.png", "measurement.png"])
def test_plot_checks_every_figure_before_writing_any(data_dir, tmp_path, blocked):
    """plot's up-front check named every figure under one key, so only the last one
    (measurement.png) was checked: a folder at fit.png was found after scene_3d.png and
    plan_view.png had been written."""
    out = tmp_path / "figs"
    out.mkdir()
    (out / blocked).mkdir()
    ref = data_dir / "reference_out_staircase_30s.mat"
    rc, _, err = _run(
        ["plot", str(ref), "-o", str(out), "--measurement", str(data_dir / "staircase_30s.mat")]
    )
    assert rc == 2 and f"{blocked}: is a directory" in _one_line(err)
    assert sorted(p.name for p in out.iterdir()) == [blocked]
