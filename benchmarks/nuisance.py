"""Cost of the marginalised nuisance terms in one wedge's log-likelihood.

Times :func:`erti.inference.posterior.wedge_loglik_compiled` on staircase_30s's fine level
(wedge 14, two facets and the ceiling) inside numba, with J = 0 (no nuisance terms),
1 (the pedestal), the default (pedestal and the interreflection tail, whose column is
built at every call), 3 (pedestal, visible shift, late light) fixed columns, and the
default with the relay band following the facets (its column built at every call); the
variants run alternately, 7 rounds of 20 000 calls each, and the medians are printed.

Run: ``.venv/bin/python benchmarks/nuisance.py``. Prints only; never asserts on time.
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import numba
import numpy as np

from erti.forward import work_size
from erti.inference.init import prepare_level
from erti.inference.posterior import wedge_loglik_compiled
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "erti2020"


@numba.njit(cache=True)
def _loop(d, k, rows, nk, ceil_h, ceil_a, phi_max, phys, model, work, n):
    total = 0.0
    for _ in range(n):
        total += wedge_loglik_compiled(d, k, rows, nk, ceil_h, ceil_a, phi_max, phys, model, work)
    return total


def main() -> None:
    meas = read_measurement(DATA / "staircase_30s.mat")
    off = dict(interreflection=False)
    variants = {
        "J=0": dict(pedestal=False, **off),
        "J=1 (pedestal)": dict(pedestal=True, **off),
        "default (+tail)": dict(pedestal=True, interreflection=True),
        "J=3 (fixed)": dict(pedestal=True, late_light=True, visible_shift=True, **off),
        "band on facets": dict(pedestal=True, interreflection=True, relay_band_follows_facets=True),
    }
    levels = {
        name: prepare_level(meas, ReconstructionSettings(**kw))[0] for name, kw in variants.items()
    }
    d0 = levels["J=0"]
    t = (1.10 - d0.min_range_m) / d0.range_step_m
    rows = np.array(
        [[t, 0.0, math.log(0.6), 0.1], [t + 500.0, 0.0, math.log(3.0), -0.2]], dtype=float
    )
    phys = np.zeros((8, 4))
    model = np.zeros(d0.num_bins)
    work = np.zeros(work_size(d0.num_bins, 8))
    phi_max = ReconstructionSettings().orientation_max_rad
    n = 20_000
    times = {name: [] for name in levels}
    for d in levels.values():  # compile / warm up
        _loop(d, 14, rows, 2, 3.85, 0.5, phi_max, phys, model, work, 10)
    for _ in range(7):
        for name, d in levels.items():
            t0 = time.perf_counter()
            _loop(d, 14, rows, 2, 3.85, 0.5, phi_max, phys, model, work, n)
            times[name].append((time.perf_counter() - t0) / n * 1e6)
    base = statistics.median(times["J=0"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:16s} {med:6.2f} us per call (x{med / base:.2f}), T = {d0.num_bins} bins")


if __name__ == "__main__":
    main()
