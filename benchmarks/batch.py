"""Throughput of ``erti batch``: the 24 real 2020 files with 1 and 2 Dask workers.

For each worker count it starts a LocalCluster (worker processes with one thread, not
daemonic, as :func:`erti.batch.run_batch` makes them), runs the 24 files
(``{staircase,empty_room,board,mannequin,mannequins,big_empty_room}_{10,20,30,60}s``)
with one seed at the default settings (2 chains per reconstruction) through
``run_batch(..., scheduler=<its address>)``, and prints:

* wall time of the batch (cluster start excluded: the cluster is warmed with one run
  first, so numba's kernels are loaded in every worker), runs per minute, and the
  scaling efficiency ``rate(2) / (2 rate(1))``;
* memory per worker: peak resident set of the worker process and of its forked chain
  processes (``getrusage``), and the worker's resident set after the batch;
* the scheduler's overhead per task, measured: the round trip of 400 empty tasks on the
  same cluster, and the batch's own wall time minus the sum of its task times;
* what N machines would give on the same work, from those measured numbers.

Run: ``.venv/bin/python benchmarks/batch.py [--data DIR] [--workers 1 2]``.
Prints only; never asserts on time. The machine is shared: its load average is printed
with the numbers, which are only as good as the machine was quiet.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
SCENES = ("staircase", "empty_room", "board", "mannequin", "mannequins", "big_empty_room")
DWELLS_S = (10, 20, 30, 60)


def _noop(i: int) -> int:
    return i


def _peak_memory() -> dict[str, float]:
    import resource

    import psutil

    return {
        "peak_self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "peak_children_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
        "rss_mb": psutil.Process().memory_info().rss / 2**20,
    }


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} / {fifteen:.1f} (1 / 5 / 15 min)"


def measure(n_workers: int, files: list[Path], work: Path) -> dict:
    import dask
    from distributed import Client, LocalCluster

    from erti.batch import Manifest, run_batch

    with dask.config.set({"distributed.worker.daemon": False}):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    client = Client(cluster)
    try:
        # warm every worker: one small run each (numba loads its kernels per process)
        warm = Manifest.from_mapping(
            {"inputs": [str(files[0])], "seeds": list(range(n_workers)),
             "settings": {"iterations": 50}}
        )  # fmt: skip
        run_batch(warm, work / f"warm{n_workers}", scheduler=cluster.scheduler_address)
        manifest = Manifest.from_mapping({"inputs": [str(p) for p in files], "seeds": [0]})
        load_before = _load()
        t0 = time.perf_counter()
        result = run_batch(manifest, work / f"w{n_workers}", scheduler=cluster.scheduler_address)
        wall = time.perf_counter() - t0
        load_after = _load()
        memory = client.run(_peak_memory)
        t1 = time.perf_counter()
        client.gather(client.map(_noop, range(400), pure=False))
        noop_s = (time.perf_counter() - t1) / 400
    finally:
        client.close()
        cluster.close()
    tasks = [r.task_s for r in result.records if r.status == "ok"]
    return {
        "workers": n_workers,
        "wall_s": wall,
        "ok": sum(r.status == "ok" for r in result.records),
        "runs": len(result.records),
        "task_s": tasks,
        "runtime_s": [r.runtime_s for r in result.records if r.status == "ok"],
        "memory": memory,
        "noop_s": noop_s,
        "load": (load_before, load_after),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=Path(os.environ.get("ERTI_DATA", DEFAULT_DATA))
    )
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    files = [args.data / f"{s}_{d}s.mat" for s in SCENES for d in DWELLS_S]
    missing = [p for p in files if not p.is_file()]
    if missing:
        raise SystemExit(f"missing {missing[0]} (give --data DIR)")
    import dask
    import distributed
    import numba
    import numpy

    cpu = platform.processor() or platform.machine()
    print(f"machine: {os.cpu_count()} cores, {cpu}, python {platform.python_version()}, "
          f"numpy {numpy.__version__}, numba {numba.__version__}, dask {dask.__version__}, "
          f"distributed {distributed.__version__}")  # fmt: skip
    print(f"before: {_load()} -- the machine is shared with other work")
    out = {}
    with tempfile.TemporaryDirectory(prefix="erti-bench-batch-") as tmp:
        for n in args.workers:
            m = measure(n, files, Path(tmp))
            out[n] = m
            rate = 60.0 * m["ok"] / m["wall_s"]
            print(f"\n{n} worker(s): {m['ok']}/{m['runs']} runs ok in {m['wall_s']:.1f} s "
                  f"-> {rate:.1f} runs/min")  # fmt: skip
            print(f"  task time per run: median {statistics.median(m['task_s']):.2f} s, "
                  f"sum {sum(m['task_s']):.1f} s; reconstruction runtime median "
                  f"{statistics.median(m['runtime_s']):.2f} s")  # fmt: skip
            for addr, mem in sorted(m["memory"].items()):
                print(f"  worker {addr}: peak {mem['peak_self_mb']:.0f} MB (its chain "
                      f"processes peak {mem['peak_children_mb']:.0f} MB each at most), "
                      f"{mem['rss_mb']:.0f} MB resident after the batch")  # fmt: skip
            overhead = (m["wall_s"] * n - sum(m["task_s"])) / m["ok"]
            print(f"  scheduler round trip of an empty task: {1e3 * m['noop_s']:.2f} ms; "
                  f"batch wall x workers - sum of task times: {overhead:.2f} s per run "
                  "(idle worker time: queueing, transfer, the client writing results, "
                  "and the batch's tail)")  # fmt: skip
            print(f"  {m['load'][0]} before, {m['load'][1]} after")
    if 1 in out and 2 in out:
        r1 = out[1]["ok"] / out[1]["wall_s"]
        r2 = out[2]["ok"] / out[2]["wall_s"]
        print(f"\nscaling 1 -> 2 workers on {os.cpu_count()} cores: {r2 / r1:.2f}x, "
              f"efficiency {r2 / (2 * r1):.0%}")  # fmt: skip
    best = max(out.values(), key=lambda m: m["ok"] / m["wall_s"])
    per_machine = 60.0 * best["ok"] / best["wall_s"]
    task = statistics.median(best["task_s"])
    noop = best["noop_s"]
    print(f"\nN machines like this one ({best['workers']} worker(s) each, "
          f"{per_machine:.1f} runs/min each; task {task:.2f} s; scheduler "
          f"{1e3 * noop:.2f} ms per task):")  # fmt: skip
    for n in (1, 2, 4, 8, 16, 24, 48, 96):
        # the scheduler handles about 1/noop tasks per second; it is far from the limit
        rate = min(n * per_machine, 60.0 / noop)
        slots = n * best["workers"]
        makespan24 = -(-24 // slots) * task  # the 24-file batch: granularity bound
        print(f"  N={n:>3}: {rate:8.1f} runs/min if the work is long; the 24-file batch "
              f"takes >= {makespan24:.1f} s ({24 / slots:.2f} runs per worker)")  # fmt: skip


if __name__ == "__main__":
    main()
