"""erti's HDF5 measurement format: exact round trips and clear errors."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from erti.errors import ErtiError
from erti.io.hdf5 import FORMAT_VERSION, read_hdf5, write_measurement
from erti.measurement import Measurement, Provenance
from erti.scene import Ceiling, Cylinder, Scene, Wall


def _measurement(**over) -> Measurement:
    rng = np.random.default_rng(7)
    fields = dict(
        counts=rng.poisson(50.0, size=(5, 40)),
        bin_width_s=16e-12,
        spot_angles_rad=np.array([-0.1, -0.7, -1.3, -2.0, -2.9]),
        dwell_s=12.5,
        first_bin_s=1.0 / 3.0 * 1e-9,
        irf=np.array([0.1, 0.2, 0.4, 0.2, 0.1]),
        truth=Scene(
            walls=(Wall((0.1, 1.0), (2.0, 1.0 / 3.0), 2.5, 0.7), Wall((-1, 0.5), (-1, 3), 1.2)),
            cylinders=(Cylinder((0.5, 1.2), 0.2, 1.7, 0.9),),
            ceiling=Ceiling(2.7, 0.3),
            name="hand-made",
        ),
        provenance=Provenance(
            source="simulated", format="simulated", reader_version="0.1.0", notes="a\nb; c"
        ),
    )
    fields.update(over)
    return Measurement(**fields)


def _assert_same(a: Measurement, b: Measurement) -> None:
    np.testing.assert_array_equal(a.counts, b.counts)
    assert b.counts.dtype == np.int64
    assert a.bin_width_s == b.bin_width_s
    np.testing.assert_array_equal(a.spot_angles_rad, b.spot_angles_rad)
    assert a.dwell_s == b.dwell_s
    assert a.first_bin_s == b.first_bin_s
    if a.irf is None:
        assert b.irf is None
    else:
        np.testing.assert_array_equal(a.irf, b.irf)
    assert a.truth == b.truth
    assert a.provenance == b.provenance


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"irf": None},
        {"truth": None},
        {"first_bin_s": None},
        {"irf": None, "truth": None, "first_bin_s": None, "provenance": Provenance()},
        {"truth": Scene()},
        {"truth": Scene(ceiling=Ceiling(3.0))},
        {"counts": np.full((5, 40), 70_000)},  # needs more than uint16
        {"counts": np.full((5, 40), 2**40)},  # needs int64
    ],
    ids=[
        "full",
        "no-irf",
        "no-truth",
        "unknown-t0",
        "bare",
        "empty-scene",
        "ceiling",
        "u32",
        "i64",
    ],
)
def test_round_trip_is_exact(tmp_path, over):
    meas = _measurement(**over)
    path = tmp_path / "m.h5"
    write_measurement(meas, path)
    _assert_same(meas, read_hdf5(path))


def test_round_trip_real_file(tmp_path, data_dir):
    from erti.io.mat import read_mat

    meas = read_mat(data_dir / "synthetic_verticalT.mat")
    write_measurement(meas, tmp_path / "s.h5")
    _assert_same(meas, read_hdf5(tmp_path / "s.h5"))


def test_layout_is_self_describing(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_measurement(first_bin_s=None), path)
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "erti-measurement"
        assert f.attrs["format_version"] == 1
        assert "erti_version" in f.attrs
        assert f["counts"].attrs["axes"] == "spot, time_bin"
        assert f["counts"].compression == "gzip"
        assert f["counts"].dtype.kind in "iu"
        assert "first_bin_s" not in f.attrs and not f.attrs["first_bin_known"]
        assert f["irf"].attrs["bin_width_s"] == 16e-12
        assert f["truth/walls"].shape == (2, 6)
        assert f["truth/cylinders"].shape == (1, 5)
        assert f["provenance"].attrs["notes"] == "a\nb; c"


def test_write_is_atomic_on_failure(tmp_path):
    path = tmp_path / "m.h5"
    path.write_bytes(b"old")
    with pytest.raises(ErtiError, match="does not exist"):
        write_measurement(_measurement(), tmp_path / "missing" / "m.h5")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.h5"]


def test_truncated_file(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)
    data = path.read_bytes()
    for cut in (100, len(data) // 2, len(data) - 50):
        bad = tmp_path / f"cut{cut}.h5"
        bad.write_bytes(data[:cut])
        with pytest.raises(ErtiError, match=rf"cut{cut}\.h5: cannot (open|read) HDF5 file"):
            read_hdf5(bad)


def _tamper(path, fn) -> None:
    with h5py.File(path, "a") as f:
        fn(f)


def test_wrong_format(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)
    _tamper(path, lambda f: f.attrs.__setitem__("format", "something-else"))
    with pytest.raises(ErtiError, match=r"m\.h5: not an erti measurement file"):
        read_hdf5(path)


def test_foreign_hdf5(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = np.ones(3)
    with pytest.raises(ErtiError, match=r"other\.h5: not an erti measurement file"):
        read_hdf5(path)


def test_future_version(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)
    _tamper(path, lambda f: f.attrs.__setitem__("format_version", FORMAT_VERSION + 1))
    with pytest.raises(ErtiError, match=r"format version 2 is not supported"):
        read_hdf5(path)


def test_missing_counts(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)
    _tamper(path, lambda f: f.__delitem__("counts"))
    with pytest.raises(ErtiError, match=r"m\.h5: missing dataset 'counts'"):
        read_hdf5(path)


def test_invalid_contents_name_the_file(tmp_path):
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)

    def negate(f):
        del f["counts"]
        f["counts"] = -np.ones((5, 40), dtype=np.int64)

    _tamper(path, negate)
    with pytest.raises(ErtiError, match=r"m\.h5: counts must be non-negative"):
        read_hdf5(path)


@pytest.mark.parametrize("key", ["truth", "provenance"])
def test_a_dataset_where_a_group_belongs_is_named(tmp_path, key):
    """A 'truth' dataset was 'cannot read HDF5 file (truncated or corrupt?): Can't iterate
    over a scalar dataset', a 'provenance' one 'missing attribute provenance/source'."""
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)

    def swap(f):
        if key in f:
            del f[key]
        f[key] = 1.0

    _tamper(path, swap)
    with pytest.raises(ErtiError, match=rf"m\.h5: '{key}' must be a group, got a dataset$"):
        read_hdf5(path)


@pytest.mark.parametrize("value", [np.array([True, False, True]), np.array([b"a", b"b", b"c"])])
def test_an_irf_that_is_not_numbers_is_refused(tmp_path, value):
    """A true/false IRF was read as the samples 1, 0, 1 (normalised to 0.5, 0, 0.5)."""
    path = tmp_path / "m.h5"
    write_measurement(_measurement(), path)

    def swap(f):
        del f["irf"]
        f["irf"] = value

    _tamper(path, swap)
    with pytest.raises(ErtiError, match=r"m\.h5: .*irf"):
        read_hdf5(path)
    with pytest.raises(ErtiError, match="irf must be numeric samples, got dtype bool"):
        _measurement(irf=[True, False, True])


def test_a_tal_capture_is_named_as_such(tmp_path, capsys):
    """erti's own tal export given to info/reconstruct said 'not an erti measurement file
    (format attribute None, ...)'; it now says what the file is and how to read it."""
    from erti.cli import main
    from erti.io.tal import write_tal

    path = tmp_path / "m.hdf5"
    write_tal(_measurement(), path)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"erti: error: {path}: a tal capture (HDF5_TAL), not an erti measurement")
    assert f"erti convert {path} --to erti -o OUT.h5" in err
