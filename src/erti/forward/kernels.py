"""Numba kernels of the closed-form wedge response (docs/model.md, "The forward model").

Every function here is a plain ``@numba.njit`` function on float64 arrays, so that the
sampler's own numba code can call it without crossing into Python. None allocates (except
:func:`transient_into` given a ``work`` shorter than it needs). All use
``error_model="numpy"`` (no zero-division checks, which would stop vectorisation); the
inner loops are branch-free passes over contiguous views that LLVM vectorises, some with
``fastmath`` (docs/model.md, "Speed").

Conventions (shared with :mod:`erti.render`): the transient of a surface in time bin ``i``
is the integral of ``albedo cos_s^2 (z/R)^2 / R^4 dA`` over its visible points whose range
``R`` lies in the bin's shell ``[c t_i / 2, c t_{i+1} / 2]``, with ``t_i = first_bin_s +
i * bin_width_s`` (units 1/m^2).

Facet rows are ``[distance_m, height_m, albedo, orientation_rad]`` (erti.geometry): ``u``
the distance to the facet's nearest point in the wedge, ``eta`` its height, ``phi`` the
signed rotation of its normal from the wedge bisector (counter-clockwise positive).
Equation numbers (M1)-(M9) refer to docs/model.md.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S

__all__ = [
    "CEILING_SUBSHELLS",
    "FACET_SUBSHELLS",
    "STRIP_SCRATCH",
    "WORK_PER_FACET",
    "convolve_irf_into",
    "gaussian_loglik",
    "model_into",
    "model_loglik",
    "occluded_ceiling_into",
    "transient_into",
    "work_size",
]

_HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S

#: float64 slots of ``work`` that :func:`transient_into` needs per facet.
WORK_PER_FACET = 9
#: Sub-shells per time bin for the facet angular factor (docs/model.md, "Approximations").
FACET_SUBSHELLS = 8
#: Sub-shells per bin where the ceiling is partly hidden by a facet.
CEILING_SUBSHELLS = 4
#: Bins evaluated together by the vectorised strip passes (:func:`_half_facet`).
_GROUP = 64
#: Entries of a chunk: one per bin plus room for every bin's sub-shells.
_CHUNK = _GROUP * (1 + FACET_SUBSHELLS)
#: Arrays of ``_CHUNK`` values in the strip scratch (see :func:`_strip_rect_limits`).
_CHUNK_ARRAYS = 11
#: float64 slots of ``work`` that the strip scratch takes (after the per-facet slots).
STRIP_SCRATCH = _CHUNK * _CHUNK_ARRAYS

# work layout for n facets: block A = n rows of 5 (v, eta, albedo, phi, u), sorted by u;
# block B (from 5n) = 4n slots of scratch (occluder constants, ceiling intervals);
# block C (from 9n) = STRIP_SCRATCH slots for the strip passes.
_A_STRIDE = 5
# Key of a hidden radius (see _strip_rect_limits): above every upper-limit key.
_HIDDEN_KEY = 1e300


def work_size(num_bins: int, max_facets: int) -> int:
    """Length of the float64 ``work`` buffer that :func:`model_into` needs.

    ``4 num_bins + WORK_PER_FACET * max_facets + STRIP_SCRATCH``: :func:`model_into` (and
    :func:`occluded_ceiling_into`) keeps the un-blurred transient in the first
    ``num_bins``; :func:`transient_into` uses ``WORK_PER_FACET * n_facets +
    STRIP_SCRATCH`` (and allocates them if ``work`` is shorter). The last ``3 num_bins``
    are the likelihood's (:mod:`erti.inference.posterior`): the columns that depend on
    the facets.
    """
    return 4 * int(num_bins) + WORK_PER_FACET * max(int(max_facets), 1) + STRIP_SCRATCH


@numba.njit(cache=True, error_model="numpy", inline="always")
def _inv6(x):
    """``x^-6``."""
    x2 = x * x
    return 1.0 / (x2 * x2 * x2)


#: Coefficients ``c_k`` of ``atan(t) = t sum_k c_k t^(2k)`` on ``0 <= t <= 1``: a weighted
#: least-squares fit on Chebyshev nodes with ``c_0 = 1`` (relative error < 1e-14).
_ATAN_COEFS = (
    1.0,
    -0.3333333333303894,
    0.1999999996563431,
    -0.14285712859416494,
    0.1111108075015053,
    -0.0909051930582846,
    0.07688999214184244,
    -0.06646980950535075,
    0.057968829763708575,
    -0.049843688880056324,
    0.04062944784984526,
    -0.029733385447571307,
    0.01833447589294037,
    -0.008882955610507424,
    0.0031064061717133167,
    -0.0006882545947471389,
    7.195344062646802e-05,
)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _atan01(t):
    """``atan(t)`` for ``|t| <= 1`` by the polynomial :data:`_ATAN_COEFS`.

    No range reduction and no library call, so it vectorises (``math.atan`` does not).
    """
    # Estrin's scheme (short dependency chains) with constant indices: a loop over the
    # tuple would stop vectorisation.
    w = t * t
    w2 = w * w
    w4 = w2 * w2
    w8 = w4 * w4
    q0 = _ATAN_COEFS[0] + _ATAN_COEFS[1] * w
    q1 = _ATAN_COEFS[2] + _ATAN_COEFS[3] * w
    q2 = _ATAN_COEFS[4] + _ATAN_COEFS[5] * w
    q3 = _ATAN_COEFS[6] + _ATAN_COEFS[7] * w
    q4 = _ATAN_COEFS[8] + _ATAN_COEFS[9] * w
    q5 = _ATAN_COEFS[10] + _ATAN_COEFS[11] * w
    q6 = _ATAN_COEFS[12] + _ATAN_COEFS[13] * w
    q7 = _ATAN_COEFS[14] + _ATAN_COEFS[15] * w
    r0 = q0 + q1 * w2
    r1 = q2 + q3 * w2
    r2 = q4 + q5 * w2
    r3 = q6 + q7 * w2
    s0 = r0 + r1 * w4
    s1 = r2 + r3 * w4
    p = s0 + (s1 + _ATAN_COEFS[16] * w8) * w8
    return t * p


@numba.njit(cache=True, error_model="numpy", inline="always")
def _chunk_array(sc, j):
    """Array ``j`` of the strip scratch ``sc`` (a view of ``_CHUNK`` values)."""
    return sc[j * _CHUNK : (j + 1) * _CHUNK]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _strip_bins(sc, i_lo, n, r0_m, dr_m, big_r_start, big_r_end, y2, x_hi2, eta2, x_lo2):
    """Chunk entries ``k < n``: bins ``i_lo + k`` clipped to the strip, and their flags.

    Entry ``k`` is the range ``[lo_k, hi_k]`` (arrays 0, 1; zero width for a bin outside
    the strip, so it weighs nothing); array 10 flags the bins that need ``FACET_SUBSHELLS``
    sub-shells: the angular limits vary fast within the bin (the strip's first bin, where
    the visible width starts from zero; near the foot, ``r_b > 1.5 r_a``; a kink radius
    ``x_lo``, ``x_hi``, ``eta`` of the limits inside the bin).
    """
    lo = _chunk_array(sc, 0)
    hi = _chunk_array(sc, 1)
    flag = _chunk_array(sc, 10)
    for k in range(n):
        big_ra = r0_m + (i_lo + k) * dr_m
        big_rb = big_ra + dr_m
        big_ra = max(big_ra, big_r_start)
        big_rb = max(min(big_rb, big_r_end), big_ra)
        ra2 = big_ra * big_ra - y2
        rb2 = big_rb * big_rb - y2
        fast = (
            (big_ra == big_r_start)  # the strip's first bin: where the visible part begins
            | (rb2 > 2.25 * ra2)
            | ((ra2 < x_hi2) & (x_hi2 < rb2))
            | ((ra2 < eta2) & (eta2 < rb2))
            | ((ra2 < x_lo2) & (x_lo2 < rb2))
        )
        lo[k] = big_ra
        hi[k] = big_rb
        flag[k] = 1.0 if fast and big_rb > big_ra else 0.0


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _strip_rect_limits(sc, cnt, y2, x_hi, x_hi2, eta, eta2, x_lo, x_lo2):
    """Pass 1 over a chunk of ranges: the rectangle's angular limits (M5).

    The limits of entry ``k`` (the range ``[lo_k, hi_k]``, arrays 0, 1) are evaluated at
    its mid-range ``R_m``, in-plane radius ``r = sqrt(R_m^2 - y^2)`` (array 3: ``r^2``).
    Each limit angle ``theta`` in ``[0, pi/2]`` is held as ``(r cos theta, r sin theta)``
    (``l`` and ``sqrt(r^2 - l^2)`` for the limit ``l``: no trigonometry), the lower limit
    in arrays 4, 5, the upper in 7, 8; limits at one radius are compared by the key
    ``r (sin - cos) = sqrt(2) r sin(theta - pi/4)`` (arrays 6, 9), increasing on
    ``[-pi/4, 3pi/4]``. Branch-free (selects), so the loop vectorises.
    """
    lo = _chunk_array(sc, 0)
    hi = _chunk_array(sc, 1)
    r2a = _chunk_array(sc, 3)
    ca = _chunk_array(sc, 4)
    sa = _chunk_array(sc, 5)
    ka = _chunk_array(sc, 6)
    cb = _chunk_array(sc, 7)
    sb = _chunk_array(sc, 8)
    kb = _chunk_array(sc, 9)
    for k in range(cnt):
        big_rm = hi[k] - 0.5 * (hi[k] - lo[k])
        r2_raw = big_rm * big_rm - y2
        r2 = max(r2_raw, 1e-300)
        r2a[k] = r2
        # Lower limit: x' <= x_hi -> theta >= acos(min(1, x_hi / r)): (x_hi, sqrt(r^2 -
        # x_hi^2)), or (r, 0) if x_hi >= r; one square root either way.
        sat = x_hi2 >= r2
        q = math.sqrt(r2 - (0.0 if sat else x_hi2))
        c = q if sat else x_hi
        s = 0.0 if sat else q
        ca[k] = c
        sa[k] = s
        ka[k] = s - c if r2_raw > 0.0 else _HIDDEN_KEY
        # Upper limits: z <= eta -> theta <= asin(min(1, eta / r)); x' >= x_lo -> theta <=
        # acos(min(1, x_lo / r)). The eta limit is the lower of the two iff eta^2 + x_lo^2
        # < r^2, so only the winner's square root is taken. x_lo >= r gives a key <= -r,
        # below every lower limit: nothing visible.
        eta_wins = eta2 + x_lo2 < r2
        q = math.sqrt(max(r2 - (eta2 if eta_wins else x_lo2), 0.0))
        c = q if eta_wins else x_lo
        s = eta if eta_wins else q
        cb[k] = c
        sb[k] = s
        kb[k] = s - c


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _strip_occluder(sc, cnt, cpsi, spsi, kappa):
    """Pass 2 (once per nearer facet): intersect the limits with its visible set (M6).

    The nearer facet leaves ``theta in [psi + alpha, psi + pi - alpha]``, ``alpha =
    asin(kappa / r)``; ``kappa >= r`` hides the radius, ``kappa <= -r`` is no constraint.
    In the scaled ``(r cos, r sin)`` form of :func:`_strip_rect_limits`, ``r (cos alpha,
    sin alpha) = (sqrt(r^2 - kappa^2), kappa)`` and the rotation by ``psi`` is linear. The
    lower limit ``psi + alpha`` lies in ``(-pi, pi)``: binding only in ``(0, pi/2]``;
    above ``pi/2`` nothing is visible (key ``_HIDDEN_KEY``). The upper limit ``psi + pi -
    alpha`` lies in ``(0, 2pi)``: binding only in ``[0, pi/2)``.
    """
    r2a = _chunk_array(sc, 3)
    ca = _chunk_array(sc, 4)
    sa = _chunk_array(sc, 5)
    ka = _chunk_array(sc, 6)
    cb = _chunk_array(sc, 7)
    sb = _chunk_array(sc, 8)
    kb = _chunk_array(sc, 9)
    k2 = kappa * kappa
    for k in range(cnt):
        inside = k2 < r2a[k]
        c_al = math.sqrt(max(r2a[k] - k2, 0.0))
        s = spsi * c_al + cpsi * kappa
        c = cpsi * c_al - spsi * kappa
        key = ka[k]
        # Non-short-circuit & and | keep the loop branch-free.
        take = inside & (s > 0.0) & (c >= 0.0) & (s - c > key)
        ca[k] = c if take else ca[k]
        sa[k] = s if take else sa[k]
        key = s - c if take else key
        hide = (inside & (s > 0.0) & (c < 0.0)) | ((not inside) & (kappa > 0.0))
        ka[k] = _HIDDEN_KEY if hide else key
        c = -(cpsi * c_al + spsi * kappa)
        s = cpsi * kappa - spsi * c_al
        take = inside & (c > 0.0) & (s >= 0.0) & (s - c < kb[k])
        cb[k] = c if take else cb[k]
        sb[k] = s if take else sb[k]
        kb[k] = s - c if take else kb[k]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _strip_values(sc, cnt, y2):
    """Pass 3: radial weight (M3) x 4 x angular factor (M4) of each entry, into array 2.

    With ``delta = theta_b - theta_a`` (both in ``[0, pi/2]``), ``4 x (M4) = 2 theta -
    sin 2theta`` between the limits ``= 2 delta - 2 (sin theta_b cos theta_b - sin theta_a
    cos theta_a)``; ``delta = 2 atan(t)``, ``t = tan(delta/2) = sin delta / (1 + cos
    delta)`` (:func:`_atan01`). The radial weight is ``G(lo) - G(hi)`` with ``G(R) = (3R^2 -
    2y^2)/R^6`` (M3) on a common denominator; the three quotients share one division.
    """
    lo = _chunk_array(sc, 0)
    hi = _chunk_array(sc, 1)
    val = _chunk_array(sc, 2)
    r2a = _chunk_array(sc, 3)
    ca = _chunk_array(sc, 4)
    sa = _chunk_array(sc, 5)
    ka = _chunk_array(sc, 6)
    cb = _chunk_array(sc, 7)
    sb = _chunk_array(sc, 8)
    kb = _chunk_array(sc, 9)
    for k in range(cnt):
        a = lo[k] * lo[k]
        b = hi[k] * hi[k]
        a3 = a * a * a
        b3 = b * b * b
        num_w = (3.0 * a - 2.0 * y2) * b3 - (3.0 * b - 2.0 * y2) * a3  # weight = num_w / a3b3
        den_w = a3 * b3
        r2 = r2a[k]
        c_a = ca[k]
        s_a = sa[k]
        c_b = cb[k]
        s_b = sb[k]
        sin_d = s_b * c_a - c_b * s_a  # r^2 sin(delta)
        one_cos = r2 + c_b * c_a + s_b * s_a  # r^2 (1 + cos delta) >= r^2
        two_x = 2.0 * (s_b * c_b - s_a * c_a)  # r^2 (sin 2theta_b - sin 2theta_a)
        inv = 1.0 / (one_cos * r2 * den_w)
        t = sin_d * r2 * den_w * inv
        v = num_w * one_cos * inv * (4.0 * r2 * _atan01(t) - two_x)
        val[k] = v if kb[k] > ka[k] else 0.0


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _strip_add(out, sc, i_lo, n, pref):
    """``out[i_lo + k] += pref val_k`` for the chunk's bin entries ``k < n`` (vectorised)."""
    val = _chunk_array(sc, 2)
    dst = out[i_lo : i_lo + n]
    for k in range(n):
        dst[k] += pref * val[k]


