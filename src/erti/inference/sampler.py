"""The reversible-jump Metropolis-Hastings sampler.

It draws a move from a weighted list, asks it for a proposal, and alone accepts or
rejects with probability ``min(1, exp(d log posterior + log ratio))`` (Green 1995). Only
the changed wedge's forward model and likelihood are recomputed per move; a ceiling
move recomputes every wedge.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from erti.inference.moves.base import Move
from erti.inference.posterior import Posterior
from erti.inference.state import State

__all__ = ["ChainResult", "run_chain"]


@dataclass
class ChainResult:
    """What one chain at one resolution level produced.

    Attributes
    ----------
    final : State
        The state after the last move.
    map_state : State
        The highest-posterior state visited after burn-in.
    map_log_posterior : float
    trace_log_posterior : ndarray of shape (num_records,)
        Log posterior at each recorded sample (after burn-in).
    trace_num_facets : ndarray of shape (num_records,)
    trace_ceiling : ndarray of shape (num_records, 2)
        Ceiling height (m) and albedo at each record.
    samples : list of tuple
        ``(wedge_indices (m,), rows (m, 4))`` per record: the facets of each sample.
    acceptance : dict
        ``{kind: [accepted, proposed]}`` per proposal kind.
    """

    final: State
    map_state: State
    map_log_posterior: float
    trace_log_posterior: np.ndarray
    trace_num_facets: np.ndarray
    trace_ceiling: np.ndarray
    samples: list = field(default_factory=list)
    acceptance: dict = field(default_factory=dict)


def run_chain(
    posterior: Posterior,
    state: State,
    moves: Sequence[Move],
    weights: Sequence[float],
    num_moves: int,
    rng: np.random.Generator,
    *,
    burn_in: int = 0,
    thin: int = 1,
    progress: Callable[[int], None] | None = None,
    compiled: bool | None = None,
) -> ChainResult:
    """Run ``num_moves`` reversible-jump moves from ``state``.

    Parameters
    ----------
    posterior : Posterior
    state : State
        Starting point (its cached terms must be consistent with ``posterior``).
    moves, weights : sequences of equal length
        The move kernels and their relative frequencies.
    num_moves : int
    rng : numpy.random.Generator
    burn_in : int
        Moves before recording starts (and before the MAP is tracked).
    thin : int
        Record one sample every ``thin`` moves after burn-in.
    progress : callable, optional
        Called with the number of moves done, every 1000 moves.
    compiled : bool, optional
        Run the loop in compiled code (:mod:`erti.inference.compiled`); possible when
        every move is one of the built-in classes (at most one of each) and the
        likelihood is Gaussian. ``None``: whenever possible.

    Returns
    -------
    ChainResult
    """
    plan = _compiled_plan(posterior, moves, weights)
    if compiled is None:
        compiled = plan is not None
    if compiled:
        if plan is None:
            raise ValueError("these moves or this likelihood have no compiled loop")
        return _run_compiled(posterior, state, plan, num_moves, rng, burn_in, thin, progress)
    w = np.asarray(weights, dtype=float)
    cum = list(np.cumsum(w / w.sum()))
    cum[-1] = 1.0
    lp = posterior.log_posterior(state)
    map_state, map_lp = state, -math.inf
    acceptance: dict[str, list[int]] = {}
    tr_lp, tr_n, tr_c, samples = [], [], [], []
    for it in range(num_moves):
        move = moves[bisect.bisect_right(cum, rng.random())]
        prop = move.propose(state, rng)
        if prop is not None:
            stats = acceptance.setdefault(prop.kind, [0, 0])
            stats[1] += 1
            if prop.wedge >= 0:
                d_prior, ll = posterior.evaluate_wedge(state, prop.wedge, prop.rows)
                if d_prior > -math.inf:
                    d = d_prior + ll - state.loglik[prop.wedge]
                    if math.log(rng.random() + 1e-300) < d + prop.log_ratio:
                        state = state.with_wedge(prop.wedge, prop.rows, ll, d_prior)
                        lp += d
                        stats[0] += 1
            else:
                h, a = prop.ceiling
                d_prior, ll_all = posterior.evaluate_ceiling(state, h, a)
                if d_prior > -math.inf:
                    d = d_prior + float(np.sum(ll_all) - np.sum(state.loglik))
                    if math.log(rng.random() + 1e-300) < d + prop.log_ratio:
                        state = state.with_ceiling(h, a, ll_all)
                        lp += d
                        stats[0] += 1
        if it >= burn_in:
            if lp > map_lp:
                map_state, map_lp = state, lp
            if (it - burn_in) % thin == 0:
                tr_lp.append(lp)
                tr_n.append(state.num_facets)
                tr_c.append((state.ceiling_height_m, state.ceiling_albedo))
                idx = np.repeat(np.arange(state.n.shape[0]), state.n)
                rows = np.concatenate([state.wedge_rows(k) for k in range(state.n.shape[0])])
                samples.append((idx, rows))
        if progress is not None and (it + 1) % 1000 == 0:
            progress(it + 1)
    if map_lp == -math.inf:
        map_state, map_lp = state, lp
    return _result(state, map_state, map_lp, tr_lp, tr_n, tr_c, samples, acceptance)


def _result(final, map_state, map_lp, tr_lp, tr_n, tr_c, samples, acceptance) -> ChainResult:
    return ChainResult(
        final=final,
        map_state=map_state,
        map_log_posterior=float(map_lp),
        trace_log_posterior=np.asarray(tr_lp),
        trace_num_facets=np.asarray(tr_n),
        trace_ceiling=np.asarray(tr_c).reshape(-1, 2),
        samples=samples,
        acceptance=acceptance,
    )


_ORDER = ("birth_death", "dilate_erode", "shift", "mark", "ceiling")


def _compiled_plan(posterior: Posterior, moves: Sequence[Move], weights: Sequence[float]):
    """Parameters of the compiled loop for these moves, or None if it cannot run them."""
    from erti.inference.moves import BirthDeath, CeilingMove, DilateErode, Mark, Shift

    if posterior.likelihood != "gaussian":
        return None
    kinds = {BirthDeath: 0, DilateErode: 1, Shift: 2, Mark: 3, CeilingMove: 4}
    w = np.zeros(5)
    args = np.array([0.0, 1.0, 0.1, 0.0, 0.01])
    cdf = None
    for move, weight in zip(moves, weights, strict=True):
        j = kinds.get(type(move))
        if j is None or w[j] > 0:
            return None
        w[j] = weight
        if j == 0:
            cdf = move.cdf
        elif j == 1:
            args[0] = move.D
        elif j == 2:
            args[1] = move.std
        elif j == 3:
            args[2], args[3] = move.step, move.flip
        else:
            args[4] = move.step
    if w.sum() <= 0:
        return None
    if cdf is None:
        cdf = np.ones((posterior.data.num_wedges, posterior.data.num_cells))
    cum = np.cumsum(w / w.sum())
    cum[-1] = 1.0
    return cum, args, np.ascontiguousarray(cdf)


def _run_compiled(posterior, state, plan, num_moves, rng, burn_in, thin, progress):
    from erti.forward import work_size
    from erti.inference.compiled import run_segment
    from erti.inference.moves._kernels import KINDS

    cum, args, cdf = plan
    F, n, loglik = state.F.copy(), state.n.copy(), state.loglik.copy()
    lp = posterior.log_posterior(state)
    scalars = np.array([state.ceiling_height_m, state.ceiling_albedo, state.log_prior, lp])
    map_F, map_n, map_ll = F.copy(), n.copy(), loglik.copy()
    map_scalars = scalars.copy()
    map_scalars[3] = -np.inf
    accept = np.zeros((len(KINDS), 2), np.int64)
    ceiling_prior = np.asarray(posterior.ceiling_prior, dtype=float)
    d, p = posterior.data, posterior.prior
    work_len = work_size(d.num_bins, state.F.shape[1] + 1)

    def segment(count: int, track: bool) -> None:
        run_segment(
            F,
            n,
            loglik,
            scalars,
            map_F,
            map_n,
            map_ll,
            map_scalars,
            d,
            p,
            cdf,
            cum,
            args,
            ceiling_prior,
            count,
            track,
            posterior.use_likelihood,
            rng,
            accept,
            work_len,
        )

    done = 0
    while done < min(burn_in, num_moves):
        count = min(1000, burn_in - done)
        segment(count, False)
        done += count
        if progress is not None:
            progress(done)
    tr_lp, tr_n, tr_c, samples = [], [], [], []
    reported = done
    while done < num_moves:
        count = min(thin, num_moves - done)
        segment(count, True)
        done += count
        tr_lp.append(float(scalars[3]))
        tr_n.append(int(n.sum()))
        tr_c.append((float(scalars[0]), float(scalars[1])))
        idx = np.repeat(np.arange(n.shape[0]), n)
        samples.append((idx, np.concatenate([F[k, : n[k]] for k in range(n.shape[0])])))
        if progress is not None and done - reported >= 1000:
            progress(done)
            reported = done

    def as_state(F_, n_, ll_, sc) -> State:
        return State(
            F=F_.copy(),
            n=n_.copy(),
            ceiling_height_m=float(sc[0]),
            ceiling_albedo=float(sc[1]),
            loglik=ll_.copy(),
            log_prior=float(sc[2]),
        )

    final = as_state(F, n, loglik, scalars)
    if map_scalars[3] == -np.inf:
        map_state, map_lp = final, float(scalars[3])
    else:
        map_state, map_lp = as_state(map_F, map_n, map_ll, map_scalars), float(map_scalars[3])
    acceptance = {KINDS[i]: [int(a), int(t)] for i, (a, t) in enumerate(accept) if t > 0}
    return _result(final, map_state, map_lp, tr_lp, tr_n, tr_c, samples, acceptance)
