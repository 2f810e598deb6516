"""The authors' own 2020 reconstruction (``reference_out_*.mat``) as an erti result.

The 2020 reference implementation (MATLAB) saves its answer in ``point_cloud``:
``point_cloud.params{k}`` holds one row per facet in wedge ``k``, ``[t0_bin, a, b, c]``,
in transformed units, and ``point_cloud.ceiling`` the ceiling's ``height`` (m) and
``refl``. This module converts it to a :class:`erti.reconstruction.Reconstruction` so
that erti's figures, report and exporters can show it and so that erti's answers can be
compared with the authors'. It is a result, not ground truth.

Conversions (from the reference code, described in ``docs/data-format.md``):

* range ``u = t0_bin * c * Tbin / 2`` with ``Tbin = 64 ps`` (their x4 time rebinning);
* albedo ``exp(a + 1)``;
* height ``exp(b + 0.5)`` (m);
* orientation magnitude ``(pi/3) / (1 + exp(-(c - 1)))`` (rad). The file does not record
  the sign the authors' post-processing chose, so erti takes it **positive** (normal
  rotated counter-clockwise from the wedge bisector) for every facet.

Wedges: the 2020 files store no spot angles; the ``L`` wedges are spread evenly over
``spot_span_rad`` from azimuth pi downwards (docs/data-format.md, "Spot angles").
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from erti.constants import DEFAULT_SPOT_SPAN_RAD, MIN_SPOT_SPAN_RAD, SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.geometry import facet_endpoints
from erti.reconstruction import CeilingEstimate, FacetEstimate, Reconstruction, WedgeInfo

__all__ = ["REFERENCE_BIN_WIDTH_S", "read_reference_reconstruction"]

#: Bin width of the reference implementation after its x4 time rebinning (s).
REFERENCE_BIN_WIDTH_S = 64e-12

_HYPERPRIOR_KEYS = (
    "lambda_S",
    "log_gamma_area_int",
    "lambda_area_int",
    "Nbin",
    "k_rceil",
    "theta_rceil",
    "k_hceil",
    "theta_hceil",
)


def _field(struct: Any, name: str, source: str) -> Any:
    try:
        return getattr(struct, name)
    except AttributeError:
        raise ErtiError(f"{source}: missing field {name!r} in the reference output") from None


def _scalar(value: Any) -> float | None:
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size != 1 or not np.isfinite(arr[0]):
        return None
    return float(arr[0])


def reference_facet_marks(row: np.ndarray) -> tuple[float, float, float, float]:
    """Convert one reference row ``[t0_bin, a, b, c]`` to physical facet parameters.

    Parameters
    ----------
    row : ndarray of shape (4,)
        ``t0_bin`` (64 ps bins) and the transformed marks ``a``, ``b``, ``c``.

    Returns
    -------
    distance_m, height_m, albedo, orientation_rad : float
        Range ``t0_bin c Tbin / 2`` (m), height ``exp(b + 0.5)`` (m), albedo
        ``exp(a + 1)`` and the orientation magnitude ``(pi/3) / (1 + exp(-(c - 1)))``
        (rad, taken positive).
    """
    t0_bin, a, b, c = (float(x) for x in row)
    distance_m = t0_bin * SPEED_OF_LIGHT_M_PER_S * REFERENCE_BIN_WIDTH_S / 2.0
    albedo = math.exp(a + 1.0)
    height_m = math.exp(b + 0.5)
    orientation_rad = (math.pi / 3.0) / (1.0 + math.exp(-(c - 1.0)))
    return distance_m, height_m, albedo, orientation_rad


def read_reference_reconstruction(
    path: str | os.PathLike, *, spot_span_rad: float = DEFAULT_SPOT_SPAN_RAD
) -> Reconstruction:
    """Read the authors' 2020 reconstruction file as an erti :class:`Reconstruction`.

    Parameters
    ----------
    path : path-like
        A ``reference_out_*.mat`` file written by the 2020 reference implementation.
    spot_span_rad : float
        Azimuthal span of the wedges (rad); the ``L`` wedges lie evenly over
        ``[pi - spot_span_rad, pi]``, wedge 0 nearest azimuth pi.

    Returns
    -------
    Reconstruction
        ``input`` names the measurement the authors reconstructed (``<name>.mat`` for
        ``reference_out_<name>.mat``; the full path if it lies beside the file). One
        facet per row of ``point_cloud.params``; every standard deviation is 0 and every
        existence probability 1 (the reference reports a single MAP sample).
        ``model["gain"]`` is ``None``: the authors' data scale (``data.scale``) is kept
        as ``model["authors_data_scale"]`` but is in the reference code's own units, not
        erti's transient units (1/m^2), so consumers that need a gain fit one.

    Raises
    ------
    ErtiError
        If the file is missing, unreadable, or not a reference output.
    """
    import scipy.io

    from erti.io.files import check_input_file

    path = Path(path)
    source = str(path)
    check_input_file(path, "reference output (.mat)")
    if not MIN_SPOT_SPAN_RAD <= spot_span_rad <= math.pi:
        raise ErtiError(
            f"spot span must lie in [{MIN_SPOT_SPAN_RAD:.4f}, pi] rad, got {spot_span_rad}"
        )
    wanted = ("point_cloud", "data", "elapsed_time", "inference", "hyperpriors")
    try:
        declared = {name for name, _, _ in scipy.io.whosmat(str(path))}
        if "point_cloud" not in declared:
            raise ErtiError(f"{source}: no 'point_cloud' variable (not a reference output)")
        mat = scipy.io.loadmat(
            path,
            squeeze_me=True,
            struct_as_record=False,
            variable_names=[n for n in wanted if n in declared],
        )
    except ErtiError:
        raise
    except MemoryError:
        raise ErtiError(f"{source}: out of memory reading the MATLAB file") from None
    except Exception as exc:  # scipy raises ValueError, OSError, zlib.error, ...
        detail = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise ErtiError(f"{source}: not a readable MATLAB file ({detail})") from None
    if "point_cloud" not in mat:
        raise ErtiError(f"{source}: no 'point_cloud' variable (not a reference output)")
    cloud = mat["point_cloud"]
    params = np.atleast_1d(_field(cloud, "params", source))
    num_wedges = params.size
    if num_wedges < 1:
        raise ErtiError(f"{source}: point_cloud.params is empty")

    step = spot_span_rad / num_wedges
    wedges = tuple(
        WedgeInfo(k, math.pi - (k + 1) * step, math.pi - k * step) for k in range(num_wedges)
    )

    facets = []
    for k, rows in enumerate(params):
        rows = np.asarray(rows, dtype=float)
        if rows.size == 0:
            continue
        rows = np.atleast_2d(rows)
        if rows.shape[1] != 4 or not np.all(np.isfinite(rows)):
            raise ErtiError(
                f"{source}: point_cloud.params{{{k + 1}}} must be finite rows "
                f"[t0_bin, a, b, c], got shape {rows.shape}"
            )
        w = wedges[k]
        for row in rows:
            distance_m, height_m, albedo, orientation_rad = reference_facet_marks(row)
            p0, p1 = facet_endpoints(distance_m, orientation_rad, w.theta_min_rad, w.theta_max_rad)
            facets.append(
                FacetEstimate(
                    wedge=k,
                    distance_m=distance_m,
                    height_m=height_m,
                    albedo=albedo,
                    orientation_rad=orientation_rad,
                    p0=(float(p0[0]), float(p0[1])),
                    p1=(float(p1[0]), float(p1[1])),
                )
            )
    # The authors' post-processing draws no wedge order; sort by wedge, then range.
    facets.sort(key=lambda f: (f.wedge, f.distance_m))

    ceiling = None
    raw_ceiling = getattr(cloud, "ceiling", None)
    if raw_ceiling is not None:
        height = _scalar(_field(raw_ceiling, "height", source))
        refl = _scalar(_field(raw_ceiling, "refl", source))
        if height is None or refl is None:
            raise ErtiError(f"{source}: point_cloud.ceiling height/refl are not finite numbers")
        ceiling = CeilingEstimate(height_m=height, albedo=refl)

    scale = None
    data = mat.get("data")
    if data is not None and hasattr(data, "scale"):
        scale = _scalar(data.scale)
    runtime = _scalar(mat.get("elapsed_time", 0.0)) or 0.0

    settings: dict[str, Any] = {"spot_span_rad": spot_span_rad}
    inference = mat.get("inference")
    if inference is not None and hasattr(inference, "iterations"):
        settings["iterations_per_wedge"] = _scalar(inference.iterations)
    hyper = mat.get("hyperpriors")
    if hyper is not None:
        for key in _HYPERPRIOR_KEYS:
            if hasattr(hyper, key):
                settings[key] = _scalar(getattr(hyper, key))

    diagnostics: dict[str, Any] = {
        "note": "the authors' MAP sample; no uncertainty; orientation signs taken positive"
    }
    total = _scalar(getattr(cloud, "total_points", np.nan))
    if total is not None:
        # The file's own counter; it may disagree with the rows actually stored.
        diagnostics["authors_total_points"] = int(total)

    # ``reference_out_<name>.mat`` is the reconstruction of ``<name>.mat`` beside it.
    measured = path.name.removeprefix("reference_out_")
    measured_path = path.parent / measured
    input_name = str(measured_path) if measured_path.is_file() else measured

    result = Reconstruction(
        input=input_name,
        wedges=wedges,
        ceiling=ceiling,
        facets=tuple(facets),
        runtime_s=runtime,
        settings=settings,
        model={
            "gain": None,
            "authors_data_scale": scale,
            "bin_width_s": REFERENCE_BIN_WIDTH_S,
            "first_bin_s": 0.0,
            "width_factor": 2.0,
            "time_rebin": 4,
            "source": "erti2020 reference implementation",
        },
        diagnostics=diagnostics,
    )
    # the same checks as a result file (ranges, heights, wedges): one line if broken
    return Reconstruction.from_dict(result.to_dict(), source=source)
