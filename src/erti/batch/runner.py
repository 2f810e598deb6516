"""``run_batch``: every run of a manifest on Dask distributed, resumable, failures isolated.

How the work is placed (docs/batch.md):

* The **client** (this process) expands the manifest, hashes and reads each input once,
  skips runs whose output already exists with the same input SHA-256 and settings, and
  sends each measurement to the cluster once (``Client.scatter``); it writes every
  result JSON and the summary table itself, so workers need no shared file system.
* Each **worker** is a process with one thread (``reconstruct`` keeps per-process
  state and its compiled loops hold the GIL, so threads would not run two at once) and
  runs one reconstruction at a time; the reconstruction runs its ``chains`` in parallel
  processes forked from the worker, as ``erti reconstruct`` does. Workers therefore must
  not be daemon processes (``distributed.worker.daemon: False``; the LocalCluster here
  sets it, external workers need ``DASK_DISTRIBUTED__WORKER__DAEMON=False``).
* The default LocalCluster has ``max(1, cpu_count // chains)`` workers: one
  reconstruction's chains already fill ``chains`` cores (benchmarks/batch.py measures 1
  against 2 workers).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import json
import logging
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from erti import datasets
from erti.batch.manifest import Manifest, RunSpec, load_manifest, plan_runs
from erti.batch.table import RunRecord, record_from_result, settings_json, write_summary
from erti.batch.task import RunOutcome, one_line_error, run_one
from erti.errors import ErtiError
from erti.reconstruction import Reconstruction, load_reconstruction

__all__ = ["BatchResult", "run_batch"]


@dataclass(frozen=True)
class BatchResult:
    """What a batch did.

    Attributes
    ----------
    records : tuple of RunRecord
        One per run, in manifest order (runs not reached before an interruption are
        absent).
    output_dir : Path
    summary_parquet, summary_csv : Path
    num_ran, num_resumed, num_failed : int
        Runs reconstructed now, kept from an earlier batch, and failed.
    scheduler : str
        Address of the Dask scheduler used ("" if no run needed a cluster).
    dashboard : str or None
        Dask dashboard address, if one is served.
    """

    records: tuple[RunRecord, ...]
    output_dir: Path
    summary_parquet: Path
    summary_csv: Path
    num_ran: int
    num_resumed: int
    num_failed: int
    scheduler: str = ""
    dashboard: str | None = None


def _expected_settings(spec: RunSpec) -> dict:
    d = spec.settings.to_dict()
    d["seed"] = spec.seed
    return json.loads(json.dumps(d))  # as a JSON round trip gives it back


def _existing(path: Path, sha256: str, spec: RunSpec) -> Reconstruction | None:
    """The earlier result at ``path`` if it is for the same input bytes and settings."""
    if not path.is_file():
        return None
    try:
        result = load_reconstruction(path)
    except ErtiError:
        return None  # unreadable: done again
    batch = result.diagnostics.get("batch") or {}
    if batch.get("input_sha256") != sha256:
        return None
    return result if result.settings == _expected_settings(spec) else None


def _resolve_input(name: str) -> Path:
    return datasets.resolve(name) if datasets.is_dataset_name(name) else Path(name)


def _start_cluster(scheduler: str | None, n_workers: int, timeout_s: float, log):
    """(client, cluster or None); ErtiError if the scheduler cannot be reached."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise ErtiError("erti batch needs Dask: pip install 'erti[batch]'") from None
    if scheduler is None:
        with dask.config.set({"distributed.worker.daemon": False}):
            cluster = LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                silence_logs=logging.ERROR,
            )
        return Client(cluster), cluster
    if "://" not in scheduler:
        scheduler = "tcp://" + scheduler
    try:
        client = Client(scheduler, timeout=f"{timeout_s}s")
    except ValueError as exc:
        raise ErtiError(f"invalid Dask scheduler address {scheduler} ({exc})") from None
    except (OSError, TimeoutError):
        raise ErtiError(
            f"cannot reach the Dask scheduler at {scheduler} within {timeout_s:g} s"
        ) from None
    except Exception as exc:  # something answered, but not a Dask scheduler
        raise ErtiError(
            f"cannot talk to a Dask scheduler at {scheduler} ({one_line_error(exc)})"
        ) from None
    return client, None


def _is_daemon() -> bool:
    import multiprocessing

    return bool(multiprocessing.current_process().daemon)


