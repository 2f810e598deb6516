"""The simulator: a hidden scene -> a :class:`~erti.measurement.Measurement` with photon noise.

Model (docs/simulator.md): for spot ``k`` and time bin ``i``,

    mean[k, i] = dwell_s * ( gain * (irf * h_k)[i]
                             + visible_counts_per_bin_per_s
                             + background_counts_per_bin_per_s )            (S.1)
    counts[k, i] ~ Poisson(mean[k, i])                                       (S.2)

plus the optional instrument effects of the 2020 data (eq. S.3, docs/simulator.md), and
where ``h_k`` is the brute-force transient of the hidden azimuths ``[phi_k + pi, pi]``
(:func:`erti.render.render_spot_histograms`, docs/model.md) and ``irf`` a Gaussian
instrument response. The hidden light is rendered by brute force, not by the closed-form
facet model, so that reconstructions of simulated data are not the model checked against
itself. The visible-scene light and background are the same for every spot and cancel in
the differences ``m_{k+1} - m_k``; they only add variance.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from erti._version import __version__
from erti.constants import (
    DEFAULT_SPOT_SPAN_RAD,
    MAX_BIN_WIDTH_S,
    MAX_DWELL_S,
    MAX_TOTAL_COUNTS,
    MAX_WINDOW_S,
    MIN_BIN_WIDTH_S,
    MIN_DWELL_S,
    MIN_SPOT_SPAN_RAD,
    NATIVE_BIN_WIDTH_S,
    NATIVE_NUM_BINS,
    SPEED_OF_LIGHT_M_PER_S,
)
from erti.errors import ErtiError
from erti.irf import (
    MAX_TAIL_S,
    gaussian_irf,
    gaussian_irf_with_tail,
    response_cdf,
    tailed_irf_samples,
)
from erti.limits import check_memory, short_repr
from erti.measurement import (
    Measurement,
    Provenance,
    default_spot_angles_rad,
    max_irf_samples,
)
from erti.render import DEFAULT_PATCH_SIZE_M, RelayLobe, render_spot_histograms
from erti.scene import MAX_NAME_LENGTH, Scene

__all__ = [
    "Acquisition",
    "acquisition_irf",
    "builtin_scenes",
    "expected_counts",
    "load_scene",
    "load_scene_file",
    "resolve_first_bin_s",
    "simulate",
]

#: Gain calibrated on staircase_30s.mat (docs/simulator.md): expected photon counts per
#: unit transient (1/m^2) per second of dwell.
CALIBRATED_GAIN = 4.82e5

#: Visible-scene light (counts per bin per second) and background (counts per bin per
#: second), calibrated so that a spot seeing no hidden scene collects the 2.86e4 counts/s
#: of spot 0 in staircase_30s.mat (their split is nominal: only the sum is observable).
CALIBRATED_VISIBLE_COUNTS_PER_BIN_PER_S = 8.15
CALIBRATED_BACKGROUND_COUNTS_PER_BIN_PER_S = 1.0


@dataclass(frozen=True)
class Acquisition:
    """How a simulated scene is measured: the spots, the time axis and the light levels.

    Defaults follow the 2020 hardware and the calibration on ``staircase_30s.mat``.

    Attributes
    ----------
    num_spots : int
        Number of illumination spots, >= 2 (``num_spots - 1`` wedges).
    spot_span_rad : float
        Azimuthal span of the wedges (rad), in (0, pi]; spot angles from
        :func:`erti.measurement.default_spot_angles_rad`.
    bin_width_s : float
        Histogram bin width (s), > 0.
    num_bins : int
        Number of histogram bins, >= 1.
    first_bin_s : float or None
        Leading edge of bin 0 (s); ``None``: chosen by :func:`resolve_first_bin_s` (0.0
        unless the nearest surface would fall outside the window).
    dwell_s : float
        Acquisition time per spot (s), > 0.
    irf_fwhm_s : float or None
        FWHM of the Gaussian instrument response (s), > 0; ``None``: no blur.
    irf_tail_fraction : float
        Share of the response's photons in an exponential diffusion tail after the
        Gaussian (:func:`erti.irf.gaussian_irf_with_tail`, eq. I.2), in [0, 1]; 0: none.
        Needs ``irf_fwhm_s``.
    irf_tail_s : float
        The tail's mean delay (s), in (0, 1e-9].
    gain : float
        Expected counts per unit transient (1/m^2) per second of dwell, >= 0.
    visible_counts_per_bin_per_s : float
        Visible-scene light, the same in every bin of every spot (counts/bin/s), >= 0.
    background_counts_per_bin_per_s : float
        Ambient light and dark counts (counts/bin/s), >= 0.

    Instrument effects (eq. S.3; all off by default; docs/simulator.md)
    -----------------------------------------------------------------
    pedestal_fraction : float
        ``F``: each spot gets a flat level ``F`` times its mean hidden count per bin, >= 0
        (its difference is then the fraction ``F / (1 + F)`` of the wedge's mean).
    late_light_counts_per_s : float
        Late light per second and radian of the spot's hidden azimuth range at the start
        of its tail (counts/bin/s/rad), >= 0; needs a ceiling (its onset).
    late_light_exponent : float
        Radial fall-off ``p`` of the late light, in [2, 10].
    visible_feature_counts_per_s : float
        Counts per second of a visible-side return seen by every spot, >= 0.
    visible_feature_range_m : float
        Its one-way range (m), > 0.
    visible_delay_s : float
        Its delay at the last spot relative to the first (s), growing linearly over the
        scan.
    interreflection_fraction : float
        Light of later bounces as a fraction of each spot's hidden light, >= 0: the hidden
        counts convolved with a causal exponential kernel of unit sum (the model's
        interreflection tail, docs/model.md N.6).
    interreflection_length_m : float
        The kernel's decay length (m of range), > 0.
    relay_lobe_gain : float
        A glossy lobe of the relay spots (:class:`erti.render.RelayLobe`): peak extra
        weight of the hidden light at the lobe's elevation and azimuth, in [0, 100].
    relay_lobe_elevation_deg, relay_lobe_elevation_width_deg : float
        Its centre in elevation (deg, in [0, 90]) and Gaussian width (deg, in (0, 90]).
    relay_lobe_azimuth_deg, relay_lobe_azimuth_width_deg : float
        Its centre in azimuth (deg, in [0, 180]; the open side at 180) and Gaussian width
        (deg, in (0, 360]).
    occluded_ceiling_fraction : float
        Share in [0, 1] of the light of the ceiling hidden behind walls and cylinders that
        reaches the relay all the same (``occluded_ceiling`` of
        :func:`erti.render.render_wedges`; the light docs/model.md N.8 models).
    """

    num_spots: int = 45
    spot_span_rad: float = DEFAULT_SPOT_SPAN_RAD
    bin_width_s: float = NATIVE_BIN_WIDTH_S
    num_bins: int = NATIVE_NUM_BINS
    first_bin_s: float | None = None
    dwell_s: float = 30.0
    irf_fwhm_s: float | None = 1.0e-10
    irf_tail_fraction: float = 0.0
    irf_tail_s: float = 1.5e-10
    gain: float = CALIBRATED_GAIN
    visible_counts_per_bin_per_s: float = CALIBRATED_VISIBLE_COUNTS_PER_BIN_PER_S
    background_counts_per_bin_per_s: float = CALIBRATED_BACKGROUND_COUNTS_PER_BIN_PER_S
    pedestal_fraction: float = 0.0
    late_light_counts_per_s: float = 0.0
    late_light_exponent: float = 6.0
    visible_feature_counts_per_s: float = 0.0
    visible_feature_range_m: float = 3.04
    visible_delay_s: float = 0.0
    interreflection_fraction: float = 0.0
    interreflection_length_m: float = 1.5
    relay_lobe_gain: float = 0.0
    relay_lobe_elevation_deg: float = 21.0
    relay_lobe_elevation_width_deg: float = 3.0
    relay_lobe_azimuth_deg: float = 165.0
    relay_lobe_azimuth_width_deg: float = 10.0
    occluded_ceiling_fraction: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str = "acquisition") -> None:
        """Raise :class:`ErtiError` naming the first impossible field (``acquisition.<key>``)."""

        def bad(key: str, what: str) -> ErtiError:
            return ErtiError(
                f"{source}: acquisition.{key} must be {what}, got {short_repr(getattr(self, key))}"
            )

        def number(key: str) -> float | None:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise bad(key, "a finite number")
            try:
                v = float(v)
            except OverflowError:
                raise bad(key, "a finite number") from None
            if not math.isfinite(v):
                raise bad(key, "a finite number")
            return v

        for key, low in (("num_spots", 2), ("num_bins", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise bad(key, f"an integer >= {low}")
        if not MIN_SPOT_SPAN_RAD <= number("spot_span_rad") <= math.pi:
            raise bad("spot_span_rad", f"in [{MIN_SPOT_SPAN_RAD:.4f}, pi] rad (5 to 180 deg)")
        for key in ("bin_width_s", "dwell_s"):
            if not number(key) > 0:
                raise bad(key, "> 0 (seconds)")
        if not MIN_BIN_WIDTH_S <= self.bin_width_s <= MAX_BIN_WIDTH_S:
            raise bad("bin_width_s", f"in [{MIN_BIN_WIDTH_S:g}, {MAX_BIN_WIDTH_S:g}] s")
        if not MIN_DWELL_S <= self.dwell_s <= MAX_DWELL_S:
            raise bad("dwell_s", f"in [{MIN_DWELL_S:g}, {MAX_DWELL_S:g}] s")
        if self.num_bins * self.bin_width_s > MAX_WINDOW_S:
            raise bad("num_bins", f"such that num_bins x bin_width_s <= {MAX_WINDOW_S:g} s")
        # counts, the rendered transient, the mean and the Poisson draw: ~6 float64 arrays
        check_memory(
            6.0 * 8 * self.num_spots * self.num_bins,
            f"simulating {self.num_spots} spots x {self.num_bins} bins",
            source,
        )
        if self.first_bin_s is not None and not abs(number("first_bin_s")) <= MAX_WINDOW_S:
            raise bad("first_bin_s", f"within +-{MAX_WINDOW_S:g} s or null")
        if self.irf_fwhm_s is not None and not 0 < number("irf_fwhm_s") <= 1e-8:
            raise bad("irf_fwhm_s", "in (0, 1e-8] seconds or null")
        if not 0 <= number("irf_tail_fraction") <= 1:
            raise bad("irf_tail_fraction", "in [0, 1]")
        if not 0 < number("irf_tail_s") <= MAX_TAIL_S:
            raise bad("irf_tail_s", f"in (0, {MAX_TAIL_S:g}] s")
        if self.irf_tail_fraction > 0:
            if self.irf_fwhm_s is None:
                raise bad("irf_tail_fraction", "0 without a Gaussian core (irf_fwhm_s: null)")
            # the response's samples, bounded like a measurement's
            samples = tailed_irf_samples(self.irf_fwhm_s, self.bin_width_s, self.irf_tail_s)
            if samples > max_irf_samples(self.num_bins):
                raise bad(
                    "irf_tail_s",
                    f"short enough for the response ({samples} samples) to fit "
                    f"max(2 x num_bins + 1, 1001) samples",
                )
        for key in (
            "gain",
            "visible_counts_per_bin_per_s",
            "background_counts_per_bin_per_s",
            "pedestal_fraction",
            "late_light_counts_per_s",
            "visible_feature_counts_per_s",
        ):
            if not 0 <= number(key) <= 1e12:
                raise bad(key, "in [0, 1e12]")
        if not 0 <= number("interreflection_fraction") <= 10:
            raise bad("interreflection_fraction", "in [0, 10]")
        if not 0 < number("interreflection_length_m") <= 1e3:
            raise bad("interreflection_length_m", "in (0, 1000] m")
        if not 2.0 <= number("late_light_exponent") <= 10.0:
            raise bad("late_light_exponent", "in [2, 10]")
        if not 0 <= number("relay_lobe_gain") <= 100:
            raise bad("relay_lobe_gain", "in [0, 100]")
        if not 0 <= number("relay_lobe_elevation_deg") <= 90:
            raise bad("relay_lobe_elevation_deg", "in [0, 90] deg")
        if not 0 < number("relay_lobe_elevation_width_deg") <= 90:
            raise bad("relay_lobe_elevation_width_deg", "in (0, 90] deg")
        if not 0 <= number("relay_lobe_azimuth_deg") <= 180:
            raise bad("relay_lobe_azimuth_deg", "in [0, 180] deg")
        if not 0 < number("relay_lobe_azimuth_width_deg") <= 360:
            raise bad("relay_lobe_azimuth_width_deg", "in (0, 360] deg")
        if not 0 <= number("occluded_ceiling_fraction") <= 1:
            raise bad("occluded_ceiling_fraction", "in [0, 1]")
        if not 0 < number("visible_feature_range_m") <= 1e3:
            raise bad("visible_feature_range_m", "in (0, 1000] m")
        if not abs(number("visible_delay_s")) <= 1e-6:
            raise bad("visible_delay_s", "within +-1e-6 s")

    def to_dict(self) -> dict:
        """Plain-data form (the ``acquisition`` mapping of a scene file)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Any, source: str = "acquisition") -> Acquisition:
        """Build and validate from a mapping; every key is optional, unknown keys are errors.

        Raises
        ------
        ErtiError
            Naming the offending key, e.g. ``acquisition.num_spots``.
        """
        if d is None:
            d = {}
        if not isinstance(d, dict):
            raise ErtiError(f"{source}: acquisition must be a mapping, got {type(d).__name__}")
        allowed = [f.name for f in fields(cls)]
        # keys of any type (YAML allows 1, null, true): compared as text, shown bounded
        unknown = sorted(str(k) for k in set(d) - set(allowed))
        if unknown:
            raise ErtiError(
                f"{source}: unknown key acquisition.{unknown[0][:40]} (allowed: {allowed})"
            )
        obj = object.__new__(cls)  # validate with the file name before construction
        for f in fields(cls):
            object.__setattr__(obj, f.name, d.get(f.name, f.default))
        obj.validate(source)
        return cls(**d)


