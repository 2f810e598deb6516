"""The reconstruction result: a 2.5D map of the hidden room with its uncertainty.

:class:`Reconstruction` is what ``erti reconstruct`` produces and what plotting, the
report and the exporters consume. Its JSON form (``format = "erti-reconstruction"``,
``version = 1``) is the stable, documented interchange format::

    {
      "format": "erti-reconstruction", "version": 1,
      "input": "/data/erti2020/staircase_30s.mat",
      "input_sha256": "9f2c...",  # SHA-256 of the input file ("" if unknown)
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

import math
import os
from dataclasses import dataclass, field
from typing import Any

from erti.constants import FRAME_DESCRIPTION
from erti.errors import ErtiError
from erti.limits import short_repr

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
        ``"existence"``: ``{"chain_0": p0, "chain_1": p1, ...}``, the existence
        probability in each chain (0.5 overall can be 1 in one chain and 0 in the other).
        ``"light"``: ``{"own_counts", "shadow_counts", "bin_noise_counts"}``, what the
        facet does to its wedge's model at the MAP (counts per analysis bin): its own
        light, the light of farther surfaces and the ceiling it hides, and the data's
        noise in that bin (:func:`erti.forward.facet_light`; docs/open-side.md).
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

    @property
    def shadow_only(self) -> bool:
        """Whether the facet is seen only by what it hides: its own light below
        :data:`OWN_LIGHT_SIGMAS` standard deviations of a bin of its wedge's data and its
        shadow above :data:`SHADOW_SIGMAS` of them (``diagnostics["light"]``; False
        without it). Such a facet explains light missing behind it (docs/open-side.md)."""
        light = self.diagnostics.get("light") or {}
        noise = light.get("bin_noise_counts")
        if noise is None or not math.isfinite(noise):
            return False
        own, shadow = light.get("own_counts"), light.get("shadow_counts")
        return bool(
            own is not None
            and shadow is not None
            and own < OWN_LIGHT_SIGMAS * noise
            and shadow > SHADOW_SIGMAS * noise
        )

    @property
    def existence_split(self) -> bool:
        """Whether the chains disagree on the facet's existence: one chain holds it in at
        least :data:`EXISTENCE_SPLIT` of its records more than another
        (``diagnostics["existence"]``; False without it or with one chain)."""
        by_chain = [v for v in (self.diagnostics.get("existence") or {}).values() if v is not None]
        return len(by_chain) >= 2 and max(by_chain) - min(by_chain) >= EXISTENCE_SPLIT

    @property
    def reaches_ceiling_probability(self) -> float:
        """Posterior probability that the facet reaches the ceiling: the fraction of its
        matched samples whose height is at least that sample's ceiling height
        (``diagnostics["reaches_ceiling"]["probability"]``; NaN without it)."""
        p = (self.diagnostics.get("reaches_ceiling") or {}).get("probability")
        return float(p) if p is not None else math.nan


#: :attr:`FacetEstimate.shadow_only`: own light below this many standard deviations of
#: one bin of the wedge's data ...
OWN_LIGHT_SIGMAS = 1.0
#: ... and a shadow above this many.
SHADOW_SIGMAS = 3.0
#: :attr:`FacetEstimate.existence_split`: the chains' existence probabilities differ by
#: at least this much (one chain always, the other never: 1).
EXISTENCE_SPLIT = 0.5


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
    #: SHA-256 (hex) of the input file's bytes, "" if unknown; ``input`` is then its
    #: absolute path when written by ``erti reconstruct``.
    input_sha256: str = ""
    #: Wall-time split of the run that made it (s; ``initialisation_s``, ``sampling_s``,
    #: ``levels_s``, ``summary_s``). Not written to JSON: it differs from run to run.
    timing: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def detected_ceiling(self) -> CeilingEstimate | None:
        """The ceiling if the data hold its light, else ``None``.

        ``diagnostics["ceiling_detected"]`` is false when removing the ceiling's light
        changes the log-likelihood by less than ``min_delta_loglik`` (an empty scene):
        its height is then not determined, and figures leave it out.
        """
        if self.diagnostics.get("ceiling_detected", True) is False:
            return None
        return self.ceiling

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
            "input_sha256": self.input_sha256,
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
        """Parse and validate the plain-data form; errors name ``source`` and the key.

        Every number must be a JSON number (not a string or a boolean), every index an
        integer; wedges must lie in [0, pi] with ``theta_min_rad < theta_max_rad`` and
        distinct indices; facets must lie in a listed wedge, at ``y >= 0``, within
        :data:`MAX_EXTENT_M` of the edge, with non-negative height and albedo, an
        orientation in [-pi/2, pi/2], an existence probability in [0, 1] and
        non-negative standard deviations; the ceiling must be above the floor.
        """
        return _parse_reconstruction(cls, d, source)

    def save_json(self, path: str | os.PathLike) -> None:
        """Write the JSON form atomically (temporary file, then rename)."""
        from erti.io.result_json import write_result_json

        write_result_json(self.to_dict(), path)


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


# --- validation of the plain-data form ------------------------------------------------
#: Largest distance from the edge (m) a facet, a wedge end point or the ceiling may
#: have in a result: far beyond any room an ERTI measurement can see (its 50 ns
#: window reaches 7.5 m).
MAX_EXTENT_M = 1000.0

#: Largest albedo (relative to the data scale ``model["gain"]``) accepted in a result.
MAX_ALBEDO = 1e6

#: Deepest nesting of lists/objects accepted under ``settings``/``model``/``diagnostics``.
MAX_NESTING = 20


class _Bad(Exception):
    """A validation failure at a key path (turned into one ErtiError)."""


def _number(value: Any, key: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Bad(f"{key} must be a number, got {short_repr(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise _Bad(
            f"{key} must be a finite number, got a {len(str(value))}-digit integer"
        ) from None
    if not math.isfinite(x):
        raise _Bad(f"{key} must be finite, got the non-finite value {x}")
    if not low <= x <= high:
        raise _Bad(f"{key} must lie in [{low:g}, {high:g}], got {x:g}")
    return x


def _integer(value: Any, key: str, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Bad(f"{key} must be an integer, got {short_repr(value)}")
    if value < low or value > 10**9:
        raise _Bad(f"{key} must be an integer in [{low}, 1e9], got {value}")
    return value


def _mapping(value: Any, key: str, required: tuple[str, ...] = ()) -> dict:
    if not isinstance(value, dict):
        raise _Bad(f"{key} must be an object, got {type(value).__name__}")
    for k in required:
        if k not in value:
            raise _Bad(f"{key}.{k} is missing")
    return value


def _array(value: Any, key: str) -> list:
    if not isinstance(value, list):
        raise _Bad(f"{key} must be a list, got {type(value).__name__}")
    return value


def _point(value: Any, key: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise _Bad(f"{key} must be a pair [x, y] of numbers, got {short_repr(value)}")
    x = _number(value[0], f"{key}[0]", -MAX_EXTENT_M, MAX_EXTENT_M)
    # end points lie on rays at azimuths in [0, pi]: y >= 0 up to rounding
    y = _number(value[1], f"{key}[1]", -1e-6, MAX_EXTENT_M)
    return (x, y)


def _depth(value: Any, key: str) -> None:
    """Refuse nesting deeper than MAX_NESTING (iteratively: no recursion limit)."""
    stack = [(value, 0)]
    while stack:
        v, level = stack.pop()
        if level > MAX_NESTING:
            raise _Bad(f"{key} is nested more than {MAX_NESTING} levels deep")
        if isinstance(v, dict):
            stack.extend((x, level + 1) for x in v.values())
        elif isinstance(v, list):
            stack.extend((x, level + 1) for x in v)


#: Types of the ``model`` entries that plotting and the report read.
_MODEL_NUMBERS = (
    "gain",
    "bin_width_s",
    "first_bin_s",
    "width_factor",
    "irf_fwhm_s",
    "min_range_m",
    "range_step_m",
)


def _check_model(model: dict) -> None:
    for key in _MODEL_NUMBERS:
        if model.get(key) is not None:
            _number(model[key], f"model.{key}")
    if model.get("bin_width_s") is not None and not model["bin_width_s"] > 0:
        raise _Bad(f"model.bin_width_s must be > 0, got {model['bin_width_s']}")
    if model.get("width_factor") is not None and not 0 < model["width_factor"] <= 10:
        raise _Bad(f"model.width_factor must lie in (0, 10], got {model['width_factor']}")
    if model.get("irf_fwhm_s") is not None and not 0 <= model["irf_fwhm_s"] <= 1e-8:
        raise _Bad(f"model.irf_fwhm_s must lie in [0, 1e-8] s, got {model['irf_fwhm_s']}")
    if model.get("time_rebin") is not None:
        rebin = _integer(model["time_rebin"], "model.time_rebin", 1)
        if rebin > 1024:
            raise _Bad(f"model.time_rebin must be at most 1024, got {rebin}")
    if model.get("irf_from_measurement") is not None and not isinstance(
        model["irf_from_measurement"], bool
    ):
        raise _Bad(
            f"model.irf_from_measurement must be true/false, "
            f"got {short_repr(model['irf_from_measurement'])}"
        )
    if model.get("likelihood") is not None and not isinstance(model["likelihood"], str):
        raise _Bad(f"model.likelihood must be a string, got {short_repr(model['likelihood'])}")
    left_out = model.get("spots_left_out")
    if left_out is not None:
        if not isinstance(left_out, list):
            raise _Bad(
                f"model.spots_left_out must be a list of spot indices, got {short_repr(left_out)}"
            )
        for i, spot in enumerate(left_out):
            _integer(spot, f"model.spots_left_out[{i}]")


def _parse_facet(f: Any, i: int, indices: set[int]) -> FacetEstimate:
    key = f"facets[{i}]"
    f = _mapping(
        f, key, ("wedge", "distance_m", "height_m", "albedo", "orientation_rad", "p0", "p1")
    )
    wedge = _integer(f["wedge"], f"{key}.wedge")
    if wedge not in indices:
        raise _Bad(f"{key} lies in wedge {wedge}, which is not among the wedges listed")
    std = _mapping(f.get("std") or {}, f"{key}.std")
    marks = _mapping(f.get("map") or {}, f"{key}.map")
    half_pi = 0.5 * math.pi
    bounds = {
        "distance_m": (0.0, MAX_EXTENT_M),
        "height_m": (0.0, MAX_EXTENT_M),
        "albedo": (0.0, MAX_ALBEDO),
        "orientation_rad": (-half_pi - 1e-9, half_pi + 1e-9),
    }
    return FacetEstimate(
        wedge=wedge,
        distance_m=_number(f["distance_m"], f"{key}.distance_m", *bounds["distance_m"]),
        height_m=_number(f["height_m"], f"{key}.height_m", *bounds["height_m"]),
        albedo=_number(f["albedo"], f"{key}.albedo", *bounds["albedo"]),
        orientation_rad=_number(
            f["orientation_rad"], f"{key}.orientation_rad", *bounds["orientation_rad"]
        ),
        p0=_point(f["p0"], f"{key}.p0"),
        p1=_point(f["p1"], f"{key}.p1"),
        existence_probability=_number(
            f.get("existence_probability", 1.0), f"{key}.existence_probability", 0.0, 1.0
        ),
        std={k: _number(std.get(k, 0.0), f"{key}.std.{k}", 0.0) for k in _STD_KEYS},
        map={k: _number(marks[k], f"{key}.map.{k}", *bounds[k]) for k in _STD_KEYS if k in marks},
        diagnostics=_facet_diagnostics(f.get("diagnostics"), f"{key}.diagnostics"),
    )


def _facet_diagnostics(d: Any, key: str) -> dict[str, dict[str, float | None]]:
    """A facet's ``diagnostics`` object: ``{statistic: {quantity: number or None}}``."""
    if d is None:
        return {}
    d = _mapping(d, key)
    out: dict[str, dict[str, float | None]] = {}
    for name, values in d.items():
        values = _mapping(values, f"{key}.{name}")
        out[str(name)] = {
            str(q): None if v is None else _number(v, f"{key}.{name}.{q}")
            for q, v in values.items()
        }
    return out


