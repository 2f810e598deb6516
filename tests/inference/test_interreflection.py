"""The interreflection tail (docs/model.md, N.6) against independent computations.

Its column is the wedge's facet model convolved with a causal exponential kernel, so it
depends on the facets and joins the fixed nuisance columns at every evaluation. With its
amplitude ``rho ~ N(mu_t, s_t^2)`` marginalised with the others, the likelihood must
equal the dense multivariate normal density ``N(y; m + B~ mu~, W^-1 + B~ S~ B~')`` with
``B~ = [B; kappa * m]`` (``scipy.stats.multivariate_normal``), up to the constant the
Gaussian likelihood drops; the kernel must equal ``numpy.convolve`` with the kernel
written out.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from test_nuisance import ROWS, L, T, _dropped_constant, _model, _posterior

from erti.errors import ErtiError
from erti.inference.posterior import LevelData, tail_into
from erti.inference.run import build_posterior
from erti.inference.settings import ReconstructionSettings

DECAY = 0.93
#: A gate efficiency: 1 inside, ramps at both ends, 0 outside.
EFF = np.clip(np.minimum(np.arange(50) - 2.0, 46.0 - np.arange(50)) / 3.0, 0.0, 1.0)


def _kernel_column(m: np.ndarray, decay: float, eff: np.ndarray | None = None) -> np.ndarray:
    """``eff_t sum_{j >= 1} (1 - decay) decay^(j - 1) m[t - j]``, by numpy.convolve."""
    j = np.arange(1, m.size + 1)
    kernel = np.concatenate([[0.0], (1 - decay) * decay ** (j[:-1] - 1)])
    out = np.convolve(m, kernel)[: m.size]
    return out if eff is None else out * eff


def test_tail_column_is_the_causal_exponential_convolution():
    rng = np.random.default_rng(0)
    m = rng.uniform(0, 5, size=300)
    out = np.zeros_like(m)
    tail_into(out, m, DECAY, np.zeros(0))
    np.testing.assert_allclose(out, _kernel_column(m, DECAY), rtol=1e-12, atol=1e-12)
    eff = rng.uniform(0, 1, size=m.size)
    tail_into(out, m, DECAY, eff)
    np.testing.assert_allclose(out, _kernel_column(m, DECAY, eff), rtol=1e-12, atol=1e-12)
    # the kernel sums to one: a long constant input gives a tail equal to it
    flat = np.ones(2000)
    tail_into(out := np.zeros_like(flat), flat, DECAY, np.zeros(0))
    assert out[-1] == pytest.approx(1.0, rel=1e-12)
    assert out[0] == 0.0  # causal: nothing before the light arrives


def _with_tail(post, *, mean: float, std: float, no_fixed: bool = False):
    d = post.data
    changes = {"tail_decay": DECAY, "tail_mean": mean, "tail_std": std, "tail_efficiency": EFF}
    if no_fixed:
        defaults = LevelData._field_defaults
        changes.update({f: defaults[f] for f in defaults if f.startswith("nuis_")})
    return build_posterior(d._replace(**changes), ReconstructionSettings())


@pytest.mark.parametrize("J", [0, 1, 2])
def test_marginal_with_tail_matches_dense_multivariate_normal(J):
    rng = np.random.default_rng(11 + J)
    post, basis, mu, std = _posterior(max(J, 1), rng)
    post = _with_tail(post, mean=0.2, std=0.4, no_fixed=J == 0)
    d = post.data
    m = _model()
    c = _kernel_column(m, DECAY, EFF)
    for k in range(L):
        cols = [basis[k][j] for j in range(J)] + [c]
        means = [mu[k][j] for j in range(J)] + [0.2]
        stds = [std[k][j] for j in range(J)] + [0.4]
        B, mean, S = np.array(cols), np.array(means), np.diag(np.array(stds) ** 2)
        cov = np.diag(1.0 / d.inv_var[k]) + B.T @ S @ B
        want = stats.multivariate_normal(mean=m + mean @ B, cov=cov).logpdf(d.y[k])
        got = post.wedge_loglik(k, ROWS, 0.0, 0.0) + _dropped_constant(d.inv_var[k])
        assert got == pytest.approx(want, rel=1e-9, abs=1e-7)


def test_tail_off_is_the_likelihood_without_it():
    rng = np.random.default_rng(3)
    post, *_ = _posterior(1, rng)
    with_zero = build_posterior(post.data._replace(tail_decay=DECAY), ReconstructionSettings())
    for k in range(L):
        assert with_zero.wedge_loglik(k, ROWS, 0.0, 0.0) == post.wedge_loglik(k, ROWS, 0.0, 0.0)


def test_fit_statistics_estimate_the_tail_amplitude():
    """A wedge whose data hold the facet's light plus 0.4 of its tail: the posterior mean
    of the amplitude (generalised least squares, computed here with numpy) is reported."""
    rng = np.random.default_rng(9)
    post, basis, mu, std = _posterior(1, rng)
    m = _model()
    c = _kernel_column(m, DECAY, EFF)
    y = m + 0.4 * c + mu[:, :1] * basis[:, 0] + 2 * rng.standard_normal(T)
    d = post.data._replace(y=y, inv_var=np.full((L, T), 1 / 4.0))
    from erti.inference.nuisance import marginal_terms

    bw, a_inv, b0, const = marginal_terms(basis, mu, std, y, d.inv_var)
    d = d._replace(nuis_bw=bw, nuis_a_inv=a_inv, nuis_b0=b0, nuis_const=const)
    post = _with_tail(build_posterior(d, ReconstructionSettings()), mean=0.0, std=0.5)
    F = np.zeros((L, post.capacity, 4))
    F[:, 0] = ROWS[0]
    fit = post.fit_statistics(post.make_state(F, np.ones(L, np.int64), 0.0, 0.0))
    for k in range(L):
        W = post.data.inv_var[k]
        B = np.array([basis[k][0], c])
        A = (B * W) @ B.T + np.diag(1 / np.array([std[k][0], 0.5]) ** 2)
        beta = np.linalg.solve(
            A, (B * W) @ (y[k] - m) + np.array([mu[k][0], 0.0]) / np.array([std[k][0], 0.5]) ** 2
        )
        assert fit.nuisance[k] == pytest.approx(beta, rel=1e-8)
        assert beta[1] == pytest.approx(0.4, abs=0.05)  # and it is the true size
        assert fit.dof[k] == pytest.approx(T - 4 - 2 - 2.0 / L)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("interreflection", "yes"),
        ("interreflection_length_m", 0.0),
        ("interreflection_length_m", math.inf),
        ("interreflection_prior_std", -1.0),
    ],
)
def test_tail_settings_are_validated(key, value):
    with pytest.raises(ErtiError, match=key):
        ReconstructionSettings.from_mapping({key: value})