# --- scene files ----------------------------------------------------------------------
_SCENE_KEYS = {"name", "description", "walls", "cylinders", "ceiling", "acquisition"}


def _parse_scene_dict(d: Any, source: str, default_name: str) -> tuple[Scene, Acquisition]:
    if not isinstance(d, dict):
        raise ErtiError(f"{source}: a scene file must hold a mapping, got {type(d).__name__}")
    unknown = sorted(str(k) for k in set(d) - _SCENE_KEYS)  # keys of any type, as text
    if unknown:
        raise ErtiError(f"{source}: unknown key {unknown[0][:40]} (allowed: {sorted(_SCENE_KEYS)})")
    description = d.get("description", "")
    if not isinstance(description, str):
        raise ErtiError(f"{source}: description must be a string")
    scene_part = {k: v for k, v in d.items() if k not in ("acquisition", "description")}
    # the file's stem when no name is given, made one printable line like a given name
    stem = "".join(c if c.isprintable() else "?" for c in default_name)
    scene_part.setdefault("name", stem[:MAX_NAME_LENGTH])
    scene = Scene.from_dict(scene_part, source)
    acquisition = Acquisition.from_dict(d.get("acquisition"), source)
    return scene, acquisition


def _parse_text(text: str, source: str, suffix: str) -> Any:
    from erti.io.structured import parse_json, parse_yaml

    if suffix == ".json":
        return parse_json(text, source)
    return parse_yaml(text, source)


