"""The occluded-ceiling term (docs/model.md, N.8) against independent computations.

Its column is the single-bounce ceiling's light that the wedge's facets hide. It must
equal what erti's brute-force renderer (:mod:`erti.render`, patch sums with ray tests)
adds when hidden ceiling patches are let through (``occluded_ceiling=1`` minus ``0``);
with its amplitude and the interreflection tail's marginalised alongside the fixed
columns, the likelihood must equal the dense multivariate normal density
``N(y; m + B~ mu~, W^-1 + B~ S~ B~')`` (``scipy.stats.multivariate_normal``), up to the
constant the Gaussian likelihood drops.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.forward import occluded_ceiling_into, wedge_transient, work_size
from erti.geometry import facet_endpoints
from erti.inference.nuisance import marginal_terms
from erti.inference.posterior import LevelData, tail_into
from erti.inference.run import build_posterior
from erti.inference.settings import ReconstructionSettings
from erti.irf import gaussian_irf
from erti.render import render_azimuth_range
from erti.scene import Ceiling, Scene, Wall

WEDGE = (1.45, 1.62)  # rad: a wedge of 10 degrees
G = 0.5 * (WEDGE[1] - WEDGE[0])
BIN_S = 64e-12
CEILING = (3.0, 0.8)
#: [u, eta, albedo, phi]: a tall wall at 1.6 m and a low object before it.
FACETS = np.array([[1.0, 0.5, 1.0, 0.1], [1.6, 2.2, 0.9, -0.2]])


def _scene(facets, ceiling) -> Scene:
    walls = []
    for u, eta, alb, phi in facets:
        p0, p1 = facet_endpoints(u, phi, WEDGE[0], WEDGE[1])
        e = (p1 - p0) / np.linalg.norm(p1 - p0)
        walls.append(Wall(tuple(p0 - 0.02 * e), tuple(p1 + 0.02 * e), height_m=eta, albedo=alb))
    return Scene(walls=tuple(walls), ceiling=Ceiling(*ceiling))


def _column(facets, ceiling, n, irf) -> np.ndarray:
    out = np.zeros(n)
    f = np.ascontiguousarray(facets, dtype=float)
    occluded_ceiling_into(
        out, f, f.shape[0], *ceiling, G, 0.0, BIN_S, irf, np.zeros(work_size(n, f.shape[0]))
    )
    return out


@pytest.mark.parametrize("fwhm_s", [None, 200e-12])
def test_column_is_the_renderers_hidden_ceiling(fwhm_s):
    n = int(math.ceil(6.0 / (0.5 * SPEED_OF_LIGHT_M_PER_S * BIN_S)))
    irf = np.zeros(0) if fwhm_s is None else gaussian_irf(fwhm_s, BIN_S)
    scene = _scene(FACETS, CEILING)
    kw = dict(irf=None if fwhm_s is None else irf)
    through = render_azimuth_range(scene, *WEDGE, 0.0, BIN_S, n, occluded_ceiling=1.0, **kw)
    dark = render_azimuth_range(scene, *WEDGE, 0.0, BIN_S, n, **kw)
    brute = through - dark
    got = _column(FACETS, CEILING, n, irf)
    assert brute.sum() > 0.05 * np.abs(dark).sum()  # the tall wall hides much ceiling
    assert np.abs(got - brute).sum() / brute.sum() < 0.01
    # nothing before the wall's top hides the ceiling: sqrt(d^2 z_c^2 / eta^2 + z_c^2)
    hidden_from_m = math.hypot(1.6 * math.cos(G + 0.2) * CEILING[0] / 2.2, CEILING[0])
    r = 0.5 * SPEED_OF_LIGHT_M_PER_S * BIN_S * (np.arange(n) + 0.5)
    if fwhm_s is None:
        assert np.all(got[r < hidden_from_m - 0.05] == 0.0)
    # the column and the visible ceiling add up to the free ceiling of the closed form
    blur = kw["irf"]
    free = wedge_transient(np.zeros((0, 4)), CEILING, G, 0.0, BIN_S, n, blur)
    visible = wedge_transient(FACETS, CEILING, G, 0.0, BIN_S, n, blur) - wedge_transient(
        FACETS, None, G, 0.0, BIN_S, n, blur
    )
    np.testing.assert_allclose(got + visible, free, rtol=1e-9, atol=1e-12 * free.max())


def test_column_is_zero_without_occluder_or_ceiling():
    n = 500
    assert not _column(np.zeros((0, 4)), CEILING, n, np.zeros(0)).any()
    assert not _column(FACETS, (3.0, 0.0), n, np.zeros(0)).any()
    low = np.array([[1.0, 0.05, 1.0, 0.0]])  # hides the ceiling only beyond the axis
    assert not _column(low, CEILING, n, np.zeros(0)).any()


# --- the marginal likelihood with the tail and the occluded ceiling -------------------

L, T = 2, 420
FIRST_BIN_S = 2 * 0.9 / SPEED_OF_LIGHT_M_PER_S
MIN_RANGE_M, RANGE_STEP_M, NUM_CELLS = 0.6, 0.01, 300
PHI_MAX = ReconstructionSettings().orientation_max_rad
GAIN = 2.0e5
ROWS = np.array(
    [[40.0, math.log(1.0), math.log(0.5), 0.3], [100.0, math.log(0.9), math.log(2.2), -0.4]]
)  # transformed [t, a, h, o]: 1.0 m and 1.6 m
DECAY = 0.93


def _physical(rows):
    out = np.empty_like(rows)
    out[:, 0] = MIN_RANGE_M + rows[:, 0] * RANGE_STEP_M
    out[:, 1] = np.exp(rows[:, 2])
    out[:, 2] = np.exp(rows[:, 1])
    out[:, 3] = PHI_MAX * np.tanh(rows[:, 3])
    return out


def _fixed_fields(basis, mu, std, y, inv_var) -> dict:
    """The :class:`LevelData` fields of fixed nuisance columns ``basis`` (L, J, T)."""
    bw, a_inv, b0, const = marginal_terms(basis, mu, std, y, inv_var)
    return dict(
        nuis_basis=basis,
        nuis_bw=bw,
        nuis_a_inv=a_inv,
        nuis_b0=b0,
        nuis_const=const,
        nuis_mean=mu,
        nuis_std=std,
    )


def _data(J: int, rng, *, tail: bool, occl: tuple[float, float]) -> LevelData:
    irf = gaussian_irf(1.0e-10, BIN_S)
    m = GAIN * wedge_transient(_physical(ROWS), CEILING, G, FIRST_BIN_S, BIN_S, T, irf)
    inv_var = 1.0 / rng.uniform(50.0, 400.0, size=(L, T))
    basis = np.zeros((L, J, T))
    if J > 0:
        basis[:, 0] = 1.0
    if J > 1:
        basis[:, 1] = np.linspace(0.0, 1.0, T) ** 2
    mu = rng.uniform(-5.0, 10.0, size=(L, J))
    std = rng.uniform(1.0, 6.0, size=(L, J))
    y = m[None, :] + 30.0 * rng.standard_normal((L, T)) + 8.0
    bisectors = np.array([1.53, 1.40])
    eff = np.clip(np.minimum(np.arange(T) - 2.0, T - 4.0 - np.arange(T)) / 3.0, 0.0, 1.0)
    fixed = _fixed_fields(basis, mu, std, y, inv_var) if J else {}
    return LevelData(
        y=y,
        inv_var=inv_var,
        lower=np.full((L, T), 100, np.int64),
        upper=np.full((L, T), 100, np.int64),
        wedge_edges_rad=np.stack([bisectors - G, bisectors + G], axis=1),
        wedge_index=np.arange(L),
        model_half_angle_rad=np.full(L, G),
        bisectors_rad=bisectors,
        first_bin_s=FIRST_BIN_S,
        bin_width_s=BIN_S,
        irf=irf,
        gain=GAIN,
        min_range_m=MIN_RANGE_M,
        range_step_m=RANGE_STEP_M,
        num_cells=NUM_CELLS,
        log_candidates=np.full((L, NUM_CELLS), -math.log(NUM_CELLS)),
        tail_decay=DECAY,
        tail_mean=0.1 if tail else 0.0,
        tail_std=0.4 if tail else 0.0,
        tail_efficiency=eff,
        occl_mean=occl[0],
        occl_std=occl[1],
        **fixed,
    )


def _dense(d: LevelData, k: int, extra=None) -> float:
    """``log N(y; m + B~ mu~, W^-1 + B~ S~ B~')`` with the columns written out here
    (``extra``: one more ``(column, prior mean, prior std)``)."""
    return _dense_density(d, k, extra)(d.y[k])


def _dense_density(d: LevelData, k: int, extra=None):
    """:func:`_dense` as a function of wedge ``k``'s data (the normal factorised once)."""
    irf = d.irf
    phys = _physical(ROWS)
    m = d.gain * wedge_transient(phys, CEILING, G, d.first_bin_s, d.bin_width_s, T, irf)
    cols, means, stds = [], [], []
    J = d.nuis_b0.shape[1] if d.nuis_b0.shape[0] else 0
    for j in range(J):
        cols.append(d.nuis_basis[k, j])
        means.append(d.nuis_mean[k, j])
        stds.append(d.nuis_std[k, j])
    if d.tail_std > 0:
        c = np.zeros(T)
        tail_into(c, m, d.tail_decay, d.tail_efficiency)
        cols.append(c)
        means.append(d.tail_mean)
        stds.append(d.tail_std)
    if d.occl_std > 0:
        free = wedge_transient(np.zeros((0, 4)), CEILING, G, d.first_bin_s, d.bin_width_s, T, irf)
        vis = wedge_transient(phys, CEILING, G, d.first_bin_s, d.bin_width_s, T, irf)
        vis -= wedge_transient(phys, None, G, d.first_bin_s, d.bin_width_s, T, irf)
        cols.append(d.gain * d.tail_efficiency * (free - vis))
        means.append(d.occl_mean)
        stds.append(d.occl_std)
    if extra is not None:
        cols.append(extra[0])
        means.append(extra[1])
        stds.append(extra[2])
    B, mean, S = np.array(cols), np.array(means), np.diag(np.array(stds) ** 2)
    cov = np.diag(1.0 / d.inv_var[k]) + B.T @ S @ B
    dropped = -0.5 * T * math.log(2 * math.pi) + 0.5 * float(np.sum(np.log(d.inv_var[k])))
    normal = stats.multivariate_normal(mean=m + mean @ B, cov=cov)
    return lambda y: float(normal.logpdf(y)) - dropped


@pytest.mark.parametrize("J", [0, 1, 2])
@pytest.mark.parametrize("tail", [False, True])
def test_marginal_matches_dense_multivariate_normal(J, tail):
    rng = np.random.default_rng(5 + J + 10 * tail)
    d = _data(J, rng, tail=tail, occl=(0.4, 0.3))
    post = build_posterior(d, ReconstructionSettings())
    for k in range(L):
        got = post.wedge_loglik(k, ROWS, *CEILING)
        assert got == pytest.approx(_dense(d, k), rel=1e-9, abs=1e-6)


def test_fit_statistics_estimate_the_amplitude():
    """Data with 0.6 of the hidden ceiling's light: the reported posterior mean of the
    amplitude is the generalised least-squares solution (numpy) and near 0.6."""
    rng = np.random.default_rng(2)
    d = _data(1, rng, tail=False, occl=(0.0, 1.0))
    post = build_posterior(d, ReconstructionSettings())
    col = post.occluded_ceiling(0, ROWS, *CEILING)
    m = post.wedge_model(0, ROWS, *CEILING)
    y = m + 0.6 * col + 5.0 + 0.2 * rng.standard_normal(T)
    inv_var = np.full((L, T), 1 / 0.04)
    basis = np.ones((L, 1, T))
    mu, std = np.full((L, 1), 5.0), np.full((L, 1), 3.0)
    Y = np.tile(y, (L, 1))
    d = d._replace(y=Y, inv_var=inv_var, **_fixed_fields(basis, mu, std, Y, inv_var))
    post = build_posterior(d, ReconstructionSettings())
    F = np.zeros((L, post.capacity, 4))
    F[:, :2] = ROWS
    state = post.make_state(F, np.full(L, 2, np.int64), *CEILING)
    fit = post.fit_statistics(state)
    B = np.array([basis[0, 0], col])
    A = (B * inv_var[0]) @ B.T + np.diag([1 / 9.0, 1.0])
    beta = np.linalg.solve(A, (B * inv_var[0]) @ (y - m) + np.array([5.0 / 9.0, 0.0]))
    assert fit.nuisance[0] == pytest.approx(beta, rel=1e-8)
    assert beta[1] == pytest.approx(0.6, abs=0.05)


@pytest.mark.parametrize(
    "key, value",
    [
        ("occluded_ceiling", 1),
        ("occluded_ceiling_prior_std", 0.0),
        ("occluded_ceiling_prior_std", math.inf),
        ("occluded_ceiling_prior_mean", math.nan),
        ("occluded_ceiling_prior_mean", "half"),
        ("occluded_ceiling_prior_std", 1e300),  # 1/std^2 would underflow to 0
        ("occluded_ceiling_prior_mean", -1e9),
    ],
)
def test_settings_are_validated(key, value):
    with pytest.raises(ErtiError, match=key):
        ReconstructionSettings(**{key: value})


def test_renderer_refuses_an_impossible_fraction():
    scene = _scene(FACETS, CEILING)
    with pytest.raises(ErtiError, match="occluded_ceiling"):
        render_azimuth_range(scene, *WEDGE, 0.0, BIN_S, 10, occluded_ceiling=1.5)
