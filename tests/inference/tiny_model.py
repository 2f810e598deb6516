"""A tiny posterior (3 wedges x 10 range cells) whose prior can be enumerated exactly."""

from __future__ import annotations

import itertools
import math

import numpy as np

from erti.inference.moves import (
    BirthDeath,
    CeilingJoint,
    CeilingMove,
    DilateErode,
    GroupMark,
    Mark,
    Relocate,
    Shift,
    TemperedWedge,
    Turn,
    Twin,
)
from erti.inference.posterior import LevelData, Posterior
from erti.inference.prior import PriorParams

L, G = 3, 10
HARD_CORE, BOX_HALF, NEIGHBOUR, DILATE = 4, 1, 2, 2
#: The twin move's largest offset (cells): beyond the hard core, so that some twins stand.
TWIN = 5
LOG_BETA = math.log(0.3)
ETA_PER_CELL = 1.0 / (3 * (2 * BOX_HALF + 1))
MEAN0 = np.array([0.2, 0.5, 0.0])
SD0 = np.array([1.0, 0.7, 0.8])
SD_STEP = np.array([0.3, 0.2, 0.25])
PHI_MAX = math.pi / 3
BISECTORS = np.array([2.6, 2.45, 2.3])
CEILING_PRIOR = (4.0, 0.8, 2.0, 1.5)
R0_M, STEP_M = 1.0, 0.1
#: Birth/relocate range distribution: non-uniform (rising with the cell), so that the
#: proposal ratios of both moves are exercised, not cancelled.
LOG_CANDIDATES = np.log(np.tile(np.arange(1.0, G + 1.0), (L, 1)) / (G * (G + 1) / 2))


#: The soft core of :func:`tiny_posterior` (``soft_core=True``): pairs of one wedge's
#: facets closer than this many cells pay the penalty (nats) each.
SOFT_CORE_CELLS, SOFT_CORE_PENALTY = 6, 0.9


def tiny_posterior(*, visible_only: bool = False, soft_core: bool = False) -> Posterior:
    """The tiny model without a likelihood (``visible_only``: the visibility condition;
    ``soft_core``: the soft core ``SOFT_CORE_CELLS``, ``SOFT_CORE_PENALTY``)."""
    prior = PriorParams(
        LOG_BETA,
        ETA_PER_CELL,
        BOX_HALF,
        HARD_CORE,
        NEIGHBOUR,
        MEAN0,
        SD0,
        SD_STEP,
        PHI_MAX,
        BISECTORS,
        G,
        R0_M,
        STEP_M,
        visible_only,
        SOFT_CORE_CELLS if soft_core else 0,
        SOFT_CORE_PENALTY if soft_core else 0.0,
    )
    T = 8
    z = np.zeros((L, T))
    edges = np.stack([BISECTORS - 0.07, BISECTORS + 0.07], axis=1)
    data = LevelData(
        z,
        z,
        z.astype(np.int64),
        z.astype(np.int64),
        edges,
        np.arange(L),
        np.full(L, 0.07),
        BISECTORS,
        0.0,
        6.4e-11,
        np.zeros(0),
        1.0,
        R0_M,
        STEP_M,
        G,
        LOG_CANDIDATES.copy(),
    )
    return Posterior(data, prior, ceiling_prior=CEILING_PRIOR, use_likelihood=False, capacity=4)


def default_moves(post: Posterior, *, tempered: bool = False):
    """Every registered kind of move with test parameters (``tempered``: and the
    tempered wedge move, which mixes so well within a wedge that it would hide a wrong
    move's bias from the negative controls)."""
    moves, weights = (
        [
            BirthDeath(post),
            DilateErode(post, DILATE),
            Shift(post, 1.5),
            Mark(0.6, 0.2),
            CeilingMove(0.3),
            CeilingJoint(0.3),
            Relocate(post),
            GroupMark([0.5, 0.3, 0.4]),
            Turn(0.5, post),
            Twin(post, TWIN),
        ],
        [0.25, 0.2, 0.2, 0.3, 0.05, 0.05, 0.15, 0.15, 0.15, 0.15],
    )
    if tempered:
        moves.append(tempered_wedge(post))
        weights.append(0.1)
    return moves, weights


def tempered_wedge(
    post: Posterior, *, max_temperature: float = 8.0, steps: int = 1, guided: bool = False
) -> TemperedWedge:
    """The tempered wedge move with the tiny model's test parameters (3 rungs)."""
    return TemperedWedge(
        post,
        rungs=3,
        max_temperature=max_temperature,
        steps=steps,
        shift_std_cells=2.0,
        mark_step=0.3,
        flip_probability=0.1,
        guided=guided,
        floor=0.05,
    )