def _check_workers(client, scheduler: str, needs_fork: bool, wait_s: float) -> None:
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except (TimeoutError, OSError):
        raise ErtiError(
            f"no Dask worker joined the scheduler {scheduler} within {wait_s:g} s"
        ) from None
    if needs_fork:
        daemons = [addr for addr, d in client.run(_is_daemon).items() if d]
        if daemons:
            raise ErtiError(
                f"Dask worker {daemons[0]} is a daemon process and cannot start a "
                "reconstruction's parallel chains: start the workers with "
                "DASK_DISTRIBUTED__WORKER__DAEMON=False (see docs/batch.md), or use chains: 1"
            )


def run_batch(
    manifest: Manifest | str | os.PathLike,
    output_dir: str | os.PathLike,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    force: bool = False,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    connect_timeout_s: float = 5.0,
    worker_wait_s: float = 60.0,
) -> BatchResult:
    """Run every reconstruction of a manifest on Dask and write its summary table.

    Parameters
    ----------
    manifest : Manifest or path-like
        A :class:`~erti.batch.manifest.Manifest` or a YAML manifest file.
    output_dir : path-like
        Batch folder: ``runs/<stem>.s<seed>[.<tag>].json`` and ``summary.parquet``,
        ``summary.csv`` go there (created if missing).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); default: a
        LocalCluster of ``n_workers`` processes.
    n_workers : int, optional
        LocalCluster size; default ``max(1, cpu_count // max(chains))``.
    force : bool
        Redo runs whose output already exists.
    progress : bool
        Show a progress bar of runs done (on stderr).
    log : callable, optional
        Receives one-line messages (the dashboard address, what was skipped).
    connect_timeout_s : float
        How long to try to reach ``scheduler`` (s).
    worker_wait_s : float
        How long to wait for a first worker on an external scheduler (s).

    Returns
    -------
    BatchResult

    Raises
    ------
    ErtiError
        Invalid manifest, unreachable scheduler, unknown dataset or failed download.
        Failing runs do not raise: they are rows with their error.
    KeyboardInterrupt
        After stopping the cluster and writing the table of the runs finished so far.
    """
    say = log or (lambda message: None)
    if not isinstance(manifest, Manifest):
        manifest = load_manifest(manifest)
    runs = plan_runs(manifest)
    out = Path(output_dir)
    if out.exists() and not out.is_dir():
        raise ErtiError(f"{out}: exists and is not a folder")
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ErtiError(f"{out}: cannot create the batch folder ({exc.strerror})") from None

    # --- inputs: resolve, hash, and which runs are already done ---------------------
    inputs: dict[str, tuple[Path | None, str, str | None]] = {}  # name -> (path, sha, error)
    for name in manifest.inputs:
        path = _resolve_input(name)  # a failed download is an ErtiError for the batch
        try:
            inputs[name] = (path, datasets.file_sha256(path), None)
        except OSError as exc:
            inputs[name] = (None, "", f"{path}: cannot read: {exc.strerror or exc}")
    records: dict[int, RunRecord] = {}
    pending: list[int] = []
    for i, spec in enumerate(runs):
        path, sha, error = inputs[spec.input]
        common = dict(
            input=spec.input, sha256=sha, seed=spec.seed, sweep=spec.tag,
            settings=settings_json(dict(spec.overrides)),
        )  # fmt: skip
        if error is not None:
            records[i] = RunRecord(status=error, **common)
            continue
        earlier = None if force else _existing(out / "runs" / spec.output_name, sha, spec)
        if earlier is not None:
            records[i] = record_from_result(
                earlier, output=f"runs/{spec.output_name}", resumed=True, **common
            )
        else:
            pending.append(i)
    resumed = sum(1 for r in records.values() if r.resumed)
    if resumed:
        say(f"resuming: {resumed} of {len(runs)} runs already done (--force redoes them)")

    # --- read each input that has work left, once ---------------------------------
    from erti.io.read import read_measurement

    measurements = {}
    for i in list(pending):
        spec = runs[i]
        path, sha, _ = inputs[spec.input]
        if spec.input not in measurements:
            try:
                measurements[spec.input] = read_measurement(path)
            except ErtiError as exc:
                measurements[spec.input] = exc
        if isinstance(measurements[spec.input], ErtiError):
            records[i] = RunRecord(
                input=spec.input,
                sha256=sha,
                seed=spec.seed,
                sweep=spec.tag,
                settings=settings_json(dict(spec.overrides)),
                status=one_line_error(measurements[spec.input]),
            )
            pending.remove(i)

    def table() -> tuple[Path, Path]:
        return write_summary([records[i] for i in sorted(records)], out)

    if not pending:
        parquet, csv_path = table()
        return _summarise(records, out, parquet, csv_path, 0, resumed, "", None)

    # --- the cluster -----------------------------------------------------------------
    max_chains = max(runs[i].settings.chains for i in pending)
    if n_workers is not None and n_workers < 1:
        raise ErtiError(f"n_workers must be >= 1, got {n_workers}")
    workers = n_workers or max(1, (os.cpu_count() or 1) // max_chains)
    client, cluster = _start_cluster(scheduler, workers, connect_timeout_s, say)
    bar = None
    futures = {}
    ran = 0
    try:
        address = client.scheduler.address
        if cluster is None:
            _check_workers(client, address, max_chains > 1, worker_wait_s)
        dashboard = None
        if importlib.util.find_spec("bokeh") is not None:
            dashboard = client.dashboard_link
            say(f"dask dashboard: {dashboard}")
        else:
            say("dask dashboard: not served (pip install bokeh to get one)")
        n = len(client.scheduler_info().get("workers", {}))
        say(f"dask scheduler {address}: {n} worker(s); {len(pending)} run(s) to do")

        scattered = {
            name: client.scatter(meas, hash=False)
            for name, meas in measurements.items()
            if not isinstance(meas, ErtiError)
        }
        token = uuid.uuid4().hex[:8]
        for i in pending:
            spec = runs[i]
            fut = client.submit(
                run_one,
                scattered[spec.input],
                dict(spec.overrides),
                spec.seed,
                key=f"erti-run-{token}-{i}-{spec.output_name}",
                pure=False,
            )
            futures[fut] = i
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=len(runs), initial=len(runs) - len(pending), unit="run",
                desc="batch", file=sys.stderr, dynamic_ncols=True,
            )  # fmt: skip

        with _sigint_as_flag() as interrupted:
            while futures:
                finished = [f for f in futures if f.done()]
                if interrupted():
                    raise KeyboardInterrupt
                if not finished:
                    time.sleep(0.1)
                    continue
                for fut in finished:
                    i = futures.pop(fut)
                    try:
                        outcome: RunOutcome = fut.result()
                    except Exception as exc:  # the worker died, the task was lost, ...
                        outcome = RunOutcome(
                            None, one_line_error(exc), float("nan"), "", float("nan")
                        )
                    records[i] = _record(runs[i], inputs[runs[i].input][1], outcome, out)
                    ran += 1
                    table()
                    if bar is not None:
                        bar.update(1)
    except KeyboardInterrupt:
        say(f"interrupted: stopping the cluster; {ran} run(s) finished in this batch are kept")
        for fut in futures:
            fut.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
        with contextlib.suppress(Exception):
            client.close(timeout=10)
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)
        if records:
            table()
    parquet, csv_path = table()
    return _summarise(records, out, parquet, csv_path, ran, resumed, address, dashboard)


