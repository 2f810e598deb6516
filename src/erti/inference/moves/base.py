"""What every move returns, the interface it implements, and the registry of built-in moves.

A move proposes; only the sampler accepts or rejects (the split of emcee's moves,
Foreman-Mackey et al. 2013).

Two kinds of move exist:

* :class:`Move`: any object with ``propose(state, rng) -> Proposal | None``; the Python
  loop of :func:`erti.inference.sampler.run_chain` drives it (user-defined moves);
* :class:`KernelMove`: a move whose proposal is one numba kernel with the common
  signature below. Subclassing it *is* registering the move: the class declares its
  ``name`` (the key of ``move_weights`` in the settings), the ``kinds`` of proposal it
  makes (acceptance bookkeeping), its ``Params`` (a NamedTuple, the kernel's
  parameters) and its ``kernel``, and builds itself from the settings with
  :meth:`KernelMove.from_settings`. Both the Python loop and the compiled loop
  (:mod:`erti.inference.compiled`) call the same kernel; nothing else in the package
  needs to change to add one.

The kernel signature::

    kernel(params, F, n, scalars, ctx, rng, scratch) -> (wedge, m, log_ratio, kind)

``F, n`` the facet arrays of the state (:class:`~erti.inference.state.State`),
``scalars`` = ``[ceiling_height_m, ceiling_albedo, log_prior, log_posterior]``, ``ctx``
a :class:`KernelContext`, ``scratch`` a :class:`Scratch`. It returns the wedge whose
facets change (new rows in ``scratch.out[:m]``), or :data:`CEILING` with the new
``(height_m, albedo)`` in ``scratch.out[0, :2]``, or :data:`GLOBAL` (every wedge's
facets in ``scratch.tmpF``/``tmpn`` and the ceiling in ``scratch.out[0, :2]``), or
:data:`NOT_APPLICABLE`; the log
proposal ratio including the Jacobian; and the index of the proposal's kind in
``kinds``. Kernels must not modify ``F``, ``n`` or ``scalars``.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np
from numba.extending import overload

from erti.inference.state import State

if TYPE_CHECKING:
    from erti.inference.posterior import Posterior
    from erti.inference.settings import ReconstructionSettings

__all__ = [
    "CEILING",
    "GLOBAL",
    "MOVES",
    "NOT_APPLICABLE",
    "KernelContext",
    "KernelMove",
    "Move",
    "Proposal",
    "Scratch",
    "make_context",
    "make_scratch",
    "propose_kernel",
]

#: Kernel return value ``wedge``: a ceiling proposal.
CEILING = -1
#: Kernel return value ``wedge``: the move does not apply (a rejected proposal).
NOT_APPLICABLE = -2
#: Kernel return value ``wedge``: every wedge and the ceiling change (new facets in
#: ``scratch.tmpF``/``scratch.tmpn``, new ceiling in ``scratch.out[0, :2]``).
GLOBAL = -3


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


class KernelContext(NamedTuple):
    """What a kernel may read besides the state: the level's data, prior and target.

    Attributes
    ----------
    data : LevelData
    prior : PriorParams
    use_likelihood : bool
        ``False``: the chain samples the prior (the likelihood is 0, or ``-inf`` where
        the visibility condition fails).
    beta : ndarray of shape (1,)
        The chain's current inverse temperature of the likelihood (1: the posterior),
        kept up to date by the sampler; read by moves that evaluate the likelihood
        themselves.
    """

    data: Any
    prior: Any
    use_likelihood: bool
    beta: np.ndarray


def make_context(posterior: Posterior, beta: float = 1.0) -> KernelContext:
    """The :class:`KernelContext` of ``posterior`` at inverse temperature ``beta``."""
    return KernelContext(
        posterior.data,
        posterior.prior,
        bool(posterior.use_likelihood),
        np.array([float(beta)]),
    )


class Scratch(NamedTuple):
    """Work arrays of the kernels (allocated once per chain).

    Attributes
    ----------
    out : ndarray of shape (K + 1, 4)
        The proposed rows of the changed wedge (or the ceiling in ``out[0, :2]``).
    tmpF : ndarray of shape (L, K, 4)
    tmpn : ndarray of shape (L,), int64
    buf, b1, b2 : ndarray of shape (3,)
    """

    out: np.ndarray
    tmpF: np.ndarray
    tmpn: np.ndarray
    buf: np.ndarray
    b1: np.ndarray
    b2: np.ndarray


def make_scratch(num_wedges: int, capacity: int) -> Scratch:
    """Kernel work arrays for ``num_wedges`` wedges of ``capacity`` facets."""
    return Scratch(
        np.zeros((capacity + 1, 4)),
        np.zeros((num_wedges, capacity, 4)),
        np.zeros(num_wedges, np.int64),
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
    )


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


#: The registry: move name -> :class:`KernelMove` subclass.
MOVES: dict[str, type[KernelMove]] = {}
_KERNELS: dict[type, Any] = {}


class KernelMove(Move):
    """A move whose proposal is one numba kernel (see the module docstring).

    Subclasses set the class attributes below and define :meth:`from_settings`;
    instances hold their parameters in ``self.params`` (an instance of ``Params``).
    """

    #: Proposal kinds, in the order of the kernel's ``kind`` return value.
    kinds: ClassVar[tuple[str, ...]] = ()
    #: The kernel's parameters (a NamedTuple class).
    Params: ClassVar[type]
    #: The numba kernel (common signature, see the module docstring).
    kernel: ClassVar[Any]

    params: Any

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__ and "kernel" in cls.__dict__:  # a new move, not a variant
            if cls.name in MOVES:
                raise ValueError(f"a move named {cls.name!r} is already registered")
            MOVES[cls.name] = cls
            _KERNELS[cls.Params] = cls.__dict__["kernel"]

    @classmethod
    def from_settings(
        cls, posterior: Posterior, settings: ReconstructionSettings
    ) -> KernelMove:  # pragma: no cover - every registered move overrides it
        """The move with its parameters from the settings, for ``posterior``'s level."""
        raise NotImplementedError

    @property
    def kernel_function(self):
        """The numba kernel of this move."""
        return _KERNELS[type(self.params)]

    @property
    def compiled(self) -> bool:
        """Whether the compiled loop may run this move (its ``propose`` is the kernel's)."""
        return type(self).propose is KernelMove.propose

    def propose(self, state: State, rng: np.random.Generator) -> Proposal | None:
        """Run the kernel on ``state`` (needs ``self.post``, the posterior, for the context)."""
        post = getattr(self, "post", None)
        ctx = make_context(post) if post is not None else None
        K = state.F.shape[1]
        scratch = getattr(self, "_scratch", None)
        if scratch is None or scratch.tmpF.shape != state.F.shape:
            scratch = self._scratch = make_scratch(state.F.shape[0], K)
        scalars = np.array([state.ceiling_height_m, state.ceiling_albedo, state.log_prior, 0.0])
        kernel = _KERNELS[type(self.params)]
        k, m, log_ratio, kind = kernel(self.params, state.F, state.n, scalars, ctx, rng, scratch)
        if k == NOT_APPLICABLE:
            return None
        if k == CEILING:
            h, a = float(scratch.out[0, 0]), float(scratch.out[0, 1])
            return Proposal(-1, None, (h, a), float(log_ratio), self.kinds[kind])
        if k == GLOBAL:
            raise NotImplementedError("a global proposal has no Proposal form; use run_chain")
        return Proposal(int(k), scratch.out[:m].copy(), None, float(log_ratio), self.kinds[kind])


def propose_kernel(params, F, n, scalars, ctx, rng, scratch):  # pragma: no cover
    """Run the kernel of the move whose ``Params`` is ``type(params)`` (compiled code only).

    Resolved at compile time through the registry, so the compiled loop can iterate
    over a heterogeneous tuple of move parameters with ``numba.literal_unroll``.
    """
    raise NotImplementedError("propose_kernel is only callable from compiled code")


@overload(propose_kernel)
def _propose_kernel_overload(params, F, n, scalars, ctx, rng, scratch):
    kernel = _KERNELS.get(getattr(params, "instance_class", None))
    if kernel is None:
        return None

    def impl(params, F, n, scalars, ctx, rng, scratch):
        return kernel(params, F, n, scalars, ctx, rng, scratch)

    return impl