@numba.njit(cache=True, error_model="numpy")
def _half_facet(out, y, x_lo, x_hi, eta, albedo, occ, occ_base, n_occ, r0_m, dr_m, n_sub, sc):
    """Add one half facet's visible transient to ``out`` (M2)-(M6); returns its bin span.

    The half facet is the strip ``x' in [x_lo, x_hi]`` (``x_lo >= 0``), ``z in [0, eta]``
    of the vertical plane at perpendicular distance ``y``; ``x'`` is the in-plane offset
    from the foot of the perpendicular. Each nearer facet ``k`` hides ``z < a_k + b_k x'``;
    ``occ[occ_base + 4k:]`` holds ``(cos psi_k, sin psi_k, kappa_k, -)`` with
    ``psi = atan(b)``, ``kappa = a cos(psi)``: at radius ``r`` the visible polar angles
    are ``theta in [psi + asin(kappa/r), psi + pi - asin(kappa/r)]`` (M6).

    Bins are taken ``_GROUP`` at a time into the chunk scratch ``sc`` (``STRIP_SCRATCH``
    values): one entry per bin (limits at mid-range), and for each flagged bin
    (:func:`_strip_bins`) its own entry emptied and ``n_sub`` sub-shell entries of equal
    range appended; each entry has its exact radial weight (M3). The entries are
    evaluated by vectorised passes over the chunk.
    Returns ``(i0, i1)``, the bins written (``i1 <= i0`` if none).
    """
    num_bins = out.shape[0]
    y2 = y * y
    # Lower bound on z of any visible point: max_k of min over the strip of a_k + b_k x'.
    z_low = 0.0
    for k in range(n_occ):
        base = occ_base + 4 * k
        a = occ[base + 2] / occ[base]
        b = occ[base + 1] / occ[base]
        zm = min(a + b * x_lo, a + b * x_hi)
        if zm > z_low:
            z_low = zm
    if z_low >= eta:
        return 0, 0
    r2_start = x_lo * x_lo + z_low * z_low
    r2_end = x_hi * x_hi + eta * eta
    big_r_start = math.sqrt(y2 + r2_start)
    big_r_end = math.sqrt(y2 + r2_end)
    i0 = max(int(math.floor((big_r_start - r0_m) / dr_m)), 0)
    i1 = min(int(math.ceil((big_r_end - r0_m) / dr_m)), num_bins)
    # (M3) prefactor albedo y^2 / 12; the angular factor (M4) is computed as 4x its value.
    pref = albedo * y2 / 48.0
    x_hi2 = x_hi * x_hi
    x_lo2 = x_lo * x_lo
    eta2 = eta * eta
    lo = _chunk_array(sc, 0)
    hi = _chunk_array(sc, 1)
    val = _chunk_array(sc, 2)
    flag = _chunk_array(sc, 10)  # entries >= n: the bin of a sub-shell entry
    for i_lo in range(i0, i1, _GROUP):
        n = min(_GROUP, i1 - i_lo)
        _strip_bins(sc, i_lo, n, r0_m, dr_m, big_r_start, big_r_end, y2, x_hi2, eta2, x_lo2)
        cnt = n
        for k in range(n):
            if flag[k] != 0.0:
                h = (hi[k] - lo[k]) / n_sub
                for m in range(n_sub):
                    lo[cnt] = lo[k] + m * h
                    hi[cnt] = lo[k] + (m + 1) * h
                    flag[cnt] = i_lo + k
                    cnt += 1
                hi[k] = lo[k]  # zero width: weight 0
        _strip_rect_limits(sc, cnt, y2, x_hi, x_hi2, eta, eta2, x_lo, x_lo2)
        for k in range(n_occ):
            base = occ_base + 4 * k
            _strip_occluder(sc, cnt, occ[base], occ[base + 1], occ[base + 2])
        _strip_values(sc, cnt, y2)
        _strip_add(out, sc, i_lo, n, pref)
        for k in range(n, cnt):
            out[int(flag[k])] += pref * val[k]
    return i0, i1


