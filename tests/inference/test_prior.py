"""The prior's local updates agree with the full prior, on random configurations."""

import numpy as np
import pytest
from tiny_model import (
    ETA_PER_CELL,
    HARD_CORE,
    LOG_BETA,
    SOFT_CORE_CELLS,
    SOFT_CORE_PENALTY,
    exact_configurations,
    tiny_posterior,
)

from erti.inference.prior import full_log_prior, local_log_prior


def _random_state(rng, post):
    L, K = 3, 4
    F = np.zeros((L, K, 4))
    n = np.zeros(L, np.int64)
    for k in range(L):
        cells = []
        for t in rng.permutation(10):
            if all(abs(t - c) >= HARD_CORE for c in cells) and len(cells) < 3:
                cells.append(int(t))
        m = int(rng.integers(0, len(cells) + 1))
        n[k] = m
        F[k, :m, 0] = cells[:m]
        F[k, :m, 1:] = rng.standard_normal((m, 3))
    return F, n


@pytest.mark.parametrize("soft_core", [False, True])
@pytest.mark.parametrize("seed", range(20))
def test_local_difference_equals_full_difference(seed, soft_core):
    rng = np.random.default_rng(seed)
    post = tiny_posterior(soft_core=soft_core)
    F, n = _random_state(rng, post)
    F2, n2 = _random_state(rng, post)
    k = int(rng.integers(3))
    G = F.copy()
    m = G.copy()
    m[k] = F2[k]
    nn = n.copy()
    nn[k] = n2[k]
    d_full = full_log_prior(m, nn, post.prior) - full_log_prior(F, n, post.prior)
    d_local = local_log_prior(F, n, k, F2[k], int(n2[k]), post.prior) - local_log_prior(
        F, n, k, F[k], int(n[k]), post.prior
    )
    assert d_local == pytest.approx(d_full, rel=1e-12, abs=1e-12)


def test_point_process_part_matches_enumeration():
    """With all marks at a value, the prior's point-process part is beta^n exp(-eta A)."""
    post = tiny_posterior()
    F = np.zeros((3, 4, 4))
    n = np.array([1, 2, 0])
    F[0, 0, 0] = 3
    F[1, 0, 0], F[1, 1, 0] = 0, 6
    # union of boxes: rows 0..2 and cells by hand
    covered = np.zeros((3, 10), bool)
    for k, t in ((0, 3), (1, 0), (1, 6)):
        covered[max(k - 1, 0) : k + 2, max(t - 1, 0) : t + 2] = True
    marks_only = full_log_prior(F, n, post.prior) - (3 * LOG_BETA - ETA_PER_CELL * covered.sum())
    F2 = F.copy()
    F2[1, 1, 0] = 7  # moves one box; marks terms unchanged (no parent change within range)
    covered2 = np.zeros((3, 10), bool)
    for k, t in ((0, 3), (1, 0), (1, 7)):
        covered2[max(k - 1, 0) : k + 2, max(t - 1, 0) : t + 2] = True
    marks_only2 = full_log_prior(F2, n, post.prior) - (3 * LOG_BETA - ETA_PER_CELL * covered2.sum())
    assert marks_only == pytest.approx(marks_only2, abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_soft_core_costs_its_penalty_per_close_pair(seed):
    """The prior with the soft core minus without it is ``-penalty`` times the number of
    pairs of one wedge's facets closer than the soft core, counted here."""
    rng = np.random.default_rng(100 + seed)
    F, n = _random_state(rng, tiny_posterior())
    pairs = sum(
        1
        for k in range(3)
        for i in range(n[k])
        for j in range(i + 1, n[k])
        if abs(F[k, i, 0] - F[k, j, 0]) < SOFT_CORE_CELLS
    )
    with_soft = full_log_prior(F, n, tiny_posterior(soft_core=True).prior)
    without = full_log_prior(F, n, tiny_posterior().prior)
    assert with_soft - without == pytest.approx(-SOFT_CORE_PENALTY * pairs, abs=1e-12)


def test_soft_core_on_a_configuration_counted_by_hand():
    """Wedge 0 at cells 0, 4, 8 (two pairs 4 apart; 0 and 8 are 8 apart), wedge 1 at 2
    and 7 (one pair 5 apart), wedge 2 alone: three pairs closer than 6 cells."""
    F = np.zeros((3, 4, 4))
    n = np.array([3, 2, 1])
    F[0, :3, 0] = [0, 4, 8]
    F[1, :2, 0] = [2, 7]
    F[2, 0, 0] = 5
    assert SOFT_CORE_CELLS == 6
    with_soft = full_log_prior(F, n, tiny_posterior(soft_core=True).prior)
    without = full_log_prior(F, n, tiny_posterior().prior)
    assert with_soft - without == pytest.approx(-3 * SOFT_CORE_PENALTY, abs=1e-12)


def test_hard_core_violation_is_impossible():
    post = tiny_posterior()
    F = np.zeros((3, 4, 4))
    n = np.array([2, 0, 0])
    F[0, 0, 0], F[0, 1, 0] = 2, 2 + HARD_CORE - 1
    assert full_log_prior(F, n, post.prior) == -np.inf


def test_enumeration_is_normalised():
    _, p = exact_configurations()
    assert p.sum() == pytest.approx(1.0)
    assert len(p) == 36**3