def load_scene_file(path: str | Path) -> tuple[Scene, Acquisition]:
    """Read a scene description (YAML or JSON) and its optional acquisition settings.

    The schema (every key optional; unknown keys are errors)::

        name: my_room
        description: one line
        walls:      [{p0: [x, y], p1: [x, y], height_m: h, albedo: a}, ...]
        cylinders:  [{center: [x, y], radius_m: r, height_m: h, albedo: a}, ...]
        ceiling:    {height_m: h, albedo: a}          # or null
        acquisition: {num_spots: 45, dwell_s: 30, ...} # fields of Acquisition

    Parameters
    ----------
    path : path-like
        A ``.json`` file is read as JSON, anything else as YAML.

    Returns
    -------
    scene : Scene
        Named after ``name`` or, if absent, the file's stem.
    acquisition : Acquisition

    Raises
    ------
    ErtiError
        Missing or malformed file, unknown keys, impossible values (naming the key).
    """
    from erti.io.files import read_text

    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise ErtiError(f"{path}: no such scene file")
    text = read_text(path, "scene file")
    data = _parse_text(text, str(path), path.suffix.lower())
    return _parse_scene_dict(data, str(path), path.stem)


def _builtin_files() -> dict[str, Any]:
    folder = resources.files("erti.scenes")
    return {
        entry.name[: -len(".yaml")]: entry
        for entry in folder.iterdir()
        if entry.name.endswith(".yaml")
    }