@numba.njit(cache=True, error_model="numpy")
def _sort_facets(facets, n_facets, g, work):
    """Write facets into block A of ``work`` as (v, eta, albedo, phi, u), sorted by u."""
    for j in range(n_facets):
        u = facets[j, 0]
        phi = facets[j, 3]
        excess = abs(phi) - g
        v = u * math.cos(excess) if excess > 0.0 else u  # foot distance, (M1)
        pos = j
        while pos > 0 and work[(pos - 1) * _A_STRIDE + 4] > u:
            src = (pos - 1) * _A_STRIDE
            for t in range(_A_STRIDE):
                work[src + _A_STRIDE + t] = work[src + t]
            pos -= 1
        base = pos * _A_STRIDE
        work[base] = v
        work[base + 1] = facets[j, 1]
        work[base + 2] = facets[j, 2]
        work[base + 3] = phi
        work[base + 4] = u


@numba.njit(cache=True, error_model="numpy")
def _facets_into(out, n_facets, g, r0_m, dr_m, work):
    """Add every sorted facet's visible transient to ``out`` (M1)-(M6); returns the span.

    Returns ``(lo, hi)``: every bin written lies in ``[lo, hi)`` (``hi <= lo`` if none).
    ``work`` holds block A and ``STRIP_SCRATCH`` values from ``WORK_PER_FACET n_facets``.
    """
    occ_base = _A_STRIDE * n_facets
    sc = work[WORK_PER_FACET * n_facets : WORK_PER_FACET * n_facets + STRIP_SCRATCH]
    lo = out.shape[0]
    hi = 0
    for j in range(n_facets):
        bj = j * _A_STRIDE
        v = work[bj]
        eta = work[bj + 1]
        alb = work[bj + 2]
        phi = work[bj + 3]
        if alb == 0.0 or eta <= 0.0:
            continue
        # Shadow line of each nearer facet k on this facet's side +1 (M6): z = a + b x',
        # psi = atan(b) kept as (cos psi, sin psi), kappa = a cos psi. On side -1, b and
        # hence sin psi change sign.
        for k in range(j):
            bk = k * _A_STRIDE
            vk = work[bk]
            phik = work[bk + 3]
            slope = work[bk + 1] / vk
            a = slope * v * math.cos(phi - phik)
            b = slope * math.sin(phik - phi)
            cpsi = 1.0 / math.sqrt(1.0 + b * b)
            ob = occ_base + 4 * k
            work[ob] = cpsi
            work[ob + 1] = b * cpsi
            work[ob + 2] = a * cpsi
        for side in (1.0, -1.0):
            if side < 0.0:
                for k in range(j):
                    work[occ_base + 4 * k + 1] = -work[occ_base + 4 * k + 1]
            # (M1): s = v tan(delta - phi) over delta in [-g, g]; on side +1 (s >= 0) x' = s,
            # on side -1 (s <= 0) x' = -s. x' runs from the nearer to the farther wedge ray.
            x_far = side * v * math.tan(side * g - phi)
            x_near = side * v * math.tan(-side * g - phi)
            x_lo = x_near if x_near > 0.0 else 0.0
            if x_far <= x_lo:
                continue
            i0, i1 = _half_facet(
                out, v, x_lo, x_far, eta, alb, work, occ_base, j, r0_m, dr_m, FACET_SUBSHELLS, sc
            )
            if i1 > i0:
                lo = min(lo, i0)
                hi = max(hi, i1)
    return lo, hi


