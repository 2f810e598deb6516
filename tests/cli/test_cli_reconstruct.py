"""``erti reconstruct``: the result file, samples, config files, summary and user errors.

A small simulated room (9 spots, 1100 bins) keeps every run to a second or two.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from erti.cli import main
from erti.io.hdf5 import write_measurement
from erti.scene import Scene
from erti.simulate import Acquisition, simulate

ITERATIONS = "50"


def _box() -> Scene:
    return Scene.from_dict(
        {
            "name": "box",
            "walls": [
                {"p0": [-1.0, 0.0], "p1": [-1.0, 1.2], "height_m": 1.8},
                {"p0": [-1.0, 1.2], "p1": [1.2, 1.2], "height_m": 1.8},
                {"p0": [1.2, 1.2], "p1": [1.2, 0.0], "height_m": 1.8},
            ],
            "ceiling": {"height_m": 1.8, "albedo": 1.0},
        }
    )


@pytest.fixture(scope="module")
def box_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("input") / "box.h5"
    write_measurement(simulate(_box(), Acquisition(num_spots=9, num_bins=1100), rng=0), path)
    return path


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def full_run(box_file, tmp_path_factory):
    """One run with every output: (folder, rc, stdout, stderr)."""
    folder = tmp_path_factory.mktemp("full")
    rc, out, err = _run(
        [
            "reconstruct",
            str(box_file),
            "-o",
            str(folder / "out.json"),
            "--iterations",
            ITERATIONS,
            "--seed",
            "1",
            "--samples",
            str(folder / "samples.h5"),
            "--quiet",
        ]
    )
    return folder, rc, out, err


def test_result_json_has_the_documented_keys(box_file, full_run):
    folder, rc, _, err = full_run
    assert rc == 0, err
    d = json.loads((folder / "out.json").read_text())
    assert {
        "format",
        "version",
        "input",
        "frame",
        "wedges",
        "ceiling",
        "facets",
        "runtime_s",
        "settings",
    } <= set(d)
    assert d["format"] == "erti-reconstruction" and d["version"] == 1
    # the input is recorded so that it can be found again: absolute path and SHA-256
    assert d["input"] == str(box_file.resolve())
    assert d["input_sha256"] == hashlib.sha256(box_file.read_bytes()).hexdigest()
    assert isinstance(d["frame"], str) and d["frame"]
    assert len(d["wedges"]) == 8
    for w in d["wedges"]:
        assert {"index", "theta_min_rad", "theta_max_rad"} <= set(w)
        assert 0 <= w["theta_min_rad"] < w["theta_max_rad"] <= math.pi + 1e-12
    assert {"height_m", "albedo", "height_std_m"} <= set(d["ceiling"])
    assert abs(d["ceiling"]["height_m"] - 1.8) < 0.1
    assert d["facets"]
    for f in d["facets"]:
        assert {
            "wedge",
            "distance_m",
            "height_m",
            "albedo",
            "orientation_rad",
            "p0",
            "p1",
            "existence_probability",
            "std",
        } <= set(f)
        assert set(f["std"]) >= {"distance_m", "height_m", "albedo", "orientation_rad"}
        assert all(v >= 0 for v in f["std"].values())
        assert 0 <= f["existence_probability"] <= 1
    assert d["runtime_s"] > 0
    assert d["settings"]["seed"] == 1
    assert d["settings"]["iterations"] == int(ITERATIONS)
    assert d["settings"]["chains"] == 2  # the default


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_end_points_lie_on_the_wedge_rays_at_the_facet(full_run):
    """p0/p1 are where the facet's line crosses the wedge's bounding rays: their azimuths
    are theta_min/theta_max, the line's normal points along bisector + orientation, and
    the nearest point of the segment p0-p1 is ``distance_m`` from the edge base."""
    folder, rc, _, _ = full_run
    d = json.loads((folder / "out.json").read_text())
    wedges = {w["index"]: w for w in d["wedges"]}
    for f in d["facets"]:
        w = wedges[f["wedge"]]
        p0, p1 = np.array(f["p0"]), np.array(f["p1"])
        assert abs(_wrap(math.atan2(p0[1], p0[0]) - w["theta_min_rad"])) < 1e-9
        assert abs(_wrap(math.atan2(p1[1], p1[0]) - w["theta_max_rad"])) < 1e-9
        beta = 0.5 * (w["theta_min_rad"] + w["theta_max_rad"])
        normal = np.array(
            [math.cos(beta + f["orientation_rad"]), math.sin(beta + f["orientation_rad"])]
        )
        edge = p1 - p0
        assert abs(edge @ normal) < 1e-9 * max(1.0, float(np.linalg.norm(edge)))
        s = np.clip(-(p0 @ edge) / (edge @ edge), 0.0, 1.0)
        nearest = float(np.linalg.norm(p0 + s * edge))
        assert nearest == pytest.approx(f["distance_m"], rel=1e-9, abs=1e-12)


def test_summary_names_facets_ceiling_runtime_and_chain_agreement(full_run):
    folder, rc, out, _ = full_run
    d = json.loads((folder / "out.json").read_text())
    text = out.lower()
    assert f"{len(d['facets'])}" in text and "facets" in text
    assert "ceiling" in text and f"{d['ceiling']['height_m']:.2f}" in text
    assert "runtime" in text
    assert "r-hat" in text or "agreement" in text
    assert str(folder / "out.json") in out
    # the instrument terms, with the default interreflection tail's median amplitude
    rho = sorted(d["model"]["nuisance"]["posterior_mean"]["interreflection"])
    terms = next(line for line in out.splitlines() if line.startswith("terms:"))
    assert f"interreflection {rho[len(rho) // 2]:.2f}" in terms and "pedestal" in terms


def test_samples_file_holds_the_chains(full_run):
    h5py = pytest.importorskip("h5py")
    folder, rc, _, _ = full_run
    d = json.loads((folder / "out.json").read_text())
    indices = {w["index"] for w in d["wedges"]}
    with h5py.File(folder / "samples.h5", "r") as f:
        chains = sorted(k for k in f if k.startswith("chain_"))
        assert chains == ["chain_0", "chain_1"]
        for name in chains:
            g = f[name]
            offsets = g["offsets"][()]
            facets = g["facets"][()]
            wedge = g["wedge"][()]
            num = g["num_facets"][()]
            ceiling = g["ceiling"][()]
            lp = g["log_posterior"][()]
            assert offsets[0] == 0 and np.all(np.diff(offsets) >= 0)
            assert offsets[-1] == facets.shape[0] == wedge.shape[0]
            assert facets.shape[1] == 4
            assert num.shape == lp.shape == (offsets.size - 1,) and ceiling.shape == (num.size, 2)
            assert num.size >= 4
            np.testing.assert_array_equal(np.diff(offsets), num)
            assert set(wedge.tolist()) <= indices
            assert np.all(np.isfinite(lp)) and np.all(facets[:, 0] > 0)
            # heights capped at each sample's ceiling
            sample = np.repeat(np.arange(num.size), num)
            assert np.all(facets[:, 1] <= ceiling[sample, 0] + 1e-12)


@pytest.mark.parametrize("suffix", [".yaml", ".toml"])
def test_config_file(box_file, tmp_path, suffix):
    config = tmp_path / f"settings{suffix}"
    if suffix == ".yaml":
        config.write_text(
            "iterations: 20\nchains: 1\nhard_core_m: 0.5\nmove_weights: {mark: 0.5}\n"
        )
    else:
        config.write_text(
            "iterations = 20\nchains = 1\nhard_core_m = 0.5\n[move_weights]\nmark = 0.5\n"
        )
    out = tmp_path / "out.json"
    rc, _, err = _run(
        ["reconstruct", str(box_file), "-o", str(out), "--config", str(config), "--quiet"]
    )
    assert rc == 0, err
    s = json.loads(out.read_text())["settings"]
    assert (s["iterations"], s["chains"], s["hard_core_m"]) == (20, 1, 0.5)
    assert s["move_weights"]["mark"] == 0.5 and s["move_weights"]["shift"] > 0  # merged
    # the command line overrides the file
    rc, _, err = _run(
        [
            "reconstruct",
            str(box_file),
            "-o",
            str(out),
            "--config",
            str(config),
            "--iterations",
            "16",
            "--quiet",
        ]
    )
    assert rc == 0, err
    s = json.loads(out.read_text())["settings"]
    assert (s["iterations"], s["chains"]) == (16, 1)


def _one_line_error(rc: int, err: str) -> None:
    assert rc == 2
    assert err.startswith("erti: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err


PRECIOUS = b'{"precious": true}\n'


@pytest.mark.parametrize(
    "name, text, words",
    [
        ("unknown.yaml", "iterations: 20\nwarp_speed: 9\n", "warp_speed"),
        ("unknown_move.yaml", "move_weights: {teleport: 1.0}\n", "teleport"),
        ("malformed.yaml", "iterations: [20\nchains: 1\n", "malformed"),
        ("malformed.toml", "iterations = = 20\n", "malformed"),
        ("wrong_type.yaml", "iterations: many\n", "iterations"),
        ("wrong_type.toml", 'chains = "two"\n', "chains"),
        ("bad_value.yaml", "likelihood: poisson\n", "likelihood"),
        ("list.yaml", "- iterations\n- 20\n", "mapping"),
        ("settings.ini", "iterations=20\n", "config"),
    ],
)
def test_bad_config_is_one_line_and_writes_nothing(box_file, tmp_path, name, text, words):
    config = tmp_path / name
    config.write_text(text)
    out = tmp_path / "out.json"
    out.write_bytes(PRECIOUS)
    argv = ["reconstruct", str(box_file), "-o", str(out), "--config", str(config)]
    rc, _, err = _run(argv + ["--samples", str(tmp_path / "s.h5"), "--quiet"])
    _one_line_error(rc, err)
    assert words in err
    assert name in err
    assert out.read_bytes() == PRECIOUS
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "out.json"])


def test_missing_config_file(box_file, tmp_path):
    rc, _, err = _run(
        [
            "reconstruct",
            str(box_file),
            "-o",
            str(tmp_path / "o.json"),
            "--config",
            str(tmp_path / "no.yaml"),
        ]
    )
    _one_line_error(rc, err)
    assert "no.yaml" in err
    assert list(tmp_path.iterdir()) == []


def _input_error(tmp_path: Path, input_path: Path) -> str:
    out = tmp_path / "out.json"
    out.write_bytes(PRECIOUS)
    before = sorted(p.name for p in tmp_path.iterdir())
    rc, _, err = _run(
        [
            "reconstruct",
            str(input_path),
            "-o",
            str(out),
            "--samples",
            str(tmp_path / "s.h5"),
            "--quiet",
        ]
    )
    _one_line_error(rc, err)
    assert out.read_bytes() == PRECIOUS
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    return err


def test_missing_input(tmp_path):
    err = _input_error(tmp_path, tmp_path / "nothing_here.h5")
    assert "nothing_here.h5" in err


def test_text_file_as_input(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("this is not a measurement\n")
    err = _input_error(tmp_path, text)
    assert "notes.txt" in err


def test_authors_reconstruction_as_input(tmp_path, data_dir):
    err = _input_error(tmp_path, data_dir / "reference_out_staircase_30s.mat")
    assert "reference_out_staircase_30s.mat" in err


@pytest.mark.parametrize(
    "option, value",
    [("--iterations", "0"), ("--chains", "0"), ("--iterations", "-5"), ("--iterations", "0e3")],
)
def test_zero_iterations_or_chains(box_file, tmp_path, option, value):
    out = tmp_path / "out.json"
    out.write_bytes(PRECIOUS)
    rc, _, err = _run(["reconstruct", str(box_file), "-o", str(out), option, value, "--quiet"])
    _one_line_error(rc, err)
    assert option.lstrip("-") in err
    assert out.read_bytes() == PRECIOUS


def test_missing_output_folder(box_file, tmp_path):
    rc, _, err = _run(
        ["reconstruct", str(box_file), "-o", str(tmp_path / "no" / "out.json"), "--quiet"]
    )
    _one_line_error(rc, err)
    assert list(tmp_path.iterdir()) == []


def test_very_short_run_still_writes_strict_json(box_file, tmp_path):
    """16 moves per wedge: 2 chains of 4 samples, R-hat and ESS barely defined (or not),
    the file stays valid JSON."""
    out = tmp_path / "out.json"
    rc, stdout, err = _run(
        ["reconstruct", str(box_file), "-o", str(out), "--iterations", "16", "--quiet"]
    )
    assert rc == 0, err
    json.loads(out.read_text(), parse_constant=pytest.fail)
    assert "r-hat" in stdout.lower() and "ess" in stdout.lower()


def test_one_chain_says_r_hat_is_not_computed(box_file, tmp_path):
    """R-hat compares chains: with one it is not computed, which is not poor agreement.
    (The counts written as integral floats, 4e1 and 1.0, are the integers.)"""
    out = tmp_path / "out.json"
    rc, stdout, err = _run(
        ["reconstruct", str(box_file), "-o", str(out), "--iterations", "4e1", "--chains", "1.0"]
    )
    assert rc == 0, err
    assert "1 chain x 40 moves" in stdout
    assert "max R-hat not computed (one chain, nothing to compare)" in stdout
    assert "poor agreement" not in stdout and "nan" not in stdout.lower()


def test_budget_too_small_for_ess_is_an_error(box_file, tmp_path):
    """Two moves per wedge leave one sample per chain: no ESS can be estimated."""
    out = tmp_path / "out.json"
    rc, _, err = _run(["reconstruct", str(box_file), "-o", str(out), "--iterations", "2"])
    _one_line_error(rc, err)
    assert "effective sample size" in err and not out.exists()


def test_unknown_preset(box_file, tmp_path):
    rc, _, err = _run(
        ["reconstruct", str(box_file), "-o", str(tmp_path / "o.json"), "--preset", "turbo"]
    )
    _one_line_error(rc, err)
    assert "turbo" in err and "fast" in err


@pytest.mark.parametrize(
    "text, key",
    [
        ("tempering_rungs: 0\n", "tempering_rungs"),
        ("tempering_rungs: 17\n", "tempering_rungs"),
        ("tempering_rungs: -2\n", "tempering_rungs"),
        ("tempering_max_temperature: 0.5\n", "tempering_max_temperature"),
        ("tempered_wedge_rungs: 0\n", "tempered_wedge_rungs"),
        ("tempered_wedge_steps: 0\n", "tempered_wedge_steps"),
        ("tempered_wedge_max_temperature: 1\n", "tempered_wedge_max_temperature"),
        ("tempered_wedge_shift_std_m: -0.1\n", "tempered_wedge_shift_std_m"),
        ("likelihood: skellam\nmove_weights: {tempered_wedge: 0.1}\n", "tempered_wedge"),
        ("chains: 65\n", "chains"),
        ("chains: -1\n", "chains"),
    ],
)
def test_impossible_ladder_or_chain_count(box_file, tmp_path, text, key):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    rc, _, err = _run(
        ["reconstruct", str(box_file), "-o", str(tmp_path / "o.json"), "--config", str(cfg)]
    )
    _one_line_error(rc, err)
    assert key in err


def test_fast_preset_runs_and_records_its_settings(box_file, tmp_path):
    out = tmp_path / "out.json"
    rc, _, err = _run(["reconstruct", str(box_file), "-o", str(out), "--preset", "fast", "--quiet"])
    assert rc == 0, err
    from erti.inference.settings import PRESETS

    settings = json.loads(out.read_text())["settings"]
    for key, value in PRESETS["fast"].items():
        assert settings[key] == value


def _erti_executable() -> str:
    exe = Path(sys.executable).parent / "erti"
    return str(exe) if exe.exists() else (shutil.which("erti") or pytest.fail("no erti script"))


def test_installed_command(box_file, tmp_path):
    out = tmp_path / "out.json"
    done = subprocess.run(
        [
            _erti_executable(),
            "reconstruct",
            str(box_file),
            "-o",
            str(out),
            "--iterations",
            "20",
            "--chains",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    d = json.loads(out.read_text())
    assert d["format"] == "erti-reconstruction" and d["facets"]
    assert "facets" in done.stdout and "ceiling" in done.stdout
    bad = subprocess.run(
        [_erti_executable(), "reconstruct", str(tmp_path / "missing.h5"), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2
    assert bad.stderr.startswith("erti: error: ") and bad.stderr.count("\n") == 1
    assert json.loads(out.read_text()) == d


def _children(pid: int) -> list[int]:
    """Child process ids of ``pid`` (Linux /proc)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_stops_the_workers_and_keeps_the_outputs(box_file, tmp_path, sig, code):
    """A signal to the main process while the chains run: workers stopped, the existing
    output untouched, no partial file, exit 130 (SIGINT) or 143 (SIGTERM), one line."""
    import os
    import signal
    import time

    out = tmp_path / "out.json"
    out.write_bytes(PRECIOUS)
    proc = subprocess.Popen(
        [
            _erti_executable(),
            "reconstruct",
            str(box_file),
            "-o",
            str(out),
            "--iterations",
            "200000",
            "--chains",
            "2",
            "--samples",
            str(tmp_path / "s.h5"),
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            workers = [c for c in _children(proc.pid) if _alive(c)]
        assert len(workers) >= 2, "the chain workers never started"
        time.sleep(1.0)  # the workers are sampling
        os.kill(proc.pid, getattr(signal, sig))
        # generous: the shared test machine may be loaded; the stop itself is immediate
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("erti: "), stderr
    assert not any(_alive(w) for w in workers)
    assert out.read_bytes() == PRECIOUS
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_dataset_name_gives_a_plain_default_output_name(data_dir, tmp_path, monkeypatch):
    # ``erti reconstruct erti2020:NAME`` without -o writes NAME.erti.json (no colon in it)
    monkeypatch.setenv("ERTI_DATA", str(data_dir))
    monkeypatch.chdir(tmp_path)
    rc, _, err = _run(
        ["reconstruct", "erti2020:staircase_10s", "--iterations", "16", "--chains", "1", "--quiet"]
    )
    assert rc == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["staircase_10s.erti.json"]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_sigterm_handler_ends_a_forked_child_quietly(tmp_path):
    """The command's SIGTERM handler raises only in the process that installed it: a
    chain worker forked with it and terminated before resetting SIGTERM (when another
    worker failed at once) exits 143 without a traceback of the parent's exception."""
    script = tmp_path / "child.py"
    script.write_text(
        "import multiprocessing as mp, os, signal, sys, time\n"
        "from erti.cli.reconstruct import _terminated_handler\n"
        "def sleep():\n"
        "    time.sleep(30)\n"
        "if __name__ == '__main__':\n"
        "    signal.signal(signal.SIGTERM, _terminated_handler(os.getpid()))\n"
        "    p = mp.get_context('fork').Process(target=sleep)\n"
        "    p.start()\n"
        "    time.sleep(0.5)\n"
        "    p.terminate()\n"
        "    p.join(10)\n"
        "    print(p.exitcode)\n"
    )
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "143"
    assert "Traceback" not in res.stderr, res.stderr