def builtin_scenes() -> dict[str, str]:
    """Names of the built-in scenes and their one-line descriptions, sorted by name."""
    out = {}
    for name, entry in sorted(_builtin_files().items()):
        data = _parse_text(entry.read_text(encoding="utf-8"), f"built-in scene {name}", ".yaml")
        out[name] = str(data.get("description", ""))
    return out


def load_scene(name_or_path: str | Path) -> tuple[Scene, Acquisition]:
    """A built-in scene by name (``"staircase"``, ...) or a scene file by path.

    Raises
    ------
    ErtiError
        If it is neither an existing file nor a built-in name.
    """
    path = Path(name_or_path)
    if path.exists():
        return load_scene_file(path)  # refuses a directory or a FIFO with one line
    files = _builtin_files()
    name = str(name_or_path)
    if name in files:
        data = _parse_text(files[name].read_text(encoding="utf-8"), f"built-in {name}", ".yaml")
        return _parse_scene_dict(data, f"built-in scene {name}", name)
    if path.suffix.lower() in (".yaml", ".yml", ".json") or path.parent != Path("."):
        raise ErtiError(f"{path}: no such scene file")
    raise ErtiError(
        f"{name}: not a scene file nor a built-in scene (built-in: {', '.join(sorted(files))})"
    )


