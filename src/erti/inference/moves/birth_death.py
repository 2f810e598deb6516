"""Birth and death of a facet: a reverse pair in one class.

Birth: pick a wedge uniformly, a range cell from the wedge's candidate distribution
``q_k`` (matched filter mixed with a uniform floor), and marks from the conditional
prior given the parents in the previous wedge (docs/inference.md, section 4). Death: remove a
facet chosen uniformly among all ``N``. With ``P(birth) = P(death) = 1/2``:

    log ratio(birth x -> x + xi) = log[(1/(N+1))] - log[(1/L) q_k(t) g(m | parents)]

and its negative for the death of ``xi`` from ``x + xi``; marks are drawn in the
transformed coordinates the prior is written in, so the Jacobian is 1.
"""

from __future__ import annotations

import numpy as np

from erti.inference.moves._kernels import KINDS, NOT_APPLICABLE, birth_death_kernel
from erti.inference.moves.base import Move, Proposal
from erti.inference.posterior import Posterior
from erti.inference.state import State

__all__ = ["BirthDeath"]


class BirthDeath(Move):
    """Add a facet at a candidate range, or remove one."""

    name = "birth_death"

    def __init__(self, posterior: Posterior) -> None:
        self.post = posterior
        cdf = np.cumsum(np.exp(posterior.data.log_candidates), axis=1)
        self.cdf = np.ascontiguousarray(cdf / cdf[:, -1:])
        self._out = np.zeros((posterior.capacity + 1, 4))
        self._buf = np.zeros((3, 3))

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        b = self._buf
        k, m, log_ratio, kind = birth_death_kernel(
            state.F,
            state.n,
            self.post.prior,
            self.post.data.log_candidates,
            self.cdf,
            rng,
            self._out,
            b[0],
            b[1],
            b[2],
        )
        if k == NOT_APPLICABLE:
            return None
        return Proposal(int(k), self._out[:m].copy(), None, float(log_ratio), KINDS[kind])