@numba.njit(cache=True, error_model="numpy")
def _facet_hidden(facets, n_facets, g, j):
    """Whether facet ``j`` is hidden entirely by the nearer ones (M6); see
    :func:`hidden_facets_into`."""
    u_j = facets[j, 0]
    eta = facets[j, 1]
    phi = facets[j, 3]
    excess = abs(phi) - g
    v = u_j * math.cos(excess) if excess > 0.0 else u_j  # foot distance, (M1)
    for side in (1.0, -1.0):
        x_far = side * v * math.tan(side * g - phi)
        x_near = side * v * math.tan(-side * g - phi)
        lo = x_near if x_near > 0.0 else 0.0
        hi = x_far
        for i in range(n_facets):
            u_i = facets[i, 0]
            if not (u_i < u_j or (u_i == u_j and i < j)):
                continue
            phi_i = facets[i, 3]
            excess_i = abs(phi_i) - g
            v_i = u_i * math.cos(excess_i) if excess_i > 0.0 else u_i
            slope = facets[i, 1] / v_i
            a = slope * v * math.cos(phi - phi_i)
            b = side * slope * math.sin(phi_i - phi)
            if b > 0.0:
                hi = min(hi, (eta - a) / b)
            elif b < 0.0:
                lo = max(lo, (eta - a) / b)
            elif a >= eta:
                hi = lo
            if hi <= lo:
                break
        if hi > lo:
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def any_facet_hidden(facets, n_facets, g):
    """Whether any facet is hidden entirely by nearer ones; see :func:`hidden_facets_into`."""
    for j in range(n_facets):
        if _facet_hidden(facets, n_facets, g, j):
            return True
    return False


