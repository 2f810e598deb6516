"""The sampler's accept rule and its compiled inner loop.

:func:`accept_wedge`, :func:`accept_ceiling`, :func:`track_map` and :func:`select_move`
are the one implementation of the Metropolis-Hastings-Green step (Green 1995) that
both drivers of :func:`erti.inference.sampler.run_chain` call: the Python loop (any
:class:`~erti.inference.moves.Move`, any likelihood) calls them once per move from
Python; :func:`run_segment` (built-in kernel moves, Gaussian likelihood) calls them
without leaving compiled code. Randomness comes from the caller's
``numpy.random.Generator`` (numba draws from its bit generator), so one seed gives the
same chain in both drivers; a test compares their whole traces.

The acceptance probability of a proposal ``x -> x'`` at inverse temperature ``beta``
(``beta = 1``: the posterior; ``beta < 1``: a tempered replica, see
:mod:`erti.inference.tempering`) is

    min(1, exp([log p(x') - log p(x)] + beta [log L(x') - log L(x)] + log_ratio))

with ``log p`` the prior (facets and ceiling), ``log L`` the likelihood and
``log_ratio`` the move's proposal ratio with its Jacobian. The state's log posterior
(``scalars[3]``) is always the untempered ``log p + log L``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba import literal_unroll

from erti.inference.moves.base import CEILING, GLOBAL, NOT_APPLICABLE, propose_kernel
from erti.inference.posterior import wedge_loglik_visible, wedge_unchanged
from erti.inference.prior import _full, _local, ceiling_log_prior

__all__ = [
    "LoopWork",
    "accept_ceiling",
    "accept_global",
    "accept_wedge",
    "make_loop_work",
    "run_segment",
    "run_segment_uncached",
    "select_move",
    "track_map",
]


class LoopWork(NamedTuple):
    """Work arrays of the compiled loop (allocated once per chain)."""

    phys: np.ndarray
    model: np.ndarray
    work: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    buf: np.ndarray
    ll_all: np.ndarray


def make_loop_work(num_wedges: int, capacity: int, num_bins: int) -> LoopWork:
    """:class:`LoopWork` for ``num_wedges`` wedges of ``capacity`` facets, ``num_bins`` bins."""
    from erti.forward import work_size

    K = capacity
    return LoopWork(
        np.zeros((K + 1, 4)),
        np.zeros(num_bins),
        np.zeros(work_size(num_bins, K + 1)),
        np.zeros(3 * K + 6, np.int64),
        np.zeros(3 * K + 6, np.int64),
        np.zeros(3),
        np.zeros(num_wedges),
    )


@numba.njit(cache=True)
def select_move(move_cum, u):
    """Index of the move drawn by the uniform ``u`` from the cumulative weights."""
    j = 0
    last = move_cum.shape[0] - 1
    while j < last and u > move_cum[j]:
        j += 1
    return j


@numba.njit(cache=True)
def accept_wedge(F, n, loglik, scalars, k, rows, m, d_prior, ll, log_ratio, beta, rng):
    """Accept or reject new rows ``rows[:m]`` of wedge ``k``; apply them if accepted.

    ``d_prior`` is the change of the log prior, ``ll`` the wedge's new log-likelihood.
    Draws one uniform. Returns whether the proposal was accepted.
    """
    d_lik = ll - loglik[k]
    if math.log(rng.random() + 1e-300) < d_prior + beta * d_lik + log_ratio:
        for i in range(m):
            F[k, i] = rows[i]
        n[k] = m
        loglik[k] = ll
        scalars[2] += d_prior
        scalars[3] += d_prior + d_lik
        return True
    return False


@numba.njit(cache=True)
def accept_ceiling(loglik, scalars, height_m, albedo, d_prior, ll_all, log_ratio, beta, rng):
    """Accept or reject a new ceiling with every wedge's new log-likelihood ``ll_all``."""
    d_lik = 0.0
    for k in range(loglik.shape[0]):
        d_lik += ll_all[k] - loglik[k]
    if math.log(rng.random() + 1e-300) < d_prior + beta * d_lik + log_ratio:
        scalars[0] = height_m
        scalars[1] = albedo
        for k in range(loglik.shape[0]):
            loglik[k] = ll_all[k]
        scalars[3] += d_prior + d_lik
        return True
    return False


@numba.njit(cache=True)
def accept_global(
    F,
    n,
    loglik,
    scalars,
    newF,
    newn,
    height_m,
    albedo,
    d_prior,
    d_log_prior_facets,
    ll_all,
    log_ratio,
    beta,
    rng,
):
    """Accept or reject new facets of every wedge ``(newF, newn)`` and a new ceiling.

    ``d_prior`` is the change of the whole log prior (facets and ceiling),
    ``d_log_prior_facets`` its facet part, ``ll_all`` every wedge's new log-likelihood.
    """
    d_lik = 0.0
    for k in range(loglik.shape[0]):
        d_lik += ll_all[k] - loglik[k]
    if math.log(rng.random() + 1e-300) < d_prior + beta * d_lik + log_ratio:
        F[:] = newF
        n[:] = newn
        for k in range(loglik.shape[0]):
            loglik[k] = ll_all[k]
        scalars[0] = height_m
        scalars[1] = albedo
        scalars[2] += d_log_prior_facets
        scalars[3] += d_prior + d_lik
        return True
    return False


@numba.njit(cache=True)
def track_map(F, n, loglik, scalars, map_F, map_n, map_loglik, map_scalars):
    """Copy the state into the MAP arrays if its log posterior is the highest yet."""
    if scalars[3] > map_scalars[3]:
        map_F[:] = F
        map_n[:] = n
        map_loglik[:] = loglik
        map_scalars[:] = scalars