# --- simulation -----------------------------------------------------------------------
def _nearest_range_m(scene: Scene) -> float:
    """Distance (m) from the origin to the nearest surface point of the scene."""
    best = math.inf
    for w in scene.walls:
        p0, p1 = np.asarray(w.p0, float), np.asarray(w.p1, float)
        e = p1 - p0
        u = np.clip(-(p0 @ e) / (e @ e), 0.0, 1.0)
        best = min(best, float(np.hypot(*(p0 + u * e))))
    for c in scene.cylinders:
        best = min(best, float(np.hypot(*c.center)) - c.radius_m)
    if scene.ceiling is not None:
        best = min(best, scene.ceiling.height_m)
    return best


def resolve_first_bin_s(scene: Scene, acquisition: Acquisition) -> float:
    """The time of bin 0's leading edge (s) for a simulation.

    ``acquisition.first_bin_s`` if set; otherwise 0.0 (bin 0 at the edge base's return),
    unless the scene's nearest surface lies beyond the window, in which case the window
    opens one tenth of its length before that surface's return (on a whole bin).
    """
    if acquisition.first_bin_s is not None:
        return float(acquisition.first_bin_s)
    window_s = acquisition.num_bins * acquisition.bin_width_s
    near_s = 2.0 * _nearest_range_m(scene) / SPEED_OF_LIGHT_M_PER_S
    if not math.isfinite(near_s) or near_s < window_s:
        return 0.0
    return math.floor((near_s - 0.1 * window_s) / acquisition.bin_width_s) * acquisition.bin_width_s