@numba.njit(cache=True, error_model="numpy")
def hidden_facets_into(flags, facets, n_facets, g):
    """Which facets the nearer ones hide entirely (M6): the model gives them no light.

    Facet ``j`` (foot distance ``v_j``, height ``eta_j``, rotation ``phi_j``) is hidden
    when on each of its two half strips (M1) every point lies in the shadow of some
    nearer facet ``i`` (smaller distance ``u``; ties by row order, as the kernels sort):
    ``z < a_i + b_i x'`` with ``a_i, b_i`` of (M6). The visible part of a half strip
    ``x' in (x_lo, x_far)`` is the intersection of the half-lines ``a_i + b_i x' <
    eta_j``, an interval; the facet is hidden when both intervals are empty. (A facet
    so hidden adds exactly zero to :func:`transient_into`; used by the prior's
    visibility condition, docs/inference.md section 3.)

    Parameters
    ----------
    flags : int64 array of shape (>= n_facets,)
        Set to 1 for hidden facets, 0 otherwise (input row order).
    facets : float64 array of shape (>= n_facets, 4)
        Rows ``[distance_m, height_m, albedo, orientation_rad]``.
    n_facets : int
    g : float
        The model's half-angle (rad).

    Returns
    -------
    int
        The number of hidden facets.
    """
    count = 0
    for j in range(n_facets):
        hidden = _facet_hidden(facets, n_facets, g, j)
        flags[j] = 1 if hidden else 0
        count += 1 if hidden else 0
    return count