@contextlib.contextmanager
def _sigint_as_flag():
    """Within the block Ctrl-C (SIGINT) only sets a flag, polled by the caller between
    results, so that it never lands inside Dask's own callbacks; yields the poll."""
    hit = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield hit.is_set
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: hit.set())
    try:
        yield hit.is_set
    finally:
        signal.signal(signal.SIGINT, previous)


def _record(spec: RunSpec, sha256: str, outcome: RunOutcome, out: Path) -> RunRecord:
    common = dict(
        input=spec.input, sha256=sha256, seed=spec.seed, sweep=spec.tag,
        settings=settings_json(dict(spec.overrides)),
    )  # fmt: skip
    if outcome.result is None:
        return RunRecord(
            status=outcome.error or "failed", worker=outcome.worker, task_s=outcome.task_s, **common
        )
    diagnostics = dict(outcome.result.diagnostics)
    diagnostics["batch"] = {
        "input": spec.input,
        "input_sha256": sha256,
        "seed": spec.seed,
        "sweep": dict(spec.sweep),
        "reduced_chi2": outcome.reduced_chi2,
        "worker": outcome.worker,
        "task_s": outcome.task_s,
    }
    result = dataclasses.replace(outcome.result, diagnostics=diagnostics)
    try:
        result.save_json(out / "runs" / spec.output_name)
    except (ErtiError, OSError) as exc:
        return RunRecord(status=one_line_error(exc), worker=outcome.worker, **common)
    return record_from_result(result, output=f"runs/{spec.output_name}", resumed=False, **common)


def _summarise(records, out, parquet, csv_path, ran, resumed, address, dashboard) -> BatchResult:
    rows = tuple(records[i] for i in sorted(records))
    failed = sum(1 for r in rows if r.status != "ok")
    return BatchResult(rows, out, parquet, csv_path, ran, resumed, failed, address, dashboard)
