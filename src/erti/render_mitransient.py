"""Multi-bounce transient renderer: a :class:`~erti.scene.Scene` through Mitsuba 3 + mitransient.

An optional, independent backend of the simulator (extra ``erti[render]``: the PyPI
packages ``mitsuba`` and ``mitransient``). Unlike :mod:`erti.render`, which sums erti's
single-bounce, confocal weight (3.1) over surface patches, this module builds the ERTI
geometry as a Mitsuba scene and path-traces it with interreflections
(docs/multibounce.md):

* the **laser spot**: a small Lambertian floor disk (radius ``emitter_radius_m``, facing
  up) at ``spot_radius_m (cos phi_k, sin phi_k)``, whose radiance times area is 1 (by
  reciprocity the renderer swaps the roles: the detector patch emits, the spot measures);
* the **detector**: an irradiance meter on a small floor disk at ``detector_xy_m``, next to
  the edge on the open side, just beyond the occluding wall's plane (y > 0): it sees the
  whole hidden half-space and the occluding wall edge-on (a detector patch beside the
  wall's hidden face would also collect the light that face relays from the room:
  docs/multibounce.md);
* the **occluding wall**: the half-plane ``x >= 0, y = 0``, one-sided: its hidden face
  (normal +y) reflects with ``occluder_albedo``, its visible face is black (the visible
  room is not rendered: its light is the flat level of the simulator, as in eq. (S.1));
* the **hidden floor** (``y >= 0``, ``floor_albedo``), the scene's walls, cylinders (with a
  top cap) and ceiling, two-sided Lambertian with the scene's albedos as reflectances.

Radiometry. With the emitter's radiance times area ``L A = 1``, a single bounce off a
patch ``dA`` gives the detector the irradiance

    E = (L A) (albedo / pi) cos_e cos_s / d_1^2 * cos_s cos_d / d_2^2 dA           (M.1)

(``cos_e``, ``cos_d`` the floor cosines at the spot and the detector, ``d_1``, ``d_2`` the
distances); in the confocal limit (spot and detector at the edge base) ``cos_e = cos_d =
z/R``, ``d_1 = d_2 = R`` and ``pi E`` is exactly erti's weight (3.1). The transient returned
is therefore ``pi E`` per bin: the same units (1/m^2) and scale as
:func:`erti.render.render_spot_histograms`, so the simulator's gain applies unchanged.
Time: a path of optical length ``l`` (spot -> surfaces -> detector) falls in the bin of
``t = l / c``; erti's confocal ``t = 2 R / c`` is its limit for spot and detector at the
origin.

Bounces. ``max_bounces`` counts reflections at hidden surfaces (walls, ceiling, floor,
the occluder's hidden face); the relay reflections at the floor spot and the detector
patch are not counted. Mitsuba's ``max_depth`` is ``max_bounces + 1``.

Differencing. Every spot is rendered with the same Monte Carlo seed (common random
numbers): the paths are traced from the spot (the sensor, by reciprocity: see
``_scene_dict``) with the same random numbers for every spot, so they leave in the same
directions from origins ~1 mm apart and differ where the occluding wall cuts them; thus
``m_{k+1} - m_k`` carries only the Monte Carlo noise of wedge ``k``'s own light, not that
of the whole room.
"""

from __future__ import annotations

import glob
import json
import math
import os
import re
import sys
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from erti import __version__
from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.measurement import Measurement, Provenance, default_spot_angles_rad
from erti.render import apply_irf
from erti.scene import Scene
from erti.simulate import (
    Acquisition,
    acquisition_irf,
    instrument_effects,
    resolve_first_bin_s,
)

__all__ = [
    "INSTALL_HINT",
    "MitransientSettings",
    "expected_counts_mitransient",
    "render_spot_histograms_mitransient",
    "simulate_mitransient",
]

#: The install hint every missing-dependency error carries.
INSTALL_HINT = "install erti[render] (pip install 'erti[render]': mitsuba, mitransient)"

