"""Many reconstructions at once on Dask distributed (``erti batch``); see docs/batch.md.

>>> from erti.batch import run_batch
>>> result = run_batch("manifest.yaml", "out/batch")        # doctest: +SKIP
>>> [r.status for r in result.records]                      # doctest: +SKIP
"""

from erti.batch.manifest import Manifest, RunSpec, load_manifest, plan_runs
from erti.batch.runner import BatchResult, run_batch
from erti.batch.table import COLUMNS, RunRecord
from erti.batch.task import reduced_chi2

__all__ = [
    "COLUMNS",
    "BatchResult",
    "Manifest",
    "RunRecord",
    "RunSpec",
    "load_manifest",
    "plan_runs",
    "reduced_chi2",
    "run_batch",
]
