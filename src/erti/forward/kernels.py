"""Numba kernels of the closed-form wedge response (docs/model.md, "The forward model").

Every function here is a plain ``@numba.njit`` function on float64 arrays, so that the
sampler's own numba code can call it without crossing into Python. None allocates.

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

from erti.constants import SPEED_OF_LIGHT_M_PER_S

__all__ = [
    "CEILING_SUBSHELLS",
    "FACET_SUBSHELLS",
    "WORK_PER_FACET",
    "convolve_irf_into",
    "gaussian_loglik",
    "model_into",
    "transient_into",
    "work_size",
]

_HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S
_HALF_PI = 0.5 * math.pi

#: float64 slots of ``work`` that :func:`transient_into` needs per facet.
WORK_PER_FACET = 9
#: Sub-shells per time bin for the facet angular factor (docs/model.md, "Approximations").
FACET_SUBSHELLS = 8
#: Sub-shells per bin where the ceiling is partly hidden by a facet.
CEILING_SUBSHELLS = 4

# work layout for n facets: block A = n rows of 5 (v, eta, albedo, phi, u), sorted by u;
# block B (from 5n) = 4n slots of scratch (occluder constants, ceiling intervals).
_A_STRIDE = 5


def work_size(num_bins: int, max_facets: int) -> int:
    """Length of the float64 ``work`` buffer that :func:`model_into` needs.

    ``num_bins + WORK_PER_FACET * max_facets``. :func:`transient_into` alone needs only
    ``WORK_PER_FACET * n_facets`` slots; :func:`model_into` keeps the un-blurred transient
    in the first ``num_bins``.
    """
    return int(num_bins) + WORK_PER_FACET * max(int(max_facets), 1)


@numba.njit(cache=True, inline="always")
def _radial(big_r2, y2):
    """Radial antiderivative (M3): ``(3 r^2 + y^2)/(r^2 + y^2)^3 = (3R^2 - 2y^2)/R^6``."""
    return (3.0 * big_r2 - 2.0 * y2) / (big_r2 * big_r2 * big_r2)


@numba.njit(cache=True, inline="always")
def _inv6(x):
    """``x^-6``."""
    x2 = x * x
    return 1.0 / (x2 * x2 * x2)


@numba.njit(cache=True, fastmath=True)
def _half_facet(out, y, x_lo, x_hi, eta, albedo, occ, occ_base, n_occ, r0_m, dr_m, n_sub):
    """Add one half facet's visible transient to ``out`` (M2)-(M6).

    The half facet is the strip ``x' in [x_lo, x_hi]`` (``x_lo >= 0``), ``z in [0, eta]``
    of the vertical plane at perpendicular distance ``y``; ``x'`` is the in-plane offset
    from the foot of the perpendicular. Each nearer facet ``k`` hides ``z < a_k + b_k x'``;
    ``occ[occ_base + 4k:]`` holds ``(psi_k, kappa_k, sin 2psi_k, cos 2psi_k)`` with
    ``psi = atan(b)``, ``kappa = a cos(psi)``: at radius ``r`` the visible polar angles
    are ``theta in [psi + asin(kappa/r), psi + pi - asin(kappa/r)]`` (M6).
    """
    num_bins = out.shape[0]
    y2 = y * y
    # Lower bound on z of any visible point: max_k of min over the strip of a_k + b_k x'.
    z_low = 0.0
    for k in range(n_occ):
        base = occ_base + 4 * k
        psi = occ[base]
        a = occ[base + 1] / math.cos(psi)
        b = math.tan(psi)
        zm = min(a + b * x_lo, a + b * x_hi)
        if zm > z_low:
            z_low = zm
    if z_low >= eta:
        return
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
    g_carry = -1.0  # radial antiderivative at the previous bin's upper edge
    for i in range(i0, i1):
        big_ra = r0_m + i * dr_m
        big_rb = big_ra + dr_m
        if big_ra < big_r_start:
            big_ra = big_r_start
        if big_rb > big_r_end:
            big_rb = big_r_end
        if big_rb <= big_ra:
            continue
        # Sub-shells: n_sub of equal range where the angular limits vary fast within the
        # bin (near the foot, or a kink radius x_lo, x_hi, eta of the limits inside the
        # bin), else one; each with its exact radial weight (M3), limits at mid-range.
        ra2 = big_ra * big_ra - y2
        rb2 = big_rb * big_rb - y2
        ns = 1
        if rb2 > 2.25 * ra2 or ra2 < x_hi2 < rb2 or ra2 < eta2 < rb2 or ra2 < x_lo2 < rb2:
            ns = n_sub
        h = (big_rb - big_ra) / ns
        acc = 0.0
        g_prev = g_carry if g_carry >= 0.0 else _radial(big_ra * big_ra, y2)
        for m in range(ns):
            big_r_next = big_ra + (m + 1) * h
            g_next = _radial(big_r_next * big_r_next, y2)
            weight = g_prev - g_next
            g_prev = g_next
            big_rm = big_r_next - 0.5 * h
            r2 = big_rm * big_rm - y2
            if r2 <= 0.0:
                continue
            inv_r2 = 1.0 / r2
            # Each limit theta = asin(l/r) or acos(l/r) is evaluated as atan(l / sqrt(r^2 -
            # l^2)) (3x cheaper than asin), with sin 2theta = 2 l sqrt(r^2 - l^2) / r^2.
            # Lower limit: x' <= x_hi  ->  theta >= acos(x_hi / r)   (M5).
            if x_hi2 >= r2:
                th_a = 0.0
                s2_a = 0.0
            else:
                d = math.sqrt(r2 - x_hi2)
                th_a = _HALF_PI - math.atan(x_hi / d)
                s2_a = 2.0 * x_hi * d * inv_r2
            # Upper limits: z <= eta -> theta <= asin(eta / r); x' >= x_lo -> acos(x_lo/r).
            if eta2 >= r2:
                th_b = _HALF_PI
                s2_b = 0.0
            else:
                d = math.sqrt(r2 - eta2)
                th_b = math.atan(eta / d)
                s2_b = 2.0 * eta * d * inv_r2
            if x_lo > 0.0:
                if x_lo2 >= r2:
                    continue
                d = math.sqrt(r2 - x_lo2)
                th = _HALF_PI - math.atan(x_lo / d)
                if th < th_b:
                    th_b = th
                    s2_b = 2.0 * x_lo * d * inv_r2
            hidden = False
            for k in range(n_occ):
                base = occ_base + 4 * k
                kappa = occ[base + 1]
                k2 = kappa * kappa
                if k2 >= r2:
                    if kappa > 0.0:  # c = kappa / r >= 1: the whole circle is in shadow
                        hidden = True
                        break
                    continue  # c <= -1: no constraint
                psi = occ[base]
                d = math.sqrt(r2 - k2)
                alpha = math.atan(kappa / d)  # asin(c), c = kappa / r
                # sin 2(psi + alpha), sin 2(psi + pi - alpha) without further trig calls.
                c2a = 1.0 - 2.0 * k2 * inv_r2
                s2a = 2.0 * kappa * d * inv_r2
                th = psi + alpha
                if th > th_a:
                    th_a = th
                    s2_a = occ[base + 2] * c2a + occ[base + 3] * s2a
                th = psi + math.pi - alpha
                if th < th_b:
                    th_b = th
                    s2_b = occ[base + 2] * c2a - occ[base + 3] * s2a
            if hidden or th_b <= th_a:
                continue
            # 4 x (M4): 4 * (1/2)[theta - sin theta cos theta] = 2 theta - sin 2 theta.
            acc += weight * (2.0 * (th_b - th_a) - (s2_b - s2_a))
        g_carry = g_prev
        out[i] += pref * acc


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def _facets_into(out, n_facets, g, r0_m, dr_m, work):
    """Add every sorted facet's visible transient to ``out`` (M1)-(M6)."""
    occ_base = _A_STRIDE * n_facets
    for j in range(n_facets):
        bj = j * _A_STRIDE
        v = work[bj]
        eta = work[bj + 1]
        alb = work[bj + 2]
        phi = work[bj + 3]
        if alb == 0.0 or eta <= 0.0:
            continue
        for side in (1.0, -1.0):
            # (M1): s = v tan(delta - phi) over delta in [-g, g]; on side +1 (s >= 0) x' = s,
            # on side -1 (s <= 0) x' = -s. x' runs from the nearer to the farther wedge ray.
            x_far = side * v * math.tan(side * g - phi)
            x_near = side * v * math.tan(-side * g - phi)
            x_lo = x_near if x_near > 0.0 else 0.0
            if x_far <= x_lo:
                continue
            for k in range(j):
                bk = k * _A_STRIDE
                vk = work[bk]
                phik = work[bk + 3]
                slope = work[bk + 1] / vk
                a = slope * v * math.cos(phi - phik)  # shadow line z = a + b x', (M6)
                b = side * slope * math.sin(phik - phi)
                psi = math.atan(b)
                ob = occ_base + 4 * k
                work[ob] = psi
                work[ob + 1] = a * math.cos(psi)
                work[ob + 2] = math.sin(2.0 * psi)
                work[ob + 3] = math.cos(2.0 * psi)
            _half_facet(
                out, v, x_lo, x_far, eta, alb, work, occ_base, j, r0_m, dr_m, FACET_SUBSHELLS
            )


