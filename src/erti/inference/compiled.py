"""The sampler's inner loop compiled with numba: the same moves, the same acceptance.

:func:`erti.inference.sampler.run_chain` drives any :class:`~erti.inference.moves.Move`
objects from Python. For the built-in moves and the Gaussian likelihood this module runs
the identical algorithm without leaving compiled code: it calls the very proposal
kernels the move classes wrap (:mod:`erti.inference.moves._kernels`), the prior's local
terms and the forward model, and accepts with the same Metropolis-Hastings-Green rule.
Randomness comes from the caller's ``numpy.random.Generator`` (numba draws from its bit
generator), so a seed gives the same chain on every run. The prior-recovery test runs
both drivers.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from erti.inference.moves._kernels import (
    NOT_APPLICABLE,
    birth_death_kernel,
    ceiling_kernel,
    dilate_erode_kernel,
    mark_kernel,
    shift_kernel,
)
from erti.inference.posterior import wedge_loglik_compiled
from erti.inference.prior import _local

__all__ = ["run_segment"]


@numba.njit(cache=True)
def _gamma_logpdf(x, shape, scale):
    if x <= 0.0:
        return -np.inf
    return (shape - 1.0) * math.log(x) - x / scale - math.lgamma(shape) - shape * math.log(scale)


@numba.njit(cache=True)
def _loglik(rows, nk, k, ceil_h, ceil_a, d, phi_max, use_lik, phys, model, work):
    if not use_lik:
        return 0.0
    return wedge_loglik_compiled(d, k, rows, nk, ceil_h, ceil_a, phi_max, phys, model, work)


@numba.njit(cache=True)
def _local_prior(F, n, rows, nk, k, p, lo, hi, buf):
    return _local(F, n, rows, nk, k, p, lo, hi, buf)


@numba.njit(cache=True)
def run_segment(
    F,
    n,
    loglik,
    scalars,
    map_F,
    map_n,
    map_loglik,
    map_scalars,
    d,
    p,
    cdf,
    move_cum,
    move_args,
    ceiling_prior,
    num_moves,
    track_map,
    use_lik,
    rng,
    accept,
    work_len,
):
    """Run ``num_moves`` moves in place on the state ``(F, n, loglik, scalars)``.

    Parameters
    ----------
    F, n, loglik : the state's arrays (see :class:`erti.inference.state.State`), updated.
    scalars : float64 (4,)
        ``[ceiling_height_m, ceiling_albedo, log_prior, log_posterior]``, updated.
    map_F, map_n, map_loglik, map_scalars :
        The best state seen while ``track_map`` (``map_scalars[3]`` its log posterior).
    d : LevelData
    p : PriorParams
    cdf : float64 (L, G)
        Cumulative birth-range distribution.
    move_cum : float64 (5,)
        Cumulative move probabilities in the order birth_death, dilate_erode, shift,
        mark, ceiling.
    move_args : float64 (5,)
        ``[dilate offset D (cells), shift std (cells), mark step, flip probability,
        ceiling step]``.
    ceiling_prior : float64 (4,)
        Gamma shape and scale of the ceiling height and albedo.
    accept : int64 (10, 2)
        Accepted / proposed counts per kind, updated.
    work_len : int
        Scratch length for the forward model (``erti.forward.work_size(T, K + 1)``).
    """
    L = n.shape[0]
    K = F.shape[1]
    out = np.zeros((K + 1, 4))
    tmpF = np.zeros_like(F)
    tmpn = np.zeros_like(n)
    phys = np.zeros((K + 1, 4))
    model = np.zeros(d.y.shape[1])
    work = np.zeros(work_len)
    lo = np.zeros(3 * K + 6, np.int64)
    hi = np.zeros(3 * K + 6, np.int64)
    buf = np.zeros(3)
    b1 = np.zeros(3)
    b2 = np.zeros(3)
    ll_all = np.zeros(L)
    D = int(move_args[0])
    G = d.num_cells
    phi_max = p.orientation_max_rad
    for _ in range(num_moves):
        u = rng.random()
        j = 0
        while j < 4 and u > move_cum[j]:
            j += 1
        if j == 0:
            k, m, lr, kind = birth_death_kernel(
                F, n, p, d.log_candidates, cdf, rng, out, buf, b1, b2
            )
        elif j == 1:
            k, m, lr, kind = dilate_erode_kernel(
                F, n, p, D, p.mark_step_std, G, rng, out, tmpF, tmpn
            )
        elif j == 2:
            k, m, lr, kind = shift_kernel(F, n, move_args[1], G, rng, out)
        elif j == 3:
            k, m, lr, kind = mark_kernel(F, n, move_args[2], move_args[3], rng, out)
        else:
            k, m, lr, kind = ceiling_kernel(scalars[0], scalars[1], move_args[4], rng, out)
        if k == NOT_APPLICABLE:
            continue
        accept[kind, 1] += 1
        if k == -1:
            h = out[0, 0]
            a = out[0, 1]
            dp = (
                _gamma_logpdf(h, ceiling_prior[0], ceiling_prior[1])
                + _gamma_logpdf(a, ceiling_prior[2], ceiling_prior[3])
                - _gamma_logpdf(scalars[0], ceiling_prior[0], ceiling_prior[1])
                - _gamma_logpdf(scalars[1], ceiling_prior[2], ceiling_prior[3])
            )
            if dp == -np.inf:
                continue
            dl = 0.0
            for kk in range(L):
                ll_all[kk] = _loglik(F[kk], n[kk], kk, h, a, d, phi_max, use_lik, phys, model, work)
                dl += ll_all[kk] - loglik[kk]
            if math.log(rng.random() + 1e-300) < dp + dl + lr:
                scalars[0] = h
                scalars[1] = a
                for kk in range(L):
                    loglik[kk] = ll_all[kk]
                scalars[3] += dp + dl
                accept[kind, 0] += 1
        else:
            if m > K:
                continue
            new = _local_prior(F, n, out, m, k, p, lo, hi, buf)
            if new == -np.inf:
                continue
            old = _local_prior(F, n, F[k], n[k], k, p, lo, hi, buf)
            ll = _loglik(out, m, k, scalars[0], scalars[1], d, phi_max, use_lik, phys, model, work)
            dlt = new - old + ll - loglik[k]
            if math.log(rng.random() + 1e-300) < dlt + lr:
                for i in range(m):
                    F[k, i] = out[i]
                n[k] = m
                loglik[k] = ll
                scalars[2] += new - old
                scalars[3] += dlt
                accept[kind, 0] += 1
        if track_map and scalars[3] > map_scalars[3]:
            map_F[:] = F
            map_n[:] = n
            map_loglik[:] = loglik
            map_scalars[:] = scalars
