"""Python-facing wrappers of the closed-form wedge response (docs/model.md).

These validate user input (raising :class:`erti.errors.ErtiError`), convert physical
parameters to the kernel inputs of :mod:`erti.forward.kernels` and allocate the output.
The sampler calls the kernels directly.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from erti.errors import ErtiError
from erti.forward import kernels
from erti.limits import short_repr

__all__ = [
    "FacetLight",
    "KernelInputs",
    "ceiling_transient",
    "facet_light",
    "facet_transient",
    "hidden_facets",
    "kernel_inputs",
    "wedge_transient",
]


class KernelInputs(NamedTuple):
    """Validated arguments of :func:`erti.forward.kernels.transient_into`.

    Attributes
    ----------
    facets : ndarray of shape (n_facets, 4), float64, C-contiguous
        Rows ``[distance_m, height_m, albedo, orientation_rad]``.
    n_facets : int
    ceil_height_m, ceil_albedo : float
        ``ceil_albedo == 0`` means no ceiling.
    half_angle_rad : float
        Half-angle used by the model: geometric half-angle times ``width_factor``.
    """

    facets: np.ndarray
    n_facets: int
    ceil_height_m: float
    ceil_albedo: float
    half_angle_rad: float


def kernel_inputs(
    facets, ceiling, half_angle_rad: float, *, width_factor: float = 1.0, source: str = "facets"
) -> KernelInputs:
    """Validate physical parameters and convert them to kernel inputs.

    Parameters
    ----------
    facets : array-like of shape (n, 4) or (4,) or empty
        Rows ``[distance_m, height_m, albedo, orientation_rad]`` in any order:
        distance to the nearest point in the wedge (m, > 0), height (m, > 0), albedo
        (>= 0), signed normal rotation from the bisector (rad, ``|phi| + g < pi/2``).
    ceiling : tuple (height_m, albedo) or None
    half_angle_rad : float
        Geometric half-angle of the wedge (rad), in (0, pi/2).
    width_factor : float
        Multiplies the half-angle (1 = geometric; the 2020 reference code uses 2).
    source : str
        Name used in error messages.

    Raises
    ------
    ErtiError
        On any impossible value, naming it.
    """
    try:
        arr = np.asarray(facets, dtype=float)
    except (TypeError, ValueError):
        raise ErtiError(
            f"{source}: facets must be numbers of shape (n, 4), got {short_repr(facets)}"
        ) from None
    if arr.size == 0:
        arr = np.zeros((0, 4))
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ErtiError(f"{source}: facets must have shape (n, 4), got {np.shape(facets)}")
    if not np.all(np.isfinite(arr)):
        raise ErtiError(f"{source}: facets contain NaN or infinite values")
    if not (np.isfinite(width_factor) and width_factor > 0):
        raise ErtiError(f"{source}: width_factor must be > 0, got {width_factor}")
    g = float(half_angle_rad) * float(width_factor)
    if not 0 < g < 0.5 * math.pi:
        raise ErtiError(f"{source}: model half-angle must lie in (0, pi/2) rad, got {g}")
    for i, (u, eta, alb, phi) in enumerate(arr):
        if not u > 0:
            raise ErtiError(f"{source}: facet {i} distance_m must be > 0, got {u}")
        if not eta > 0:
            raise ErtiError(f"{source}: facet {i} height_m must be > 0, got {eta}")
        if not alb >= 0:
            raise ErtiError(f"{source}: facet {i} albedo must be >= 0, got {alb}")
        if not abs(phi) + g < 0.5 * math.pi:
            raise ErtiError(
                f"{source}: facet {i} needs |orientation_rad| + half-angle < pi/2, "
                f"got |{phi}| + {g}"
            )
    ceil_h, ceil_a = 1.0, 0.0
    if ceiling is not None:
        try:
            ceil_h, ceil_a = (float(x) for x in ceiling)
        except (TypeError, ValueError):
            raise ErtiError(
                f"{source}: ceiling must be (height_m, albedo), got {ceiling!r}"
            ) from None
        if not (np.isfinite(ceil_h) and ceil_h > 0):
            raise ErtiError(f"{source}: ceiling height_m must be > 0, got {ceil_h}")
        if not (np.isfinite(ceil_a) and ceil_a >= 0):
            raise ErtiError(f"{source}: ceiling albedo must be >= 0, got {ceil_a}")
    return KernelInputs(np.ascontiguousarray(arr), int(arr.shape[0]), ceil_h, ceil_a, g)


def _check_time_axis(first_bin_s: float, bin_width_s: float, num_bins: int) -> None:
    if not np.isfinite(first_bin_s):
        raise ErtiError(f"first_bin_s must be finite, got {first_bin_s}")
    if not (np.isfinite(bin_width_s) and bin_width_s > 0):
        raise ErtiError(f"bin_width_s must be > 0, got {bin_width_s}")
    if int(num_bins) != num_bins or num_bins < 1:
        raise ErtiError(f"num_bins must be a positive integer, got {num_bins}")


def _check_irf(irf) -> np.ndarray:
    irf = np.ascontiguousarray(irf, dtype=float)
    if irf.ndim != 1 or irf.size % 2 != 1:
        raise ErtiError("irf must be 1-D with an odd number of samples")
    if not np.all(np.isfinite(irf)) or np.any(irf < 0) or irf.sum() <= 0:
        raise ErtiError("irf must be finite, non-negative and not all zero")
    return irf / irf.sum()


def wedge_transient(
    facets,
    ceiling,
    half_angle_rad: float,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    irf=None,
    *,
    width_factor: float = 1.0,
) -> np.ndarray:
    """The closed-form transient of one wedge: facets with mutual occlusion, and ceiling.

    Parameters
    ----------
    facets : array-like of shape (n, 4)
        Rows ``[distance_m, height_m, albedo, orientation_rad]``, any order (see
        :func:`kernel_inputs`); may be empty.
    ceiling : tuple (height_m, albedo) or None
    half_angle_rad : float
        Geometric half-angle ``g`` of the wedge (rad).
    first_bin_s, bin_width_s : float
        Leading edge of bin 0 and bin width (s), round-trip time.
    num_bins : int
    irf : array-like of shape (num_irf_bins,), optional
        Instrument response sampled at ``bin_width_s``, odd length, centred (time zero at
        the middle sample); normalised to sum 1 here.
    width_factor : float
        Model half-angle = ``width_factor * half_angle_rad`` (docs/model.md, "Wedge width").

    Returns
    -------
    ndarray of shape (num_bins,)
        Transient (1/m^2); expected counts are ``gain`` times this.
    """
    _check_time_axis(first_bin_s, bin_width_s, num_bins)
    k = kernel_inputs(facets, ceiling, half_angle_rad, width_factor=width_factor)
    num_bins = int(num_bins)
    out = np.zeros(num_bins)
    work = np.zeros(kernels.work_size(num_bins, k.n_facets))
    irf_arr = np.zeros(0) if irf is None else _check_irf(irf)
    kernels.model_into(
        out,
        k.facets,
        k.n_facets,
        k.ceil_height_m,
        k.ceil_albedo,
        k.half_angle_rad,
        float(first_bin_s),
        float(bin_width_s),
        irf_arr,
        work,
    )
    return out


def facet_transient(
    distance_m: float,
    height_m: float,
    albedo: float,
    orientation_rad: float,
    half_angle_rad: float,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    irf=None,
) -> np.ndarray:
    """Transient (1/m^2) of a single unoccluded facet; see :func:`wedge_transient`."""
    return wedge_transient(
        [[distance_m, height_m, albedo, orientation_rad]],
        None,
        half_angle_rad,
        first_bin_s,
        bin_width_s,
        num_bins,
        irf,
    )


def ceiling_transient(
    height_m: float,
    albedo: float,
    half_angle_rad: float,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    irf=None,
) -> np.ndarray:
    """Transient (1/m^2) of the unoccluded ceiling over a wedge; see :func:`wedge_transient`."""
    return wedge_transient(
        np.zeros((0, 4)),
        (height_m, albedo),
        half_angle_rad,
        first_bin_s,
        bin_width_s,
        num_bins,
        irf,
    )


class FacetLight(NamedTuple):
    """What one facet does to its wedge's transient (:func:`facet_light`).

    Attributes
    ----------
    own : float
        Largest increase of the transient that the facet causes (1/m^2 per bin): its own
        light where nothing it hides returned light earlier.
    shadow : float
        Largest decrease (1/m^2 per bin): the light of farther facets and of the ceiling
        that it hides (docs/model.md, M6 and M8). 0 if it hides nothing that shines.
    own_bin, shadow_bin : int
        The bins of ``own`` and ``shadow`` (-1 where the value is 0).
    """

    own: float
    shadow: float
    own_bin: int
    shadow_bin: int


def facet_light(
    facets,
    index: int,
    ceiling,
    half_angle_rad: float,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    irf=None,
    *,
    width_factor: float = 1.0,
) -> FacetLight:
    """Own light and shadow of facet ``index`` of a wedge: the change of the wedge's
    transient when the facet is taken away, ``delta = u(all) - u(all but index)``.

    ``own = max(delta, 0)`` and ``shadow = max(-delta, 0)`` over the bins. A facet that
    is seen only by what it hides (a nearly black facet in front of a wall: a shadow
    without light of its own, docs/open-side.md) has ``own`` far below ``shadow``.
    Arguments as :func:`wedge_transient`; ``index`` counts the rows of ``facets``.
    """
    rows = kernel_inputs(facets, ceiling, half_angle_rad, width_factor=width_factor).facets
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise ErtiError(f"index must be an integer, got {short_repr(index)}")
    if not 0 <= index < rows.shape[0]:
        raise ErtiError(f"index {index} out of range for {rows.shape[0]} facets")
    args = (ceiling, half_angle_rad, first_bin_s, bin_width_s, num_bins, irf)
    full = wedge_transient(rows, *args, width_factor=width_factor)
    rest = wedge_transient(np.delete(rows, int(index), axis=0), *args, width_factor=width_factor)
    delta = full - rest
    i, j = int(np.argmax(delta)), int(np.argmin(delta))
    own = float(delta[i]) if delta[i] > 0 else 0.0
    shadow = float(-delta[j]) if delta[j] < 0 else 0.0
    return FacetLight(own, shadow, i if own > 0 else -1, j if shadow > 0 else -1)


def hidden_facets(facets, half_angle_rad: float, *, width_factor: float = 1.0) -> np.ndarray:
    """Which facets of a wedge the nearer ones hide entirely (docs/model.md, M6).

    A hidden facet returns no light in the model (:func:`facet_light` gives it
    ``own == 0``); the prior's visibility condition (docs/inference.md, section 3)
    excludes configurations that hold one. Arguments as :func:`wedge_transient`.

    Returns
    -------
    ndarray of shape (n,), bool
        ``True`` where the facet (in the order of ``facets``) is hidden.
    """
    k = kernel_inputs(facets, None, half_angle_rad, width_factor=width_factor)
    flags = np.zeros(k.n_facets, np.int64)
    if k.n_facets:
        kernels.hidden_facets_into(flags, k.facets, k.n_facets, k.half_angle_rad)
    return flags.astype(bool)
