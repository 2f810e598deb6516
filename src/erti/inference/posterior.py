"""The posterior of one resolution level: data, likelihood and prior together.

The likelihood (docs/inference.md, section 3) treats the bins of every wedge's difference
``y_k = m_{k+1} - m_k`` as independent given the scene:

* ``"gaussian"`` (default): ``y_kt ~ N(gain * u_kt, m_{k+1,t} + m_{k,t})``, the Gaussian
  approximation of the Skellam difference with the variance estimated from the counts;
* ``"skellam"``: the exact Skellam law of a difference of two Poisson counts with means
  ``mu_lower = m_k`` (the lower spot's count as estimate of its mean) and
  ``mu_upper = mu_lower + gain * u_kt``:
  ``log p = -(mu_u + mu_l) + (y/2) log(mu_u / mu_l) + log I_|y|(2 sqrt(mu_u mu_l))``,
  evaluated with ``scipy.special.ive`` for stability.

Bins outside the detector's gate (no counts in any spot) carry no information and get
zero weight. ``u_kt`` is the forward model (:mod:`erti.forward`) of wedge ``k``'s facets
and the ceiling, blurred by the instrument response.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from scipy import special

from erti.forward import (
    any_facet_hidden,
    hidden_facets_into,
    model_into,
    model_loglik,
    occluded_ceiling_into,
    work_size,
)
from erti.inference.prior import (
    CeilingPrior,
    PriorParams,
    _local,
    ceiling_log_prior,
    full_log_prior,
)
from erti.inference.state import State
from erti.inference.transforms import RangeGrid, physical_rows
from erti.inference.transforms import to_physical as to_physical  # also importable from here

__all__ = ["FitStatistics", "LevelData", "Posterior"]


class LevelData(NamedTuple):
    """Everything the posterior of one resolution level needs to know about the data.

    Attributes
    ----------
    y : ndarray of shape (L, T)
        Differenced counts per wedge and analysis bin.
    inv_var : ndarray of shape (L, T)
        Inverse variances ``1 / (m_k + m_{k+1})``; zero outside the gate.
    lower, upper : ndarray of shape (L, T), int64
        ``m_k`` and ``m_{k+1}`` (for the exact Skellam likelihood).
    wedge_edges_rad : ndarray of shape (L, 2)
        Geometric azimuth bounds of each wedge.
    wedge_index : ndarray of shape (L,), int
        Index of each wedge in the fine (original) wedge numbering of its level.
    model_half_angle_rad : ndarray of shape (L,)
        Half-angle the forward model uses (geometric times ``width_factor``).
    bisectors_rad : ndarray of shape (L,)
    first_bin_s, bin_width_s : float
        Analysis time axis.
    irf : ndarray of shape (K,)
        Instrument response at the analysis bin width (odd length, sum 1), or shape (0,).
    gain : float
        Data scale: expected counts per unit transient (albedos are relative to it).
    min_range_m, range_step_m : float
        Range grid: cell ``t`` is at ``min_range_m + t * range_step_m``.
    num_cells : int
        ``G``, the number of range cells.
    log_candidates : ndarray of shape (L, G)
        Log probabilities of the birth-range distribution of each wedge (each row
        normalised).
    nuis_basis : ndarray of shape (L, J, T)
        Linear nuisance columns ``B_k`` (:mod:`erti.inference.nuisance`); ``J = 0`` (or
        the default shape (0, 0, 0)) = none.
    nuis_bw : ndarray of shape (L, J, T)
        ``W_k B_k``.
    nuis_a_inv : ndarray of shape (L, J, J)
        ``(B_k' W_k B_k + S_k^-1)^-1``.
    nuis_b0 : ndarray of shape (L, J)
        ``B_k' W_k y_k + S_k^-1 mu_k``.
    nuis_const : ndarray of shape (L,)
        ``-1/2 mu_k' S_k^-1 mu_k - 1/2 log|S_k| - 1/2 log|A_k|`` (docs/model.md, N.3).
    nuis_mean, nuis_std : ndarray of shape (L, J)
        Prior ``mu_k`` and the square roots of the (diagonal) ``S_k``.
    tail_decay : float
        Interreflection tail (docs/model.md, N.6): the tail kernel's factor per analysis
        bin, ``exp(-bin range / interreflection_length_m)``.
    tail_mean, tail_std : float
        Gaussian prior of every wedge's tail amplitude (the later bounces' light over the
        single bounce's); ``tail_std = 0``: no tail term.
    tail_efficiency : ndarray of shape (T,)
        The detector gate's relative efficiency (eq. N.1), which the tail's light passes
        like all light; shape (0,): 1 everywhere.
    occl_mean, occl_std : float
        Gaussian prior of every wedge's occluded-ceiling amplitude (docs/model.md, N.8:
        the share of the ceiling's light hidden by the facets that reaches the relay);
        ``occl_std = 0``: no such term.
    band_table, band_r0, band_step : ndarray of shape (D, T), float, float
        The facet-following relay band (docs/model.md, N.7): the band's light per unit
        width of a plane at distance ``band_r0 + j band_step`` (m), entry ``j``; nonzero
        in bins ``band_lo[j] <= t < band_hi[j]`` (int64 arrays of shape (D,)).
    band_e0, band_w : float
        The band's centre elevation and Gaussian width (rad).
    band_scale : ndarray of shape (L,)
        Each wedge's scale of the column, ``gain * 2 g_k`` (counts m^2 per radian-metre).
    band_mean, band_std : float
        Gaussian prior of every wedge's band amplitude; ``band_std = 0``: the band is not
        a facet-following column (it may be a fixed one among ``nuis_*``).
    band_positive : bool
        The band amplitude's prior truncated to ``>= 0`` (docs/model.md, N.7c): the
        marginal gains the factor ``Phi(m/s) / Phi(band_mean/band_std)``.
    """

    y: np.ndarray
    inv_var: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    wedge_edges_rad: np.ndarray
    wedge_index: np.ndarray
    model_half_angle_rad: np.ndarray
    bisectors_rad: np.ndarray
    first_bin_s: float
    bin_width_s: float
    irf: np.ndarray
    gain: float
    min_range_m: float
    range_step_m: float
    num_cells: int
    log_candidates: np.ndarray
    nuis_basis: np.ndarray = np.zeros((0, 0, 0))
    nuis_bw: np.ndarray = np.zeros((0, 0, 0))
    nuis_a_inv: np.ndarray = np.zeros((0, 0, 0))
    nuis_b0: np.ndarray = np.zeros((0, 0))
    nuis_const: np.ndarray = np.zeros(0)
    nuis_mean: np.ndarray = np.zeros((0, 0))
    nuis_std: np.ndarray = np.zeros((0, 0))
    tail_decay: float = 0.0
    tail_mean: float = 0.0
    tail_std: float = 0.0
    tail_efficiency: np.ndarray = np.zeros(0)
    occl_mean: float = 0.0
    occl_std: float = 0.0
    band_table: np.ndarray = np.zeros((0, 0))
    band_lo: np.ndarray = np.zeros(0, np.int64)
    band_hi: np.ndarray = np.zeros(0, np.int64)
    band_r0: float = 0.0
    band_step: float = 1.0
    band_e0: float = 0.0
    band_w: float = 1.0
    band_scale: np.ndarray = np.zeros(0)
    band_mean: float = 0.0
    band_std: float = 0.0
    band_positive: bool = False

    @property
    def num_nuisance(self) -> int:
        """``J``, the number of linear nuisance columns per wedge."""
        return int(self.nuis_b0.shape[1]) if self.nuis_b0.shape[0] else 0

    @property
    def num_wedges(self) -> int:
        """``L``."""
        return int(self.y.shape[0])

    @property
    def num_bins(self) -> int:
        """``T``."""
        return int(self.y.shape[1])


@numba.njit(cache=True)
def wedge_unchanged(F, n, newF, newn, k):
    """Whether wedge ``k`` has the same facets in ``(newF, newn)`` as in ``(F, n)``."""
    if newn[k] != n[k]:
        return False
    for i in range(n[k]):
        for c in range(F.shape[2]):
            if newF[k, i, c] != F[k, i, c]:
                return False
    return True


@numba.njit(cache=True)
def wedge_hidden(d, k, rows, nk, ceil_h, phi_max, phys):
    """Whether a facet of wedge ``k`` (transformed ``rows``) is hidden by nearer ones.

    The prior's visibility condition (docs/inference.md, section 3) on the facets as the
    forward model sees them: heights capped at ``ceil_h``, the model's half-angle
    (:func:`erti.forward.kernels.any_facet_hidden`). ``phys`` is scratch.
    """
    if nk < 2:
        return False
    to_physical(rows, nk, ceil_h, d.min_range_m, d.range_step_m, phi_max, phys)
    return any_facet_hidden(phys, nk, d.model_half_angle_rad[k])


@numba.njit(cache=True)
def tail_into(out, model, decay, efficiency):
    """The interreflection tail's column: ``model`` convolved with the causal kernel.

    ``out_t = e_t s_t``, ``s_t = decay s_{t-1} + (1 - decay) m_{t-1}``, ``s_0 = 0``: the
    convolution with ``kappa_j = (1 - decay) decay^(j - 1)`` for ``j >= 1`` bins
    (docs/model.md, N.6), whose sum is 1 (for an infinite axis), so an amplitude ``rho``
    makes the tail ``rho`` times the single bounce's light; ``e`` the gate's efficiency
    (``efficiency``, or 1 where it has shape (0,)).
    """
    s = 0.0
    gated = efficiency.shape[0] == model.shape[0]
    for t in range(model.shape[0]):
        m = model[t]
        out[t] = s * efficiency[t] if gated else s
        s = decay * s + (1.0 - decay) * m


@numba.njit(cache=True)
def _wedge_model(rows, nk, ceil_h, ceil_a, g, t0, bw, irf, r0, step, phi_max, phys, model, work):
    to_physical(rows, nk, ceil_h, r0, step, phi_max, phys)
    model_into(model, phys, nk, ceil_h, ceil_a, g, t0, bw, irf, work)


@numba.njit(cache=True)
def _wedge_gaussian(
    rows, nk, ceil_h, ceil_a, g, t0, bw, irf, r0, step, phi_max, y, w, gain, phys, model, work
):
    """Gaussian log-likelihood of one wedge's facet rows (transformed) and the ceiling."""
    to_physical(rows, nk, ceil_h, r0, step, phi_max, phys)
    return model_loglik(model, phys, nk, ceil_h, ceil_a, g, t0, bw, irf, y, w, gain, work)


@numba.njit(cache=True, fastmath=True)
def _nuisance_gain(bw, a_inv, b0, const, model, gain, scratch):
    """The marginalised nuisance terms' part of the log-likelihood (docs/model.md, N.3).

    ``b = b0 - gain B'W u`` (``J`` dot products), returns ``const + 1/2 b' A^-1 b``.
    ``scratch`` holds at least ``J`` floats.
    """
    J = b0.shape[0]
    T = model.shape[0]
    for j in range(J):
        c = 0.0
        for t in range(T):
            c += bw[j, t] * model[t]
        scratch[j] = b0[j] - gain * c
    q = 0.0
    for i in range(J):
        row = 0.0
        for j in range(J):
            row += a_inv[i, j] * scratch[j]
        q += scratch[i] * row
    return const + 0.5 * q


_NO_BW = np.zeros((0, 1))
_NO_AINV = np.zeros((0, 0))
_NO_B0 = np.zeros(0)


@numba.njit(cache=True, fastmath=True)
def _nuisance_and_tail_gain(
    bw, a_inv, b0, const, model, gain, y, w, decay, eff, t_mean, t_std, work
):
    """The nuisance terms' part of the log-likelihood with the interreflection tail.

    The fixed columns' part as in :func:`_nuisance_gain`, ``const + 1/2 b'A0^-1 b`` with
    ``b = b0 - gain (WB)'u`` and ``A0 = B'WB + S^-1``, plus the tail's (N.6-N.7): its column
    ``c = e gain kappa * u`` depends on the facets, so it joins ``B`` here, per evaluation,
    by the Schur complement of ``A0``: ``1/2 (beta_c - v'A0^-1 b)^2 / sigma - 1/2 log sigma
    - 1/2 t_mean^2 / t_std^2 - log t_std`` with ``v = B'Wc``, ``sigma = c'Wc + 1/t_std^2 -
    v'A0^-1 v`` and ``beta_c = c'W(y - gain u) + t_mean / t_std^2``. With no fixed columns
    (``J = 0``) ``const`` is 0. ``work`` holds at least ``2 J + T`` floats.
    """
    J = b0.shape[0]
    T = model.shape[0]
    bb = work[:J]
    v = work[J : 2 * J]
    c = work[2 * J : 2 * J + T]
    tail_into(c, model, decay, eff)
    cwc = 0.0
    cwr = 0.0
    for t in range(T):
        gc = gain * c[t]
        c[t] = gc
        cwc += w[t] * gc * gc
        cwr += w[t] * gc * (y[t] - gain * model[t])
    for j in range(J):
        acc_u = 0.0
        acc_c = 0.0
        for t in range(T):
            acc_u += bw[j, t] * model[t]
            acc_c += bw[j, t] * c[t]
        bb[j] = b0[j] - gain * acc_u
        v[j] = acc_c
    q = 0.0  # b'A0^-1 b
    vab = 0.0  # v'A0^-1 b
    vav = 0.0  # v'A0^-1 v
    for i in range(J):
        row_b = 0.0
        row_v = 0.0
        for j in range(J):
            row_b += a_inv[i, j] * bb[j]
            row_v += a_inv[i, j] * v[j]
        q += bb[i] * row_b
        vab += v[i] * row_b
        vav += v[i] * row_v
    prec = 1.0 / (t_std * t_std)
    sigma = cwc + prec - vav
    e = cwr + t_mean * prec - vab
    tail = 0.5 * e * e / sigma - 0.5 * math.log(sigma) - 0.5 * t_mean * t_mean * prec
    return const + 0.5 * q + tail - math.log(t_std)


#: Most columns that depend on the facets (the tail, the occluded ceiling, the relay band).
MAX_DEPENDENT = 3

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@numba.njit(cache=True)
def log_ndtr(x: float) -> float:
    """``log Phi(x)``, the standard normal CDF's logarithm, for any real ``x`` (compiled).

    ``log(erfc(-x / sqrt 2) / 2)`` down to ``x = -35`` (``erfc`` there is ~1e-268, still
    a normal double), below it the asymptotic series ``-x^2/2 - log(-x) - log sqrt(2 pi)
    + log(1 - 1/x^2 + 3/x^4 - 15/x^6)`` (relative error < 1e-11 there).
    """
    if x > -35.0:
        return math.log(0.5 * math.erfc(-x / math.sqrt(2.0)))
    z = 1.0 / (x * x)
    return -0.5 * x * x - math.log(-x) - _LOG_SQRT_2PI + math.log(1.0 - z + 3 * z * z - 15 * z**3)


@numba.njit(cache=True, fastmath=True)
def _nuisance_and_dependent_gain(
    bw, a_inv, b0, const, model, gain, y, w, cols, M, prior, work, positive_last=False
):
    """The nuisance terms' part of the log-likelihood with ``M`` (1 to 3) columns that
    depend on the facets (the interreflection tail N.6, the occluded ceiling N.8, the
    facet-following relay band N.7).

    The fixed columns' part as in :func:`_nuisance_gain`, ``const + 1/2 b'A0^-1 b`` with
    ``b = b0 - gain (WB)'u`` and ``A0 = B'WB + S^-1``, plus the dependent columns' ``C``
    (``cols[a T:(a + 1) T]``, counts per unit amplitude, priors ``N(m_a, s_a^2)`` with
    ``m_a = prior[a]``, ``s_a = prior[MAX_DEPENDENT + a]``),
    joined by the Schur complement of ``A0`` (docs/model.md, N.6): with ``V = B'WC``,
    ``Sigma = C'WC + diag(1/s^2) - V'A0^-1 V`` and ``e = C'W(y - gain u) + m/s^2 -
    V'A0^-1 b``, ``1/2 e'Sigma^-1 e - 1/2 log|Sigma| - sum_a (1/2 m_a^2/s_a^2 + log s_a)``
    (``Sigma`` by its Cholesky factor). With no fixed columns (``J = 0``) ``const`` is 0.
    ``work`` holds at least ``8 J + 21`` floats.

    ``positive_last``: the last column's prior is truncated to amplitudes ``>= 0``
    (docs/model.md, N.7c). The exact marginal then gains ``log Phi(m/s) - log Phi(m_a/s_a)``,
    ``N(m, s^2)`` the last amplitude's Gaussian posterior with every other amplitude
    marginalised: ``s = 1/L_MM`` and ``m = z_M / L_MM`` with ``Sigma = L L'`` and ``z =
    L^-1 e`` (``Sigma^-1`` of a lower-triangular factor has ``1/L_MM^2`` last on its
    diagonal).
    """
    J = b0.shape[0]
    T = model.shape[0]
    bb = work[:J]
    ab = work[J : 2 * J]
    V = work[2 * J : 5 * J]  # V[j, a] at 3 j + a
    AV = work[5 * J : 8 * J]
    S = work[8 * J : 8 * J + 9]  # S[a, b] at 3 a + b
    E = work[8 * J + 9 : 8 * J + 12]
    Lc = work[8 * J + 12 : 8 * J + 21]
    for i in range(9):
        S[i] = 0.0
        Lc[i] = 0.0
    for a in range(3):
        E[a] = 0.0
    for t in range(T):
        r = w[t] * (y[t] - gain * model[t])
        for a in range(M):
            ca = cols[a * T + t]
            E[a] += ca * r
            wca = w[t] * ca
            for b in range(a + 1):
                S[3 * a + b] += wca * cols[b * T + t]
    for j in range(J):
        acc_u = 0.0
        for t in range(T):
            acc_u += bw[j, t] * model[t]
        bb[j] = b0[j] - gain * acc_u
        for a in range(M):
            acc = 0.0
            for t in range(T):
                acc += bw[j, t] * cols[a * T + t]
            V[3 * j + a] = acc
    q = 0.0  # b'A0^-1 b
    for i in range(J):
        row_b = 0.0
        for j in range(J):
            row_b += a_inv[i, j] * bb[j]
        ab[i] = row_b
        q += bb[i] * row_b
        for a in range(M):
            acc = 0.0
            for j in range(J):
                acc += a_inv[i, j] * V[3 * j + a]
            AV[3 * i + a] = acc
    for a in range(M):
        for i in range(J):
            E[a] -= V[3 * i + a] * ab[i]
        for b in range(a + 1):
            acc = 0.0
            for i in range(J):
                acc += V[3 * i + a] * AV[3 * i + b]
            S[3 * a + b] -= acc
    out = const + 0.5 * q
    for a in range(M):
        m = prior[a]
        sd = prior[MAX_DEPENDENT + a]
        p = 1.0 / (sd * sd)
        S[3 * a + a] += p
        E[a] += m * p
        out -= 0.5 * m * m * p + math.log(sd)
    # Cholesky S = L L' (lower triangle of S), then 1/2 |L^-1 E|^2 - sum log L_aa
    for a in range(M):
        for b in range(a + 1):
            acc = S[3 * a + b]
            for c in range(b):
                acc -= Lc[3 * a + c] * Lc[3 * b + c]
            if a == b:
                Lc[3 * a + a] = math.sqrt(acc)
            else:
                Lc[3 * a + b] = acc / Lc[3 * b + b]
    for a in range(M):
        acc = E[a]
        for c in range(a):
            acc -= Lc[3 * a + c] * E[c]
        E[a] = acc / Lc[3 * a + a]  # forward substitution in place
        out += 0.5 * E[a] * E[a] - math.log(Lc[3 * a + a])
    if positive_last:
        last = M - 1
        m = prior[last]
        sd = prior[MAX_DEPENDENT + last]
        # posterior mean over posterior std: (z_M / L_MM) / (1 / L_MM)
        out += log_ndtr(E[last]) - log_ndtr(m / sd)
    return out


@numba.njit(cache=True)
def _occluded_column(out, d, k, phys, nk, ceil_h, ceil_a, work):
    """The occluded ceiling's column of wedge ``k`` into ``out`` (N.8): ``e(t) gain`` times
    the ceiling's light hidden by the facets ``phys`` (physical rows), blurred."""
    occluded_ceiling_into(
        out,
        phys,
        nk,
        ceil_h,
        ceil_a,
        d.model_half_angle_rad[k],
        d.first_bin_s,
        d.bin_width_s,
        d.irf,
        work,
    )
    gated = d.tail_efficiency.shape[0] == out.shape[0]
    for t in range(out.shape[0]):
        out[t] *= d.gain * (d.tail_efficiency[t] if gated else 1.0)


#: Rays across the wedge at which the facet-following band samples a facet's distance.
BAND_RAYS = 3


@numba.njit(cache=True)
def _band_add(out, d, r, weight):
    """``out += weight table(r)``: the band table interpolated linearly at distance ``r``,
    over the two entries' nonzero span only."""
    D = d.band_table.shape[0]
    x = (r - d.band_r0) / d.band_step
    if x <= 0.0:
        j0, f = 0, 0.0
    elif x >= D - 1:
        j0, f = D - 2, 1.0
    else:
        j0 = int(x)
        f = x - j0
    lo = min(d.band_lo[j0], d.band_lo[j0 + 1])
    hi = max(d.band_hi[j0], d.band_hi[j0 + 1])
    a = (1.0 - f) * weight
    b = f * weight
    for t in range(lo, hi):
        out[t] += a * d.band_table[j0, t] + b * d.band_table[j0 + 1, t]


@numba.njit(cache=True)
def _band_column(out, d, k, phys, nk):
    """The facet-following relay band's column of wedge ``k`` into ``out`` (N.7b).

    Each facet ``i`` (nearest distance ``u_i``, height ``eta_i``, albedo ``a_i``,
    rotation ``phi_i``) is seen from the edge's base between the elevations ``e_lo =
    max_j atan(eta_j / u_j)`` over the nearer facets ``j`` (which hide what lies below
    their tops) and ``e_hi = atan(eta_i / u_i)``. It adds ``band_scale_k a_i`` times the
    share of the band's Gaussian in elevation between ``e_lo`` and ``e_hi``, times the
    mean over ``BAND_RAYS`` rays across the wedge (``delta`` at the midpoints of equal
    parts of ``[-g, g]``) of ``r table(r)``, ``r = v / cos(delta - phi)`` the facet's
    distance along the ray (``v`` its foot distance, (M1)): the band's light of the
    facet's strip across the wedge, as of a plane facing the edge at each ray's distance.
    Zero without facets.
    """
    T = out.shape[0]
    for t in range(T):
        out[t] = 0.0
    s2 = math.sqrt(2.0) * d.band_w
    g = d.model_half_angle_rad[k]
    for i in range(nk):
        u = phys[i, 0]
        e_hi = math.atan2(phys[i, 1], u)
        e_lo = 0.0
        for j in range(nk):
            if phys[j, 0] < u or (phys[j, 0] == u and j < i):
                e_lo = max(e_lo, math.atan2(phys[j, 1], phys[j, 0]))
        if e_hi <= e_lo:
            continue
        share = 0.5 * (math.erf((e_hi - d.band_e0) / s2) - math.erf((e_lo - d.band_e0) / s2))
        if share <= 0.0:
            continue
        phi = phys[i, 3]
        excess = abs(phi) - g
        v = u * math.cos(excess) if excess > 0.0 else u
        weight = d.band_scale[k] * phys[i, 2] * share / BAND_RAYS
        for m in range(BAND_RAYS):
            delta = g * (2.0 * m + 1.0 - BAND_RAYS) / BAND_RAYS
            r = v / math.cos(delta - phi)
            _band_add(out, d, r, weight * r)


@numba.njit(cache=True)
def wedge_model_compiled(d, k, rows, nk, ceil_h, ceil_a, phi_max, phys, model, work):
    """Wedge ``k``'s unit-gain model (facets and ceiling, blurred) into ``model`` (compiled).

    The counterpart of :func:`wedge_loglik_compiled` for code that needs the model itself
    (:mod:`erti.inference.moves.tempered_wedge`); same arguments.
    """
    _wedge_model(
        rows,
        nk,
        ceil_h,
        ceil_a,
        d.model_half_angle_rad[k],
        d.first_bin_s,
        d.bin_width_s,
        d.irf,
        d.min_range_m,
        d.range_step_m,
        phi_max,
        phys,
        model,
        work,
    )


@numba.njit(cache=True)
def wedge_loglik_compiled(d, k, rows, nk, ceil_h, ceil_a, phi_max, phys, model, work):
    """Gaussian log-likelihood of wedge ``k`` of the level data ``d`` (compiled).

    With nuisance columns (``d.nuis_b0`` non-empty) it is the likelihood with their
    amplitudes marginalised analytically (docs/model.md, N.3), up to the same constant
    as without them.

    The one seam between the sampler loops and the likelihood: both the compiled loop
    (:mod:`erti.inference.compiled`) and :meth:`Posterior.wedge_loglik` call it, so a
    change of the likelihood (new nuisance terms, say) is made here alone.

    Parameters
    ----------
    d : LevelData
    k : int
        Wedge index.
    rows : ndarray of shape (>= nk, 4)
        Transformed facet rows ``[t, a, h, o]`` of the wedge.
    nk : int
        Number of facets in ``rows``.
    ceil_h, ceil_a : float
        Ceiling height (m) and albedo.
    phi_max : float
        Orientation bound (rad).
    phys, model, work : ndarray
        Scratch arrays (facet rows in physical units, the model, forward-model work).
    """
    ll = _wedge_gaussian(
        rows,
        nk,
        ceil_h,
        ceil_a,
        d.model_half_angle_rad[k],
        d.first_bin_s,
        d.bin_width_s,
        d.irf,
        d.min_range_m,
        d.range_step_m,
        phi_max,
        d.y[k],
        d.inv_var[k],
        d.gain,
        phys,
        model,
        work,
    )
    J = d.nuis_b0.shape[1] if d.nuis_b0.shape[0] > 0 else 0
    if J > 0:  # the fixed columns' marginal terms (N.3)
        bw, a_inv, b0, const = d.nuis_bw[k], d.nuis_a_inv[k], d.nuis_b0[k], d.nuis_const[k]
    else:
        bw, a_inv, b0, const = _NO_BW, _NO_AINV, _NO_B0, 0.0
    # the forward model is done with ``work``: its head is free scratch here, its last
    # ``3 T`` values (kernels.work_size) hold the columns that depend on the facets
    if d.tail_std > 0.0 and d.occl_std == 0.0 and d.band_std == 0.0:
        # the tail alone (the default): its own fused pass (docs/model.md, Speed)
        ll += _nuisance_and_tail_gain(
            bw,
            a_inv,
            b0,
            const,
            model,
            d.gain,
            d.y[k],
            d.inv_var[k],
            d.tail_decay,
            d.tail_efficiency,
            d.tail_mean,
            d.tail_std,
            work,
        )
    elif d.tail_std > 0.0 or d.occl_std > 0.0 or d.band_std > 0.0:
        T = model.shape[0]
        W = work.shape[0]
        cols = work[W - MAX_DEPENDENT * T : W]
        # the columns in the order tail, occluded ceiling, band (the order of
        # Posterior.nuisance_columns); their priors after them, below the columns
        M = 0
        if d.tail_std > 0.0:
            tail_into(cols[:T], model, d.tail_decay, d.tail_efficiency)
            for t in range(T):
                cols[t] *= d.gain
            M += 1
        if d.occl_std > 0.0:
            col = cols[M * T : (M + 1) * T]
            _occluded_column(col, d, k, phys, nk, ceil_h, ceil_a, work[: W - MAX_DEPENDENT * T])
            M += 1
        if d.band_std > 0.0:
            _band_column(cols[M * T : (M + 1) * T], d, k, phys, nk)
            M += 1
        prior = work[W - MAX_DEPENDENT * T - 2 * MAX_DEPENDENT : W - MAX_DEPENDENT * T]
        a = 0
        for present, mean, std in (
            (d.tail_std > 0.0, d.tail_mean, d.tail_std),
            (d.occl_std > 0.0, d.occl_mean, d.occl_std),
            (d.band_std > 0.0, d.band_mean, d.band_std),
        ):
            if present:
                prior[a] = mean
                prior[MAX_DEPENDENT + a] = std
                a += 1
        positive = d.band_positive and d.band_std > 0.0  # the band is the last column
        ll += _nuisance_and_dependent_gain(
            bw,
            a_inv,
            b0,
            const,
            model,
            d.gain,
            d.y[k],
            d.inv_var[k],
            cols,
            M,
            prior,
            work,
            positive,
        )
    elif J > 0:
        ll += _nuisance_gain(bw, a_inv, b0, const, model, d.gain, work)
    return ll


@numba.njit(cache=True)
def wedge_loglik_visible(
    d, k, rows, nk, ceil_h, ceil_a, phi_max, visible_only, use_lik, phys, model, work
):
    """Wedge ``k``'s log-likelihood as the samplers see it (compiled).

    ``-inf`` where the prior's visibility condition fails (:func:`wedge_hidden`, if
    ``visible_only``), else 0 without the likelihood (``use_lik`` false: the prior is
    sampled), else :func:`wedge_loglik_compiled`. The compiled loop and the moves that
    evaluate the likelihood themselves (:mod:`erti.inference.moves.tempered_wedge`)
    call it.
    """
    if visible_only and wedge_hidden(d, k, rows, nk, ceil_h, phi_max, phys):
        return -np.inf
    if not use_lik:
        return 0.0
    return wedge_loglik_compiled(d, k, rows, nk, ceil_h, ceil_a, phi_max, phys, model, work)


class FitStatistics(NamedTuple):
    """Goodness of fit of a state, with the nuisance terms at their posterior mean.

    Attributes
    ----------
    chi2 : ndarray of shape (L,)
        ``sum_t w_kt (y_kt - e_kt)^2`` per wedge, ``e`` the expected difference
        (facets, ceiling and nuisance terms), over the gated bins.
    dof : ndarray of shape (L,)
        Gated bins minus the wedge's parameters (4 per facet, one per nuisance column;
        the two ceiling parameters shared out over the wedges).
    residuals : ndarray of shape (L, T)
        Normalised residuals ``(y - e) sqrt(w)`` (0 outside the gate).
    nuisance : ndarray of shape (L, J)
        Posterior means of the nuisance amplitudes.
    """

    chi2: np.ndarray
    dof: np.ndarray
    residuals: np.ndarray
    nuisance: np.ndarray

    @property
    def chi2_per_dof(self) -> np.ndarray:
        """ndarray (L,): ``chi2 / dof`` per wedge."""
        return self.chi2 / np.maximum(self.dof, 1.0)

    @property
    def overall(self) -> float:
        """``sum chi2 / sum dof`` over the wedges."""
        return float(self.chi2.sum() / max(float(self.dof.sum()), 1.0))


def log_bessel_i(order: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``log I_v(x)`` of the modified Bessel function, stable for large orders.

    ``log(ive(v, x)) + x`` (``scipy.special.ive``) where that is finite; where ``ive``
    underflows (order far above ``x``, e.g. ``v^2 / x > ~1400``) the uniform asymptotic
    (Debye) expansion with its first two correction terms, Abramowitz & Stegun 9.7.7:
    ``I_v(v z) ~ exp(v eta) / (sqrt(2 pi v) (1 + z^2)^(1/4)) (1 + u1(t)/v + u2(t)/v^2)``,
    ``eta = sqrt(1 + z^2) + log(z / (1 + sqrt(1 + z^2)))``, ``t = 1 / sqrt(1 + z^2)``.
    """
    order = np.asarray(order, dtype=float)
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore"):
        out = np.log(special.ive(order, x)) + x
    bad = ~np.isfinite(out) & (order > 0) & (x > 0)
    if np.any(bad):
        v, xb = order[bad], x[bad]
        z = xb / v
        root = np.sqrt(1.0 + z * z)
        eta = root + np.log(z / (1.0 + root))
        t = 1.0 / root
        u1 = (3.0 * t - 5.0 * t**3) / 24.0
        u2 = (81.0 * t**2 - 462.0 * t**4 + 385.0 * t**6) / 1152.0
        out[bad] = (
            v * eta
            - 0.5 * np.log(2.0 * np.pi * v)
            - 0.5 * np.log(root)
            + np.log1p(u1 / v + u2 / v**2)
        )
    return out


class Posterior:
    """Log posterior of facet configurations and ceiling for one resolution level.

    Parameters
    ----------
    data : LevelData
    prior : PriorParams
    orientation_max_rad : float
    ceiling_prior : CeilingPrior or tuple of 4 floats
        Gamma (shape, scale) of the ceiling height and of its albedo.
    likelihood : {"gaussian", "skellam"}
    use_likelihood : bool
        ``False`` samples the prior (the prior-recovery test).
    capacity : int
        Maximum facets per wedge (never binding: set from the hard core).
    """

    def __init__(
        self,
        data: LevelData,
        prior: PriorParams,
        *,
        ceiling_prior: CeilingPrior | tuple[float, float, float, float] = (4.0, 1.0, 2.0, 1.0),
        likelihood: str = "gaussian",
        use_likelihood: bool = True,
        capacity: int = 16,
    ) -> None:
        self.data = data
        self.prior = prior
        self.ceiling_prior = CeilingPrior(*(float(v) for v in ceiling_prior))
        self.likelihood = likelihood
        self.use_likelihood = use_likelihood
        self.capacity = int(capacity)
        self._phys = np.zeros((self.capacity + 1, 4))
        self._model = np.zeros(data.num_bins)
        self._work = np.zeros(work_size(data.num_bins, self.capacity + 1))
        K = self.capacity + 1
        self._lo = np.empty(3 * K + 3, np.int64)
        self._hi = np.empty(3 * K + 3, np.int64)
        self._buf = np.empty(3)
        if likelihood == "skellam":
            mu_l = np.maximum(data.lower.astype(float), 0.5)
            self._mu_lower = mu_l
            self._gate = data.inv_var > 0

    # --- likelihood -----------------------------------------------------------------
    def wedge_model(
        self, k: int, rows: np.ndarray, ceiling_height_m: float, ceiling_albedo: float
    ) -> np.ndarray:
        """Expected differenced counts ``gain * u_k`` of wedge ``k`` (ndarray (T,), a copy)."""
        rows = np.ascontiguousarray(rows, dtype=float).reshape(-1, 4)
        _wedge_model(
            rows,
            rows.shape[0],
            *self._geometry(k, ceiling_height_m, ceiling_albedo),
            self._phys,
            self._model,
            self._work,
        )
        return self.data.gain * self._model

    def wedge_loglik(
        self, k: int, rows: np.ndarray, ceiling_height_m: float, ceiling_albedo: float
    ) -> float:
        """Log-likelihood of wedge ``k``'s data given its facet rows (m, 4) and the ceiling.

        ``-inf`` where the prior's visibility condition fails (a facet hidden entirely by
        nearer ones, :func:`wedge_hidden`), with or without ``use_likelihood``.
        """
        rows = np.ascontiguousarray(rows, dtype=float).reshape(-1, 4)
        if self.prior.visible_only and wedge_hidden(
            self.data,
            k,
            rows,
            rows.shape[0],
            ceiling_height_m,
            self.prior.orientation_max_rad,
            self._phys,
        ):
            return -math.inf
        if not self.use_likelihood:
            return 0.0
        if self.likelihood == "gaussian":
            return float(
                wedge_loglik_compiled(
                    self.data,
                    k,
                    rows,
                    rows.shape[0],
                    ceiling_height_m,
                    ceiling_albedo,
                    self.prior.orientation_max_rad,
                    self._phys,
                    self._model,
                    self._work,
                )
            )
        mean = self.wedge_model(k, rows, ceiling_height_m, ceiling_albedo)
        d = self.data
        if d.num_nuisance == 0 and d.tail_std == 0 and d.occl_std == 0 and d.band_std == 0:
            return self._skellam(k, mean)
        # Nuisance amplitudes profiled at their conditional (Gaussian-approximation)
        # posterior mean; their Gaussian log prior is added (docs/model.md, N.5).
        basis, mu, std = self.nuisance_columns(k, mean, rows, ceiling_height_m, ceiling_albedo)
        beta = self._amplitudes(k, mean, basis, mu, std)
        total = mean + beta @ basis
        log_prior = -0.5 * float(np.sum(((beta - mu) / std) ** 2))
        if self._band_positive:  # the truncated prior's normalisation (N.7c)
            log_prior -= float(log_ndtr(mu[-1] / std[-1]))
        return self._skellam(k, total) + log_prior

    def nuisance_columns(
        self,
        k: int,
        mean: np.ndarray,
        rows: np.ndarray | None = None,
        ceiling_height_m: float = 0.0,
        ceiling_albedo: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wedge ``k``'s nuisance columns and their priors, given its facet model.

        The fixed columns ``B_k``; with the interreflection tail on (docs/model.md, N.6),
        its column ``kappa * mean``, which depends on the facet model ``mean = gain * u``
        (ndarray (T,)); with the occluded ceiling on (N.8), the ceiling's light that the
        facets ``rows`` (transformed, (m, 4)) hide, which needs them and the ceiling.

        Returns
        -------
        basis : ndarray of shape (J', T)
        prior_mean, prior_std : ndarrays of shape (J',)
        """
        d = self.data
        J = d.num_nuisance
        basis = [d.nuis_basis[k][j] for j in range(J)]
        mu = [float(d.nuis_mean[k, j]) for j in range(J)]
        std = [float(d.nuis_std[k, j]) for j in range(J)]
        if d.tail_std > 0:
            col = np.zeros(d.num_bins)
            tail_into(col, np.ascontiguousarray(mean, dtype=float), d.tail_decay, d.tail_efficiency)
            basis.append(col)
            mu.append(d.tail_mean)
            std.append(d.tail_std)
        if d.occl_std > 0:
            if rows is None:
                raise ValueError("the occluded-ceiling column needs the wedge's facet rows")
            basis.append(self.occluded_ceiling(k, rows, ceiling_height_m, ceiling_albedo))
            mu.append(d.occl_mean)
            std.append(d.occl_std)
        if d.band_std > 0:
            if rows is None:
                raise ValueError("the facet-following relay band needs the wedge's facet rows")
            basis.append(self.band_column(k, rows, ceiling_height_m))
            mu.append(d.band_mean)
            std.append(d.band_std)
        if not basis:
            return np.zeros((0, d.num_bins)), np.zeros(0), np.zeros(0)
        return np.array(basis), np.array(mu), np.array(std)

    def occluded_ceiling(
        self, k: int, rows: np.ndarray, ceiling_height_m: float, ceiling_albedo: float
    ) -> np.ndarray:
        """Wedge ``k``'s occluded-ceiling column (docs/model.md, N.8), counts per unit
        amplitude: ``e(t) gain`` times the ceiling's light hidden by the facets ``rows``
        (transformed, (m, 4)), blurred. ndarray of shape (T,), a copy."""
        phys = physical_rows(rows, self.grid, ceiling_height_m)
        col = np.zeros(self.data.num_bins)
        work = np.zeros(work_size(self.data.num_bins, phys.shape[0] + 1))
        _occluded_column(
            col, self.data, k, phys, phys.shape[0], ceiling_height_m, ceiling_albedo, work
        )
        return col

    def band_column(self, k: int, rows: np.ndarray, ceiling_height_m: float) -> np.ndarray:
        """Wedge ``k``'s facet-following relay-band column (docs/model.md, N.7), counts per
        unit amplitude, for the facets ``rows`` (transformed, (m, 4)); ndarray (T,)."""
        phys = physical_rows(rows, self.grid, ceiling_height_m)
        col = np.zeros(self.data.num_bins)
        _band_column(col, self.data, k, phys, phys.shape[0])
        return col

    def _amplitudes(self, k, mean, basis, mu, std) -> np.ndarray:
        """The amplitudes' posterior mean: ``A^-1 (B'W (y - mean) + S^-1 mu)``, ``A = B'WB +
        S^-1``; with the band's amplitude (the last column) truncated to ``>= 0``
        (``band_positive``, docs/model.md, N.7c) the truncated normal's mean ``m + s
        phi(m/s) / Phi(m/s)`` for it, the others shifted by their regression on it
        (``Cov[:, -1] / s^2`` times the shift)."""
        if basis.shape[0] == 0:
            return np.zeros(0)
        w = self.data.inv_var[k]
        wb = basis * w
        a = wb @ basis.T + np.diag(1.0 / std**2)
        b = wb @ (self.data.y[k] - mean) + mu / std**2
        beta = np.linalg.solve(a, b)
        if self._band_positive:
            cov_last = np.linalg.solve(a, np.eye(a.shape[0])[-1])
            s = math.sqrt(cov_last[-1])
            alpha = beta[-1] / s
            ratio = math.exp(-0.5 * alpha * alpha - _LOG_SQRT_2PI - float(log_ndtr(alpha)))
            beta = beta + cov_last / cov_last[-1] * (s * ratio)
        return beta

    @property
    def _band_positive(self) -> bool:
        """Whether the last nuisance column is the band with its amplitude truncated."""
        return bool(self.data.band_positive and self.data.band_std > 0)

    def nuisance_mean(
        self,
        k: int,
        mean: np.ndarray,
        rows: np.ndarray | None = None,
        ceiling_height_m: float = 0.0,
        ceiling_albedo: float = 0.0,
    ) -> np.ndarray:
        """Posterior mean of wedge ``k``'s nuisance amplitudes given the facet model
        ``mean = gain * u`` (ndarray (T,)), in the order of :meth:`nuisance_columns`
        (whose other arguments it passes on).

        Returns
        -------
        ndarray of shape (J',)
        """
        basis, mu, std = self.nuisance_columns(k, mean, rows, ceiling_height_m, ceiling_albedo)
        return self._amplitudes(k, mean, basis, mu, std)

    def wedge_fit(
        self, k: int, rows: np.ndarray, ceiling_height_m: float, ceiling_albedo: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Expected difference of wedge ``k`` with the nuisance terms at their posterior mean.

        Returns
        -------
        expected : ndarray of shape (T,)
            ``gain u_k + B_k beta_hat`` (counts; the tail's column included).
        beta : ndarray of shape (J',)
            The nuisance amplitudes' posterior mean.
        """
        mean = self.wedge_model(k, rows, ceiling_height_m, ceiling_albedo)
        basis, mu, std = self.nuisance_columns(k, mean, rows, ceiling_height_m, ceiling_albedo)
        beta = self._amplitudes(k, mean, basis, mu, std)
        if beta.size:
            mean = mean + beta @ basis
        return mean, beta

    def _geometry(self, k: int, ceiling_height_m: float, ceiling_albedo: float) -> tuple:
        """The forward-model arguments of wedge ``k`` shared by the kernels."""
        d = self.data
        return (
            ceiling_height_m,
            ceiling_albedo,
            d.model_half_angle_rad[k],
            d.first_bin_s,
            d.bin_width_s,
            d.irf,
            d.min_range_m,
            d.range_step_m,
            self.prior.orientation_max_rad,
        )

    def _skellam(self, k: int, mean: np.ndarray) -> float:
        gate = self._gate[k]
        y = self.data.y[k][gate]
        mu_l = self._mu_lower[k][gate]
        mu_u = np.maximum(mu_l + mean[gate], 1e-3)
        x = 2.0 * np.sqrt(mu_u * mu_l)
        lp = -(mu_u + mu_l) + 0.5 * y * np.log(mu_u / mu_l) + log_bessel_i(np.abs(y), x)
        return float(np.sum(lp))

    @property
    def grid(self) -> RangeGrid:
        """The level's range grid and orientation bound (:mod:`erti.inference.transforms`)."""
        return RangeGrid(
            float(self.data.min_range_m),
            float(self.data.range_step_m),
            float(self.prior.orientation_max_rad),
        )

    def fit_statistics(self, state: State) -> FitStatistics:
        """Per-wedge chi^2, degrees of freedom and normalised residuals of ``state``."""
        d = self.data
        L, T = d.y.shape
        J = d.num_nuisance + sum(1 for x in (d.tail_std, d.occl_std, d.band_std) if x > 0)
        chi2, dof = np.zeros(L), np.zeros(L)
        resid, beta = np.zeros((L, T)), np.zeros((L, J))
        for k in range(L):
            nk = int(state.n[k])
            e, b = self.wedge_fit(k, state.F[k, :nk], state.ceiling_height_m, state.ceiling_albedo)
            z = (d.y[k] - e) * np.sqrt(d.inv_var[k])
            resid[k] = z
            chi2[k] = float(np.sum(z * z))
            dof[k] = float(np.count_nonzero(d.inv_var[k])) - 4 * nk - J - 2.0 / L
            beta[k] = b
        return FitStatistics(chi2, dof, resid, beta)

    # --- prior ----------------------------------------------------------------------
    def ceiling_log_prior(self, height_m: float, albedo: float) -> float:
        """Gamma log priors of the ceiling height and albedo."""
        return float(ceiling_log_prior(float(height_m), float(albedo), self.ceiling_prior))

    def log_posterior(self, state: State) -> float:
        """Unnormalised log posterior of a state (from its cached terms)."""
        return (
            float(np.sum(state.loglik))
            + state.log_prior
            + self.ceiling_log_prior(state.ceiling_height_m, state.ceiling_albedo)
        )

    # --- proposals --------------------------------------------------------------------
    def evaluate_wedge(self, state: State, k: int, rows: np.ndarray) -> tuple[float, float]:
        """Change of log prior and new log-likelihood if wedge ``k`` had facet ``rows``.

        Returns
        -------
        d_log_prior : float
            ``-inf`` if the proposal leaves the prior's support.
        loglik_k : float
        """
        rows = np.ascontiguousarray(rows, dtype=float).reshape(-1, 4)
        if rows.shape[0] > self.capacity:
            return -math.inf, 0.0
        new = self._local_prior(state, k, rows, rows.shape[0])
        if new == -math.inf:
            return -math.inf, 0.0
        old = self._local_prior(state, k, state.F[k], int(state.n[k]))
        ll = self.wedge_loglik(k, rows, state.ceiling_height_m, state.ceiling_albedo)
        return new - old, ll

    def _local_prior(self, state: State, k: int, rows: np.ndarray, nk: int) -> float:
        """:func:`erti.inference.prior.local_log_prior` with this posterior's buffers."""
        return _local(state.F, state.n, rows, nk, k, self.prior, self._lo, self._hi, self._buf)

    def evaluate_ceiling(
        self, state: State, height_m: float, albedo: float
    ) -> tuple[float, np.ndarray]:
        """Change of log prior and every wedge's new log-likelihood for a new ceiling."""
        d_prior = self.ceiling_log_prior(height_m, albedo) - self.ceiling_log_prior(
            state.ceiling_height_m, state.ceiling_albedo
        )
        if d_prior == -math.inf:
            return d_prior, state.loglik
        ll = np.array(
            [
                self.wedge_loglik(k, state.wedge_rows(k), height_m, albedo)
                for k in range(self.data.num_wedges)
            ]
        )
        return d_prior, ll

    def evaluate_global(
        self, state: State, F: np.ndarray, n: np.ndarray, height_m: float, albedo: float
    ) -> tuple[float, float, np.ndarray]:
        """Changes of the log prior and every wedge's log-likelihood for new facets of
        every wedge ``(F, n)`` and a new ceiling.

        Returns
        -------
        d_log_prior : float
            Change of the whole log prior (``-inf`` outside its support).
        d_log_prior_facets : float
            Its facet part.
        loglik : ndarray of shape (L,)
        """
        d_ceiling = self.ceiling_log_prior(height_m, albedo) - self.ceiling_log_prior(
            state.ceiling_height_m, state.ceiling_albedo
        )
        d_facets = full_log_prior(F, n, self.prior) - state.log_prior
        if d_ceiling == -math.inf or d_facets == -math.inf:
            return -math.inf, -math.inf, state.loglik
        same_ceiling = height_m == state.ceiling_height_m and albedo == state.ceiling_albedo
        ll = np.array(
            [
                state.loglik[k]  # the same facets and ceiling: cached
                if same_ceiling and wedge_unchanged(state.F, state.n, F, n, k)
                else self.wedge_loglik(k, F[k, : n[k]], height_m, albedo)
                for k in range(self.data.num_wedges)
            ]
        )
        return d_facets + d_ceiling, d_facets, ll

    def make_state(
        self, F: np.ndarray, n: np.ndarray, ceiling_height_m: float, ceiling_albedo: float
    ) -> State:
        """A state with all cached terms computed from scratch.

        Under the prior's visibility condition (``prior.visible_only``) the facets it
        forbids are dropped first (:meth:`drop_hidden`), so that the state lies in the
        prior's support.
        """
        F = np.array(F, dtype=float)
        n = np.array(n, dtype=np.int64)
        if self.prior.visible_only:
            self.drop_hidden(F, n, ceiling_height_m)
        ll = np.array(
            [
                self.wedge_loglik(k, F[k, : n[k]], ceiling_height_m, ceiling_albedo)
                for k in range(self.data.num_wedges)
            ]
        )
        return State(
            F=F,
            n=n,
            ceiling_height_m=float(ceiling_height_m),
            ceiling_albedo=float(ceiling_albedo),
            loglik=ll,
            log_prior=full_log_prior(F, n, self.prior),
        )

    def drop_hidden(self, F: np.ndarray, n: np.ndarray, ceiling_height_m: float) -> int:
        """Remove, in place, the facets hidden entirely by nearer ones of their wedge.

        The farthest hidden facet of a wedge goes first, then the test is repeated (a
        hidden facet may hide others). ``F`` (L, K, 4) transformed rows, ``n`` (L,)
        counts; heights capped at ``ceiling_height_m``. Returns the number removed.
        """
        removed = 0
        grid = self.grid
        for k in range(self.data.num_wedges):
            while n[k] > 1:
                phys = physical_rows(F[k, : n[k]], grid, ceiling_height_m)
                flags = np.zeros(n[k], np.int64)
                if not hidden_facets_into(flags, phys, n[k], self.data.model_half_angle_rad[k]):
                    break
                hidden = np.flatnonzero(flags)
                j = int(hidden[np.argmax(phys[hidden, 0])])
                F[k, j : n[k] - 1] = F[k, j + 1 : n[k]].copy()
                F[k, n[k] - 1] = 0.0
                n[k] -= 1
                removed += 1
        return removed

    def empty_state(self, ceiling_height_m: float, ceiling_albedo: float) -> State:
        """A state with no facets."""
        L = self.data.num_wedges
        return self.make_state(
            np.zeros((L, self.capacity, 4)), np.zeros(L, np.int64), ceiling_height_m, ceiling_albedo
        )