@numba.njit(cache=True, error_model="numpy")
def _ceiling_visible_measure(rho, g, n_facets, work):
    """Visible azimuthal measure of the ceiling circle of radius ``rho`` in the wedge (M8).

    Facet ``i`` hides azimuths ``|alpha - phi_i| < acos(d_i / rho)``, ``d_i`` stored at
    ``work[5n + i]``; returns ``2g`` minus the length of the union of these intervals
    clipped to ``[-g, g]``. Scratch intervals at ``work[6n:]``.
    """
    base_d = _A_STRIDE * n_facets
    base_iv = base_d + n_facets
    m = 0
    for i in range(n_facets):
        d = work[base_d + i]
        if d >= rho:
            continue
        half = 2.0 * _atan01(math.sqrt((rho - d) / (rho + d)))  # acos(d / rho)
        phi = work[i * _A_STRIDE + 3]
        lo = max(phi - half, -g)
        hi = min(phi + half, g)
        if hi <= lo:
            continue
        pos = m  # insertion sort by lo
        while pos > 0 and work[base_iv + 2 * (pos - 1)] > lo:
            work[base_iv + 2 * pos] = work[base_iv + 2 * (pos - 1)]
            work[base_iv + 2 * pos + 1] = work[base_iv + 2 * (pos - 1) + 1]
            pos -= 1
        work[base_iv + 2 * pos] = lo
        work[base_iv + 2 * pos + 1] = hi
        m += 1
    hidden = 0.0
    cur_lo = -g
    cur_hi = -g
    for k in range(m):
        lo = work[base_iv + 2 * k]
        hi = work[base_iv + 2 * k + 1]
        if lo > cur_hi:
            hidden += cur_hi - cur_lo
            cur_lo = lo
            cur_hi = hi
        elif hi > cur_hi:
            cur_hi = hi
    hidden += cur_hi - cur_lo
    return 2.0 * g - hidden


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _ceiling_visible_bins(out, c, r0_m, dr_m, i_lo, i_hi):
    """``out[i] += c (R_i^-6 - R_(i+1)^-6)`` for ``i in [i_lo, i_hi)`` (M7), vectorised.

    ``R_a^-6 - R_b^-6 = (R_b^6 - R_a^6) / (R_a^6 R_b^6)``: one division per bin.
    """
    dst = out[i_lo:i_hi]  # indices from 0: no wrap-around checks, so the loop vectorises
    for k in range(i_hi - i_lo):
        ra = r0_m + (i_lo + k) * dr_m
        rb = ra + dr_m
        a2 = ra * ra
        b2 = rb * rb
        a6 = a2 * a2 * a2
        b6 = b2 * b2 * b2
        dst[k] += c * (b6 - a6) / (a6 * b6)


@numba.njit(cache=True, error_model="numpy")
def _ceiling_into(out, zc, albedo, g, n_facets, r0_m, dr_m, work):
    """Add the visible ceiling's transient to ``out`` (M7)-(M8); returns its bin span."""
    num_bins = out.shape[0]
    zc2 = zc * zc
    pref = albedo * zc2 * zc2 / 6.0  # (M7): albedo z_c^4 [R1^-6 - R2^-6] / 6 per radian
    # Hiding distances d_i = v_i max(1, z_c/eta_i); the wedge is wholly hidden beyond
    # rho = d_i / cos(g + |phi_i|), partly hidden beyond d_i.
    base_d = _A_STRIDE * n_facets
    d_min = math.inf
    rho_end = math.inf
    for i in range(n_facets):
        b = i * _A_STRIDE
        eta = work[b + 1]
        if eta <= 0.0:
            work[base_d + i] = math.inf
            continue
        d = work[b] * max(1.0, zc / eta)
        work[base_d + i] = d
        d_min = min(d_min, d)
        rho_end = min(rho_end, d / math.cos(g + abs(work[b + 3])))
    big_r_partial = math.sqrt(d_min * d_min + zc2) if d_min < math.inf else math.inf
    big_r_end = math.sqrt(rho_end * rho_end + zc2) if rho_end < math.inf else math.inf
    i0 = max(int(math.floor((zc - r0_m) / dr_m)), 0)
    if big_r_end < math.inf:
        i1 = min(int(math.ceil((big_r_end - r0_m) / dr_m)), num_bins)
    else:
        i1 = num_bins
    i = i0
    while i < i1:
        ra = r0_m + i * dr_m
        rb = ra + dr_m
        if ra >= zc and rb <= big_r_partial and rb <= big_r_end:
            # Wholly visible bins from here on: one branch-free loop up to the first bin
            # that reaches R_partial or R_end (M7).
            r_stop = min(big_r_partial, big_r_end)
            i_stop = i1
            if r0_m + (i1 - 1) * dr_m + dr_m > r_stop:  # r_stop finite, inside the axis
                i_stop = max(int(math.floor((r_stop - r0_m) / dr_m)) - 1, i + 1)
                while i_stop < i1 and r0_m + i_stop * dr_m + dr_m <= r_stop:
                    i_stop += 1
                while i_stop > i + 1 and r0_m + (i_stop - 1) * dr_m + dr_m > r_stop:
                    i_stop -= 1
            _ceiling_visible_bins(out, pref * 2.0 * g, r0_m, dr_m, i, i_stop)
            i = i_stop
            continue
        if ra < zc:
            ra = zc
        if rb > big_r_end:
            rb = big_r_end
        if rb <= ra:
            i += 1
            continue
        if rb <= big_r_partial:
            out[i] += pref * 2.0 * g * (_inv6(ra) - _inv6(rb))
            i += 1
            continue
        h = (rb - ra) / CEILING_SUBSHELLS
        acc = 0.0
        for m in range(CEILING_SUBSHELLS):
            sa = ra + m * h
            sb = sa + h
            big_rm = sa + 0.5 * h
            rho = math.sqrt(max(big_rm * big_rm - zc2, 0.0))
            acc += (_inv6(sa) - _inv6(sb)) * _ceiling_visible_measure(rho, g, n_facets, work)
        out[i] += pref * acc
        i += 1
    return i0, i1


