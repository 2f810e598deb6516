"""``erti info``: a sane summary for every real file, one-line errors for bad input."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from erti.cli import main
from erti.cli.info import fwhm_s, sparkline
from erti.io.hdf5 import write_measurement
from erti.measurement import Measurement, Provenance
from erti.scene import Ceiling, Cylinder, Scene, Wall

# stem -> (spots, bins) from the data README.
FILES = {
    **{
        f"{scene}_{d}s": (spots, 3124)
        for scene, spots in [
            ("empty_room", 45),
            ("big_empty_room", 73),
            ("board", 45),
            ("mannequin", 37),
            ("mannequins", 45),
            ("staircase", 45),
        ]
        for d in (10, 20, 30, 60)
    },
    **{
        f"synthetic_{n}": (49, 2000)
        for n in ("empty_room", "cylinder", "farT", "farT_cylinder", "verticalT")
    },
}


def _field(out: str, name: str) -> str:
    m = re.search(rf"^{name}\s+(.*)$", out, flags=re.MULTILINE)
    assert m, f"no {name!r} line in:\n{out}"
    return m.group(1)


@pytest.mark.parametrize("stem", sorted(FILES))
def test_info_on_every_real_file(data_dir, capsys, stem):
    spots, bins = FILES[stem]
    assert main(["info", str(data_dir / f"{stem}.mat")]) == 0
    out = capsys.readouterr().out
    assert _field(out, "spots").startswith(f"{spots},")
    assert _field(out, "wedges").startswith(f"{spots - 1},")
    assert _field(out, "bins").startswith(f"{bins} x 16 ps = {bins * 0.016:.2f} ns")
    assert "erti2020-mat" in _field(out, "format")
    # Counts per spot per second: about 4.5e4-5.5e4 for the real data (README: 5.7e4
    # for the staircase), recomputed independently of the printed total.
    per_s = float(re.search(r"([\d.e+]+) per spot per second", out).group(1))
    snr = re.search(r"min (-?[\d.]+) / median (-?[\d.]+) / max (-?[\d.]+)", out)
    lo, med, hi = (float(x) for x in snr.groups())
    assert lo <= med <= hi and hi > 5
    spark = re.search(r"^wedge SNR .*\n\s+(\S+)$", out, flags=re.MULTILINE).group(1)
    assert len(spark) == spots - 1 and set(spark) <= set("▁▂▃▄▅▆▇█")
    if stem.startswith("synthetic"):
        assert _field(out, "dwell").startswith("1 s")
        assert "FWHM 33" in _field(out, "irf")
        assert 1e5 < per_s < 1e7
    else:
        assert _field(out, "irf") == "none"
        assert 4.0e4 < per_s < 6.0e4
    assert ("warning" in out) == stem.startswith("mannequins_")


def test_info_on_hdf5_with_truth(tmp_path, capsys):
    meas = Measurement(
        counts=np.arange(3 * 50).reshape(3, 50),
        bin_width_s=64e-12,
        spot_angles_rad=np.array([-0.2, -1.0, -2.0]),
        dwell_s=5.0,
        first_bin_s=2e-9,
        irf=np.array([1.0, 2.0, 1.0]),
        truth=Scene(
            walls=(Wall((0, 1), (1, 1), 2.0), Wall((1, 1), (1, 3), 2.0)),
            cylinders=(Cylinder((0.5, 2.0), 0.2, 1.7),),
            ceiling=Ceiling(2.5),
        ),
        provenance=Provenance(source="simulated", format="simulated"),
    )
    path = tmp_path / "sim.h5"
    write_measurement(meas, path)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "2 walls, 1 cylinders, ceiling at 2.5 m" in _field(out, "truth")
    assert _field(out, "first bin").startswith("2.000 ns")
    assert _field(out, "bins").startswith("50 x 64 ps = 3.20 ns")
    assert _field(out, "dwell").startswith("5 s")
    # IRF [1, 2, 1] / 4 on 64 ps bins: half maximum crossed halfway, FWHM 2 bins.
    assert _field(out, "irf") == "3 samples, FWHM 128 ps"
    assert _field(out, "counts").startswith(f"{np.arange(150).sum():.4g} total")


def test_sparkline_and_fwhm():
    assert sparkline(np.array([0.0, 1.0, 2.0, 7.0])) == "▁▂▃█"
    assert sparkline(np.array([3.0, 3.0])) == "▅▅"
    assert fwhm_s(np.array([0.0, 1.0, 0.0]), 1.0) == pytest.approx(1.0)
    x = np.arange(-50, 51)
    g = np.exp(-0.5 * (x / 10.0) ** 2)
    assert fwhm_s(g, 1.0) == pytest.approx(2.3548 * 10, rel=1e-3)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing.mat", "no such file"),
        (lambda d: d, "is a directory"),
        (lambda d: (d / "t.txt", (d / "t.txt").write_text("hi"))[0], "not a .mat or HDF5"),
    ],
    ids=["missing", "directory", "text"],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, make, message):
    path = make(tmp_path)
    assert main(["info", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert err.startswith("erti: error: ") and message in err
    assert "\n" not in err


def test_reference_file_is_refused(data_dir, capsys):
    assert main(["info", str(data_dir / "reference_out_staircase_30s.mat")]) == 2
    assert "reconstruction result" in capsys.readouterr().err


def test_spot_span_option(data_dir, capsys):
    assert main(["info", str(data_dir / "board_10s.mat"), "--spot-span-rad", "1.5707963"]) == 0
    assert "down to 90.0 deg" in _field(capsys.readouterr().out, "wedges")
    assert main(["info", str(data_dir / "board_10s.mat"), "--spot-span-rad", "5"]) == 2
    assert "spot span must lie in [0.0873, pi]" in capsys.readouterr().err


def _erti_executable() -> str:
    exe = Path(sys.executable).with_name("erti")
    return str(exe) if exe.exists() else (shutil.which("erti") or "erti")


def test_installed_command_gives_no_traceback(tmp_path, data_dir):
    truncated = tmp_path / "cut.mat"
    truncated.write_bytes((data_dir / "staircase_10s.mat").read_bytes()[:5000])
    proc = subprocess.run(
        [_erti_executable(), "info", str(truncated)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("erti: error: ") and proc.stderr.count("\n") == 1
    # An ASCII-only stdout still gets a summary (ASCII sparkline), not a traceback.
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    ok = subprocess.run(
        [_erti_executable(), "info", str(data_dir / "staircase_10s.mat")],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert ok.returncode == 0 and "wedge SNR" in ok.stdout
    assert "Traceback" not in ok.stderr