def batch_mean(x: np.ndarray, batches: int = 30) -> tuple[float, float]:
    """Mean of ``x`` and its standard error by batch means."""
    x = np.asarray(x, float)
    b = x[: len(x) // batches * batches].reshape(batches, -1).mean(axis=1)
    return float(b.mean()), float(b.std(ddof=1) / math.sqrt(batches))


def chains_z(a, b, features) -> dict[str, float]:
    """|difference| / standard error of each feature's mean between the chains ``a`` and
    ``b``; ``features(result)`` gives the per-record feature arrays by name."""
    fa, fb = features(a), features(b)
    out = {}
    for key in fa:
        (ma, sa), (mb, sb) = batch_mean(fa[key]), batch_mean(fb[key])
        out[key] = abs(ma - mb) / max(math.hypot(sa, sb), 1e-12)
    return out


def wedge_subsets() -> list[tuple[int, ...]]:
    """Every set of cells of one wedge that respects the hard core."""
    out = []
    for m in range(0, 4):
        for c in itertools.combinations(range(G), m):
            if all(b - a >= HARD_CORE for a, b in itertools.pairwise(c)):
                out.append(c)
    return out


def exact_configurations(*, soft_core: bool = False) -> tuple[list, np.ndarray]:
    """All configurations and their exact prior probabilities (enumeration).

    Written independently of erti.inference.prior: p(x) ~ beta^n exp(-eta A(x)/|B|),
    with A the number of (wedge, cell) grid cells covered by the union of the boxes;
    with ``soft_core`` times ``exp(-SOFT_CORE_PENALTY)`` per pair of one wedge's facets
    closer than ``SOFT_CORE_CELLS``.
    """
    subsets = wedge_subsets()
    configs, logw = [], []
    for combo in itertools.product(subsets, repeat=L):
        covered = np.zeros((L, G), bool)
        for k, cells in enumerate(combo):
            for t in cells:
                covered[max(k - 1, 0) : k + 2, max(t - BOX_HALF, 0) : t + BOX_HALF + 1] = True
        n = sum(len(c) for c in combo)
        pairs = sum(
            1 for cells in combo for a, b in itertools.combinations(cells, 2)
            if abs(a - b) < SOFT_CORE_CELLS
        )  # fmt: skip
        configs.append(combo)
        logw.append(
            n * LOG_BETA - ETA_PER_CELL * covered.sum() - soft_core * SOFT_CORE_PENALTY * pairs
        )
    logw = np.array(logw)
    p = np.exp(logw - logw.max())
    return configs, p / p.sum()


def _orientation_mean(t_parent, o_parent, b_parent, t_child, b_child):
    """Transformed orientation the child expects from one parent (written independently).

    Half the parent's own orientation carried over (same absolute normal), half the
    orientation of the line through the two facets' points on their bisectors, as a
    complex-number computation.
    """
    lim = 0.999 * PHI_MAX
    carried = PHI_MAX * np.tanh(o_parent) + b_parent - b_child
    p = (R0_M + STEP_M * t_parent) * np.exp(1j * b_parent)
    c = (R0_M + STEP_M * t_child) * np.exp(1j * b_child)
    normal = (c - p) * -1j  # tangent turned by -90 degrees
    if (normal * np.conj(c)).real < 0:
        normal = -normal
    implied = np.angle(normal * np.exp(-1j * b_child))
    implied = np.clip(implied, -lim, lim)
    phi = np.clip(0.5 * (carried + implied), -lim, lim)
    return np.arctanh(phi / PHI_MAX)


def ancestral_marks(combo, rng) -> list[list[np.ndarray]]:
    """Marks of a configuration drawn wedge by wedge from the Gaussian Markov chain."""
    marks: list[list[np.ndarray]] = []
    for k, cells in enumerate(combo):
        row = []
        for t in cells:
            parents = (
                []
                if k == 0
                else [
                    (tp, mp)
                    for tp, mp in zip(combo[k - 1], marks[k - 1], strict=True)
                    if abs(tp - t) <= NEIGHBOUR
                ]
            )
            if parents:
                pm = np.array([mp for _, mp in parents])
                mean = np.array(
                    [
                        pm[:, 0].mean(),
                        pm[:, 1].mean(),
                        np.mean(
                            [
                                _orientation_mean(tp, mp[2], BISECTORS[k - 1], t, BISECTORS[k])
                                for tp, mp in parents
                            ]
                        ),
                    ]
                )
                row.append(mean + SD_STEP * rng.standard_normal(3))
            else:
                row.append(MEAN0 + SD0 * rng.standard_normal(3))
        marks.append(row)
    return marks


def tiny_posterior_with_data(strength: float = 12.0) -> Posterior:
    """The tiny model with a Gaussian likelihood: noiseless data of one facet in wedge 1.

    The time axis covers ranges 0.9-1.9 m (the grid's); the data are the forward model
    of one facet at cell 4 of wedge 1 (albedo 1, height 1 m), and the weights are scaled
    so that explaining it gains ``strength`` in log-likelihood over the empty room: a
    posterior that differs clearly from the prior, and from its tempered versions.
    """
    base = tiny_posterior()
    c = 299_792_458.0
    T = 40
    bw = 2 * 0.025 / c
    d = base.data._replace(
        y=np.zeros((L, T)),
        inv_var=np.ones((L, T)),
        lower=np.zeros((L, T), np.int64),
        upper=np.zeros((L, T), np.int64),
        first_bin_s=2 * 0.9 / c,
        bin_width_s=bw,
    )
    post = Posterior(d, base.prior, ceiling_prior=CEILING_PRIOR, use_likelihood=True, capacity=4)
    u = post.wedge_model(1, np.array([[4.0, 0.0, 0.0, 0.0]]), 3.0, 2.0)
    y = np.zeros((L, T))
    y[1] = u
    w = np.full((L, T), 2.0 * strength / float(u @ u))
    d = d._replace(y=y, inv_var=w)
    return Posterior(d, base.prior, ceiling_prior=CEILING_PRIOR, use_likelihood=True, capacity=4)
