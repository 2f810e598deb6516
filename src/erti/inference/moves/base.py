"""What every move returns, and the interface it implements.

A move proposes; only the sampler accepts or rejects (style.md, "Moves are objects").
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np

from erti.inference.state import State

__all__ = ["Move", "Proposal"]


class Proposal(NamedTuple):
    """A proposed change of one wedge's facets, or of the ceiling.

    Attributes
    ----------
    wedge : int
        The wedge whose facets change, or -1 for a ceiling proposal.
    rows : ndarray of shape (m, 4) or None
        The wedge's complete new facet rows ``[t, a, h, o]``.
    ceiling : tuple of float or None
        New ``(height_m, albedo)`` of the ceiling.
    log_ratio : float
        ``log q(x | x') - log q(x' | x)`` plus the log Jacobian of the transformation:
        everything the acceptance ratio needs besides the posterior ratio.
    kind : str
        Sub-kind for bookkeeping (``"birth"``, ``"death"``, ...).
    """

    wedge: int
    rows: np.ndarray | None
    ceiling: tuple[float, float] | None
    log_ratio: float
    kind: str


class Move(abc.ABC):
    """A reversible-jump proposal kernel."""

    #: Name used in move weights and acceptance statistics.
    name: str = "move"

    @abc.abstractmethod
    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        """Propose a new state from ``state``; ``None`` if the move cannot apply.

        ``None`` counts as a rejected proposal (the chain stays where it is), which
        keeps detailed balance when, e.g., a death is drawn with no facets.
        """
