"""The erti-samples HDF5 format: exact round trip of hand-made arrays, clear errors."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from erti.errors import ErtiError
from erti.io.samples import ChainSamples, read_samples, write_samples_file


def _chain(n_samples: int = 3) -> ChainSamples:
    counts = np.arange(n_samples) % 3  # 0, 1, 2 facets
    offsets = np.concatenate([[0], np.cumsum(counts)])
    rows = int(offsets[-1])
    return ChainSamples(
        offsets=offsets,
        wedge=np.arange(rows) % 4,
        facets=np.arange(rows * 4, dtype=float).reshape(rows, 4) / 7,
        log_posterior=-np.arange(n_samples, dtype=float),
        num_facets=counts,
        ceiling=np.tile([2.5, 0.9], (n_samples, 1)),
    )


def test_round_trip(tmp_path):
    chains = [_chain(3), _chain(5)]
    write_samples_file(tmp_path / "s.h5", chains)
    back = read_samples(tmp_path / "s.h5")
    assert len(back) == 2
    for a, b in zip(chains, back, strict=True):
        for key in ("offsets", "wedge", "facets", "log_posterior", "num_facets", "ceiling"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    with h5py.File(tmp_path / "s.h5") as f:
        assert f.attrs["format"] == "erti-samples" and f.attrs["format_version"] == 1


def test_members_other_than_chains_are_not_read_as_chains(tmp_path):
    # a reconstruction's samples file also holds a ``fit`` group (normalised residuals)
    chains = [_chain(3), _chain(4)]
    write_samples_file(tmp_path / "s.h5", chains)
    with h5py.File(tmp_path / "s.h5", "a") as f:
        f.create_group("fit").create_dataset("residuals", data=np.zeros((2, 5)))
    back = read_samples(tmp_path / "s.h5")
    assert [len(c.log_posterior) for c in back] == [3, 4]


def test_a_missing_chain_is_refused(tmp_path):
    write_samples_file(tmp_path / "s.h5", [_chain(3), _chain(4), _chain(2)])
    with h5py.File(tmp_path / "s.h5", "a") as f:
        del f["chain_1"]
    with pytest.raises(ErtiError, match="missing group chain_1"):
        read_samples(tmp_path / "s.h5")


def test_inconsistent_offsets_are_refused(tmp_path):
    write_samples_file(tmp_path / "s.h5", [_chain(4)])
    with h5py.File(tmp_path / "s.h5", "a") as f:
        off = f["chain_0/offsets"][()]
        del f["chain_0/offsets"]
        f["chain_0/offsets"] = off + 1
    with pytest.raises(ErtiError, match="inconsistent sample arrays"):
        read_samples(tmp_path / "s.h5")


def test_other_files_are_refused(tmp_path):
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f.attrs["format"] = "erti-measurement"
    with pytest.raises(ErtiError, match="not an erti samples file"):
        read_samples(tmp_path / "m.h5")
    (tmp_path / "t.h5").write_bytes(b"not hdf5")
    with pytest.raises(ErtiError, match="cannot read samples file"):
        read_samples(tmp_path / "t.h5")
