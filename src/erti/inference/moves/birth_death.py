"""Birth and death of a facet: a reverse pair in one class.

Birth: pick a wedge uniformly, a range cell from the wedge's candidate distribution
``q_k`` (matched filter mixed with a uniform floor), and marks from the conditional
prior given the parents in the previous wedge (erti-model.md section 5). Death: remove a
facet chosen uniformly among all ``N``. With ``P(birth) = P(death) = 1/2``:

    log ratio(birth x -> x + xi) = log[(1/(N+1))] - log[(1/L) q_k(t) g(m | parents)]

and its negative for the death of ``xi`` from ``x + xi``; marks are drawn in the
transformed coordinates the prior is written in, so the Jacobian is 1.
"""

from __future__ import annotations

import math

import numpy as np

from erti.inference.moves.base import Move, Proposal
from erti.inference.posterior import Posterior
from erti.inference.prior import mark_parent_mean
from erti.inference.state import State

__all__ = ["BirthDeath"]


class BirthDeath(Move):
    """Add a facet at a candidate range, or remove one."""

    name = "birth_death"

    def __init__(self, posterior: Posterior) -> None:
        self.post = posterior
        self._cdf = np.cumsum(np.exp(posterior.data.log_candidates), axis=1)
        self._cdf /= self._cdf[:, -1:]
        self._buf = np.zeros(3)

    def _mark_mean_std(self, state: State, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        p = self.post.prior
        cnt = mark_parent_mean(
            state.F,
            state.n,
            state.F[0],
            0,
            -10,
            k,
            t,
            p.neighbour_cells,
            p.bisectors_rad,
            p.orientation_max_rad,
            self._buf,
        )
        if cnt > 0:
            return self._buf.copy(), p.mark_step_std
        return p.mark_mean, p.mark_std

    def _log_q_birth(self, state: State, k: int, row: np.ndarray) -> float:
        """log[(1/L) q_k(t) g(m | parents)] for adding ``row`` to wedge ``k`` of ``state``."""
        L = self.post.data.num_wedges
        mean, std = self._mark_mean_std(state, k, row[0])
        z = (row[1:] - mean) / std
        log_g = float(np.sum(-0.5 * z * z - np.log(std) - 0.5 * math.log(2 * math.pi)))
        return -math.log(L) + float(self.post.data.log_candidates[k, int(row[0])]) + log_g

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        L = self.post.data.num_wedges
        N = state.num_facets
        if rng.random() < 0.5:
            k = int(rng.integers(L))
            t = float(np.searchsorted(self._cdf[k], rng.random(), side="right"))
            t = min(t, self.post.data.num_cells - 1)
            mean, std = self._mark_mean_std(state, k, t)
            marks = mean + std * rng.standard_normal(3)
            row = np.array([t, marks[0], marks[1], marks[2]])
            rows = np.vstack([state.wedge_rows(k), row])
            log_ratio = -math.log(N + 1) - self._log_q_birth(state, k, row)
            return Proposal(k, rows, None, log_ratio, "birth")
        if N == 0:
            return None
        k, i = state.locate(int(rng.integers(N)))
        row = state.F[k, i].copy()
        rows = np.delete(state.wedge_rows(k), i, axis=0)
        # the reverse birth starts from the state without the facet: parents live in
        # wedge k-1, which the death does not change
        log_ratio = self._log_q_birth(state, k, row) + math.log(N)
        return Proposal(k, rows, None, log_ratio, "death")