@numba.njit(cache=True, error_model="numpy")
def occluded_ceiling_into(
    out,
    facets,
    n_facets,
    ceil_height_m,
    ceil_albedo,
    half_angle_rad,
    first_bin_s,
    bin_width_s,
    irf,
    work,
):
    """The ceiling's light that the facets hide, blurred by ``irf``, written into ``out``.

    The single-bounce ceiling of (M7)-(M8) with nothing in front of it minus the same
    ceiling behind the facets (the visible part that :func:`transient_into` adds): the
    column of the occluded-ceiling term (docs/model.md, N.8). Zero where no facet hides
    the ceiling (and everywhere without facets or ceiling). Same arguments as
    :func:`model_into`; ``work`` holds at least ``work_size(num_bins, n_facets)`` values.
    """
    n = out.shape[0]
    for i in range(n):
        out[i] = 0.0
    if n_facets == 0 or ceil_albedo == 0.0 or ceil_height_m <= 0.0:
        return
    tmp = work[:n]
    for i in range(n):
        tmp[i] = 0.0
    sub = work[n:]
    r0_m = _HALF_C * first_bin_s
    dr_m = _HALF_C * bin_width_s
    _sort_facets(facets, n_facets, half_angle_rad, sub)
    # linear in the albedo: -(visible) + (free) = the hidden part
    v_lo, v_hi = _ceiling_into(
        tmp, ceil_height_m, -ceil_albedo, half_angle_rad, n_facets, r0_m, dr_m, sub
    )
    f_lo, f_hi = _ceiling_into(tmp, ceil_height_m, ceil_albedo, half_angle_rad, 0, r0_m, dr_m, sub)
    lo = min(v_lo, f_lo)
    hi = max(v_hi, f_hi)
    # the visible part cancels the free one exactly up to the first occluded range; clear
    # the rounding there so that the blur's span starts where the hidden light does
    first = lo
    while first < hi and abs(tmp[first]) <= 1e-12 * abs(ceil_albedo) * _inv6(ceil_height_m):
        tmp[first] = 0.0
        first += 1
    if hi <= first:
        for i in range(n):
            tmp[i] = 0.0
        return
    if irf.shape[0] == 0:
        for i in range(n):
            out[i] = tmp[i]
        return
    _convolve_span(out, tmp, irf, first, hi - 1)