@numba.njit(cache=True)
def _loglik(rows, nk, k, ceil_h, ceil_a, d, phi_max, visible_only, use_lik, w):
    """Wedge ``k``'s log-likelihood, ``-inf`` where the visibility condition fails."""
    return wedge_loglik_visible(
        d, k, rows, nk, ceil_h, ceil_a, phi_max, visible_only, use_lik, w.phys, w.model, w.work
    )


def _run_segment(
    F,
    n,
    loglik,
    scalars,
    map_F,
    map_n,
    map_loglik,
    map_scalars,
    ctx,
    move_params,
    move_cum,
    ceiling_prior,
    num_moves,
    track,
    use_lik,
    beta,
    rng,
    accept,
    scratch,
    w,
):
    """Run ``num_moves`` moves in place on the state ``(F, n, loglik, scalars)``.

    Parameters
    ----------
    F, n, loglik : the state's arrays (see :class:`erti.inference.state.State`), updated.
    scalars : float64 (4,)
        ``[ceiling_height_m, ceiling_albedo, log_prior, log_posterior]``, updated.
    map_F, map_n, map_loglik, map_scalars :
        The best state seen after a move while ``track`` (``map_scalars[3]`` its log
        posterior), updated.
    ctx : KernelContext
        The level's data and prior.
    move_params : tuple
        The ``params`` of each move (NamedTuples of registered kernel moves).
    move_cum : float64 (M,)
        Cumulative move probabilities, in the order of ``move_params``.
    ceiling_prior : CeilingPrior
    num_moves : int
    track : bool
        Track the MAP after every move.
    use_lik : bool
        ``False`` samples the prior.
    beta : float
        Inverse temperature of the likelihood (1 = the posterior).
    rng : numpy.random.Generator
    accept : int64 (M, max kinds, 2)
        Accepted / proposed counts per move and kind, updated.
    scratch : Scratch
        The kernels' work arrays.
    w : LoopWork
        The loop's work arrays.
    """
    d, p = ctx.data, ctx.prior
    L = n.shape[0]
    K = F.shape[1]
    phi_max = p.orientation_max_rad
    out = scratch.out
    for _ in range(num_moves):
        j = select_move(move_cum, rng.random())
        k = NOT_APPLICABLE
        m = 0
        lr = 0.0
        kind = 0
        i = 0
        for params in literal_unroll(move_params):
            if i == j:
                k, m, lr, kind = propose_kernel(params, F, n, scalars, ctx, rng, scratch)
            i += 1
        if k == CEILING:
            accept[j, kind, 1] += 1
            h = out[0, 0]
            a = out[0, 1]
            dp = ceiling_log_prior(h, a, ceiling_prior) - ceiling_log_prior(
                scalars[0], scalars[1], ceiling_prior
            )
            if dp > -np.inf:
                for kk in range(L):
                    w.ll_all[kk] = _loglik(
                        F[kk], n[kk], kk, h, a, d, phi_max, p.visible_only, use_lik, w
                    )
                if accept_ceiling(loglik, scalars, h, a, dp, w.ll_all, lr, beta, rng):
                    accept[j, kind, 0] += 1
        elif k == GLOBAL:
            accept[j, kind, 1] += 1
            h = out[0, 0]
            a = out[0, 1]
            newF, newn = scratch.tmpF, scratch.tmpn
            dp_c = ceiling_log_prior(h, a, ceiling_prior) - ceiling_log_prior(
                scalars[0], scalars[1], ceiling_prior
            )
            dp_f = _full(newF, newn, p, w.lo, w.hi, w.buf) - scalars[2]
            if dp_c > -np.inf and dp_f > -np.inf:
                same_ceiling = h == scalars[0] and a == scalars[1]
                for kk in range(L):
                    if same_ceiling and wedge_unchanged(F, n, newF, newn, kk):
                        w.ll_all[kk] = loglik[kk]  # the same facets and ceiling: cached
                    else:
                        w.ll_all[kk] = _loglik(
                            newF[kk], newn[kk], kk, h, a, d, phi_max, p.visible_only, use_lik, w
                        )
                if accept_global(
                    F,
                    n,
                    loglik,
                    scalars,
                    newF,
                    newn,
                    h,
                    a,
                    dp_f + dp_c,
                    dp_f,
                    w.ll_all,
                    lr,
                    beta,
                    rng,
                ):
                    accept[j, kind, 0] += 1
        elif k != NOT_APPLICABLE:
            accept[j, kind, 1] += 1
            if m <= K:
                new = _local(F, n, out, m, k, p, w.lo, w.hi, w.buf)
                if new > -np.inf:
                    old = _local(F, n, F[k], n[k], k, p, w.lo, w.hi, w.buf)
                    ll = _loglik(
                        out, m, k, scalars[0], scalars[1], d, phi_max, p.visible_only, use_lik, w
                    )
                    if accept_wedge(F, n, loglik, scalars, k, out, m, new - old, ll, lr, beta, rng):
                        accept[j, kind, 0] += 1
        if track:
            track_map(F, n, loglik, scalars, map_F, map_n, map_loglik, map_scalars)


#: The compiled loop, cached on disk: for moves defined in this package only (a cache
#: entry for a move defined elsewhere would make the cache unreadable where that
#: module cannot be imported).
run_segment = numba.njit(cache=True)(_run_segment)
#: The same loop, not cached: for kernel moves defined outside the package.
run_segment_uncached = numba.njit(cache=False)(_run_segment)
