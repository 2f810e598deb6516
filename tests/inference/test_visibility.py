"""The prior's visibility condition: no facet hidden entirely by nearer ones.

Its sampling distribution is checked in ``test_prior_recovery.py``; here its plumbing:
the settings reach the prior, a hidden configuration has log posterior ``-inf`` in both
the Python and the compiled evaluation (with or without the likelihood), and starting
states drop their hidden facets, farthest first.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tiny_model import L, tiny_posterior

from erti.errors import ErtiError
from erti.inference.compiled import _loglik as compiled_wedge_term
from erti.inference.compiled import make_loop_work
from erti.inference.levels import build_posterior
from erti.inference.settings import ReconstructionSettings


def _config(post, heights_m):
    """Wedge 1 holds facets at cells 0, 5, 9 (1.0, 1.5, 1.9 m) of the given heights."""
    F = np.zeros((L, post.capacity, 4))
    n = np.zeros(L, np.int64)
    for i, (t, h) in enumerate(zip((0, 5, 9), heights_m, strict=False)):
        F[1, i] = [t, math.log(0.8), math.log(h), 0.0]
    n[1] = len(heights_m)
    return F, n


def test_a_facet_behind_a_taller_nearer_one_is_outside_the_support():
    # fronto-parallel: the 2 m facet at 1.0 m hides the one at 1.5 m below 3.0 m
    on, off = tiny_posterior(visible_only=True), tiny_posterior()
    F, n = _config(on, (2.0, 2.5))
    rows = F[1, :2]
    assert on.wedge_loglik(1, rows, 4.0, 1.0) == -math.inf
    assert off.wedge_loglik(1, rows, 4.0, 1.0) == 0.0  # tiny model: likelihood off
    assert on.wedge_loglik(1, F[1, :1], 4.0, 1.0) == 0.0
    # taller than the sight line over the nearer one's top: visible
    F2, _ = _config(on, (2.0, 3.2))
    assert on.wedge_loglik(1, F2[1, :2], 4.0, 1.0) == 0.0
    # ... unless the ceiling caps both at the same height: 2.0 m and 2.0 m, hidden
    assert on.wedge_loglik(1, F2[1, :2], 2.0, 1.0) == -math.inf


def test_the_compiled_wedge_term_agrees_with_the_python_one():
    post = tiny_posterior(visible_only=True)
    w = make_loop_work(L, post.capacity, post.data.num_bins)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(200):
        F, _n = _config(post, tuple(rng.uniform(0.3, 3.5, 3)))
        F[1, :3, 3] = rng.normal(0.0, 0.8, 3)
        ceiling = float(rng.uniform(1.5, 4.0))
        py = post.wedge_loglik(1, F[1, :3], ceiling, 1.0)
        rows = np.ascontiguousarray(F[1, :3])
        c = compiled_wedge_term(
            rows, 3, 1, ceiling, 1.0, post.data, post.prior.orientation_max_rad, True, False, w
        )
        assert c == py
        seen.add(py)
    assert seen == {0.0, -math.inf}  # both outcomes occurred


def test_make_state_drops_hidden_facets_farthest_first():
    post = tiny_posterior(visible_only=True)
    # 1.0 m tall 2 m hides 1.5 m (1.2 m) and 1.9 m (2.5 m): the farthest goes first,
    # then the middle one is still hidden and goes too
    F, n = _config(post, (2.0, 1.2, 2.5))
    state = post.make_state(F, n, 4.0, 1.0)
    assert state.n[1] == 1 and state.F[1, 0, 0] == 0
    assert np.isfinite(post.log_posterior(state))
    # 1.0 m tall at 1.0 m hides 1.5 m below 1.5 m (the 1.2 m facet goes) but not the
    # 3.5 m facet at 1.9 m (hidden below 1.9 m): kept
    F, n = _config(post, (1.0, 1.2, 3.5))
    state = post.make_state(F, n, 4.0, 1.0)
    assert state.n[1] == 2 and list(state.F[1, :2, 0]) == [0.0, 9.0]
    # without the condition nothing is dropped
    F, n = _config(post, (2.0, 1.2, 2.5))
    assert tiny_posterior().make_state(F, n, 4.0, 1.0).n[1] == 3


def test_a_setting_that_is_not_a_boolean_is_refused_in_one_line():
    with pytest.raises(ErtiError, match="visible_facets_only must be true or false"):
        ReconstructionSettings.from_mapping({"visible_facets_only": "yes"})


def test_the_setting_reaches_the_prior():
    data = tiny_posterior().data
    assert build_posterior(data, ReconstructionSettings()).prior.visible_only is True
    off = ReconstructionSettings(visible_facets_only=False)
    assert build_posterior(data, off).prior.visible_only is False
