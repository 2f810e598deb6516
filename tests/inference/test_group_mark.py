"""The group mark move: its run against scipy's connected components, its proposal.

The move's correctness as a sampler (symmetry, Jacobian) is proven by the prior recovery
test (``test_prior_recovery.py``); here the pieces it relies on.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from tiny_model import tiny_posterior

from erti.inference.moves import GroupMark
from erti.inference.moves.base import GLOBAL, make_context, make_scratch
from erti.inference.moves.group_mark import group_mark_kernel, neighbour_run


def _random_configuration(rng, L=12, K=3, G=40):
    n = rng.integers(0, K + 1, size=L)
    F = np.zeros((L, K, 4))
    for k in range(L):
        F[k, : n[k], 0] = np.sort(rng.choice(G, size=n[k], replace=False))
        F[k, : n[k], 1:] = rng.normal(size=(n[k], 3))
    return F, n.astype(np.int64)


def _components(F, n, neighbour, k0, half_width):
    """Independent reference: the facets as graph nodes, scipy's connected components."""
    nodes = [(k, i) for k in range(len(n)) for i in range(n[k]) if abs(k - k0) <= half_width]
    index = {v: j for j, v in enumerate(nodes)}
    rows, cols = [], []
    for (k, i), a in index.items():
        for (kk, j), b in index.items():
            if abs(k - kk) == 1 and abs(F[k, i, 0] - F[kk, j, 0]) <= neighbour:
                rows.append(a)
                cols.append(b)
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(nodes), len(nodes)))
    _, labels = connected_components(graph, directed=False)
    return nodes, labels, index


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("half_width", [1, 3, 100])
def test_run_is_the_connected_component(seed, half_width):
    rng = np.random.default_rng(seed)
    F, n = _random_configuration(rng)
    nodes, labels, index = _components(F, n, 4, 5, half_width)
    for i0 in range(n[5]):
        in_run = np.zeros(F.shape[:2], bool)
        size = neighbour_run(F, n, 5, i0, 4, half_width, in_run, np.empty(2 * n.sum(), np.int64))
        label = labels[index[(5, i0)]]
        expected = {v for v, lab in zip(nodes, labels, strict=True) if lab == label}
        got = {(k, i) for k in range(len(n)) for i in range(n[k]) if in_run[k, i]}
        assert got == expected and size == len(expected)


def test_proposal_moves_one_mark_of_the_run_by_one_common_step():
    post = tiny_posterior()
    move = GroupMark([0.5, 0.3, 0.4], half_widths=[100])
    F = np.zeros((3, post.capacity, 4))
    n = np.ones(3, np.int64)
    F[0, 0], F[1, 0], F[2, 0] = [2, 0.1, 0.2, 0.3], [3, 0.4, 0.5, 0.6], [9, 0.7, 0.8, 0.9]
    # cells 2 and 3 are neighbours (<= NEIGHBOUR = 2 cells apart), cell 9 is not
    scalars = np.array([3.0, 2.0, 0.0, 0.0])
    ctx = make_context(post)
    scratch = make_scratch(3, post.capacity)
    rng = np.random.default_rng(0)
    changed_marks = set()
    for _ in range(60):
        k, _, log_ratio, kind = group_mark_kernel(move.params, F, n, scalars, ctx, rng, scratch)
        assert k == GLOBAL and log_ratio == 0.0
        assert scratch.tmpn.tolist() == [1, 1, 1] and scratch.out[0, :2].tolist() == [3.0, 2.0]
        d = scratch.tmpF[:, 0] - F[:, 0]
        assert np.all(d[:, 0] == 0)  # ranges never change
        moved = np.flatnonzero(np.any(d != 0, axis=1))
        assert set(moved.tolist()) in ({0, 1}, {2})  # the run, whole
        cols = np.flatnonzero(np.any(d[moved] != 0, axis=0))
        assert cols.tolist() == [1 + kind]  # one mark, the kind's
        assert np.allclose(d[moved, cols[0]], d[moved[0], cols[0]], rtol=0, atol=1e-12)  # one step
        changed_marks.add(int(cols[0]))
    assert changed_marks == {1, 2, 3}