@numba.njit(cache=True)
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
        half = math.acos(d / rho)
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


@numba.njit(cache=True)
def _ceiling_into(out, zc, albedo, g, n_facets, r0_m, dr_m, work):
    """Add the visible ceiling's transient to ``out`` (M7)-(M8)."""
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
    for i in range(i0, i1):
        ra = r0_m + i * dr_m
        rb = ra + dr_m
        if ra < zc:
            ra = zc
        if rb > big_r_end:
            rb = big_r_end
        if rb <= ra:
            continue
        if rb <= big_r_partial:
            out[i] += pref * 2.0 * g * (_inv6(ra) - _inv6(rb))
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


@numba.njit(cache=True)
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
    work : float64 ndarray of shape (>= WORK_PER_FACET * n_facets,)
        Scratch; contents on return are unspecified.
    """
    for i in range(out.shape[0]):
        out[i] = 0.0
    r0_m = _HALF_C * first_bin_s
    dr_m = _HALF_C * bin_width_s
    g = half_angle_rad
    _sort_facets(facets, n_facets, g, work)
    _facets_into(out, n_facets, g, r0_m, dr_m, work)
    if ceil_albedo != 0.0 and ceil_height_m > 0.0:
        _ceiling_into(out, ceil_height_m, ceil_albedo, g, n_facets, r0_m, dr_m, work)


@numba.njit(cache=True, fastmath=True)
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
    nk = irf.shape[0]
    c = (nk - 1) // 2
    first = 0
    while first < n and src[first] == 0.0:
        first += 1
    last = n - 1
    while last >= first and src[last] == 0.0:
        last -= 1
    # Output bins that can be non-zero: [first - c, last + c]; gather form (vectorises).
    j0 = max(first - c, 0)
    j1 = min(last + c + 1, n)
    for j in range(j0):
        out[j] = 0.0
    for j in range(j1, n):
        out[j] = 0.0
    for j in range(j0, j1):
        out[j] = 0.0
    # Tap-outer loop: each pass is a long contiguous multiply-add (vectorises).
    for k in range(nk):
        w = irf[k]
        # out[i + k - c] += src[i] w for i in [first, last] with the target in range.
        i_lo = max(first, c - k)
        i_hi = min(last + 1, n + c - k)
        if i_hi <= i_lo:
            continue
        # Views with indices from 0 so numba emits no negative-index wrap-around checks.
        dst = out[i_lo + k - c : i_hi + k - c]
        seg = src[i_lo:i_hi]
        for i in range(i_hi - i_lo):
            dst[i] += w * seg[i]


@numba.njit(cache=True)
def gaussian_loglik(model, y, inv_var, gain):
    """Gaussian log-likelihood ``-0.5 sum_i (y_i - gain model_i)^2 inv_var_i`` (no constant).

    Parameters
    ----------
    model, y, inv_var : float64 ndarray of shape (num_bins,)
        Transient (1/m^2), observed difference (counts), inverse variance (1/counts^2).
    gain : float
        Counts per unit transient.
    """
    acc = 0.0
    for i in range(model.shape[0]):
        d = y[i] - gain * model[i]
        acc += d * d * inv_var[i]
    return -0.5 * acc


@numba.njit(cache=True)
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
        transient_into(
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
    transient_into(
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
    convolve_irf_into(out, tmp, irf, work)
