"""Time one wedge response plus its Gaussian log-likelihood (docs/model.md, "Speed").

Scene: a facet at 1.1 m (0.6 m tall) in front of a facet at 2.4 m (3 m tall), a ceiling at
3.8 m; wedge 22 of the 45-spot 2020 layout (geometric half-angle 0.95 pi / 88); 781 bins of
64 ps from t = 0; Gaussian instrument response of FWHM 300 ps (the order of the 2020
SPAD + laser jitter; 15 samples at 64 ps). Reports the median over many repeats, after JIT
warm-up, of (a) a Python call of a numba wrapper and (b) N calls inside one numba
function, divided by N; and (c) one :func:`erti.forward.facet_light` call (the own light
and shadow every reported facet gets: two validated transients).

Run: ``.venv/bin/python benchmarks/forward.py``
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from erti.forward import facet_light, gaussian_loglik, model_into, model_loglik, work_size
from erti.irf import gaussian_irf

NUM_BINS = 781
BIN_WIDTH_S = 64e-12
FWHM_S = 300e-12
NUM_WEDGES = 44
HALF_ANGLE_RAD = 0.5 * 0.95 * math.pi / NUM_WEDGES


@numba.njit(cache=True)
def one_call(out, facets, n, zc, ac, g, t0, dt, irf, work, y, inv_var, gain):
    """One wedge response + log-likelihood (what the sampler pays per move)."""
    model_into(out, facets, n, zc, ac, g, t0, dt, irf, work)
    return gaussian_loglik(out, y, inv_var, gain)


@numba.njit(cache=True)
def one_fused(out, facets, n, zc, ac, g, t0, dt, irf, work, y, inv_var, gain):
    """The same through the fused kernel :func:`erti.forward.model_loglik`."""
    return model_loglik(out, facets, n, zc, ac, g, t0, dt, irf, y, inv_var, gain, work)


@numba.njit(cache=True)
def many_fused(num_calls, out, facets, n, zc, ac, g, t0, dt, irf, work, y, inv_var, gain):
    """``num_calls`` fused calls inside numba (distance jittered as in :func:`many_calls`)."""
    acc = 0.0
    for k in range(num_calls):
        facets[0, 0] = 1.1 + 1e-6 * (k % 7)
        acc += one_fused(out, facets, n, zc, ac, g, t0, dt, irf, work, y, inv_var, gain)
    facets[0, 0] = 1.1
    return acc


@numba.njit(cache=True)
def many_calls(num_calls, out, facets, n, zc, ac, g, t0, dt, irf, work, y, inv_var, gain):
    """``num_calls`` responses inside numba; the distance jitters so nothing is hoisted."""
    acc = 0.0
    for k in range(num_calls):
        facets[0, 0] = 1.1 + 1e-6 * (k % 7)
        acc += one_call(out, facets, n, zc, ac, g, t0, dt, irf, work, y, inv_var, gain)
    facets[0, 0] = 1.1
    return acc


def main() -> None:
    facets = np.array([[1.1, 0.6, 1.0, 0.1], [2.4, 3.0, 0.8, -0.2]])
    zc, ac = 3.8, 0.5
    irf = gaussian_irf(FWHM_S, BIN_WIDTH_S)
    out = np.zeros(NUM_BINS)
    work = np.zeros(work_size(NUM_BINS, 8))
    rng = np.random.default_rng(0)
    y = rng.normal(size=NUM_BINS)
    inv_var = np.ones(NUM_BINS)
    args = (out, facets, 2, zc, ac, HALF_ANGLE_RAD, 0.0, BIN_WIDTH_S, irf, work, y, inv_var, 1e4)
    one_call(*args)
    many_calls(10, *args)
    many_fused(10, *args)
    support = np.flatnonzero(out)
    print(
        f"wedge g = {HALF_ANGLE_RAD:.5f} rad, {NUM_BINS} bins x {BIN_WIDTH_S * 1e12:.0f} ps, "
        f"IRF FWHM {FWHM_S * 1e12:.0f} ps ({irf.size} samples); non-zero bins "
        f"{support[0]}..{support[-1]}"
    )
    reps = 20000
    times = np.empty(reps)
    for i in range(reps):
        t = time.perf_counter()
        one_call(*args)
        times[i] = time.perf_counter() - t
    print(f"from Python (one call per numba dispatch): median {np.median(times) * 1e6:.2f} us")
    num_calls = 2000
    per = np.empty(50)
    for i in range(per.size):
        t = time.perf_counter()
        many_calls(num_calls, *args)
        per[i] = (time.perf_counter() - t) / num_calls
    print(f"inside numba (loop of {num_calls} calls / N):   median {np.median(per) * 1e6:.2f} us")
    for i in range(per.size):
        t = time.perf_counter()
        many_fused(num_calls, *args)
        per[i] = (time.perf_counter() - t) / num_calls
    print(f"inside numba, fused model_loglik:        median {np.median(per) * 1e6:.2f} us")
    args_no_irf = args[:8] + (np.zeros(0),) + args[9:]
    for i in range(per.size):
        t = time.perf_counter()
        many_calls(num_calls, *args_no_irf)
        per[i] = (time.perf_counter() - t) / num_calls
    print(f"inside numba, without IRF:               median {np.median(per) * 1e6:.2f} us")
    # what each reported facet costs the result's diagnostics (docs/inference.md, section 6)
    facet_light(facets, 0, (zc, ac), HALF_ANGLE_RAD, 0.0, BIN_WIDTH_S, NUM_BINS, irf)
    light = np.empty(2000)
    for i in range(light.size):
        t = time.perf_counter()
        facet_light(facets, 0, (zc, ac), HALF_ANGLE_RAD, 0.0, BIN_WIDTH_S, NUM_BINS, irf)
        light[i] = time.perf_counter() - t
    print(
        f"facet_light (own light and shadow), from Python: median {np.median(light) * 1e6:.1f} us"
    )


if __name__ == "__main__":
    main()