#: Most surface patches a simulation may render (about 3 minutes on one core; the
#: built-in staircase needs about 1.2 million).
MAX_RENDER_PATCHES = 50_000_000


def check_simulation_size(
    scene: Scene, acquisition: Acquisition, patch_size_m: float, source: str = "scene"
) -> None:
    """Refuse a simulation whose brute-force rendering would take hours.

    The work is the number of surface patches: wall and cylinder areas, and the ceiling
    over the window's range (``c / 2`` times the window's end) within the wedges'
    span, each divided by ``patch_size_m ** 2``.

    Raises
    ------
    ErtiError
        With the estimated number of patches, if above :data:`MAX_RENDER_PATCHES`.
    """
    acq = acquisition
    if not (math.isfinite(patch_size_m) and patch_size_m > 0):
        raise ErtiError(f"{source}: patch size must be a positive number of metres")
    area = sum(math.dist(w.p0, w.p1) * w.height_m for w in scene.walls)
    area += sum(2 * math.pi * c.radius_m * c.height_m for c in scene.cylinders)
    if scene.ceiling is not None:
        t_end = (acq.first_bin_s or 0.0) + acq.num_bins * acq.bin_width_s
        reach = 0.5 * SPEED_OF_LIGHT_M_PER_S * max(0.0, t_end)
        area += 0.5 * acq.spot_span_rad * reach**2
    patches = area / patch_size_m**2
    if patches > MAX_RENDER_PATCHES:
        raise ErtiError(
            f"{source}: rendering would take {patches:.3g} surface patches of "
            f"{patch_size_m * 100:g} cm, more than {MAX_RENDER_PATCHES:.3g} (hours of work); "
            "use a smaller scene, fewer bins or a larger patch"
        )


def acquisition_irf(acquisition: Acquisition) -> np.ndarray | None:
    """The acquisition's instrument response at its bin width (None: no blur).

    The Gaussian of ``irf_fwhm_s`` (:func:`erti.irf.gaussian_irf`), with the exponential
    tail of ``irf_tail_fraction``, ``irf_tail_s`` when the fraction is above 0
    (:func:`erti.irf.gaussian_irf_with_tail`). Odd length, time zero at the centre.
    """
    if acquisition.irf_fwhm_s is None:
        return None
    if acquisition.irf_tail_fraction > 0:
        return gaussian_irf_with_tail(
            acquisition.irf_fwhm_s,
            acquisition.bin_width_s,
            acquisition.irf_tail_fraction,
            acquisition.irf_tail_s,
        )
    return gaussian_irf(acquisition.irf_fwhm_s, acquisition.bin_width_s)


