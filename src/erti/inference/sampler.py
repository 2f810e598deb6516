"""The reversible-jump Metropolis-Hastings sampler.

It draws a move from a weighted list, asks it for a proposal, and alone accepts or
rejects with probability ``min(1, exp(d log posterior + log ratio))`` (Green 1995). Only
the changed wedge's forward model and likelihood are recomputed per move; a ceiling
move recomputes every wedge.

A :class:`Walker` holds one chain's mutable state and runs moves in one of two drivers
that share the accept rule, the MAP tracking and the recording schedule
(:mod:`erti.inference.compiled`):

* the **compiled** driver (every move a registered
  :class:`~erti.inference.moves.KernelMove`, Gaussian likelihood) runs whole segments
  of moves in numba (:func:`erti.inference.compiled.run_segment`);
* the **Python** driver runs anything else: user-defined
  :class:`~erti.inference.moves.Move` objects and the exact Skellam likelihood
  (through :meth:`Posterior.evaluate_wedge` and :meth:`Posterior.evaluate_ceiling`).

From one seed both give the same chain, record for record.

**Recording schedule** (both drivers): the MAP is tracked after every move once
``burn_in`` moves are done; a sample is recorded after move number
``burn_in + j * thin`` for ``j = 1, 2, ...`` (so ``(num_moves - burn_in) // thin``
samples).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from erti.inference.compiled import (
    accept_ceiling,
    accept_global,
    accept_wedge,
    make_loop_work,
    run_segment,
    run_segment_uncached,
    select_move,
    track_map,
)
from erti.inference.moves.base import (
    CEILING,
    GLOBAL,
    NOT_APPLICABLE,
    KernelMove,
    Move,
    make_context,
    make_scratch,
)
from erti.inference.posterior import Posterior
from erti.inference.state import State

__all__ = ["ChainResult", "Walker", "run_chain"]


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


class Walker:
    """One chain: its mutable state, its moves and its records.

    Parameters
    ----------
    posterior : Posterior
    state : State
        Starting point (its cached terms consistent with ``posterior``); copied.
    moves, weights : sequences of equal length
        The moves and their relative frequencies.
    rng : numpy.random.Generator
    compiled : bool, optional
        Use the compiled driver; ``None``: whenever possible (see :attr:`can_compile`).
    inverse_temperature : float
        ``beta`` of the tempered likelihood (1: the posterior).
    """

    def __init__(
        self,
        posterior: Posterior,
        state: State,
        moves: Sequence[Move],
        weights: Sequence[float],
        rng: np.random.Generator,
        *,
        compiled: bool | None = None,
        inverse_temperature: float = 1.0,
    ) -> None:
        if len(moves) != len(weights) or not moves:
            raise ValueError("give one weight per move, and at least one move")
        w = np.asarray(weights, dtype=float)
        if not (np.all(w >= 0) and w.sum() > 0):
            raise ValueError("move weights must be >= 0 and not all zero")
        self.post = posterior
        self.moves = list(moves)
        cum = np.cumsum(w / w.sum())
        cum[-1] = 1.0
        self.move_cum = cum
        self.rng = rng
        # the inverse temperature lives in the kernels' context (``beta`` reads it)
        self.ctx = make_context(posterior, inverse_temperature)
        can = self.can_compile(posterior, self.moves)
        if compiled and not can:
            raise ValueError("these moves or this likelihood have no compiled loop")
        self.compiled = can if compiled is None else bool(compiled)
        self.F = np.array(state.F, dtype=float)
        self.n = np.array(state.n, dtype=np.int64)
        self.loglik = np.array(state.loglik, dtype=float)
        self.scalars = np.array(
            [
                state.ceiling_height_m,
                state.ceiling_albedo,
                state.log_prior,
                posterior.log_posterior(state),
            ]
        )
        self.map_F, self.map_n = self.F.copy(), self.n.copy()
        self.map_loglik, self.map_scalars = self.loglik.copy(), self.scalars.copy()
        self.map_scalars[3] = -np.inf
        L, K = self.F.shape[:2]
        self.scratch = make_scratch(L, K)
        self.work = make_loop_work(L, K, posterior.data.num_bins) if self.compiled else None
        self.move_params = tuple(getattr(m, "params", None) for m in self.moves)
        self._package_moves = all(type(p).__module__.startswith("erti.") for p in self.move_params)
        self.accept = np.zeros((len(self.moves), 4, 2), np.int64)
        self.other_acceptance: dict[str, list[int]] = {}
        self.trace_log_posterior: list[float] = []
        self.trace_num_facets: list[int] = []
        self.trace_ceiling: list[tuple[float, float]] = []
        self.samples: list[tuple[np.ndarray, np.ndarray]] = []

    @property
    def beta(self) -> float:
        """Inverse temperature of the likelihood (1: the posterior); the moves see it too."""
        return float(self.ctx.beta[0])

    @beta.setter
    def beta(self, value: float) -> None:
        self.ctx.beta[0] = float(value)

    @staticmethod
    def can_compile(posterior: Posterior, moves: Sequence[Move]) -> bool:
        """Whether the compiled driver can run these moves on this posterior."""
        return posterior.likelihood == "gaussian" and all(
            isinstance(m, KernelMove) and m.compiled for m in moves
        )

    # --- running ----------------------------------------------------------------------
    def advance(self, num_moves: int, *, track: bool) -> None:
        """Run ``num_moves`` moves; if ``track``, track the MAP after each."""
        if num_moves <= 0:
            return
        if self.compiled:
            loop = run_segment if self._package_moves else run_segment_uncached
            loop(
                self.F,
                self.n,
                self.loglik,
                self.scalars,
                self.map_F,
                self.map_n,
                self.map_loglik,
                self.map_scalars,
                self.ctx,
                self.move_params,
                self.move_cum,
                self.post.ceiling_prior,
                int(num_moves),
                bool(track),
                bool(self.post.use_likelihood),
                self.beta,
                self.rng,
                self.accept,
                self.scratch,
                self.work,
            )
            return
        for _ in range(num_moves):
            self._python_step()
            if track:
                self.track()

    def _python_step(self) -> None:
        rng = self.rng
        j = int(select_move(self.move_cum, rng.random()))
        move = self.moves[j]
        if isinstance(move, KernelMove) and move.compiled:
            k, m, log_ratio, kind = move.kernel_function(
                move.params, self.F, self.n, self.scalars, self.ctx, rng, self.scratch
            )
            if k == NOT_APPLICABLE:
                return
            out = self.scratch.out
            wedge, rows, ceiling = int(k), out[:m], (float(out[0, 0]), float(out[0, 1]))
            counts = self.accept[j, kind]
        else:
            prop = move.propose(self.state(copy=False), rng)
            if prop is None:
                return
            wedge = CEILING if prop.wedge < 0 else int(prop.wedge)
            rows = None if prop.rows is None else np.ascontiguousarray(prop.rows, dtype=float)
            ceiling, log_ratio = prop.ceiling, prop.log_ratio
            counts = self.other_acceptance.setdefault(prop.kind, [0, 0])
        counts[1] += 1
        view = self.state(copy=False)
        if wedge == GLOBAL:
            h, a = ceiling
            newF, newn = self.scratch.tmpF, self.scratch.tmpn
            d_prior, d_facets, ll_all = self.post.evaluate_global(view, newF, newn, h, a)
            if d_prior == -math.inf:
                return
            accepted = accept_global(
                self.F,
                self.n,
                self.loglik,
                self.scalars,
                newF,
                newn,
                h,
                a,
                d_prior,
                d_facets,
                ll_all,
                log_ratio,
                self.beta,
                rng,
            )
        elif wedge == CEILING:
            h, a = ceiling
            d_prior, ll_all = self.post.evaluate_ceiling(view, h, a)
            if d_prior == -math.inf:
                return
            accepted = accept_ceiling(
                self.loglik, self.scalars, h, a, d_prior, ll_all, log_ratio, self.beta, rng
            )
        else:
            rows = rows.reshape(-1, 4)
            d_prior, ll = self.post.evaluate_wedge(view, wedge, rows)
            if d_prior == -math.inf:
                return
            accepted = accept_wedge(
                self.F,
                self.n,
                self.loglik,
                self.scalars,
                wedge,
                rows,
                rows.shape[0],
                d_prior,
                ll,
                log_ratio,
                self.beta,
                rng,
            )
        if accepted:
            counts[0] += 1

    # --- records ----------------------------------------------------------------------
    def track(self) -> None:
        """Track the MAP with the current state (e.g. after a replica swap)."""
        track_map(
            self.F,
            self.n,
            self.loglik,
            self.scalars,
            self.map_F,
            self.map_n,
            self.map_loglik,
            self.map_scalars,
        )

    def record(self) -> None:
        """Append the current state to the traces and samples."""
        n = self.n
        self.trace_log_posterior.append(float(self.scalars[3]))
        self.trace_num_facets.append(int(n.sum()))
        self.trace_ceiling.append((float(self.scalars[0]), float(self.scalars[1])))
        idx = np.repeat(np.arange(n.shape[0]), n)
        self.samples.append((idx, np.concatenate([self.F[k, : n[k]] for k in range(n.shape[0])])))

    @property
    def log_posterior(self) -> float:
        """The current state's (untempered) log posterior."""
        return float(self.scalars[3])

    @property
    def log_likelihood(self) -> float:
        """The current state's log-likelihood (sum over wedges)."""
        return float(np.sum(self.loglik))

    def state(self, *, copy: bool = True) -> State:
        """The current state (``copy=False``: a view of the walker's arrays)."""
        return _as_state(self.F, self.n, self.loglik, self.scalars, copy)

    def swap_states(self, other: Walker) -> None:
        """Exchange the current states (not the records) of two walkers of one posterior."""
        for name in ("F", "n", "loglik", "scalars"):
            a, b = getattr(self, name), getattr(other, name)
            tmp = a.copy()
            a[...] = b
            b[...] = tmp

    def acceptance(self) -> dict[str, list[int]]:
        """``{kind: [accepted, proposed]}`` over every move so far."""
        out: dict[str, list[int]] = {}
        for j, move in enumerate(self.moves):
            for i, kind in enumerate(getattr(move, "kinds", ())):
                acc, tot = (int(v) for v in self.accept[j, i])
                if tot:
                    entry = out.setdefault(kind, [0, 0])
                    entry[0] += acc
                    entry[1] += tot
        for kind, (acc, tot) in self.other_acceptance.items():
            entry = out.setdefault(kind, [0, 0])
            entry[0] += acc
            entry[1] += tot
        return out

    def result(self) -> ChainResult:
        """The chain's :class:`ChainResult` so far."""
        final = self.state()
        if self.map_scalars[3] == -np.inf:
            map_state, map_lp = final, float(self.scalars[3])
        else:
            map_state = _as_state(
                self.map_F, self.map_n, self.map_loglik, self.map_scalars, copy=True
            )
            map_lp = float(self.map_scalars[3])
        return ChainResult(
            final=final,
            map_state=map_state,
            map_log_posterior=map_lp,
            trace_log_posterior=np.asarray(self.trace_log_posterior, dtype=float),
            trace_num_facets=np.asarray(self.trace_num_facets, dtype=np.int64),
            trace_ceiling=np.asarray(self.trace_ceiling, dtype=float).reshape(-1, 2),
            samples=list(self.samples),
            acceptance=self.acceptance(),
        )


