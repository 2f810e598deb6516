"""Resource limits and hostile inputs of the readers: refused before allocation, one line.

Expected figures are computed here from the declared shapes (bytes = elements x (item
size + 8 for the int64 copy of the counts)), not taken from the code under test.
"""

from __future__ import annotations

import os
import struct
import time

import h5py
import numpy as np
import pytest
import scipy.io

from erti.errors import ErtiError
from erti.io.hdf5 import read_hdf5, write_measurement
from erti.io.mat import read_mat
from erti.io.read import read_measurement
from erti.io.structured import parse_json, parse_yaml
from erti.limits import check_memory, format_bytes, memory_budget_bytes, short_repr
from erti.measurement import Measurement, default_spot_angles_rad


def _mat(path, **over):
    d = {"Y": np.ones((5, 300), np.uint16), "binRes": 16e-12, "dwellSeconds": 10.0}
    d.update(over)
    scipy.io.savemat(path, {k: v for k, v in d.items() if v is not None})
    return path


def _meas(**over) -> Measurement:
    fields = dict(
        counts=np.ones((5, 300), dtype=np.int64),
        bin_width_s=16e-12,
        spot_angles_rad=default_spot_angles_rad(5),
        dwell_s=10.0,
    )
    fields.update(over)
    return Measurement(**fields)


# --- the budget -----------------------------------------------------------------------
def test_budget_default_and_environment(monkeypatch):
    monkeypatch.delenv("ERTI_MEMORY_BUDGET_GIB", raising=False)
    assert memory_budget_bytes() == 4 * 1024**3
    monkeypatch.setenv("ERTI_MEMORY_BUDGET_GIB", "0.5")
    assert memory_budget_bytes() == 512 * 1024**2
    for bad in ("-1", "0", "lots", "nan", "inf"):
        monkeypatch.setenv("ERTI_MEMORY_BUDGET_GIB", bad)
        with pytest.raises(ErtiError, match="ERTI_MEMORY_BUDGET_GIB"):
            memory_budget_bytes()


def test_check_memory_message_has_the_figures(monkeypatch):
    monkeypatch.delenv("ERTI_MEMORY_BUDGET_GIB", raising=False)
    check_memory(4 * 1024**3, "exactly the budget", "x")  # allowed
    with pytest.raises(ErtiError) as info:
        check_memory(9 * 1024**3, "a big array", "f.mat")
    assert str(info.value) == (
        "f.mat: a big array would need 9.0 GiB, more than the memory budget of 4.0 GiB "
        "(set ERTI_MEMORY_BUDGET_GIB to change it)"
    )
    assert format_bytes(1536) == "1.5 KiB"


def test_mat_declaring_a_huge_array_is_refused_before_loading(tmp_path):
    path = _mat(tmp_path / "m.mat")
    data = bytearray(path.read_bytes())
    # first variable Y: tag (8 bytes), array flags (16), dimensions tag (8), then dims
    assert struct.unpack("<ii", data[160:168]) == (5, 300)
    data[160:168] = struct.pack("<ii", 100_000, 300_000)
    path.write_bytes(data)
    assert path.stat().st_size < 10_000
    gib = 100_000 * 300_000 * (2 + 8) / 1024**3
    start = time.perf_counter()
    with pytest.raises(ErtiError) as info:
        read_measurement(path)
    assert time.perf_counter() - start < 5
    message = str(info.value)
    assert "variable 'Y' (100000 x 300000 uint16)" in message
    assert f"{gib:.1f} GiB" in message and "memory budget of 4.0 GiB" in message


def test_hdf5_declaring_a_huge_dataset_is_refused(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_meas(), path)
    with h5py.File(path, "a") as f:
        del f["counts"]
        f.create_dataset("counts", shape=(40_000, 1_000_000), dtype=np.uint16, chunks=(1, 1000))
    assert path.stat().st_size < 100_000
    gib = 40_000 * 1_000_000 * (2 + 8) / 1024**3
    with pytest.raises(ErtiError, match=rf"dataset 'counts' .* {gib:.1f} GiB"):
        read_hdf5(path)


def test_budget_is_configurable(tmp_path, monkeypatch):
    path = _mat(tmp_path / "m.mat", Y=np.ones((5, 3000), np.uint16))
    monkeypatch.setenv("ERTI_MEMORY_BUDGET_GIB", str(100_000 / 1024**3))  # 100 kB
    with pytest.raises(ErtiError, match="memory budget of 97.7 KiB"):
        read_mat(path)
    monkeypatch.delenv("ERTI_MEMORY_BUDGET_GIB")
    assert read_mat(path).counts.shape == (5, 3000)


# --- .mat contents ----------------------------------------------------------------------
@pytest.mark.parametrize("bin_res", [1.0, 1e-30])
def test_implausible_bin_width(tmp_path, bin_res):
    with pytest.raises(ErtiError, match="is not a histogram bin width"):
        read_mat(_mat(tmp_path / "m.mat", binRes=bin_res))


def test_transposed_y_is_recognised_from_the_file(tmp_path):
    counts = np.arange(45 * 3124, dtype=np.uint16).reshape(45, 3124)
    meas = read_mat(_mat(tmp_path / "m.mat", Y=counts.T.copy()))
    assert meas.counts.shape == (45, 3124)
    np.testing.assert_array_equal(meas.counts, counts)
    assert "other way round" in meas.provenance.notes