def expected_counts(
    scene: Scene, acquisition: Acquisition | None = None, *, patch_size_m: float | None = None
) -> np.ndarray:
    """Mean photon counts per spot and bin, eq. (S.1).

    Parameters
    ----------
    scene : Scene
    acquisition : Acquisition or None
        ``None``: the defaults.
    patch_size_m : float or None
        Renderer patch size (m); ``None``: :data:`erti.render.DEFAULT_PATCH_SIZE_M`.

    Returns
    -------
    ndarray of shape (num_spots, num_bins)
        Expected counts over the dwell time.
    """
    acq = Acquisition() if acquisition is None else acquisition
    patch = DEFAULT_PATCH_SIZE_M if patch_size_m is None else patch_size_m
    check_simulation_size(scene, acq, patch, scene.name or "scene")
    angles = default_spot_angles_rad(acq.num_spots, acq.spot_span_rad)
    hidden = render_spot_histograms(
        scene,
        angles,
        resolve_first_bin_s(scene, acq),
        acq.bin_width_s,
        acq.num_bins,
        patch_size_m=DEFAULT_PATCH_SIZE_M if patch_size_m is None else patch_size_m,
        irf=acquisition_irf(acq),
        relay_lobe=relay_lobe(acq),
        occluded_ceiling=acq.occluded_ceiling_fraction,
    )
    flat = acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s
    # eq. (S.1); the IRF tail may ring to -1e-20: clip to a valid Poisson mean
    mean = np.maximum(acq.dwell_s * (acq.gain * hidden + flat), 0.0)
    return mean + instrument_effects(scene, acq, angles, acq.dwell_s * acq.gain * hidden)


def relay_lobe(acq: Acquisition) -> RelayLobe | None:
    """The acquisition's relay lobe for the renderer, or None (``relay_lobe_gain == 0``)."""
    if acq.relay_lobe_gain == 0:
        return None
    return RelayLobe(
        acq.relay_lobe_gain,
        math.radians(acq.relay_lobe_elevation_deg),
        math.radians(acq.relay_lobe_elevation_width_deg),
        math.radians(acq.relay_lobe_azimuth_deg),
        math.radians(acq.relay_lobe_azimuth_width_deg),
    )


#: Length (m) of the late light's linear rise after the ceiling onset (its plateau).
LATE_LIGHT_RAMP_M = 0.6


def instrument_effects(
    scene: Scene, acq: Acquisition, angles_rad: np.ndarray, hidden_counts: np.ndarray
) -> np.ndarray:
    """Expected counts of the 2020 instrument's extra light, eq. (S.3).

    For spot ``s`` (angle ``phi_s``, hidden azimuth range ``|phi_s|``) at bin range ``R``:

    * pedestal ``F * mean_i hidden_s[i]`` (flat);
    * late light ``dwell * A * |phi_s| * ramp(R) * (R_t / max(R, R_t))^p``, ``ramp``
      rising linearly from 0 at the ceiling height ``z_c`` to 1 at
      ``R_t = z_c + LATE_LIGHT_RAMP_M``, blurred by the IRF;
    * a visible-side return of ``dwell * V`` counts at range ``r_v``, delayed by
      ``visible_delay_s * s / (S - 1)``, shaped by the IRF (Gaussian integrated over bins);
    * interreflections ``rho * (kappa * hidden_s)``, ``kappa_j = (1 - a) a^(j - 1)`` for
      ``j >= 1`` bins, ``a = exp(-c bin_width_s / 2 / length)``.

    Returns
    -------
    ndarray of shape (num_spots, num_bins)
        Zeros when every effect is off.
    """
    S, T = hidden_counts.shape
    out = np.zeros((S, T))
    if acq.pedestal_fraction > 0:
        out += acq.pedestal_fraction * hidden_counts.mean(axis=1, keepdims=True)
    first = resolve_first_bin_s(scene, acq)
    edges_m = 0.5 * SPEED_OF_LIGHT_M_PER_S * (first + acq.bin_width_s * np.arange(T + 1))
    centres_m = 0.5 * (edges_m[:-1] + edges_m[1:])
    irf = acquisition_irf(acq)
    if acq.late_light_counts_per_s > 0 and scene.ceiling is not None:
        z_c = scene.ceiling.height_m
        r_t = z_c + LATE_LIGHT_RAMP_M
        ramp = np.clip((centres_m - z_c) / LATE_LIGHT_RAMP_M, 0.0, 1.0)
        shape = ramp * (r_t / np.maximum(centres_m, r_t)) ** acq.late_light_exponent
        if irf is not None:
            shape = np.convolve(shape, irf, mode="same")
        out += acq.dwell_s * acq.late_light_counts_per_s * np.abs(angles_rad)[:, None] * shape
    if acq.visible_feature_counts_per_s > 0:
        from scipy.special import ndtr

        sigma_m = 0.5 * SPEED_OF_LIGHT_M_PER_S * (acq.irf_fwhm_s or acq.bin_width_s) / 2.3548
        frac = np.arange(S) / max(S - 1, 1)
        centre = acq.visible_feature_range_m + 0.5 * SPEED_OF_LIGHT_M_PER_S * (
            acq.visible_delay_s * frac
        )
        if acq.irf_fwhm_s is not None and acq.irf_tail_fraction > 0:
            # the same response as the hidden light's, tail included (eq. I.2)
            delay_s = 2.0 * (edges_m[None, :] - centre[:, None]) / SPEED_OF_LIGHT_M_PER_S
            cdf = response_cdf(delay_s, acq.irf_fwhm_s, acq.irf_tail_fraction, acq.irf_tail_s)
        else:
            cdf = ndtr((edges_m[None, :] - centre[:, None]) / sigma_m)
        out += acq.dwell_s * acq.visible_feature_counts_per_s * np.diff(cdf, axis=1)
    if acq.interreflection_fraction > 0:
        from scipy.signal import lfilter

        a = math.exp(-SPEED_OF_LIGHT_M_PER_S * acq.bin_width_s / 2.0 / acq.interreflection_length_m)
        # s_t = a s_{t-1} + (1 - a) h_{t-1}: the kernel (1 - a) a^(j - 1), j >= 1
        tail = lfilter([0.0, 1.0 - a], [1.0, -a], hidden_counts, axis=1)
        out += acq.interreflection_fraction * tail
    return out


