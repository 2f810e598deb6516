"""The reconstruction result: a 2.5D map of the hidden room with its uncertainty.

:class:`Reconstruction` is what ``erti reconstruct`` produces and what plotting, the
report and the exporters consume. Its JSON form (``format = "erti-reconstruction"``,
``version = 1``) is the stable, documented interchange format::

    {
      "format": "erti-reconstruction", "version": 1,
      "input": "staircase_30s.mat",
      "frame": "origin at the edge base; occluding wall along +x at y=0; ...",
      "wedges": [{"index": 0, "theta_min_rad": 3.074, "theta_max_rad": 3.142}, ...],
      "ceiling": {"height_m": 3.8, "albedo": 1.2, "height_std_m": 0.03, "albedo_std": 0.1},
      "facets": [{"wedge": 0, "distance_m": 1.61, "height_m": 3.8, "albedo": 1.1,
                  "orientation_rad": 0.02, "p0": [x, y], "p1": [x, y],
                  "existence_probability": 0.98,
                  "std": {"distance_m": .., "height_m": .., "albedo": .., "orientation_rad": ..}}],
      "runtime_s": 3.2,
      "settings": {"seed": 0, "iterations": 3000, "chains": 2, ...},
      "model": {"gain": .., "bin_width_s": .., "first_bin_s": .., "width_factor": 1.0,
                "irf_fwhm_s": .., "time_rebin": 4},
      "diagnostics": {"rhat": {...}, "acceptance": {...}, ...}
    }

``p0``/``p1`` are the facet's floor end points (x, y in metres) where it crosses its
wedge's bounding rays at ``theta_min_rad`` and ``theta_max_rad``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from erti.errors import ErtiError
from erti.io.atomic import atomic_path

__all__ = [
    "FRAME_DESCRIPTION",
    "CeilingEstimate",
    "FacetEstimate",
    "ModelInfo",
    "Reconstruction",
    "WedgeInfo",
    "load_reconstruction",
]

FORMAT = "erti-reconstruction"
FORMAT_VERSION = 1
FRAME_DESCRIPTION = (
    "origin at the edge base; occluding wall along +x at y=0; hidden scene y>0; z up; "
    "metres, radians"
)
_STD_KEYS = ("distance_m", "height_m", "albedo", "orientation_rad")


@dataclass(frozen=True)
class WedgeInfo:
    """One angular wedge of the hidden scene: azimuths ``[theta_min_rad, theta_max_rad]``."""

    index: int
    theta_min_rad: float
    theta_max_rad: float


@dataclass(frozen=True)
class CeilingEstimate:
    """Posterior summary of the ceiling: height (m) and albedo, with standard deviations."""

    height_m: float
    albedo: float
    height_std_m: float = 0.0
    albedo_std: float = 0.0


@dataclass(frozen=True)
class FacetEstimate:
    """One reconstructed vertical facet.

    Attributes
    ----------
    wedge : int
        Wedge index.
    distance_m : float
        Distance from the edge base to the facet's nearest point in its wedge (m):
        posterior mean over the samples that contain the facet.
    height_m : float
        Height of its top edge (m), posterior mean (capped at the ceiling).
    albedo : float
        Albedo relative to the data scale ``model["gain"]``, posterior mean.
    orientation_rad : float
        Signed rotation of the facet normal from the wedge bisector (rad); positive is
        counter-clockwise (nearer end towards ``theta_max``). See :mod:`erti.geometry`.
        Its magnitude is the posterior mean of ``|orientation|``, its sign the MAP's
        (a lone facet's transient does not depend on the sign).
    p0, p1 : tuple of float
        Floor end points (x, y) in metres on the wedge's rays at theta_min and theta_max.
    existence_probability : float
        Posterior probability that a facet exists in this wedge near this range.
    std : dict
        Posterior standard deviations of ``distance_m``, ``height_m``, ``albedo``,
        ``orientation_rad``.
    map : dict
        The same four quantities in the MAP sample (the highest-posterior configuration
        after burn-in, which decides which facets exist).
    diagnostics : dict
        Chain diagnostics of the facet's ``distance_m`` and ``height_m`` over the matched
        samples: ``{"rhat": {...}, "ess_bulk": {...}, "ess_tail": {...}}`` (rank-normalised
        split R-hat and effective sample sizes, Vehtari et al. 2021; ``None`` where not
        computable). The ESS says how many independent draws the ``std`` rests on.
    """

    wedge: int
    distance_m: float
    height_m: float
    albedo: float
    orientation_rad: float
    p0: tuple[float, float]
    p1: tuple[float, float]
    existence_probability: float = 1.0
    std: dict[str, float] = field(default_factory=lambda: dict.fromkeys(_STD_KEYS, 0.0))
    map: dict[str, float] = field(default_factory=dict)
    diagnostics: dict[str, dict[str, float | None]] = field(default_factory=dict)


@dataclass(frozen=True)
class ModelInfo:
    """The forward model and data scale a reconstruction was made with (``model`` in JSON).

    Attributes
    ----------
    gain : float or None
        Data scale: expected counts per unit transient (albedos are relative to it).
    bin_width_s, first_bin_s : float or None
        The analysis time axis.
    time_rebin : int or None
        Histogram bins summed into one analysis bin.
    width_factor : float or None
        Model wedge width over the geometric one.
    irf_fwhm_s : float or None
        Gaussian IRF FWHM used when the measurement carries none.
    irf_from_measurement : bool or None
        Whether the measurement's own IRF was used.
    min_range_m, range_step_m : float or None
        The facet range grid.
    likelihood : str or None
    spots_left_out : tuple of int
        Spots left out of the measurement (a corrupted first wedge).
    extra : dict
        Other keys of the JSON object (kept as read, written back unchanged).
    """

    gain: float | None = None
    bin_width_s: float | None = None
    first_bin_s: float | None = None
    time_rebin: int | None = None
    width_factor: float | None = None
    irf_fwhm_s: float | None = None
    irf_from_measurement: bool | None = None
    min_range_m: float | None = None
    range_step_m: float | None = None
    likelihood: str | None = None
    spots_left_out: tuple[int, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (``extra`` keys included)."""
        d: dict[str, Any] = dict(self.extra)
        for name in _MODEL_KEYS:
            d[name] = getattr(self, name)
        d["spots_left_out"] = list(self.spots_left_out)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ModelInfo:
        """From the JSON object; missing keys are ``None``, unknown ones go to ``extra``."""
        d = dict(d or {})
        known = {k: d.pop(k) for k in _MODEL_KEYS if k in d}
        left = tuple(int(i) for i in d.pop("spots_left_out", None) or ())
        return cls(**known, spots_left_out=left, extra=d)


_MODEL_KEYS = (
    "gain",
    "bin_width_s",
    "first_bin_s",
    "time_rebin",
    "width_factor",
    "irf_fwhm_s",
    "irf_from_measurement",
    "min_range_m",
    "range_step_m",
    "likelihood",
)


@dataclass(frozen=True)
class Reconstruction:
    """A reconstructed hidden room (see the module docstring for the JSON form)."""

    input: str
    wedges: tuple[WedgeInfo, ...]
    ceiling: CeilingEstimate | None
    facets: tuple[FacetEstimate, ...]
    runtime_s: float
    settings: dict[str, Any] = field(default_factory=dict)
    model: dict[str, Any] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)
    #: Wall-time split of the run that made it (s; ``initialisation_s``, ``sampling_s``,
    #: ``levels_s``, ``summary_s``). Not written to JSON: it differs from run to run.
    timing: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def model_info(self) -> ModelInfo:
        """``model`` as a typed record."""
        return ModelInfo.from_dict(self.model)

    # --- JSON ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready plain-data form."""
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "input": self.input,
            "frame": FRAME_DESCRIPTION,
            "wedges": [
                {
                    "index": w.index,
                    "theta_min_rad": w.theta_min_rad,
                    "theta_max_rad": w.theta_max_rad,
                }
                for w in self.wedges
            ],
            "ceiling": None
            if self.ceiling is None
            else {
                "height_m": self.ceiling.height_m,
                "albedo": self.ceiling.albedo,
                "height_std_m": self.ceiling.height_std_m,
                "albedo_std": self.ceiling.albedo_std,
            },
            "facets": [
                {
                    "wedge": f.wedge,
                    "distance_m": f.distance_m,
                    "height_m": f.height_m,
                    "albedo": f.albedo,
                    "orientation_rad": f.orientation_rad,
                    "p0": list(f.p0),
                    "p1": list(f.p1),
                    "existence_probability": f.existence_probability,
                    "std": {k: f.std.get(k, 0.0) for k in _STD_KEYS},
                    "map": {k: f.map[k] for k in _STD_KEYS if k in f.map},
                    **({"diagnostics": _json_safe(f.diagnostics)} if f.diagnostics else {}),
                }
                for f in self.facets
            ],
            "runtime_s": self.runtime_s,
            "settings": self.settings,
            "model": self.model,
            "diagnostics": _json_safe(self.diagnostics),
        }

    @classmethod
    def from_dict(cls, d: Any, source: str = "result") -> Reconstruction:
        """Parse and validate the plain-data form; errors name ``source`` and the key."""
        if not isinstance(d, dict):
            raise ErtiError(f"{source}: not an erti reconstruction (top level is not an object)")
        if d.get("format") != FORMAT:
            raise ErtiError(f"{source}: not an erti reconstruction (format {d.get('format')!r})")
        if d.get("version") != FORMAT_VERSION:
            raise ErtiError(
                f"{source}: unsupported reconstruction version {d.get('version')!r} "
                f"(this erti reads version {FORMAT_VERSION})"
            )
        try:
            wedges = tuple(
                WedgeInfo(int(w["index"]), _finite(w["theta_min_rad"]), _finite(w["theta_max_rad"]))
                for w in d["wedges"]
            )
            c = d.get("ceiling")
            ceiling = (
                None
                if c is None
                else CeilingEstimate(
                    _finite(c["height_m"]),
                    _finite(c["albedo"]),
                    _finite(c.get("height_std_m", 0.0)),
                    _finite(c.get("albedo_std", 0.0)),
                )
            )
            facets = tuple(
                FacetEstimate(
                    wedge=int(f["wedge"]),
                    distance_m=_finite(f["distance_m"]),
                    height_m=_finite(f["height_m"]),
                    albedo=_finite(f["albedo"]),
                    orientation_rad=_finite(f["orientation_rad"]),
                    p0=(_finite(f["p0"][0]), _finite(f["p0"][1])),
                    p1=(_finite(f["p1"][0]), _finite(f["p1"][1])),
                    existence_probability=_finite(f.get("existence_probability", 1.0)),
                    std={k: _finite(f.get("std", {}).get(k, 0.0)) for k in _STD_KEYS},
                    map={k: _finite(v) for k, v in (f.get("map") or {}).items() if k in _STD_KEYS},
                    diagnostics=_facet_diagnostics(f.get("diagnostics")),
                )
                for f in d["facets"]
            )
            runtime = _finite(d.get("runtime_s", 0.0))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ErtiError(
                f"{source}: malformed reconstruction ({type(exc).__name__}: {exc})"
            ) from None
        num_wedges = len(wedges)
        indices = {w.index for w in wedges}
        for f in facets:
            if f.wedge not in indices:
                raise ErtiError(
                    f"{source}: a facet lies in wedge {f.wedge}, which is not among the "
                    f"{num_wedges} wedges listed"
                )
        return cls(
            input=str(d.get("input", "")),
            wedges=wedges,
            ceiling=ceiling,
            facets=facets,
            runtime_s=runtime,
            settings=dict(d.get("settings") or {}),
            model=dict(d.get("model") or {}),
            diagnostics=dict(d.get("diagnostics") or {}),
        )

    def save_json(self, path: str | os.PathLike) -> None:
        """Write the JSON form atomically (temporary file, then rename)."""
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False)
        with atomic_path(path) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (e.g. the R-hat of a chain that never moved,
    ``inf``) replaced by ``None``, which strict JSON can hold (written as ``null``)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _facet_diagnostics(d: Any) -> dict[str, dict[str, float | None]]:
    """A facet's ``diagnostics`` object: ``{statistic: {quantity: number or None}}``."""
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise TypeError("facet diagnostics must be an object")
    return {
        str(name): {str(q): None if v is None else float(v) for q, v in dict(values).items()}
        for name, values in d.items()
    }


def _finite(value: Any) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"non-finite value {value}")
    return value


def load_reconstruction(path: str | os.PathLike) -> Reconstruction:
    """Read a reconstruction JSON file written by ``erti reconstruct``.

    Raises
    ------
    ErtiError
        Missing file, invalid JSON, or not an erti reconstruction.
    """
    path = Path(path)
    if not path.is_file():
        raise ErtiError(f"{path}: no such file")
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ErtiError(f"{path}: not valid JSON ({exc})") from None
    return Reconstruction.from_dict(d, source=str(path))
