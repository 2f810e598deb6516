"""Hyperparameters and sampler settings of the reconstruction, in one frozen object.

Every field has a documented default; a YAML or TOML file (``erti reconstruct --config``)
may override any of them, and an unknown key is an error. Lengths are in metres, angles
in radians, times in seconds.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from erti.errors import ErtiError
from erti.limits import integral, short_repr

__all__ = [
    "MAX_CHAINS",
    "MAX_RUNGS",
    "PRESETS",
    "ReconstructionSettings",
    "load_settings",
    "preset_settings",
]

#: Largest ``chains`` accepted.
MAX_CHAINS = 64
#: Largest ``anneal_temperature`` accepted (beyond it the likelihood is switched off).
MAX_ANNEAL_TEMPERATURE = 1.0e6
#: Largest ``tempering_rungs`` accepted.
MAX_RUNGS = 16

#: Bounds on the sampler's budget and the range grid (docs/limits.md): beyond them a
#: run would take days or the range grid would not fit in memory.
MAX_ITERATIONS = 10_000_000
MIN_RANGE_STEP_M = 1e-4
MAX_RANGE_M = 1000.0
MAX_WIDTH_FACTOR = 10.0


#: Largest prior std (and |mean|) of a marginalised nuisance amplitude.
NUISANCE_PRIOR_LIMIT = 1e6
#: Smallest prior std of a facet's marks (log albedo, log height, orientation).
MIN_PRIOR_STD = 1e-6
#: The settings that are the marks' prior stds (isolated facets and steps from neighbours).
MARK_PRIOR_STDS = (
    "log_albedo_std",
    "log_albedo_step_std",
    "log_height_std",
    "log_height_step_std",
    "orientation_std",
    "orientation_step_std",
)


@dataclass(frozen=True)
class ReconstructionSettings:
    """All hyperparameters of erti's reconstruction (docs/inference.md, sections 3 and 6).

    Sampler
    -------
    iterations : int
        Moves per wedge per resolution level (the 2020 reference: 3000); each level runs
        ``iterations * num_wedges`` moves and discards the first ``burn_in_fraction``.
    burn_in_fraction : float
        Fraction of each level's moves discarded as burn-in (reference: 0.5).
    chains : int
        Independent chains (independent ``SeedSequence`` streams), run in parallel.
    levels : int
        Resolution levels: 2 = coarse (adjacent spot pairs summed) then fine; 1 = fine only.
    move_weights : dict
        Relative frequency of each registered move (:data:`erti.inference.moves.MOVES`):
        ``birth_death``, ``dilate_erode``, ``shift``, ``mark``, ``ceiling``,
        ``ceiling_joint``, ``relocate``, ``group_mark``, ``turn``, ``tempered_wedge``,
        ``twin``; moves are listed in this order.
    thin : int
        Keep one posterior sample every ``thin * num_wedges`` moves after burn-in.
    tempering_rungs : int
        Replicas per chain in replica exchange (:mod:`erti.inference.tempering`);
        1 = no tempering. Each replica runs every move (cost ``rungs`` x).
    tempering_max_temperature : float
        Temperature of the hottest replica (geometric ladder from 1).
    tempering_swap_every : int
        Moves per wedge between swap rounds of adjacent replicas.
    anneal_temperature : float
        Annealed burn-in: the likelihood's temperature at the start of each level's
        burn-in, falling geometrically to 1 (:func:`erti.inference.sampler.run_chain`);
        1 = no annealing. Recorded samples always come from the posterior. Not applied
        with replica exchange (``tempering_rungs > 1``, whose hot replicas do the
        exploring) nor in ``erti live``'s window runs.
    anneal_fraction : float
        Fraction of each level's burn-in over which the temperature falls to 1.

    Data and model
    --------------
    time_rebin : int
        Histogram bins summed into one analysis bin (reference: 4, 16 ps -> 64 ps).
    range_step_m : float or None
        Grid step of facet ranges (m); ``None`` = the native bin's range step
        ``c * bin_width / 2`` before time rebinning (2.4 mm for 16 ps), finer than the
        analysis bins, so that the 16 ps resolution is used.
    min_range_m, max_range_m : float or None
        Facet ranges considered; ``None`` = from the detector's gate (first and last
        bins with counts).
    width_factor : float
        Model wedge width over the geometric one (1 = geometric; the 2020 code used 2).
    irf_fwhm_s : float or None
        Gaussian instrument response FWHM (s) when the measurement carries none;
        0 disables the convolution.
    likelihood : str
        ``"gaussian"`` (Skellam differences approximated by N(u, m_k + m_{k+1})) or
        ``"skellam"`` (exact).
    drop_corrupted_first_wedge : bool
        Detect a first difference corrupted by the wall edge and leave it out.

    Nuisance terms (docs/model.md, "Nuisance terms"; linear, marginalised analytically)
    ---------------------------------------------------------------------------------
    pedestal : bool
        A flat level per wedge (times the gate efficiency), prior tied to the wedge's
        mean difference by the fraction measured in the pre-hidden window. On by default:
        chi^2/dof falls on all six 2020 30 s files (docs/model.md).
    late_light : bool
        A per-wedge amplitude of ceiling-like light not cut off behind walls, from the
        data's ceiling onset with the radial fall-off measured on the data. Off by
        default: it helps three 30 s files by <= 0.014 in chi^2/dof, hurts three (board
        +0.10, staircase +0.03, mannequins +0.02: tall facets replace low objects) and is
        reported on simulations without late light.
    visible_shift : bool
        The derivative of the visible-side light per wedge (the visible scene's
        per-spot delay), prior centred on the delays measured on the histograms. Off by
        default: over the nine 2020 files and four seeds it changes chi^2/dof by -0.008
        to +0.006 and lowers the staircase's survey score (docs/model.md).
    interreflection : bool
        Light of later bounces: per wedge, the wedge's own single-bounce light convolved
        with a causal exponential kernel (docs/model.md, N.6), its amplitude marginalised
        analytically. On by default: chi^2/dof falls on all nine 2020 files compared
        (the 30 s files and the staircase's dwells) and the ceiling comes lower.
    interreflection_length_m : float
        The kernel's decay length (m of range).
    interreflection_prior_std : float
        Prior std of the amplitude (prior mean 0: no later bounces).
    relay_band : bool
        Extra light in a narrow band of elevation seen from the edge's base, per wedge:
        the first return's wall light weighted by a Gaussian in elevation (docs/model.md,
        N.7), its amplitude marginalised analytically (prior mean 0). On by default:
        chi^2/dof falls on all nine 2020 files compared (seeds 0-3) and the open side's
        black shadow facets all but vanish (44 faint facets in 36 runs without, 3 with).
    relay_band_elevation_deg, relay_band_width_deg : float
        The band's centre (deg, in (0, 90)) and Gaussian width (deg, in (0, 45]).
    occluded_ceiling : bool
        Ceiling light that the facets hide, reaching the relay all the same, per wedge:
        the single-bounce ceiling's light behind the wedge's facets (docs/model.md, N.8),
        its amplitude (the share of that light seen) marginalised analytically.
    occluded_ceiling_prior_mean, occluded_ceiling_prior_std : float
        Gaussian prior of the amplitude.
    relay_band_prior_std : float
        Prior std of the fixed column's amplitude (relative to the first return's peak).
    relay_band_follows_facets : bool
        Compute the band from the sampled facets (each facet's light in the band, as far
        as it shows above the nearer ones; its amplitude the relay lobe's gain) instead
        of a fixed column at the first-return range read off the data at setup
        (docs/model.md, N.7b). Off by default: on the 2020 files it fits a little better
        (chi^2/dof 0.004 lower on average, seeds 0-3) and the staircase's survey score
        rises, at 1.44x the reconstruction's time (docs/model.md, "Switches and
        defaults").
    relay_band_gain_prior_std : float
        Prior std of the band's gain when it follows the facets (prior mean 0).
    relay_band_gain_positive : bool
        Truncate that prior to gains ``>= 0`` (a lobe adds light; docs/model.md, N.7c),
        still marginalised exactly. Off by default: where the data hold no band the
        truncated gain's posterior mean, which the result reports and the fit uses, is
        biased upward (0.1-1.0 on a simulation without a lobe).

    Prior (marked point process, docs/inference.md section 3)
    ------------------------------------------------------
    facets_per_wedge : float
        Poisson reference intensity, as expected facets per wedge; the total reference
        intensity scales with the number of wedges.
    area_interaction : float
        ``eta``: log prior ``-= eta * (covered area) / (one box's area)``; attractive.
    box_half_range_m : float
        Half extent in range of each facet's interaction box (reference: 41 x 9.6 mm);
        the box spans +-1 wedge.
    hard_core_m : float
        Minimum range separation of two facets in one wedge (reference: 0.4 m).
    soft_core_m, soft_core_penalty : float
        A soft core (Strauss interaction): each pair of one wedge's facets closer than
        ``soft_core_m`` costs ``soft_core_penalty`` (nats) in the log prior (0: off, the
        default). With a small ``hard_core_m`` it lets two fronts at one range stand where
        the data ask for it while keeping weak duplicates out (docs/inference.md,
        section 3; docs/model.md, "Facets narrower than their wedge").
    visible_facets_only : bool
        The prior's visibility condition: no facet may be hidden entirely by nearer
        ones of its wedge (docs/inference.md, section 3). Such a facet returns no light,
        so the data cannot see it and without the condition its presence follows the
        prior alone. On by default: without it 4.5-6 such facets per sample came and
        went on the 2020 files and made the chains' facet counts look alike while their
        visible maps differed (docs/inference.md, section 8.5).
    neighbour_range_m : float
        Facets in adjacent wedges within this range difference are neighbours (marks
        prior and dilate/erode).
    log_albedo_mean, log_albedo_std : float
        Prior of an isolated facet's log albedo (albedo relative to the data scale).
    log_albedo_step_std : float
        Std of log albedo about the mean of its neighbours in the previous wedge.
    log_height_mean, log_height_std, log_height_step_std : float
        The same for log height (m).
    orientation_max_rad : float
        Orientations are ``orientation_max_rad * tanh(o)`` (signed).
    orientation_std, orientation_step_std : float
        Prior std of ``o`` for an isolated facet and about its neighbours' mean
        (after accounting for the change of wedge bisector).
    ceiling_height_shape, ceiling_height_scale_m : float
        Gamma prior on the ceiling height (m).
    ceiling_albedo_shape, ceiling_albedo_scale : float
        Gamma prior on the ceiling albedo (relative to the data scale).

    Proposals
    ---------
    shift_std_m : float
        Std of a shift move's range step (m).
    dilate_offset_m : float
        Half width of the uniform range offset of a dilate move from its parent (m).
    twin_offset_m : float
        Largest range offset of a twin move's new facet from its parent in the same
        wedge (m; :mod:`erti.inference.moves.twin`, at least one range cell).
    mark_step_std : float
        Random-walk std of a mark move in transformed units (log albedo, log height, o).
    mark_flip_probability : float
        Probability that a mark move flips the orientation's sign instead of a step.
    ceiling_step_std : float
        Random-walk std of log ceiling height and log albedo.
    turn_step_std : float
        Random-walk std of the transformed orientation in the turn move
        (:mod:`erti.inference.moves.turn`).
    tempered_wedge_rungs, tempered_wedge_max_temperature : int, float
        The tempered wedge move's ladder (:mod:`erti.inference.moves.tempered_wedge`):
        ``rungs`` inverse temperatures ``T^(-j/rungs)`` below the chain's, down to
        ``1 / max_temperature``.
    tempered_wedge_steps : int
        Its inner Metropolis-Hastings steps per rung (up and down).
    tempered_wedge_shift_std_m : float
        Std of its inner range shifts (m).
    tempered_wedge_guided : bool
        Its inner births draw their range from where the wedge's residual rises
        (:func:`erti.inference.moves.tempered_wedge.onset_log_q`) instead of the
        matched filter's fixed ``q_k``.
    candidate_floor : float
        Weight of the uniform part of the birth-range distribution (the rest follows
        the matched filter), keeping every range reachable.

    Post-processing (docs/inference.md section 6)
    -----------------------------------------
    min_height_m : float
        Facets shorter than this are removed.
    min_delta_loglik : float
        Facets whose removal lowers the log-likelihood by less than this are removed.
    match_radius_m : float
        A posterior sample's facet in the same wedge within this range of a MAP facet
        counts as the same facet (existence probability, posterior std).
    max_mean_loglik_loss : float
        Facets are reported at their posterior means, unless in their wedge the means fit
        worse than the MAP values by more than this log-likelihood (then the MAP values).
    """

    iterations: int = 3000
    burn_in_fraction: float = 0.5
    chains: int = 2
    levels: int = 2
    move_weights: dict = dataclasses.field(
        default_factory=lambda: {
            "birth_death": 0.2,
            "dilate_erode": 0.15,
            "shift": 0.25,
            "mark": 0.395,
            "ceiling": 0.005,
            "ceiling_joint": 0.0,
            "relocate": 0.0,
            "group_mark": 0.0,
            "turn": 0.0,
            "tempered_wedge": 0.0,
            "twin": 0.0,
        }
    )
    thin: int = 2
    tempering_rungs: int = 1
    anneal_temperature: float = 10.0
    anneal_fraction: float = 0.5
    tempering_max_temperature: float = 10.0
    tempering_swap_every: int = 1

    time_rebin: int = 4
    range_step_m: float | None = None
    min_range_m: float | None = None
    max_range_m: float | None = None
    width_factor: float = 1.0
    irf_fwhm_s: float | None = 1.0e-10
    likelihood: str = "gaussian"
    drop_corrupted_first_wedge: bool = True

    pedestal: bool = True
    late_light: bool = False
    visible_shift: bool = False
    relay_band: bool = True
    relay_band_elevation_deg: float = 18.0
    relay_band_width_deg: float = 4.0
    relay_band_prior_std: float = 1.0
    relay_band_follows_facets: bool = False
    relay_band_gain_prior_std: float = 1.0
    relay_band_gain_positive: bool = False
    occluded_ceiling: bool = False
    occluded_ceiling_prior_mean: float = 0.0
    occluded_ceiling_prior_std: float = 0.5
    interreflection: bool = True
    interreflection_length_m: float = 1.5
    interreflection_prior_std: float = 0.5

    facets_per_wedge: float = 1.0
    area_interaction: float = 2.0
    box_half_range_m: float = 0.4
    hard_core_m: float = 0.4
    soft_core_m: float = 0.0
    soft_core_penalty: float = 0.0
    visible_facets_only: bool = True
    neighbour_range_m: float = 0.4
    log_albedo_mean: float = 0.0
    log_albedo_std: float = 1.5
    log_albedo_step_std: float = 0.5
    log_height_mean: float = 0.0
    log_height_std: float = 1.0
    log_height_step_std: float = 0.3
    orientation_max_rad: float = 1.3
    orientation_std: float = 0.5
    orientation_step_std: float = 0.15
    ceiling_height_shape: float = 4.0
    ceiling_height_scale_m: float = 1.0
    ceiling_albedo_shape: float = 2.0
    ceiling_albedo_scale: float = 1.0

    shift_std_m: float = 0.02
    dilate_offset_m: float = 0.15
    twin_offset_m: float = 0.2
    mark_step_std: float = 0.15
    mark_flip_probability: float = 0.1
    ceiling_step_std: float = 0.004
    turn_step_std: float = 0.3
    tempered_wedge_rungs: int = 8
    tempered_wedge_max_temperature: float = 30.0
    tempered_wedge_steps: int = 2
    tempered_wedge_shift_std_m: float = 0.1
    tempered_wedge_guided: bool = False
    candidate_floor: float = 0.05

    min_height_m: float = 0.1
    min_delta_loglik: float = 2.0
    match_radius_m: float = 0.2
    max_mean_loglik_loss: float = 10.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str = "settings") -> None:
        """Raise :class:`ErtiError` naming the first impossible value."""

        def need(ok: bool, key: str, what: str) -> None:
            if not ok:
                raise ErtiError(
                    f"{source}: {key} must be {what}, got {short_repr(getattr(self, key))}"
                )

        def number(key: str, allow_none: bool = False) -> bool:
            value = getattr(self, key)
            if value is None and allow_none:
                return False
            need(
                not isinstance(value, bool)
                and isinstance(value, (int, float))
                and math.isfinite(value),
                key,
                "a finite number" + (" or null" if allow_none else ""),
            )
            return True

        def integer(key: str, low: int, high: int) -> None:
            value = getattr(self, key)
            need(
                isinstance(value, int) and not isinstance(value, bool) and low <= value <= high,
                key,
                f"an integer in [{low}, {high}]",
            )

        integer("iterations", 2, MAX_ITERATIONS)
        number("burn_in_fraction")
        need(0 <= self.burn_in_fraction < 1, "burn_in_fraction", "in [0, 1)")
        integer("chains", 1, MAX_CHAINS)
        need(self.levels in (1, 2) and not isinstance(self.levels, bool), "levels", "1 or 2")
        integer("thin", 1, max(1, self.iterations))
        integer("time_rebin", 1, 1024)
        if number("range_step_m", allow_none=True):
            need(
                MIN_RANGE_STEP_M <= self.range_step_m <= 1.0,
                "range_step_m",
                f"in [{MIN_RANGE_STEP_M:g}, 1] m or null",
            )
        if number("min_range_m", allow_none=True):
            need(
                0 <= self.min_range_m < MAX_RANGE_M,
                "min_range_m",
                f"in [0, {MAX_RANGE_M:g}) m or null",
            )
        if number("max_range_m", allow_none=True):
            need(
                0 < self.max_range_m <= MAX_RANGE_M,
                "max_range_m",
                f"in (0, {MAX_RANGE_M:g}] m or null",
            )
            if self.min_range_m is not None:
                need(
                    self.max_range_m > self.min_range_m,
                    "max_range_m",
                    f"greater than min_range_m ({self.min_range_m})",
                )
        number("width_factor")
        need(
            0 < self.width_factor <= MAX_WIDTH_FACTOR,
            "width_factor",
            f"in (0, {MAX_WIDTH_FACTOR:g}]",
        )
        if number("irf_fwhm_s", allow_none=True):
            need(0 <= self.irf_fwhm_s <= 1e-8, "irf_fwhm_s", "in [0, 1e-8] s or null")
        integer("tempering_rungs", 1, MAX_RUNGS)
        need(
            isinstance(self.tempering_max_temperature, (int, float))
            and not isinstance(self.tempering_max_temperature, bool)
            and math.isfinite(self.tempering_max_temperature)
            and self.tempering_max_temperature >= 1,
            "tempering_max_temperature",
            "a number >= 1",
        )
        integer("tempering_swap_every", 1, MAX_ITERATIONS)
        integer("tempered_wedge_rungs", 1, 100)
        integer("tempered_wedge_steps", 1, 1000)
        number("tempered_wedge_max_temperature")
        need(self.tempered_wedge_max_temperature > 1, "tempered_wedge_max_temperature", "> 1")
        need(
            isinstance(self.anneal_temperature, (int, float))
            and not isinstance(self.anneal_temperature, bool)
            and math.isfinite(self.anneal_temperature)
            and 1 <= self.anneal_temperature <= MAX_ANNEAL_TEMPERATURE,
            "anneal_temperature",
            f"a number in [1, {MAX_ANNEAL_TEMPERATURE:g}] (1 = no annealing)",
        )
        if number("anneal_fraction"):
            need(0 <= self.anneal_fraction <= 1, "anneal_fraction", "in [0, 1]")
        need(self.likelihood in ("gaussian", "skellam"), "likelihood", "'gaussian' or 'skellam'")
        if number("relay_band_elevation_deg"):
            need(
                0 < self.relay_band_elevation_deg < 90, "relay_band_elevation_deg", "in (0, 90) deg"
            )
        if number("relay_band_width_deg"):
            need(0 < self.relay_band_width_deg <= 45, "relay_band_width_deg", "in (0, 45] deg")
        for key in (
            "drop_corrupted_first_wedge",
            "pedestal",
            "late_light",
            "visible_shift",
            "interreflection",
            "relay_band",
            "relay_band_follows_facets",
            "relay_band_gain_positive",
            "occluded_ceiling",
            "visible_facets_only",
            "tempered_wedge_guided",
        ):
            need(isinstance(getattr(self, key), bool), key, "true or false")
        for key in (
            "facets_per_wedge",
            "box_half_range_m",
            "hard_core_m",
            "neighbour_range_m",
            *MARK_PRIOR_STDS,
            "ceiling_height_shape",
            "ceiling_height_scale_m",
            "ceiling_albedo_shape",
            "ceiling_albedo_scale",
            "shift_std_m",
            "dilate_offset_m",
            "twin_offset_m",
            "mark_step_std",
            "ceiling_step_std",
            "turn_step_std",
            "tempered_wedge_shift_std_m",
            "match_radius_m",
            "max_mean_loglik_loss",
            "interreflection_length_m",
            "interreflection_prior_std",
            "relay_band_prior_std",
            "relay_band_gain_prior_std",
            "occluded_ceiling_prior_std",
        ):
            value = getattr(self, key)
            need(
                isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
                key,
                "a positive number",
            )
        for key in (
            "area_interaction",
            "orientation_max_rad",
            "candidate_floor",
            "min_height_m",
            "min_delta_loglik",
            "log_albedo_mean",
            "log_height_mean",
            "occluded_ceiling_prior_mean",
        ):
            number(key)
        # Lengths counted in range cells: bounded so that the count stays a machine integer.
        for key in (
            "box_half_range_m",
            "hard_core_m",
            "neighbour_range_m",
            "dilate_offset_m",
            "twin_offset_m",
        ):
            need(getattr(self, key) <= 1e3, key, "a positive number at most 1e3 m")
        # The log albedo is drawn and stepped in log space: exp() of a mean beyond +-50 or
        # of a step of std beyond 10 overflows the light (measured: a traceback at 1e9).
        need(abs(self.log_albedo_mean) <= 50, "log_albedo_mean", "within +-50")
        for key in ("log_albedo_std", "log_albedo_step_std", "mark_step_std"):
            need(getattr(self, key) <= 10, key, "a positive number at most 10")
        # The marks' prior stds square into their log density: below ~1e-154 a facet off
        # the mean has log prior -inf (measured: NaN in the chain diagnostics at 1e-300).
        for key in MARK_PRIOR_STDS:
            need(getattr(self, key) >= MIN_PRIOR_STD, key, f"at least {MIN_PRIOR_STD:g}")
        for key, limit in (("soft_core_m", 1e3), ("soft_core_penalty", 1e6)):
            value = getattr(self, key)
            need(
                isinstance(value, (int, float)) and math.isfinite(value) and 0 <= value <= limit,
                key,
                f"a number in [0, {limit:g}]",
            )
        # The marginalised amplitudes are O(1) (relative to the light they scale): a prior
        # std or mean beyond 1e6 underflows 1/std^2 or overflows mean^2/std^2 to NaN, a
        # std below 1e-6 overflows 1/std^2 (measured: a traceback at 1e-300).
        for key in (
            "interreflection_prior_std",
            "relay_band_prior_std",
            "relay_band_gain_prior_std",
            "occluded_ceiling_prior_std",
        ):
            need(
                1 / NUISANCE_PRIOR_LIMIT <= getattr(self, key) <= NUISANCE_PRIOR_LIMIT,
                key,
                "in [1e-6, 1e6]",
            )
        need(
            abs(self.occluded_ceiling_prior_mean) <= NUISANCE_PRIOR_LIMIT,
            "occluded_ceiling_prior_mean",
            "within +-1e6",
        )
        need(self.area_interaction >= 0, "area_interaction", ">= 0")
        need(0 < self.orientation_max_rad < math.pi / 2, "orientation_max_rad", "in (0, pi/2)")
        need(0 < self.candidate_floor <= 1, "candidate_floor", "in (0, 1]")
        need(self.min_height_m >= 0, "min_height_m", ">= 0")
        need(self.min_delta_loglik >= 0, "min_delta_loglik", ">= 0")
        number("mark_flip_probability")
        need(0 <= self.mark_flip_probability <= 1, "mark_flip_probability", "in [0, 1]")
        if not isinstance(self.move_weights, dict):
            raise ErtiError(f"{source}: move_weights must be a mapping")
        from erti.inference.moves import MOVES  # the registry of moves

        allowed = set(MOVES)
        for key, value in self.move_weights.items():
            if key not in allowed:
                raise ErtiError(
                    f"{source}: unknown key move_weights.{key} (allowed: {sorted(allowed)})"
                )
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or not value >= 0
            ):
                raise ErtiError(
                    f"{source}: move_weights.{key} must be a finite number >= 0, "
                    f"got {short_repr(value)}"
                )
        if sum(self.move_weights.values()) <= 0:
            raise ErtiError(f"{source}: move_weights must not all be zero")
        if self.move_weights.get("tempered_wedge", 0) > 0 and self.likelihood != "gaussian":
            raise ErtiError(
                f"{source}: move_weights.tempered_wedge needs likelihood: gaussian (its inner "
                f"steps evaluate it), got {short_repr(self.likelihood)}"
            )

    @property
    def relay_band_params(self) -> tuple[float, float, float] | None:
        """``(elevation_deg, width_deg, prior_std)`` of the relay band as a fixed column, or
        None if off or following the facets (``relay_band_follows_facets``)."""
        if not self.relay_band or self.relay_band_follows_facets:
            return None
        return (self.relay_band_elevation_deg, self.relay_band_width_deg, self.relay_band_prior_std)

    def replace(self, **changes: Any) -> ReconstructionSettings:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, d: Any, source: str = "settings") -> ReconstructionSettings:
        """Settings from a plain mapping; unknown keys and wrong types are errors."""
        if d is None:
            d = {}
        if not isinstance(d, dict):
            raise ErtiError(f"{source}: settings must be a mapping of key: value")
        known = {f.name: f for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        defaults = cls()
        for key, value in d.items():
            if key not in known:
                raise ErtiError(f"{source}: unknown setting {short_repr(key)}")
            default = getattr(defaults, key)
            if key == "move_weights":
                if not isinstance(value, dict):
                    raise ErtiError(f"{source}: move_weights must be a mapping")
                merged = dict(default)
                merged.update(value)
                value = merged
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ErtiError(
                        f"{source}: {key} must be true or false, got {short_repr(value)}"
                    )
            elif isinstance(default, int) and not isinstance(default, bool):
                integral_value = integral(value)
                if integral_value is None:
                    raise ErtiError(f"{source}: {key} must be an integer, got {short_repr(value)}")
                value = integral_value
            elif isinstance(default, float) or (default is None and key != "likelihood"):
                if value is not None and (
                    isinstance(value, bool) or not isinstance(value, (int, float))
                ):
                    raise ErtiError(f"{source}: {key} must be a number, got {short_repr(value)}")
                if value is not None:
                    try:
                        value = float(value)
                    except OverflowError:
                        raise ErtiError(
                            f"{source}: {key} must be a finite number, got {short_repr(value)}"
                        ) from None
            elif isinstance(default, str) and not isinstance(value, str):
                raise ErtiError(f"{source}: {key} must be a string, got {short_repr(value)}")
            kwargs[key] = value
        try:
            settings = dataclasses.replace(defaults, **kwargs) if kwargs else defaults
        except ErtiError as exc:  # raised by __post_init__ with the generic source name
            message = str(exc)
            if message.startswith("settings: "):
                message = message[len("settings: ") :]
            raise ErtiError(f"{source}: {message}") from None
        settings.validate(source)
        return settings

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON/YAML-ready)."""
        return dataclasses.asdict(self)


def load_settings(path: str | os.PathLike, *, preset: str = "default") -> ReconstructionSettings:
    """Read settings from a YAML (``.yaml``/``.yml``) or TOML (``.toml``) file.

    The file's keys change the settings of ``preset`` (:data:`PRESETS`).

    Raises
    ------
    ErtiError
        Missing file, malformed file, unknown key or impossible value.
    """
    from erti.io.files import read_text
    from erti.io.structured import parse_json, parse_toml, parse_yaml

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json", ".toml"):
        raise ErtiError(f"{path}: config must be .yaml, .yml, .json or .toml")
    text = read_text(path, "config file")
    if suffix == ".toml":
        d = parse_toml(text, str(path))
    elif suffix == ".json":
        d = parse_json(text, str(path))
    else:
        d = parse_yaml(text, str(path))
    if d is not None and not isinstance(d, dict):
        raise ErtiError(f"{path}: settings must be a mapping of key: value")
    return preset_settings(preset, d, source=str(path))


def setting_changes(items: list[str], *, source: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` strings (each VALUE a YAML value, so JSON too) as a dict of changes.

    Used by the scripts' ``--set`` options. The changes are checked like a settings
    file's keys (unknown key, wrong type, impossible value).

    Raises
    ------
    ErtiError
        An item without ``=``, a malformed value, or a change the settings refuse.
    """
    from erti.io.structured import parse_yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ErtiError(f"{source} {item!r}: expected KEY=VALUE")
        out[key] = parse_yaml(value, f"{source} {key}")
    ReconstructionSettings.from_mapping(out, source=source)
    return out


#: Named settings (``erti reconstruct --preset NAME``): changes from the defaults.
#: ``default`` is the defaults; ``fast`` runs 500 instead of 3000 moves per wedge per
#: level (both levels kept); their speed and quality are measured in docs/inference.md.
PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "fast": {"iterations": 500},
}


def preset_settings(
    name: str, changes: dict[str, Any] | None = None, *, source: str | None = None
) -> ReconstructionSettings:
    """The settings of preset ``name`` (:data:`PRESETS`), with ``changes`` on top.

    ``source`` names the changes' origin in error messages.

    Raises
    ------
    ErtiError
        Unknown preset, or an impossible change.
    """
    if name not in PRESETS:
        raise ErtiError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    changes = dict(changes or {})
    merged = {**PRESETS[name], **changes}
    if "move_weights" in PRESETS[name] and isinstance(changes.get("move_weights"), dict):
        merged["move_weights"] = {**PRESETS[name]["move_weights"], **changes["move_weights"]}
    return ReconstructionSettings.from_mapping(merged, source=source or f"preset {name}")


def records_per_chain(s: ReconstructionSettings) -> int:
    """Posterior samples each chain records at the last level (independent of the number
    of wedges): ``floor((iterations - burn-in) / thin)``, per wedge of moves."""
    burn = math.floor(s.burn_in_fraction * s.iterations)
    return max(s.iterations - burn, 0) // s.thin
