"""``erti batch`` on a LocalCluster of 2 worker processes with the real engine.

The manifest holds two small simulated rooms and one truncated (corrupt) file, two
seeds: four runs must succeed and the corrupt input must give two error rows.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest
from batch_helpers import ITERATIONS, write_manifest

from erti.batch import COLUMNS, run_batch
from erti.batch.manifest import load_manifest, plan_runs
from erti.batch.runner import _existing
from erti.cli import main
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement
from erti.reconstruction import load_reconstruction

SEEDS = (0, 3)


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def batch(inputs, tmp_path_factory):
    """One batch through the CLI: (manifest, output folder, rc, stdout, stderr)."""
    folder = tmp_path_factory.mktemp("batch")
    manifest = write_manifest(
        folder,
        f"inputs: ['{inputs}/box_*.h5', '{inputs}/broken.h5']\n"
        f"seeds: {list(SEEDS)}\n"
        f"settings: {{iterations: {ITERATIONS}}}\n",
    )
    out = folder / "out"
    rc, stdout, stderr = _run(["batch", str(manifest), "-o", str(out), "--workers", "2"])
    return manifest, out, rc, stdout, stderr


def _csv_rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_every_run_is_a_row_and_the_corrupt_input_only_its_own(batch, inputs):
    _, out, rc, stdout, stderr = batch
    assert rc == 0, stderr
    rows = _csv_rows(out / "summary.csv")
    assert tuple(rows[0]) == COLUMNS
    expected = [(f"{inputs / n}", s) for n in ("box_a.h5", "box_b.h5", "broken.h5") for s in SEEDS]
    assert [(r["input"], int(r["seed"])) for r in rows] == expected
    for r in rows:
        if r["input"].endswith("broken.h5"):
            assert r["status"] != "ok" and "broken.h5" in r["status"]
            assert "\n" not in r["status"] and r["output"] == ""
        else:
            assert r["status"] == "ok", r["status"]
            assert r["worker"].startswith("tcp://127.0.0.1:")
    assert "2 failed" in stdout and "4 run now" in stdout
    # the dashboard line: an address or the note that bokeh is missing
    assert "dask dashboard:" in stderr


def test_run_files_hold_the_inputs_hash_and_settings(batch, inputs):
    _, out, *_ = batch
    names = sorted(p.name for p in (out / "runs").iterdir())
    assert names == sorted(f"box_{x}.s{s}.json" for x in "ab" for s in SEEDS)
    for name in names:
        result = load_reconstruction(out / "runs" / name)
        stem, seed = name.split(".")[0], int(name.split(".")[1][1:])
        digest = hashlib.sha256((inputs / f"{stem}.h5").read_bytes()).hexdigest()
        assert result.diagnostics["batch"]["input_sha256"] == digest
        assert result.settings["seed"] == seed
        assert result.settings["iterations"] == ITERATIONS


def test_a_batch_run_is_the_same_as_a_direct_reconstruction(batch, inputs):
    _, out, *_ = batch
    direct = reconstruct(
        read_measurement(inputs / "box_b.h5"),
        ReconstructionSettings(iterations=ITERATIONS),
        seed=3,
    )
    batched = load_reconstruction(out / "runs" / "box_b.s3.json")
    assert [f.wedge for f in batched.facets] == [f.wedge for f in direct.facets]
    np.testing.assert_allclose(
        [f.distance_m for f in batched.facets], [f.distance_m for f in direct.facets], rtol=1e-12
    )
    assert batched.ceiling.height_m == pytest.approx(direct.ceiling.height_m, rel=1e-12)


def test_parquet_and_csv_agree_with_the_run_files(batch):
    _, out, *_ = batch
    table = pq.read_table(out / "summary.parquet").to_pylist()
    rows = _csv_rows(out / "summary.csv")
    assert len(table) == len(rows) == 6
    for t, r in zip(table, rows, strict=True):
        assert t["status"] == r["status"] and t["sha256"] == r["sha256"]
        if t["status"] != "ok":
            assert t["num_facets"] == -1 and math.isnan(t["ceiling_height_m"])
            continue
        result = load_reconstruction(out / t["output"])
        assert t["num_facets"] == int(r["num_facets"]) == len(result.facets)
        assert t["ceiling_height_m"] == float(r["ceiling_height_m"]) == result.ceiling.height_m
        assert t["runtime_s"] == result.runtime_s
        assert t["reduced_chi2"] == result.diagnostics["batch"]["reduced_chi2"]
        assert t["chi2_per_dof"] == result.diagnostics["fit"]["chi2_per_dof"]
        rhat = [v for v in result.diagnostics["rhat"].values() if v is not None]
        assert t["rhat_max"] == pytest.approx(max(rhat))
        assert json.loads(t["settings"]) == {"iterations": ITERATIONS}


def test_resuming_skips_finished_runs_and_keeps_their_files(batch):
    manifest, out, *_ = batch
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "runs").iterdir()}
    result = run_batch(manifest, out)  # no run is left to do: no cluster is started
    assert (result.num_ran, result.num_resumed, result.num_failed) == (0, 4, 2)
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "runs").iterdir()}
    assert after == before
    rows = _csv_rows(out / "summary.csv")
    assert [r["resumed"] for r in rows] == ["True"] * 4 + ["False"] * 2


def test_an_output_is_reused_only_for_the_same_input_bytes_and_settings(batch, inputs, tmp_path):
    manifest, out, *_ = batch
    spec = next(s for s in plan_runs(load_manifest(manifest)) if s.output_name == "box_a.s0.json")
    path = out / "runs" / spec.output_name
    digest = hashlib.sha256((inputs / "box_a.h5").read_bytes()).hexdigest()
    assert _existing(path, digest, spec) is not None
    assert _existing(path, "0" * 64, spec) is None  # the input's bytes changed
    other = plan_runs(
        load_manifest(
            write_manifest(
                tmp_path,
                f"inputs: ['{inputs}/box_a.h5']\nseeds: [0]\nsettings: {{iterations: 41}}\n",
            )
        )
    )[0]
    assert _existing(path, digest, other) is None  # other settings
    broken = tmp_path / "box_a.s0.json"
    broken.write_text("{not json")
    assert _existing(broken, digest, spec) is None  # an unreadable output is redone
