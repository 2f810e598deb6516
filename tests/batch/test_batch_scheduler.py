"""``erti batch --scheduler``: the path a cluster user takes, on separate processes.

A ``dask scheduler`` and two ``dask worker`` processes are started on 127.0.0.1 (each
its own process, as on a cluster), then ``erti batch`` runs as a third command line
against them; then again with ``--force``; then a batch interrupted by SIGINT (Ctrl-C)
must stop cleanly keeping its finished runs and their table.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from batch_helpers import ITERATIONS, write_manifest

from erti.reconstruction import load_reconstruction

pytestmark = pytest.mark.slow

ERTI = [sys.executable, "-m", "erti"]


def _wait_for(predicate, timeout_s: float, what: str) -> None:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.2)


@contextlib.contextmanager
def _cluster(folder: Path, num_workers: int, daemon: bool):
    """Yield the address of a scheduler with ``num_workers`` workers (1 thread each),
    every one its own process; daemonic workers unless ``daemon`` is False."""
    info = folder / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": str(daemon)}
    dask = [sys.executable, "-m", "dask"]
    logs = open(folder / "cluster.log", "w")  # noqa: SIM115 - closed at teardown
    procs = [
        subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(info)],
            stdout=logs, stderr=subprocess.STDOUT, env=env,
        )
    ]  # fmt: skip
    try:
        _wait_for(info.exists, 60, "the scheduler file")
        address = json.loads(info.read_text())["address"]
        for i in range(num_workers):
            procs.append(
                subprocess.Popen(
                    [*dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                     "--no-dashboard", "--name", f"w{i}"],
                    stdout=logs, stderr=subprocess.STDOUT, env=env,
                )
            )  # fmt: skip
        wait = (
            "import sys; from distributed import Client; "
            "c = Client(sys.argv[1], timeout='30s'); "
            "c.wait_for_workers(int(sys.argv[2]), timeout=90); c.close()"
        )
        subprocess.run(
            [sys.executable, "-c", wait, address, str(num_workers)], check=True, timeout=120
        )
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and two non-daemonic workers, as docs/batch.md says to start them."""
    with _cluster(tmp_path_factory.mktemp("cluster"), 2, daemon=False) as address:
        yield address


def _rows(path: Path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_batch_through_a_running_scheduler(cluster, inputs, tmp_path):
    manifest = write_manifest(
        tmp_path,
        f"inputs: ['{inputs}/box_*.h5', '{inputs}/broken.h5']\nseeds: [0, 1]\n"
        f"settings: {{iterations: {ITERATIONS}}}\n",
    )
    out = tmp_path / "out"
    cmd = [*ERTI, "batch", str(manifest), "-o", str(out), "--scheduler", cluster]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "2 worker(s)" in done.stderr
    rows = _rows(out / "summary.csv")
    assert [r["status"] == "ok" for r in rows] == [True] * 4 + [False] * 2
    assert all(r["worker"].startswith("tcp://127.0.0.1:") for r in rows[:4])
    for r in rows[:4]:
        assert load_reconstruction(out / r["output"]).settings["iterations"] == ITERATIONS

    again = subprocess.run([*cmd, "--force"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "4 run now, 0 kept" in again.stdout
    assert all(r["resumed"] == "False" for r in _rows(out / "summary.csv"))


def test_ctrl_c_stops_cleanly_and_keeps_finished_runs(cluster, inputs, tmp_path):
    manifest = write_manifest(
        tmp_path,
        f"inputs: ['{inputs}/box_*.h5']\nseeds: {list(range(12))}\n"
        f"settings: {{iterations: {ITERATIONS * 4}}}\n",
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*ERTI, "batch", str(manifest), "-o", str(out), "--scheduler", cluster],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _wait_for(lambda: (out / "summary.csv").exists(), 120, "a first finished run")
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "erti: interrupted" in stderr and "Traceback" not in stderr
    rows = _rows(out / "summary.csv")
    assert 1 <= len(rows) < 24
    assert all(r["status"] == "ok" for r in rows)
    runs = sorted(p.name for p in (out / "runs").glob("*.json"))
    assert sorted(Path(r["output"]).name for r in rows) == runs  # no half-written file
    for name in runs:
        load_reconstruction(out / "runs" / name)


def test_daemonic_workers_are_refused_in_one_line(inputs, tmp_path):
    manifest = write_manifest(tmp_path, f"inputs: ['{inputs}/box_a.h5']\n")
    with _cluster(tmp_path, 1, daemon=True) as address:
        done = subprocess.run(
            [*ERTI, "batch", str(manifest), "-o", str(tmp_path / "out"), "--scheduler", address],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert done.returncode == 2
        assert done.stderr.startswith("erti: error: Dask worker ")
        assert "DASK_DISTRIBUTED__WORKER__DAEMON=False" in done.stderr
        assert done.stderr.count("\n") == 1
        assert not (tmp_path / "out" / "summary.csv").exists()
