"""Replica exchange (parallel tempering) over a ladder of likelihood temperatures.

Replica ``i`` samples the tempered posterior ``p_i(x) ~ prior(x) L(x)^beta_i`` with
``1 = beta_0 > beta_1 > ... > beta_{R-1}`` (a geometric ladder down to
``1 / max_temperature``); hot replicas cross between modes of the posterior that the
cold one cannot leave. Every ``swap_every`` moves, adjacent pairs ``(i, i+1)`` (even
pairs, then odd pairs, alternately) propose to exchange their states, accepted with
probability

    min(1, exp((beta_i - beta_{i+1}) (log L(x_{i+1}) - log L(x_i))))

which keeps the product of the tempered posteriors invariant (Geyer 1991; Earl and Deem
2005), so the cold replica still samples the posterior. Only the cold replica records
samples and tracks the MAP. Each replica runs every move (the cost is ``R`` chains).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from erti.inference.moves.base import Move
from erti.inference.posterior import Posterior
from erti.inference.sampler import ChainResult, Walker
from erti.inference.state import State

__all__ = ["TemperedResult", "geometric_ladder", "run_tempered"]


def geometric_ladder(rungs: int, max_temperature: float) -> np.ndarray:
    """Inverse temperatures ``beta_i = max_temperature^(-i / (rungs - 1))``, i = 0..rungs-1."""
    if rungs < 1:
        raise ValueError("a ladder needs at least one rung")
    if rungs == 1:
        return np.ones(1)
    return max_temperature ** (-np.arange(rungs) / (rungs - 1.0))


@dataclass
class TemperedResult:
    """The cold replica's chain and the swap statistics.

    Attributes
    ----------
    chain : ChainResult
        The cold replica (``beta = 1``): samples, traces, MAP, final state.
    betas : ndarray of shape (R,)
    swaps : ndarray of shape (R - 1, 2), int
        Accepted and proposed swaps of each adjacent pair.
    """

    chain: ChainResult
    betas: np.ndarray
    swaps: np.ndarray


def _swap_log_ratio(beta_i: float, beta_j: float, loglik_i: float, loglik_j: float) -> float:
    """Log acceptance ratio of exchanging the states of replicas at ``beta_i`` and ``beta_j``."""
    return (beta_i - beta_j) * (loglik_j - loglik_i)


def run_tempered(
    posterior: Posterior,
    state: State,
    moves: Sequence[Move],
    weights: Sequence[float],
    num_moves: int,
    rng: np.random.Generator,
    *,
    betas: Sequence[float],
    swap_every: int,
    burn_in: int = 0,
    thin: int = 1,
    progress: Callable[[int], None] | None = None,
    compiled: bool | None = None,
    swap_log_ratio: Callable[[float, float, float, float], float] = _swap_log_ratio,
) -> TemperedResult:
    """Replica exchange: ``len(betas)`` replicas from ``state``, ``num_moves`` moves each.

    Parameters
    ----------
    posterior, state, moves, weights, num_moves, rng, burn_in, thin, progress, compiled :
        As :func:`erti.inference.sampler.run_chain` (for the cold replica; the schedule of
        records and MAP tracking is the same).
    betas : sequence of float
        Inverse temperatures, ``betas[0] == 1`` and decreasing.
    swap_every : int
        Moves per replica between swap rounds.
    swap_log_ratio : callable
        The swap rule (replaceable only to test that a wrong one is caught).
    """
    betas = np.asarray(betas, dtype=float)
    if betas.size < 1 or betas[0] != 1.0 or np.any(np.diff(betas) >= 0) or betas[-1] <= 0:
        raise ValueError("betas must start at 1 and decrease strictly, staying > 0")
    if swap_every < 1 or thin < 1:
        raise ValueError("swap_every and thin must be >= 1")
    walkers = [
        Walker(posterior, state, moves, weights, rng, compiled=compiled, inverse_temperature=b)
        for b in betas
    ]
    cold = walkers[0]
    swaps = np.zeros((max(betas.size - 1, 0), 2), np.int64)
    burn = min(max(int(burn_in), 0), num_moves)
    done, reported, parity = 0, 0, 0
    while done < num_moves:
        next_swap = (done // swap_every + 1) * swap_every
        if done < burn:
            next_record = burn
        else:
            next_record = burn + ((done - burn) // thin + 1) * thin
        stop = min(next_swap, next_record, num_moves)
        count = stop - done
        for w in walkers:
            # moves before burn is done are not tracked; the segment never straddles it
            w.advance(count, track=(w is cold and done >= burn))
        done = stop
        if done == next_swap and betas.size > 1:
            for i in range(parity, betas.size - 1, 2):
                a, b = walkers[i], walkers[i + 1]
                swaps[i, 1] += 1
                log_r = swap_log_ratio(betas[i], betas[i + 1], a.log_likelihood, b.log_likelihood)
                if math.log(rng.random() + 1e-300) < log_r:
                    a.swap_states(b)
                    swaps[i, 0] += 1
            parity = 1 - parity
            if done > burn:
                cold.track()
        if done > burn and (done - burn) % thin == 0:
            cold.record()
        if progress is not None and done - reported >= 1000:
            progress(done)
            reported = done
    return TemperedResult(cold.result(), betas, swaps)