@numba.njit(cache=True, error_model="numpy")
def _transient(out, facets, n_facets, ceil_height_m, ceil_albedo, g, first_bin_s, dt_s, work):
    """:func:`transient_into`; returns ``(lo, hi)``: ``out`` is zero outside ``[lo, hi)``."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    if work.shape[0] < WORK_PER_FACET * n_facets + STRIP_SCRATCH:
        work = np.empty(WORK_PER_FACET * n_facets + STRIP_SCRATCH)  # a short buffer: allocate
    r0_m = _HALF_C * first_bin_s
    dr_m = _HALF_C * dt_s
    _sort_facets(facets, n_facets, g, work)
    lo, hi = _facets_into(out, n_facets, g, r0_m, dr_m, work)
    if ceil_albedo != 0.0 and ceil_height_m > 0.0:
        c_lo, c_hi = _ceiling_into(out, ceil_height_m, ceil_albedo, g, n_facets, r0_m, dr_m, work)
        if c_hi > c_lo:
            lo = min(lo, c_lo)
            hi = max(hi, c_hi)
    return lo, hi


@numba.njit(cache=True, error_model="numpy")
def transient_into(
    out,
    facets,
    n_facets,
    ceil_height_m,
    ceil_albedo,
    half_angle_rad,
    first_bin_s,
    bin_width_s,
    work,
):
    """One wedge's transient, without instrument response, written into ``out``.

    Parameters
    ----------
    out : float64 ndarray of shape (num_bins,)
        Overwritten with the transient (1/m^2) of bins ``[first_bin_s + i bin_width_s,
        first_bin_s + (i+1) bin_width_s]``.
    facets : float64 ndarray of shape (>= n_facets, 4)
        Rows ``[distance_m, height_m, albedo, orientation_rad]``, any order; facets are
        occluded by nearer ones (by ``distance_m``). Requires ``|phi| + g < pi/2``.
    n_facets : int
        Number of rows of ``facets`` to use.
    ceil_height_m, ceil_albedo : float
        The ceiling; absent when ``ceil_albedo == 0``.
    half_angle_rad : float
        Half-angle ``g`` of the wedge used by the model (geometric or widened).
    first_bin_s, bin_width_s : float
        Time axis (s).
    work : float64 ndarray of shape (>= WORK_PER_FACET * n_facets + STRIP_SCRATCH,)
        Scratch; contents on return are unspecified. If it is shorter (at least
        ``WORK_PER_FACET * n_facets`` was enough before the vectorised strip passes), a
        scratch buffer is allocated for the call.
    """
    _transient(
        out,
        facets,
        n_facets,
        ceil_height_m,
        ceil_albedo,
        half_angle_rad,
        first_bin_s,
        bin_width_s,
        work,
    )


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _add_tap(out, src, w, shift, j_lo, j_hi):
    """``out[j] += w src[j + shift]`` for ``j in [j_lo, j_hi)`` (contiguous, vectorises)."""
    if j_hi <= j_lo:
        return
    # Views with indices from 0 so numba emits no negative-index wrap-around checks.
    dst = out[j_lo:j_hi]
    seg = src[j_lo + shift : j_hi + shift]
    for i in range(j_hi - j_lo):
        dst[i] += w * seg[i]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _convolve_span(out, src, irf, first, last):
    """(M9) of :func:`convolve_irf_into` for ``src`` zero outside ``[first, last]``.

    Tap ``k`` adds ``irf[k] src[j + c - k]`` to ``out[j]`` for ``j + c - k`` in
    ``[first, last]``. Taps go eight at a time over the output bins that all eight reach
    (one load and store of ``out`` per eight multiply-adds), each tap's remaining bins
    alone.
    """
    n = src.shape[0]
    nk = irf.shape[0]
    c = (nk - 1) // 2
    for j in range(n):
        out[j] = 0.0
    if last < first:
        return
    k = 0
    while k < nk:
        m = min(8, nk - k)
        # Output bins reached by every tap of the group: [j_lo, j_hi).
        j_lo = max(first - c + k + m - 1, 0)
        j_hi = max(min(last - c + k + 1, n), j_lo)
        if m == 8 and j_hi > j_lo:
            # src[j + c - k - t] for t = 0..7 is seg[i + 7 - t], i = j - j_lo.
            dst = out[j_lo:j_hi]
            seg = src[j_lo + c - k - 7 : j_hi + c - k]
            w0 = irf[k]
            w1 = irf[k + 1]
            w2 = irf[k + 2]
            w3 = irf[k + 3]
            w4 = irf[k + 4]
            w5 = irf[k + 5]
            w6 = irf[k + 6]
            w7 = irf[k + 7]
            for i in range(j_hi - j_lo):
                dst[i] += (
                    w0 * seg[i + 7]
                    + w1 * seg[i + 6]
                    + w2 * seg[i + 5]
                    + w3 * seg[i + 4]
                    + w4 * seg[i + 3]
                    + w5 * seg[i + 2]
                    + w6 * seg[i + 1]
                    + w7 * seg[i]
                )
        else:
            j_hi = j_lo  # nothing done jointly
        for t in range(k, k + m):
            # Tap t alone reaches [a, b); the part [j_lo, j_hi) is done (if m == 8).
            a = max(first - c + t, 0)
            b = min(last - c + t + 1, n)
            _add_tap(out, src, irf[t], c - t, a, min(b, j_lo))
            _add_tap(out, src, irf[t], c - t, max(a, j_hi), b)
        k += m


@numba.njit(cache=True, error_model="numpy")
def convolve_irf_into(out, src, irf, work):
    """Blur ``src`` with the instrument response into ``out`` (M9), 'same' alignment.

    ``out[j] = sum_k src[j - (k - c)] irf[k]`` with ``c = (len(irf) - 1) / 2``: sample
    ``c`` of ``irf`` is time zero. Only the non-zero span of ``src`` is visited.

    Parameters
    ----------
    out : float64 ndarray of shape (num_bins,)
        Overwritten; must not be ``src``.
    src : float64 ndarray of shape (num_bins,)
    irf : float64 ndarray of shape (num_irf_bins,)
        Odd length, sampled at the bin width, summing to 1.
    work : float64 ndarray
        Unused (kept so that callers need not change if a scratch buffer becomes useful).
    """
    n = src.shape[0]
    first = 0
    while first < n and src[first] == 0.0:
        first += 1
    last = n - 1
    while last >= first and src[last] == 0.0:
        last -= 1
    _convolve_span(out, src, irf, first, last)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def gaussian_loglik(model, y, inv_var, gain):
    """Gaussian log-likelihood ``-0.5 sum_i (y_i - gain model_i)^2 inv_var_i`` (no constant).

    Parameters
    ----------
    model, y, inv_var : float64 ndarray of shape (num_bins,)
        Transient (1/m^2), observed difference (counts), inverse variance (1/counts^2).
    gain : float
        Counts per unit transient.

    Notes
    -----
    ``fastmath``: the sum is vectorised, so its rounding differs from a sequential sum
    (relative differences of order 1e-16 x the number of bins).
    """
    acc = 0.0
    for i in range(model.shape[0]):
        d = y[i] - gain * model[i]
        acc += d * d * inv_var[i]
    return -0.5 * acc


@numba.njit(cache=True, error_model="numpy")
def model_into(
    out,
    facets,
    n_facets,
    ceil_height_m,
    ceil_albedo,
    half_angle_rad,
    first_bin_s,
    bin_width_s,
    irf,
    work,
):
    """:func:`transient_into` followed by :func:`convolve_irf_into` (if ``irf`` non-empty).

    ``work`` must hold ``work_size(num_bins, n_facets)`` float64 values; ``irf`` of shape
    (0,) means no instrument response.
    """
    n = out.shape[0]
    if irf.shape[0] == 0:
        _transient(
            out,
            facets,
            n_facets,
            ceil_height_m,
            ceil_albedo,
            half_angle_rad,
            first_bin_s,
            bin_width_s,
            work,
        )
        return
    tmp = work[:n]
    lo, hi = _transient(
        tmp,
        facets,
        n_facets,
        ceil_height_m,
        ceil_albedo,
        half_angle_rad,
        first_bin_s,
        bin_width_s,
        work[n:],
    )
    _convolve_span(out, tmp, irf, lo, hi - 1)


@numba.njit(cache=True, error_model="numpy")
def model_loglik(
    out,
    facets,
    n_facets,
    ceil_height_m,
    ceil_albedo,
    half_angle_rad,
    first_bin_s,
    bin_width_s,
    irf,
    y,
    inv_var,
    gain,
    work,
):
    """:func:`model_into` and :func:`gaussian_loglik` of its result in one call.

    Same arguments as :func:`model_into` plus ``y``, ``inv_var`` (float64 ndarrays of
    shape (num_bins,): observed difference, counts; inverse variance, 1/counts^2) and
    ``gain`` (counts per unit transient). ``out`` receives the model (transient blurred by
    ``irf``, 1/m^2). Returns ``-0.5 sum_i (y_i - gain out_i)^2 inv_var_i``.
    """
    model_into(
        out,
        facets,
        n_facets,
        ceil_height_m,
        ceil_albedo,
        half_angle_rad,
        first_bin_s,
        bin_width_s,
        irf,
        work,
    )
    return gaussian_loglik(out, y, inv_var, gain)