def _parse_reconstruction(cls, d: Any, source: str) -> Reconstruction:
    if not isinstance(d, dict):
        raise ErtiError(f"{source}: not an erti reconstruction (top level is not an object)")
    if d.get("format") != FORMAT:
        raise ErtiError(
            f"{source}: not an erti reconstruction (format {short_repr(d.get('format'))})"
        )
    version = d.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
        raise ErtiError(
            f"{source}: unsupported reconstruction version {short_repr(version)} "
            f"(this erti reads version {FORMAT_VERSION})"
        )
    try:
        text_input = d.get("input", "")
        if not isinstance(text_input, str):
            raise _Bad(f"input must be a string, got {short_repr(text_input)}")
        sha = d.get("input_sha256", "") or ""
        if not isinstance(sha, str) or (sha and not _is_sha256(sha)):
            raise _Bad(f"input_sha256 must be 64 hexadecimal digits, got {short_repr(sha)}")
        wedges = []
        for i, w in enumerate(_array(d.get("wedges"), "wedges")):
            key = f"wedges[{i}]"
            w = _mapping(w, key, ("index", "theta_min_rad", "theta_max_rad"))
            lo = _number(w["theta_min_rad"], f"{key}.theta_min_rad", 0.0, math.pi)
            hi = _number(w["theta_max_rad"], f"{key}.theta_max_rad", 0.0, math.pi)
            if not lo < hi:
                raise _Bad(f"{key}: theta_min_rad {lo:g} must be below theta_max_rad {hi:g}")
            wedges.append(WedgeInfo(_integer(w["index"], f"{key}.index"), lo, hi))
        indices = {w.index for w in wedges}
        if len(indices) != len(wedges):
            raise _Bad("wedges: two wedges share an index")
        # erti's order: wedge 0 nearest azimuth pi, later wedges at lower azimuths, no overlap
        ordered = sorted(wedges, key=lambda w: w.index)
        for a, b in zip(ordered, ordered[1:], strict=False):
            if b.theta_max_rad > a.theta_min_rad + 1e-9:
                raise _Bad(
                    f"wedges {a.index} and {b.index} are out of order or overlap (wedge "
                    f"{b.index} must lie below azimuth {a.theta_min_rad:g})"
                )
        c = d.get("ceiling")
        ceiling = None
        if c is not None:
            c = _mapping(c, "ceiling", ("height_m", "albedo"))
            height = _number(c["height_m"], "ceiling.height_m", 0.0, MAX_EXTENT_M)
            if not height > 0:
                raise _Bad("ceiling.height_m must be > 0 (above the floor), got 0")
            ceiling = CeilingEstimate(
                height,
                _number(c["albedo"], "ceiling.albedo", 0.0, MAX_ALBEDO),
                _number(c.get("height_std_m", 0.0), "ceiling.height_std_m", 0.0),
                _number(c.get("albedo_std", 0.0), "ceiling.albedo_std", 0.0),
            )
        facets = tuple(
            _parse_facet(f, i, indices) for i, f in enumerate(_array(d.get("facets"), "facets"))
        )
        runtime = _number(d.get("runtime_s", 0.0), "runtime_s", 0.0)
        extras = {}
        for key in ("settings", "model", "diagnostics"):
            value = d.get(key)
            extras[key] = {} if value is None else dict(_mapping(value, key))
            _depth(extras[key], key)
        _check_model(extras["model"])
        if "rhat" in extras["diagnostics"] and not isinstance(
            extras["diagnostics"]["rhat"], (dict, type(None))
        ):
            raise _Bad("diagnostics.rhat must be an object")
    except _Bad as exc:
        raise ErtiError(f"{source}: malformed reconstruction: {exc}") from None
    return cls(
        input=text_input,
        wedges=tuple(wedges),
        ceiling=ceiling,
        facets=facets,
        runtime_s=runtime,
        settings=extras["settings"],
        model=extras["model"],
        diagnostics=extras["diagnostics"],
        input_sha256=sha,
    )


def _is_sha256(text: str) -> bool:
    return len(text) == 64 and all(ch in "0123456789abcdef" for ch in text)


def load_reconstruction(path: str | os.PathLike) -> Reconstruction:
    """Read a reconstruction JSON file written by ``erti reconstruct``.

    Raises
    ------
    ErtiError
        Missing file (or not a regular file), invalid JSON, or not a valid erti
        reconstruction (see :meth:`Reconstruction.from_dict`).
    """
    from erti.io.result_json import read_result_json

    return Reconstruction.from_dict(read_result_json(path), source=str(path))