#: Oldest libLLVM the CPU variant is known to work with (15 aborts in code generation).
_MIN_LLVM_MAJOR = 19

#: Height of the emitter and detector disks above the floor (m): off the floor's plane.
_LIFT_M = 1e-4


@dataclass(frozen=True)
class MitransientSettings:
    """How the multi-bounce renderer builds and samples the ERTI scene.

    Attributes
    ----------
    max_bounces : int
        Reflections at hidden surfaces per path, >= 1 (1: erti's single bounce).
    samples_per_spot : int
        Monte Carlo paths per spot (traced from the spot, by reciprocity), >= 1.
    spot_radius_m : float
        Radius of the arc of laser spots about the edge base (m), > 0 (Rapp et al.
        2020: ~1.5 cm).
    emitter_radius_m : float
        Radius of the emitting disk at each spot (m), > 0; shrunk per spot if the disk
        would touch the occluding wall's plane.
    detector_xy_m : tuple of float
        Floor position (x, y) of the detector patch's centre (m); ``y`` > ``detector_radius_m``
        (beyond the occluding wall's plane). Default: 1.5 cm from the edge on the open
        side, 2 mm beyond the plane.
    detector_radius_m : float
        Radius of the detector patch (m), > 0; the irradiance is averaged over it.
    floor_albedo : float
        Reflectance of the hidden floor, in [0, 1].
    occluder_albedo : float
        Reflectance of the occluding wall's hidden face, in [0, 1].
    variant : str
        Mitsuba variant; a CPU LLVM one (``llvm_ad_mono``) by default.
    """

    max_bounces: int = 3
    samples_per_spot: int = 2**22
    spot_radius_m: float = 0.015
    emitter_radius_m: float = 5e-4
    detector_xy_m: tuple[float, float] = (-0.015, 0.002)
    detector_radius_m: float = 1e-3
    floor_albedo: float = 1.0
    occluder_albedo: float = 1.0
    variant: str = "llvm_ad_mono"

    def __post_init__(self) -> None:
        def bad(key: str, what: str) -> ErtiError:
            return ErtiError(
                f"mitransient renderer: {key} must be {what}, got {getattr(self, key)!r}"
            )

        for key, low in (("max_bounces", 1), ("samples_per_spot", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise bad(key, f"an integer >= {low}")
        for key in ("spot_radius_m", "emitter_radius_m", "detector_radius_m"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(key, "a positive number of metres")
        for key in ("floor_albedo", "occluder_albedo"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise bad(key, "a reflectance in [0, 1]")
        xy = self.detector_xy_m
        if len(xy) != 2 or not all(math.isfinite(float(v)) for v in xy):
            raise bad("detector_xy_m", "a finite pair (x, y) in metres")
        if not float(xy[1]) > self.detector_radius_m:
            raise bad("detector_xy_m", "beyond the edge: y > detector_radius_m")

    def to_dict(self) -> dict:
        """Plain-data form (recorded in the measurement's provenance)."""
        return asdict(self)


# --- the optional dependency ----------------------------------------------------------
def _llvm_major(path: str) -> int:
    match = re.search(r"libLLVM(?:-(\d+)|\.so\.(\d+))", os.path.basename(path))
    return int(match.group(1) or match.group(2)) if match else -1


def _point_drjit_at_llvm() -> None:
    """Point Dr.Jit at the newest system libLLVM (it may otherwise pick an older one)."""
    if "DRJIT_LIBLLVM_PATH" in os.environ or "drjit" in sys.modules:
        return
    found = sorted(
        glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*"),
        key=_llvm_major,
    )
    if not found or _llvm_major(found[-1]) < _MIN_LLVM_MAJOR:
        raise ErtiError(
            f"the mitransient renderer needs libLLVM >= {_MIN_LLVM_MAJOR} for Mitsuba's CPU "
            f"variant (Debian: apt-get install libllvm{_MIN_LLVM_MAJOR}), or set "
            "DRJIT_LIBLLVM_PATH"
        )
    os.environ["DRJIT_LIBLLVM_PATH"] = found[-1]


@lru_cache(maxsize=4)
def _mitsuba(variant: str) -> Any:
    """Import Mitsuba with ``variant`` set and mitransient's plugins registered."""
    try:
        _point_drjit_at_llvm()
        import mitsuba as mi
    except ImportError:
        raise ErtiError(f"the mitransient renderer needs Mitsuba 3: {INSTALL_HINT}") from None
    if variant not in mi.variants():
        raise ErtiError(f"mitransient renderer: unknown Mitsuba variant {variant!r}")
    try:
        mi.set_variant(variant)
    except (ImportError, RuntimeError) as exc:
        raise ErtiError(f"mitransient renderer: cannot use variant {variant!r}: {exc}") from None
    try:
        import mitransient  # noqa: F401  (registers transient_path, transient_hdr_film)
    except ImportError:
        raise ErtiError(f"the mitransient renderer needs mitransient: {INSTALL_HINT}") from None
    return mi


# --- the scene ------------------------------------------------------------------------
def _diffuse(albedo: float, two_sided: bool) -> dict:
    bsdf = {"type": "diffuse", "reflectance": {"type": "uniform", "value": float(albedo)}}
    return {"type": "twosided", "bsdf": bsdf} if two_sided else bsdf


def _black() -> dict:
    return _diffuse(0.0, two_sided=False)


def _rectangle(mi, centre, half_u, half_v, albedo: float, two_sided: bool) -> dict:
    """A rectangle ``centre + s half_u + t half_v`` (s, t in [-1, 1]), normal u x v."""
    u, v = np.asarray(half_u, float), np.asarray(half_v, float)
    n = np.cross(u, v)
    n /= np.linalg.norm(n)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u, v, n, centre
    return {
        "type": "rectangle",
        "to_world": mi.ScalarTransform4f(mi.ScalarMatrix4f(m.tolist())),
        "bsdf": _diffuse(albedo, two_sided),
    }


def _disk(mi, x: float, y: float, z: float, radius: float) -> Any:
    return mi.ScalarTransform4f().translate([x, y, z]).scale(radius)


def _check_albedos(scene: Scene) -> None:
    parts = [(f"walls[{i}]", w.albedo) for i, w in enumerate(scene.walls)]
    parts += [(f"cylinders[{i}]", c.albedo) for i, c in enumerate(scene.cylinders)]
    if scene.ceiling is not None:
        parts.append(("ceiling", scene.ceiling.albedo))
    for key, albedo in parts:
        if albedo > 1:
            raise ErtiError(
                f"mitransient renderer: {key}.albedo = {albedo} > 1; the multi-bounce renderer "
                "reads albedos as reflectances in [0, 1]"
            )


def _scene_dict(
    mi, scene: Scene, settings: MitransientSettings, reach_m: float, film: dict, spot_xy
) -> dict:
    """The Mitsuba scene description: everything within ``reach_m`` of the edge base."""
    clip_m = scene.ceiling.height_m if scene.ceiling is not None else math.inf
    occluder_h = scene.ceiling.height_m if scene.ceiling is not None else reach_m
    d: dict[str, Any] = {
        "type": "scene",
        "integrator": {
            "type": "transient_path",
            "max_depth": settings.max_bounces + 1,
            "rr_depth": settings.max_bounces + 2,  # no Russian roulette: a fixed path set
            "temporal_filter": "box",
        },
        # by reciprocity (Lambertian surfaces), the detector patch emits and the spot
        # measures: the occluding wall then cuts the spot's own first rays, ~1 mm from it,
        # where a shadow ray towards an emitting spot would be skipped by Mitsuba's
        # shadow epsilon (1e-3 of its length)
        "detector": {
            "type": "disk",
            "to_world": _disk(mi, *settings.detector_xy_m, _LIFT_M, settings.detector_radius_m),
            "emitter": {
                "type": "area",
                "radiance": {
                    "type": "uniform",
                    "value": 1.0 / (math.pi * settings.detector_radius_m**2),
                },
            },
            "bsdf": _black(),
        },
        "spot": {
            "type": "disk",
            "to_world": _disk(mi, *spot_xy, _LIFT_M, settings.emitter_radius_m),
            "bsdf": _black(),
            "sensor": {
                "type": "irradiancemeter",
                "film": film,
                "sampler": {"type": "independent", "sample_count": 1},
            },
        },
        # the occluding wall x >= 0, y = 0: hidden face (normal +y) only
        "occluder": _rectangle(
            mi,
            [0.5 * reach_m, 0.0, 0.5 * occluder_h],
            [0.0, 0.0, 0.5 * occluder_h],
            [0.5 * reach_m, 0.0, 0.0],
            settings.occluder_albedo,
            two_sided=False,
        ),
        # the hidden floor, normal +z
        "floor": _rectangle(
            mi,
            [0.0, 0.5 * reach_m, 0.0],
            [reach_m, 0.0, 0.0],
            [0.0, 0.5 * reach_m, 0.0],
            settings.floor_albedo,
            two_sided=False,
        ),
    }
    if scene.ceiling is not None:
        d["ceiling"] = _rectangle(
            mi,
            [0.0, 0.5 * reach_m, scene.ceiling.height_m],
            [reach_m, 0.0, 0.0],
            [0.0, 0.5 * reach_m, 0.0],
            scene.ceiling.albedo,
            two_sided=True,
        )
    for i, w in enumerate(scene.walls):
        h = min(w.height_m, clip_m)
        p0, p1 = np.asarray(w.p0, float), np.asarray(w.p1, float)
        mid = 0.5 * (p0 + p1)
        d[f"wall_{i}"] = _rectangle(
            mi,
            [mid[0], mid[1], 0.5 * h],
            [0.5 * (p1[0] - p0[0]), 0.5 * (p1[1] - p0[1]), 0.0],
            [0.0, 0.0, 0.5 * h],
            w.albedo,
            two_sided=True,
        )
    for i, c in enumerate(scene.cylinders):
        h = min(c.height_m, clip_m)
        d[f"cylinder_{i}"] = {
            "type": "cylinder",
            "p0": [c.center[0], c.center[1], 0.0],
            "p1": [c.center[0], c.center[1], h],
            "radius": c.radius_m,
            "bsdf": _diffuse(c.albedo, two_sided=True),
        }
        d[f"cylinder_{i}_top"] = {
            "type": "disk",
            "to_world": _disk(mi, c.center[0], c.center[1], h, c.radius_m),
            "bsdf": _diffuse(c.albedo, two_sided=True),
        }
    return d


def _spot_xy(phi: float, settings: MitransientSettings) -> tuple[float, float, float] | None:
    """Spot centre and emitter radius, or ``None`` for a spot on the occluder's plane."""
    x = settings.spot_radius_m * math.cos(phi)
    y = settings.spot_radius_m * math.sin(phi)
    if x > 0 and -y < 1e-6:
        return None  # phi = 0: in the plane of the occluding wall, it sees no hidden light
    radius = settings.emitter_radius_m
    if x > -radius:  # keep the disk clear of the occluder's plane (y = 0, x >= 0)
        radius = min(radius, 0.5 * -y)
    return x, y, radius


# --- public API -----------------------------------------------------------------------
def render_spot_histograms_mitransient(
    scene: Scene,
    spot_angles_rad: np.ndarray,
    first_bin_s: float,
    bin_width_s: float,
    num_bins: int,
    *,
    settings: MitransientSettings | None = None,
    irf: np.ndarray | None = None,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Hidden-scene light seen by each floor spot, with interreflections (Mitsuba 3).

    The counterpart of :func:`erti.render.render_spot_histograms`: same arguments, same
    units (1/m^2 per bin, eq. (M.1) times pi) and the same time axis; spot ``k`` lights the
    hidden room from the floor at polar angle ``phi_k``, and the occluding wall decides
    what it sees.

    Parameters
    ----------
    scene : Scene
        Walls, cylinders, ceiling (metres); albedos are reflectances in [0, 1].
    spot_angles_rad : ndarray of shape (N,)
        Floor polar angles ``phi_k`` in [-pi, 0] (rad), strictly decreasing.
    first_bin_s, bin_width_s : float
        Leading edge of bin 0 and bin width (s); bin ``i`` holds path lengths ``c t`` for
        ``t`` in ``[first_bin_s + i bin_width_s, first_bin_s + (i + 1) bin_width_s]``.
    num_bins : int
    settings : MitransientSettings or None
        ``None``: the defaults (3 bounces, 2^22 paths per spot).
    irf : ndarray of shape (num_irf_bins,) or None
        Instrument response at ``bin_width_s`` (odd length, centred), convolved after.
    rng : Generator, int or None
        Source of the Monte Carlo seed (one seed for all spots: common random numbers).

    Returns
    -------
    ndarray of shape (N, num_bins)
        Transient per spot (1/m^2 per bin); a spot at ``phi = 0`` gives zeros.

    Raises
    ------
    ErtiError
        Missing extra (naming ``erti[render]``), bad axis, albedo > 1.
    """
    settings = MitransientSettings() if settings is None else settings
    phi = np.asarray(spot_angles_rad, dtype=float)
    if phi.ndim != 1 or phi.size < 1:
        raise ErtiError(f"spot_angles_rad must be 1-D and non-empty, got shape {phi.shape}")
    if np.any(phi > 1e-9) or np.any(phi < -np.pi - 1e-9) or np.any(np.diff(phi) >= 0):
        raise ErtiError("spot_angles_rad must lie in [-pi, 0] rad and strictly decrease")
    if not (math.isfinite(bin_width_s) and bin_width_s > 0 and math.isfinite(first_bin_s)):
        raise ErtiError("bin_width_s must be > 0 and first_bin_s finite (seconds)")
    if int(num_bins) != num_bins or num_bins < 1:
        raise ErtiError(f"num_bins must be a positive integer, got {num_bins}")
    num_bins = int(num_bins)
    _check_albedos(scene)
    seed = int(np.random.default_rng(rng).integers(2**31))
    mi = _mitsuba(settings.variant)

    c = SPEED_OF_LIGHT_M_PER_S
    film = {
        "type": "transient_hdr_film",
        "width": 1,
        "height": 1,
        "temporal_bins": num_bins,
        "start_opl": c * first_bin_s,
        "bin_width_opl": c * bin_width_s,
        "rfilter": {"type": "box"},
    }
    # no path longer than the window reaches farther than half its length from the edge
    reach_m = 0.5 * c * (first_bin_s + num_bins * bin_width_s) + 1.0
    out = np.zeros((phi.size, num_bins))
    placed = [_spot_xy(float(p), settings) for p in phi]
    first = next((s for s in placed if s is not None), None)
    if first is None:
        return out
    mscene = mi.load_dict(_scene_dict(mi, scene, settings, reach_m, film, first[:2]))
    params = mi.traverse(mscene)
    for k, spot in enumerate(placed):
        if spot is None:
            continue
        x, y, radius = spot
        params["spot.to_world"] = _disk(mi, x, y, _LIFT_M, radius)
        params.update()
        _, transient = mi.render(mscene, spp=settings.samples_per_spot, seed=seed)
        out[k] = math.pi * np.asarray(transient, dtype=float).reshape(-1)[:num_bins]  # (M.1)
    return apply_irf(out, irf)


def expected_counts_mitransient(
    scene: Scene,
    acquisition: Acquisition | None = None,
    *,
    settings: MitransientSettings | None = None,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Mean photon counts per spot and bin, eq. (S.1) with the multi-bounce transient.

    ``mean = dwell_s * (gain * (irf * h_k) + visible + background)`` plus the
    acquisition's instrument effects (:func:`erti.simulate.instrument_effects`), exactly as
    :func:`erti.simulate.expected_counts`, with ``h_k`` from
    :func:`render_spot_histograms_mitransient` (same units, so the same gain).

    Returns
    -------
    ndarray of shape (num_spots, num_bins)
        Expected counts over the dwell time.
    """
    acq = Acquisition() if acquisition is None else acquisition
    if acq.relay_lobe_gain != 0:
        # the lobe is a weight of erti's renderer (erti.render.RelayLobe); Mitsuba's relay
        # spots are Lambertian, so it would be left out without a word
        raise ErtiError(
            "acquisition.relay_lobe_gain: the mitransient renderer has Lambertian relay "
            "spots (no relay lobe); set it to 0 or use the built-in renderer"
        )
    if acq.occluded_ceiling_fraction != 0:
        # a weight of erti's renderer too; Mitsuba renders the light its paths carry
        raise ErtiError(
            "acquisition.occluded_ceiling_fraction: the mitransient renderer renders the "
            "light its paths carry (no extra ceiling light); set it to 0 or use the "
            "built-in renderer"
        )
    irf = acquisition_irf(acq)
    angles = default_spot_angles_rad(acq.num_spots, acq.spot_span_rad)
    hidden = render_spot_histograms_mitransient(
        scene,
        angles,
        resolve_first_bin_s(scene, acq),
        acq.bin_width_s,
        acq.num_bins,
        settings=settings,
        irf=irf,
        rng=rng,
    )
    flat = acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s
    # eq. (S.1); Monte Carlo and IRF ringing may dip below zero: clip to a Poisson mean
    mean = np.maximum(acq.dwell_s * (acq.gain * hidden + flat), 0.0)
    # the acquisition's instrument effects (pedestal, ...), eq. (S.3), as erti.simulate adds
    return mean + instrument_effects(scene, acq, angles, acq.dwell_s * acq.gain * hidden)


def simulate_mitransient(
    scene: Scene,
    acquisition: Acquisition | None = None,
    *,
    rng: np.random.Generator | int | None = None,
    settings: MitransientSettings | None = None,
) -> Measurement:
    """Simulate an ERTI acquisition with the multi-bounce renderer: eqs. (S.1)-(S.2).

    The same :class:`~erti.measurement.Measurement` as :func:`erti.simulate.simulate`
    (time axis, bin width, dwell scaling, IRF, Poisson noise), the hidden light rendered
    by Mitsuba 3 + mitransient with ``settings.max_bounces`` interreflections.

    Parameters
    ----------
    scene : Scene
    acquisition : Acquisition or None
        ``None``: the calibrated 2020-like defaults.
    rng : Generator, int or None
        Draws the Monte Carlo seed of the render first, then the Poisson noise; the same
        seed gives identical counts.
    settings : MitransientSettings or None

    Returns
    -------
    Measurement
        Counts of shape (num_spots, num_bins), ``truth=scene``, provenance format
        ``"simulated"`` with the renderer and its settings in the notes.
    """
    acq = Acquisition() if acquisition is None else acquisition
    settings = MitransientSettings() if settings is None else settings
    rng = np.random.default_rng(rng)
    mean = expected_counts_mitransient(scene, acq, settings=settings, rng=rng)
    counts = rng.poisson(mean)  # eq. (S.2)
    notes = (
        "simulated by erti.render_mitransient (Mitsuba 3 + mitransient, multi-bounce); "
        f"renderer: {json.dumps(settings.to_dict(), sort_keys=True)}; "
        f"acquisition: {json.dumps(acq.to_dict(), sort_keys=True)}"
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