def simulate(
    scene: Scene,
    acquisition: Acquisition | None = None,
    *,
    rng: np.random.Generator | int | None = None,
    patch_size_m: float | None = None,
) -> Measurement:
    """Simulate an ERTI acquisition of a hidden scene: eqs. (S.1)-(S.2).

    Parameters
    ----------
    scene : Scene
        The hidden room (carried as ``truth`` in the result).
    acquisition : Acquisition or None
        ``None``: the calibrated 2020-like defaults (45 spots, 30 s dwell, 16 ps bins).
    rng : Generator, int or None
        Source of the Poisson noise; the same seed gives identical counts.
    patch_size_m : float or None
        Renderer patch size (m); ``None``: the renderer's default.

    Returns
    -------
    Measurement
        Counts of shape (num_spots, num_bins), spot angles from
        :func:`erti.measurement.default_spot_angles_rad`, the Gaussian IRF, ``truth=scene``
        and provenance format ``"simulated"``.
    """
    acq = Acquisition() if acquisition is None else acquisition
    rng = np.random.default_rng(rng)
    mean = expected_counts(scene, acq, patch_size_m=patch_size_m)
    total = float(mean.sum())
    if not total <= 0.5 * MAX_TOTAL_COUNTS:
        raise ErtiError(
            f"{scene.name or 'scene'}: the simulation expects {total:.3g} photons in all, "
            "more than a measurement can hold (2**53); lower the albedos, gain or dwell"
        )
    counts = rng.poisson(mean)  # eq. (S.2)
    notes = "simulated by erti.simulate (brute-force renderer); acquisition: " + json.dumps(
        acq.to_dict(), sort_keys=True
    )
    return Measurement(
        counts=counts,
        bin_width_s=acq.bin_width_s,
        spot_angles_rad=default_spot_angles_rad(acq.num_spots, acq.spot_span_rad),
        dwell_s=acq.dwell_s,
        first_bin_s=resolve_first_bin_s(scene, acq),
        irf=acquisition_irf(acq),
        truth=scene,
        provenance=Provenance(
            source=scene.name or "simulated",
            format="simulated",
            reader_version=__version__,
            notes=notes,
        ),
    )