def _as_state(F, n, loglik, scalars, copy: bool) -> State:
    c = (lambda a: a.copy()) if copy else (lambda a: a)
    return State(
        F=c(F),
        n=c(n),
        ceiling_height_m=float(scalars[0]),
        ceiling_albedo=float(scalars[1]),
        loglik=c(loglik),
        log_prior=float(scalars[2]),
    )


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
    inverse_temperature: float = 1.0,
    anneal_temperature: float = 1.0,
    anneal_moves: int = 0,
) -> ChainResult:
    """Run ``num_moves`` reversible-jump moves from ``state`` (a warm start is fine).

    Parameters
    ----------
    posterior : Posterior
    state : State
        Starting point (its cached terms must be consistent with ``posterior``); not
        modified.
    moves, weights : sequences of equal length
        The moves and their relative frequencies.
    num_moves : int
    rng : numpy.random.Generator
    burn_in : int
        Moves before recording starts (and before the MAP is tracked).
    thin : int
        Record one sample every ``thin`` moves after burn-in (see the module docstring).
    progress : callable, optional
        Called with the number of moves done, about every 1000 moves.
    compiled : bool, optional
        Use the compiled driver; ``None``: whenever possible.
    inverse_temperature : float
        Inverse temperature of the likelihood (1: the posterior).
    anneal_temperature, anneal_moves : float, int
        Annealed burn-in: over the first ``anneal_moves`` moves (at most the burn-in) the
        likelihood's temperature falls geometrically from ``anneal_temperature`` to 1,
        ``T(i) = anneal_temperature^(1 - i / anneal_moves)``, in steps of 1000 moves;
        the rest of the burn-in and every recorded move run at temperature 1, so the
        samples are of the posterior whatever the schedule (it only moves the start).

    Returns
    -------
    ChainResult
        ``final`` the state after the last move, ``map_state`` the best state after
        burn-in, the traces and samples of the records.
    """
    if thin < 1:
        raise ValueError("thin must be >= 1")
    walker = Walker(
        posterior,
        state,
        moves,
        weights,
        rng,
        compiled=compiled,
        inverse_temperature=inverse_temperature,
    )
    done = 0
    burn = min(max(int(burn_in), 0), num_moves)
    anneal = min(max(int(anneal_moves), 0), burn) if anneal_temperature > 1.0 else 0
    while done < burn:
        count = min(1000, burn - done)
        if done < anneal:
            walker.beta = inverse_temperature / anneal_temperature ** (1.0 - done / anneal)
        else:
            walker.beta = float(inverse_temperature)
        walker.advance(count, track=False)
        done += count
        if progress is not None:
            progress(done)
    walker.beta = float(inverse_temperature)
    reported = done
    while done < num_moves:
        count = min(thin, num_moves - done)
        walker.advance(count, track=True)
        done += count
        if count == thin:
            walker.record()
        if progress is not None and done - reported >= 1000:
            progress(done)
            reported = done
    return walker.result()