def test_histdata_stored_spots_by_bins_is_recognised(tmp_path):
    counts = np.arange(37 * 3124, dtype=np.uint16).reshape(37, 3124)
    meas = read_mat(_mat(tmp_path / "m.mat", Y=None, histData=counts))
    np.testing.assert_array_equal(meas.counts, counts)


def test_ambiguous_layout_is_refused(tmp_path):
    with pytest.raises(ErtiError, match=r"cannot tell spots from bins in 'Y' \(100 x 150"):
        read_mat(_mat(tmp_path / "m.mat", Y=np.ones((100, 150), np.uint16)))


def test_both_counts_variables_are_refused(tmp_path):
    y = np.ones((5, 300), np.uint16)
    with pytest.raises(ErtiError, match="both 'Y' and 'histData'"):
        read_mat(_mat(tmp_path / "m.mat", Y=y, histData=y.T.copy()))


def test_logical_counts_are_refused(tmp_path):
    with pytest.raises(ErtiError, match="logical"):
        read_mat(_mat(tmp_path / "m.mat", Y=np.ones((5, 300), bool)))


def test_counts_near_int64_overflow_are_refused(tmp_path):
    y = np.full((5, 300), 2**62, dtype=np.int64)
    with pytest.raises(ErtiError, match="add up to"):
        read_mat(_mat(tmp_path / "m.mat", Y=y))


def test_irf_of_two_million_samples_is_refused_quickly():
    start = time.perf_counter()
    with pytest.raises(ErtiError, match="irf has 2000001 samples"):
        _meas(irf=np.ones(2_000_001))
    assert time.perf_counter() - start < 5


# --- HDF5 attributes and links ----------------------------------------------------------
def _h5(tmp_path, change):
    path = tmp_path / "m.h5"
    write_measurement(_meas(first_bin_s=None), path)
    with h5py.File(path, "a") as f:
        change(f, tmp_path)
    return path


def test_fractional_format_version_is_refused(tmp_path):
    path = _h5(tmp_path, lambda f, _: f.attrs.__setitem__("format_version", 1.7))
    with pytest.raises(ErtiError, match="format_version attribute must be an integer"):
        read_hdf5(path)


@pytest.mark.parametrize("value", ["false", 0, 1])
def test_first_bin_known_must_be_a_boolean(tmp_path, value):
    path = _h5(tmp_path, lambda f, _: f.attrs.__setitem__("first_bin_known", value))
    with pytest.raises(ErtiError, match="first_bin_known' must be a boolean"):
        read_hdf5(path)


def test_external_link_is_not_followed(tmp_path):
    def link(f, folder):
        with h5py.File(folder / "elsewhere.h5", "w") as g:
            g.create_dataset("c", data=f["counts"][()])
        del f["counts"]
        f["counts"] = h5py.ExternalLink(str(folder / "elsewhere.h5"), "/c")

    with pytest.raises(ErtiError, match="counts is a link to another file"):
        read_hdf5(_h5(tmp_path, link))


# --- non-regular files ------------------------------------------------------------------
def test_fifo_is_refused_without_blocking(tmp_path):
    from erti.inference.settings import load_settings
    from erti.reconstruction import load_reconstruction
    from erti.simulate import load_scene

    for name, read in [
        ("m.mat", read_measurement),
        ("c.yaml", load_settings),
        ("r.json", load_reconstruction),
        ("s.yaml", load_scene),
    ]:
        fifo = tmp_path / name
        os.mkfifo(fifo)
        with pytest.raises(ErtiError, match="FIFO"):
            read(fifo)


# --- YAML and JSON -----------------------------------------------------------------------
def test_duplicate_yaml_keys_are_refused():
    with pytest.raises(ErtiError, match=r"duplicate key 'chains' \(line 3, column 1\)"):
        parse_yaml("chains: 1\niterations: 5\nchains: 2\n", "c.yaml")


def test_alias_bomb_gives_a_short_message():
    levels = ["a: &a [" + ", ".join(["lol"] * 9) + "]"]
    for i in range(1, 8):
        prev, name = chr(96 + i), chr(97 + i)
        levels.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    text = "\n".join(levels) + "\n"
    assert len(text) < 400
    with pytest.raises(ErtiError) as info:
        parse_yaml(text, "bomb.yaml")
    # 9 + 9^2 + ... + 9^8 values (plus the nodes of the lists) are far above the limit
    assert "alias bomb" in str(info.value) and len(str(info.value)) < 200


def test_recursive_alias_is_refused():
    with pytest.raises(ErtiError, match="contains itself"):
        parse_yaml("a: &x [1, *x]\n", "r.yaml")


def test_deep_json_is_one_line():
    with pytest.raises(ErtiError, match="nested too deeply"):
        parse_json("[" * 100_000 + "]" * 100_000, "deep.json")


def test_short_repr_is_bounded():
    value = {"k": [list(range(10**5))] * 10}
    assert len(short_repr(value)) <= 80
    assert len(short_repr("x" * 10**6)) <= 80


def test_deep_yaml_brackets_are_refused_before_parsing():
    # PyYAML's scanner is quadratic in the bracket depth: 50 000 levels took minutes
    start = time.perf_counter()
    with pytest.raises(ErtiError, match="brackets nested 50000 levels deep"):
        parse_yaml("x: " + "[" * 50_000 + "]" * 50_000, "deep.yaml")
    assert time.perf_counter() - start < 5
