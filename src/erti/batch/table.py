"""The batch's summary table: one row per run, written as Parquet and CSV (atomically)."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from erti.io.atomic import atomic_path
from erti.reconstruction import Reconstruction

__all__ = ["COLUMNS", "RunRecord", "record_from_result", "write_summary"]


@dataclass(frozen=True)
class RunRecord:
    """One row of ``summary.parquet`` / ``summary.csv``.

    Attributes
    ----------
    input : str
        The input as expanded from the manifest (absolute path or dataset name).
    sha256 : str
        SHA-256 of the input file's bytes ("" if it could not be read).
    seed : int
    sweep : str
        The sweep tag (``key=value,...``; "" without a sweep).
    settings : str
        JSON of the settings that differ from the defaults for this run.
    status : str
        ``"ok"`` or the run's one-line error.
    num_facets : int
        Reported facets (-1 on error).
    num_facets_sure : int
        Facets with existence probability >= 0.9 (-1 on error).
    ceiling_height_m, ceiling_height_std_m : float
        Posterior mean and std of the ceiling height (m); NaN if none.
    chi2_per_dof : float
        The result's own goodness of fit, ``diagnostics["fit"]["chi2_per_dof"]`` (chi^2
        per degree of freedom over the gated bins, docs/inference.md); NaN if the result
        does not carry it.
    reduced_chi2 : float
        Goodness of fit computed by the batch, :func:`erti.batch.task.reduced_chi2`
        (the same for results of every erti version).
    rhat_max : float
        Chain agreement: the largest split R-hat of the result's diagnostics (NaN with
        one chain); < 1.1 good.
    runtime_s : float
        The reconstruction's own runtime (s), as the result records it.
    task_s : float
        Wall time of the task on its worker (s).
    worker : str
        Dask worker address that ran it.
    output : str
        The run's JSON, relative to the batch folder (``runs/...``); "" on error.
    resumed : bool
        True if the output existed already (same input hash and settings) and was kept.
    """

    input: str
    sha256: str
    seed: int
    sweep: str
    settings: str
    status: str
    num_facets: int = -1
    num_facets_sure: int = -1
    ceiling_height_m: float = math.nan
    ceiling_height_std_m: float = math.nan
    chi2_per_dof: float = math.nan
    reduced_chi2: float = math.nan
    rhat_max: float = math.nan
    runtime_s: float = math.nan
    task_s: float = math.nan
    worker: str = ""
    output: str = ""
    resumed: bool = False


COLUMNS = tuple(f.name for f in dataclasses.fields(RunRecord))


def _max_rhat(result: Reconstruction) -> float:
    values = [
        float(v)
        for v in (result.diagnostics.get("rhat") or {}).values()
        if isinstance(v, (int, float)) and math.isfinite(v)
    ]
    return max(values) if values else math.nan


def record_from_result(
    result: Reconstruction,
    *,
    input: str,
    sha256: str,
    seed: int,
    sweep: str,
    settings: str,
    output: str,
    resumed: bool,
) -> RunRecord:
    """The row of a successful run, from its result (``diagnostics["batch"]`` included)."""
    batch = result.diagnostics.get("batch") or {}
    c = result.ceiling
    chi2 = batch.get("reduced_chi2")
    own = (result.diagnostics.get("fit") or {}).get("chi2_per_dof")
    task = batch.get("task_s")
    return RunRecord(
        input=input,
        sha256=sha256,
        seed=seed,
        sweep=sweep,
        settings=settings,
        status="ok",
        num_facets=len(result.facets),
        num_facets_sure=sum(1 for f in result.facets if f.existence_probability >= 0.9),
        ceiling_height_m=math.nan if c is None else c.height_m,
        ceiling_height_std_m=math.nan if c is None else c.height_std_m,
        chi2_per_dof=float(own) if isinstance(own, (int, float)) else math.nan,
        reduced_chi2=math.nan if chi2 is None else float(chi2),
        rhat_max=_max_rhat(result),
        runtime_s=float(result.runtime_s),
        task_s=math.nan if task is None else float(task),
        worker=str(batch.get("worker", "")),
        output=output,
        resumed=resumed,
    )


def _csv_text(records: list[RunRecord]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in records:
        row = []
        for v in dataclasses.astuple(r):
            if isinstance(v, float):
                row.append("" if math.isnan(v) else repr(v))
            else:
                row.append(v)
        w.writerow(row)
    return buf.getvalue()


def write_summary(records: list[RunRecord], folder: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``summary.parquet`` and ``summary.csv`` into ``folder`` (atomically each).

    Returns
    -------
    (Path, Path)
        The Parquet and CSV files.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(folder)
    types = {
        "seed": pa.int64(),
        "num_facets": pa.int64(),
        "num_facets_sure": pa.int64(),
        "resumed": pa.bool_(),
    }
    schema = pa.schema(
        [
            (
                f.name,
                types.get(f.name, pa.float64() if f.type in (float, "float") else pa.string()),
            )
            for f in dataclasses.fields(RunRecord)
        ]
    )
    table = pa.Table.from_pylist([dataclasses.asdict(r) for r in records], schema=schema)
    parquet = folder / "summary.parquet"
    with atomic_path(parquet) as tmp:
        pq.write_table(table, tmp)
    csv_path = folder / "summary.csv"
    with atomic_path(csv_path) as tmp:
        tmp.write_text(_csv_text(records), encoding="utf-8")
    return parquet, csv_path


def settings_json(overrides: dict) -> str:
    """The overrides as compact, key-sorted JSON (the table's ``settings`` column)."""
    return json.dumps(overrides, sort_keys=True, separators=(",", ":"))
