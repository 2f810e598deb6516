"""Tempered wedge: a tempered transition (Neal 1996) of one wedge's facets.

The chains' modes are often a single wedge's alternatives that no single move connects:
a wall 20-30 cm nearer together with a short black facet in front of it, say, which
the other chain's state would gain 20-100 in log posterior by taking but can reach only
through states far worse than both (docs/inference.md, section 8.5). This move heats
*one wedge's* likelihood, lets that wedge's facets wander at the higher temperatures,
cools it again, and proposes where it ends.

With ``p_j(x) = prior(x) L_k(x)^(beta_j) prod_{l != k} L_l(x)``, the chain's target
``p_0`` (``beta_0`` = the chain's inverse temperature) and a ladder
``beta_0 > beta_1 > ... > beta_R`` (``beta_j = beta_0 T^(-j/R)``), the move draws a
wedge ``k`` uniformly and runs

    x^_0 = x,  x^_j = T_j(x^_(j-1))  (j = 1..R),  xv_R = x^_R,  xv_(j-1) = T_j(xv_j)  (j = R..1)

where ``T_j`` is ``steps`` random-scan Metropolis-Hastings steps on wedge ``k`` alone,
each reversible with respect to ``p_j`` (a birth at a candidate range with marks from
the conditional prior / the death of one of the wedge's facets, a range shift, a mark
step or orientation flip). The end ``x' = xv_0`` is accepted with probability
``min(1, A)``,

    log A = sum_(j=0)^(R-1) (beta_(j+1) - beta_j) log L_k(x^_j)
          + sum_(j=0)^(R-1) (beta_j - beta_(j+1)) log L_k(xv_j)

(Neal 1996, eq. 11): the up-and-down path of reversible transitions is its own reverse,
so ``A`` satisfies detailed balance with respect to ``p_0``. Only wedge ``k``'s
likelihood is tempered, so its differences between rungs are those of one wedge's
data (tens), not of the whole measurement's (thousands): a short ladder suffices, where
replica exchange over the whole likelihood needed tens of rungs (section 8.1).

The sampler accepts with ``d_prior + beta_0 d_lik + log_ratio``; the kernel returns
``log_ratio = log A - d_prior - beta_0 d_lik`` so that the two agree. Its inner steps
evaluate the Gaussian likelihood, so the move runs only with ``likelihood:
gaussian``. With ``guided`` the inner births draw their range from where the wedge's
residual rises (:func:`onset_log_q`), evaluated for the reverse death at the state
after it.

Measured on the 2020 files it is accepted ~30 % of the time but does not make the
chains agree (docs/inference.md, section 8.5), so its default weight is 0.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.forward.kernels import STRIP_SCRATCH, WORK_PER_FACET
from erti.inference.moves._kernels import birth_marks_mean_std, draw_cell
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove
from erti.inference.moves.birth_death import candidate_distribution
from erti.inference.posterior import wedge_loglik_visible, wedge_model_compiled
from erti.inference.prior import _local, _normal_logpdf

__all__ = ["TemperedWedge", "TemperedWedgeParams", "tempered_ladder"]


class TemperedWedgeParams(NamedTuple):
    """Parameters of :class:`TemperedWedge`.

    Attributes
    ----------
    ladder : ndarray of shape (R,)
        ``beta_j / beta_0`` for ``j = 1..R``, decreasing, in (0, 1).
    steps : int
        Inner Metropolis-Hastings steps per rung, up and down.
    shift_std_cells : float
        Std of the inner range shifts, in cells.
    mark_step : float
        Std of the inner mark steps (transformed units).
    flip_probability : float
        Probability that an inner mark step is an orientation flip.
    cdf : ndarray of shape (L, G)
        Cumulative birth-range distribution of each wedge (the birth move's).
    log_q : ndarray of shape (L, G)
        Its log probabilities.
    guided : bool
        Inner births draw their range cell from :func:`onset_log_q` of the current
        state instead of ``cdf``.
    floor : float
        The uniform part of that distribution.
    bin_of_cell : ndarray of shape (G,), int64
    cells_per_bin : ndarray of shape (T,)
        :func:`bin_of_cell` of the level.
    """

    ladder: np.ndarray
    steps: int
    shift_std_cells: float
    mark_step: float
    flip_probability: float
    cdf: np.ndarray
    log_q: np.ndarray
    guided: bool
    floor: float
    bin_of_cell: np.ndarray
    cells_per_bin: np.ndarray


@numba.njit(cache=True)
def onset_log_q(d, k, model, floor, bin_of_cell, cells_per_bin, out):
    """Log birth-range distribution over the cells from where wedge ``k``'s residual rises.

    ``z = (y - gain model) sqrt(w)`` (the residual of the state whose unit-gain model is
    ``model``, in noise units); its onset statistic per bin ``o_b = (z_b + z_(b+1) +
    z_(b+2) - z_(b-1) - z_(b-2) - z_(b-3)) / sqrt(6)``; ``q(cell) = floor / G + (1 -
    floor) max(0, o_b)^2 / (S n_b)`` with ``b`` the cell's bin, ``n_b`` the number of
    cells in it and ``S = sum_b max(0, o_b)^2`` over the bins holding cells. A facet at
    range ``r`` starts returning light at its bin, so light the state does not explain
    draws births to where it starts. ``bin_of_cell`` and ``cells_per_bin`` (``n_b``) are
    :func:`bin_of_cell`'s. Writes ``log q`` into ``out`` (G,).
    """
    y, w = d.y[k], d.inv_var[k]
    T = y.shape[0]
    G = out.shape[0]
    z = np.empty(T)
    for b in range(T):
        z[b] = (y[b] - d.gain * model[b]) * math.sqrt(w[b])
    s = np.zeros(T)
    for b in range(T):
        acc = 0.0
        for j in range(3):
            if b + j < T:
                acc += z[b + j]
            if b - 1 - j >= 0:
                acc -= z[b - 1 - j]
        o = acc / math.sqrt(6.0)
        s[b] = o * o if o > 0.0 else 0.0
    cells = cells_per_bin
    total = 0.0
    for b in range(T):
        if cells[b] > 0:
            total += s[b]
    for t in range(G):
        q = floor / G
        b = bin_of_cell[t]
        if b >= 0 and total > 0.0:
            q += (1.0 - floor) * s[b] / (total * cells[b])
        elif total == 0.0:
            q = 1.0 / G
        out[t] = math.log(q)
    return out


def bin_of_cell(d) -> tuple[np.ndarray, np.ndarray]:
    """The analysis bin where light from each range cell starts, and the cells per bin.

    A facet at range ``r`` first returns light at time ``2 r / c``
    (docs/model.md), in bin ``floor((2 r / c - first_bin_s) / bin_width_s)``.

    Returns
    -------
    bins : ndarray of shape (G,), int64
        Each cell's bin, or -1 outside the time axis.
    cells_per_bin : ndarray of shape (T,)
        The number of cells in each bin (float).
    """
    r = d.min_range_m + d.range_step_m * np.arange(d.num_cells)
    b = np.floor((2.0 * r / SPEED_OF_LIGHT_M_PER_S - d.first_bin_s) / d.bin_width_s)
    b = np.where((b >= 0) & (b < d.y.shape[1]), b, -1).astype(np.int64)
    counts = np.bincount(b[b >= 0], minlength=d.y.shape[1]).astype(float)
    return np.ascontiguousarray(b), np.ascontiguousarray(counts)


def tempered_ladder(rungs: int, max_temperature: float) -> np.ndarray:
    """``beta_j / beta_0 = T^(-j/R)`` for ``j = 1..R`` (geometric, hottest last)."""
    j = np.arange(1, int(rungs) + 1, dtype=float)
    return np.asarray(float(max_temperature) ** (-j / int(rungs)))


@numba.njit(cache=True)
def _state_log_q(params, d, k, rows, m, ceil_h, ceil_a, p, phys, model, work, lq):
    """:func:`onset_log_q` of the state whose wedge ``k`` holds ``rows[:m]``."""
    wedge_model_compiled(d, k, rows, m, ceil_h, ceil_a, p.orientation_max_rad, phys, model, work)
    onset_log_q(d, k, model, params.floor, params.bin_of_cell, params.cells_per_bin, lq)


@numba.njit(cache=True)
def _draw_log_q(lq, u):
    """The cell drawn by the uniform ``u`` from the log probabilities ``lq``."""
    acc = 0.0
    for t in range(lq.shape[0]):
        acc += math.exp(lq[t])
        if u < acc:
            return t
    return lq.shape[0] - 1


@numba.njit(cache=True)
def _inner_step(params, F, n, k, ceil_h, ceil_a, cur, m, ll, lp, b, ctx, prop, bufs, rng):
    """One random-scan MH step on wedge ``k`` (rows ``cur[:m]``) at inverse temperature ``b``.

    The step is reversible with respect to ``prior * L_k^b`` with the other wedges held
    fixed. Updates ``cur`` in place; returns ``(m, ll, lp)``.
    """
    d, p = ctx.data, ctx.prior
    lo, hi, buf, mean, std, phys, model, work, lq = bufs
    K = F.shape[1]
    G = p.num_cells
    u = rng.random()
    lr = 0.0
    for i in range(m):
        prop[i] = cur[i]
    mm = m
    if u < 0.3:  # birth or death within wedge k (1/2 each)
        if rng.random() < 0.5:
            if m >= K:
                return m, ll, lp
            if params.guided:
                _state_log_q(params, d, k, cur, m, ceil_h, ceil_a, p, phys, model, work, lq)
                t = float(_draw_log_q(lq, rng.random()))
                log_qt = lq[int(t)]
            else:
                t = float(draw_cell(params.cdf[k], rng.random()))
                log_qt = params.log_q[k, int(t)]
            birth_marks_mean_std(F, n, k, t, p, buf, mean, std)
            prop[m, 0] = t
            lg = 0.0
            for c in range(3):
                prop[m, 1 + c] = mean[c] + std[c] * rng.standard_normal()
                lg += _normal_logpdf(prop[m, 1 + c], mean[c], std[c])
            mm = m + 1
            # q(birth) = q_k(t) g(m | parents); q(reverse death) = 1 / (m + 1)
            lr = -math.log(m + 1) - log_qt - lg
        else:
            if m == 0:
                return m, ll, lp
            i = rng.integers(0, m)
            t = cur[i, 0]
            birth_marks_mean_std(F, n, k, t, p, buf, mean, std)
            lg = 0.0
            for c in range(3):
                lg += _normal_logpdf(cur[i, 1 + c], mean[c], std[c])
            mm = 0
            for j in range(m):
                if j != i:
                    prop[mm] = cur[j]
                    mm += 1
            if params.guided:  # the reverse birth's distribution, at the state after death
                _state_log_q(params, d, k, prop, mm, ceil_h, ceil_a, p, phys, model, work, lq)
                log_qt = lq[int(t)]
            else:
                log_qt = params.log_q[k, int(t)]
            lr = math.log(m) + log_qt + lg
    elif u < 0.6:  # range shift of one facet (symmetric)
        if m == 0:
            return m, ll, lp
        i = rng.integers(0, m)
        step = float(np.rint(params.shift_std_cells * rng.standard_normal()))
        if step == 0.0:
            step = 1.0 if rng.random() < 0.5 else -1.0
        t = cur[i, 0] + step
        if t < 0 or t > G - 1:
            return m, ll, lp
        prop[i, 0] = t
    else:  # one mark of one facet, or an orientation flip (symmetric)
        if m == 0:
            return m, ll, lp
        i = rng.integers(0, m)
        if rng.random() < params.flip_probability:
            prop[i, 3] = -prop[i, 3]
        else:
            c = 1 + rng.integers(0, 3)
            prop[i, c] += params.mark_step * rng.standard_normal()
    new_lp = _local(F, n, prop, mm, k, p, lo, hi, buf)
    if new_lp == -np.inf:
        return m, ll, lp
    new_ll = wedge_loglik_visible(
        d,
        k,
        prop,
        mm,
        ceil_h,
        ceil_a,
        p.orientation_max_rad,
        p.visible_only,
        ctx.use_likelihood,
        phys,
        model,
        work,
    )
    if new_ll == -np.inf:
        return m, ll, lp
    if math.log(rng.random() + 1e-300) < (new_lp - lp) + b * (new_ll - ll) + lr:
        for i in range(mm):
            cur[i] = prop[i]
        return mm, new_ll, new_lp
    return m, ll, lp


@numba.njit(cache=True)
def tempered_wedge_kernel(params, F, n, scalars, ctx, rng, scratch):
    """A tempered transition of one wedge drawn uniformly; kinds ``("tempered",)``."""
    d, p = ctx.data, ctx.prior
    L, K = n.shape[0], F.shape[1]
    k = rng.integers(0, L)
    ceil_h, ceil_a = scalars[0], scalars[1]
    beta0 = ctx.beta[0]
    T = d.y.shape[1]
    bufs = (
        np.empty(3 * K + 6, np.int64),
        np.empty(3 * K + 6, np.int64),
        np.empty(3),
        np.empty(3),
        np.empty(3),
        np.empty((K + 1, 4)),
        np.empty(T),
        np.empty(T + WORK_PER_FACET * (K + 1) + STRIP_SCRATCH),
        np.empty(p.num_cells),
    )
    cur = scratch.out
    prop = np.empty((K + 1, 4))
    m = n[k]
    for i in range(m):
        cur[i] = F[k, i]
    lo, hi, buf = bufs[0], bufs[1], bufs[2]
    lp0 = _local(F, n, cur, m, k, p, lo, hi, buf)
    ll0 = wedge_loglik_visible(
        d,
        k,
        cur,
        m,
        ceil_h,
        ceil_a,
        p.orientation_max_rad,
        p.visible_only,
        ctx.use_likelihood,
        bufs[5],
        bufs[6],
        bufs[7],
    )
    if lp0 == -np.inf or ll0 == -np.inf:  # not a state of the chain (cannot happen)
        return NOT_APPLICABLE, 0, 0.0, 0
    lp, ll = lp0, ll0
    R = params.ladder.shape[0]
    log_a = 0.0
    b_prev = beta0
    for j in range(R):  # up: x^_j -> x^_(j+1) with T_(j+1)
        b = beta0 * params.ladder[j]
        log_a += (b - b_prev) * ll
        for _ in range(params.steps):
            m, ll, lp = _inner_step(
                params, F, n, k, ceil_h, ceil_a, cur, m, ll, lp, b, ctx, prop, bufs, rng
            )
        b_prev = b
    for j in range(R - 1, -1, -1):  # down: xv_(j+1) -> xv_j with T_(j+1)
        b = beta0 * params.ladder[j]
        for _ in range(params.steps):
            m, ll, lp = _inner_step(
                params, F, n, k, ceil_h, ceil_a, cur, m, ll, lp, b, ctx, prop, bufs, rng
            )
        b_next = beta0 * params.ladder[j - 1] if j > 0 else beta0
        log_a += (b_next - b) * ll
    return k, m, log_a - (lp - lp0) - beta0 * (ll - ll0), 0


class TemperedWedge(KernelMove):
    """Heat one wedge's likelihood, let its facets wander, cool it, propose the end."""

    name = "tempered_wedge"
    kinds = ("tempered",)
    Params = TemperedWedgeParams
    kernel = tempered_wedge_kernel

    def __init__(
        self,
        posterior,
        *,
        rungs: int,
        max_temperature: float,
        steps: int,
        shift_std_cells: float,
        mark_step: float,
        flip_probability: float,
        guided: bool,
        floor: float,
    ) -> None:
        """The move with its parameters (their defaults are the settings', see
        :meth:`from_settings`)."""
        if posterior.likelihood != "gaussian":
            raise ErtiError(
                "move_weights.tempered_wedge needs likelihood: gaussian "
                f"(its inner steps evaluate it), got {posterior.likelihood!r}"
            )
        self.post = posterior
        cdf, log_q = candidate_distribution(posterior.data.log_candidates)
        self.params = TemperedWedgeParams(
            tempered_ladder(rungs, max_temperature),
            int(steps),
            float(shift_std_cells),
            float(mark_step),
            float(flip_probability),
            cdf,
            log_q,
            bool(guided),
            float(floor),
            *bin_of_cell(posterior.data),
        )

    @classmethod
    def from_settings(cls, posterior, settings) -> TemperedWedge:
        """``tempered_wedge_rungs``, ``_max_temperature``, ``_steps``, ``_shift_std_m``;
        the inner mark steps are the mark move's (``mark_step_std``,
        ``mark_flip_probability``)."""
        return cls(
            posterior,
            rungs=settings.tempered_wedge_rungs,
            max_temperature=settings.tempered_wedge_max_temperature,
            steps=settings.tempered_wedge_steps,
            shift_std_cells=settings.tempered_wedge_shift_std_m / posterior.data.range_step_m,
            mark_step=settings.mark_step_std,
            flip_probability=settings.mark_flip_probability,
            guided=settings.tempered_wedge_guided,
            floor=settings.candidate_floor,
        )
