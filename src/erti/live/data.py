"""Incremental data preparation: what the sampler needs, updated one spot at a time.

The batch initialisation (:mod:`erti.inference.init`, docs/inference.md section 1) prepares
every wedge at once. Here the same quantities grow with the spots:

* each spot's histogram is time-rebinned once, when it arrives;
* **rate-normalised differences**: with dwell ``tau_j`` per spot and a reference dwell
  ``tau_ref`` (the first spot's),
  ``y_k = tau_ref (m_{k+1} / tau_{k+1} - m_k / tau_k)`` with variance
  ``tau_ref^2 (m_{k+1} / tau_{k+1}^2 + m_k / tau_k^2)`` (Poisson counts), floored at
  ``(tau_ref / max(tau_k, tau_{k+1}))^2``. With equal dwells this is exactly the batch
  ``y_k = m_{k+1} - m_k``, variance ``max(m_{k+1} + m_k, 1)``;
* the **gate** (bins where all spots so far hold more than 0.1 % of the median positive
  bin total) is updated with every spot; the **range grid** is fixed from the first two
  spots' gate (or the settings' ``min_range_m``/``max_range_m``), so that facet range
  cells keep their meaning as spots arrive;
* the **nuisance terms** of the likelihood (:mod:`erti.inference.nuisance`: the
  pedestal, ...) are estimated as the batch does, on the wedges of each sampler run;
* the **matched filter** (candidate ranges and the best single facet) is computed for
  the new wedge only, with wall templates cached per model half-angle and ceiling height;
* the **ceiling** (height by the batch's "best wall + ceiling" score, a grid search) and
  the **data scale** ``gain`` (median best-facet amplitude over strong wedges) are refitted
  only when :meth:`LiveData.refit` is called (the live reconstruction does it when the
  number of wedges doubles), since the ceiling search costs about as much as a spot's
  whole sampling budget.
"""

from __future__ import annotations

import math

import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.forward import gaussian_irf, wedge_transient
from erti.irf import rebin_irf
from erti.live import _engine

__all__ = ["LiveData"]

_HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S
_STRONG_SCORE = 5.0  # matched-filter SNR above which a wedge has a facet (as init.py)


class LiveData:
    """The growing data of a live scan (mutable; owned by one live reconstruction).

    Parameters
    ----------
    num_bins : int
        Histogram bins per spot (before time rebinning).
    bin_width_s, first_bin_s : float
        Histogram time axis.
    irf : ndarray of shape (n,) or None
        Instrument response at ``bin_width_s`` (odd length), or None (then the
        settings' Gaussian ``irf_fwhm_s``).
    settings : ReconstructionSettings
    """

    def __init__(self, num_bins, bin_width_s, first_bin_s, irf, settings) -> None:
        s = settings
        self.settings = s
        self.raw_num_bins = int(num_bins)
        self.factor = int(s.time_rebin)
        T = self.raw_num_bins // self.factor
        if T < 2:
            raise ErtiError(f"{num_bins} bins cannot be rebinned by {self.factor}")
        self.num_bins = T
        self.bin_width_s = float(bin_width_s) * self.factor
        self.first_bin_s = float(first_bin_s)
        if irf is not None:
            self.irf = np.ascontiguousarray(
                rebin_irf(irf, self.factor) if self.factor > 1 else irf, dtype=float
            )
        elif s.irf_fwhm_s:
            self.irf = gaussian_irf(s.irf_fwhm_s, self.bin_width_s)
        else:
            self.irf = np.zeros(0)
        edges = self.first_bin_s + self.bin_width_s * np.arange(T + 1)
        self.centres_m = 0.25 * SPEED_OF_LIGHT_M_PER_S * (edges[:-1] + edges[1:])
        self.counts: list[np.ndarray] = []  # rebinned, per spot
        self.dwell_s: list[float] = []
        self.angles_rad: list[float] = []
        self.total = np.zeros(T, np.int64)
        self.gate = np.zeros(T, bool)
        # per wedge
        self.y: list[np.ndarray] = []
        self.var: list[np.ndarray] = []
        self.log_candidates: list[np.ndarray] = []
        self.best_range_m: list[float] = []
        self.best_amp: list[float] = []
        # fixed at the first wedge
        self.r_min = self.r_max = self.step_m = math.nan
        self.num_cells = 0
        self.score_r = np.zeros(0)
        self.j_of_cell = np.zeros(0, np.int64)
        # refitted
        self.ceiling_height_m = math.nan
        self.ceiling_amp = 0.0
        self.gain = 1.0
        self._templates: dict[tuple[float, float], np.ndarray] = {}
        self._ceiling_unit: dict[tuple[float, float], np.ndarray] = {}

    # --- sizes ------------------------------------------------------------------------
    @property
    def num_spots(self) -> int:
        """Spots received."""
        return len(self.counts)

    @property
    def num_wedges(self) -> int:
        """Wedges formed (one per pair of adjacent spots)."""
        return len(self.y)

    @property
    def reference_dwell_s(self) -> float:
        """``tau_ref``: the first spot's dwell."""
        return self.dwell_s[0]

    def wedge_edges_rad(self) -> np.ndarray:
        """ndarray of shape (num_wedges, 2): ``[theta_min, theta_max]`` per wedge."""
        a = np.asarray(self.angles_rad) + np.pi
        return np.stack([a[1:], a[:-1]], axis=1)

    def half_angles_rad(self) -> np.ndarray:
        """Model half-angle per wedge (geometric half-width times ``width_factor``)."""
        e = self.wedge_edges_rad()
        return 0.5 * (e[:, 1] - e[:, 0]) * self.settings.width_factor

    # --- adding spots -----------------------------------------------------------------
    def add_spot(self, histogram: np.ndarray, dwell_s: float, angle_rad: float) -> None:
        """Append a validated spot (raw bins); forms the new wedge if there are two."""
        c = histogram[: self.num_bins * self.factor].reshape(self.num_bins, self.factor)
        self.counts.append(c.sum(axis=1).astype(np.int64))
        self.dwell_s.append(float(dwell_s))
        self.angles_rad.append(float(angle_rad))
        self.total += self.counts[-1]
        self._update_gate()
        if self.num_spots >= 2:
            if self.num_wedges == 0:
                self._fix_range_grid()
            y, v = self._difference(self.num_spots - 2)
            self.y.append(y)
            self.var.append(v)
            self.log_candidates.append(np.zeros(0))
            self.best_range_m.append(math.nan)
            self.best_amp.append(0.0)
            if math.isfinite(self.ceiling_height_m):
                self._matched_filter(self.num_wedges - 1)

    def replace_last_spot(self, histogram: np.ndarray, dwell_s: float) -> None:
        """Replace the last spot by a longer (or shorter) integration at the same place."""
        self.total -= self.counts[-1]
        c = histogram[: self.num_bins * self.factor].reshape(self.num_bins, self.factor)
        self.counts[-1] = c.sum(axis=1).astype(np.int64)
        self.dwell_s[-1] = float(dwell_s)
        self.total += self.counts[-1]
        self._update_gate()
        if self.num_wedges:
            k = self.num_wedges - 1
            self.y[k], self.var[k] = self._difference(k)
            if math.isfinite(self.ceiling_height_m):
                self._matched_filter(k)

    def _difference(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Rate-normalised difference of spots ``k + 1`` and ``k`` and its variance."""
        ref = self.reference_dwell_s
        lo, hi = self.counts[k], self.counts[k + 1]
        t_lo, t_hi = self.dwell_s[k], self.dwell_s[k + 1]
        a_lo, a_hi = ref / t_lo, ref / t_hi  # both exactly 1 with equal dwells
        y = a_hi * hi - a_lo * lo
        var = a_hi * a_hi * hi + a_lo * a_lo * lo
        floor = (ref / max(t_lo, t_hi)) ** 2
        return y, np.maximum(var, floor)

    def _update_gate(self) -> None:
        positive = self.total[self.total > 0]
        if positive.size == 0:
            self.gate = self.total > 0
        else:
            self.gate = self.total > 1e-3 * float(np.median(positive))

    def _fix_range_grid(self) -> None:
        s = self.settings
        idx = np.flatnonzero(self.gate)
        if idx.size == 0:
            raise ErtiError("the first two spots hold no photons: no detector gate to use")
        lo, hi = self.centres_m[idx[0]], self.centres_m[idx[-1]]
        self.step_m = s.range_step_m or _HALF_C * self.bin_width_s / self.factor
        self.r_min = s.min_range_m if s.min_range_m is not None else max(0.05, lo)
        self.r_max = s.max_range_m if s.max_range_m is not None else hi
        if not self.r_max > self.r_min:
            raise ErtiError(
                f"range window is empty: min {self.r_min:.3f} m, max {self.r_max:.3f} m"
            )
        self.num_cells = int(math.floor((self.r_max - self.r_min) / self.step_m)) + 1
        in_window = (self.centres_m >= self.r_min) & (self.centres_m <= self.r_max)
        self.score_r = self.centres_m[in_window]
        cell_r = self.r_min + self.step_m * np.arange(self.num_cells)
        self.j_of_cell = np.clip(np.searchsorted(self.score_r, cell_r), 0, self.score_r.size - 1)

    # --- arrays for the sampler -----------------------------------------------------
    def inv_var(self, k: int) -> np.ndarray:
        """Inverse variance of wedge ``k``, zero outside the current gate."""
        return np.where(self.gate, 1.0 / self.var[k], 0.0)

    def nuisance(self, lo: int, hi: int) -> dict:
        """Nuisance fields of wedges ``lo .. hi - 1`` (see :func:`_engine.nuisance_fields`),
        estimated from these wedges' spots (rate-normalised to the reference dwell)."""
        ref = self.reference_dwell_s
        counts = np.array([self.counts[j] * (ref / self.dwell_s[j]) for j in range(lo, hi + 1)])
        y = np.ascontiguousarray([self.y[k] for k in range(lo, hi)], dtype=float)
        w = np.ascontiguousarray([self.inv_var(k) for k in range(lo, hi)], dtype=float)
        return _engine.nuisance_fields(
            counts, y, w, self.gate, self.centres_m, self.bin_width_s, self.irf, self.settings
        )

    def level(self, lo: int, hi: int):
        """:class:`LevelData` of wedges ``lo .. hi - 1`` (their global indices kept)."""
        idx = np.arange(lo, hi)
        edges = self.wedge_edges_rad()[lo:hi]
        half = 0.5 * (edges[:, 1] - edges[:, 0]) * self.settings.width_factor
        lower = np.array([self.counts[k] for k in idx], np.int64)
        upper = np.array([self.counts[k + 1] for k in idx], np.int64)
        nuis = self.nuisance(lo, hi)
        nuis.pop("fixed")
        nuis.update(
            _engine.relay_band_fields(
                self.settings, self.centres_m, self.irf, nuis["tail_efficiency"], self.gain, half
            )
        )
        return _engine.level_data(
            **nuis,
            y=np.ascontiguousarray([self.y[k] for k in idx], dtype=float),
            inv_var=np.ascontiguousarray([self.inv_var(k) for k in idx], dtype=float),
            lower=lower,
            upper=upper,
            wedge_edges_rad=np.ascontiguousarray(edges),
            wedge_index=idx,
            model_half_angle_rad=np.ascontiguousarray(half),
            bisectors_rad=np.ascontiguousarray(0.5 * (edges[:, 0] + edges[:, 1])),
            first_bin_s=self.first_bin_s,
            bin_width_s=self.bin_width_s,
            irf=self.irf,
            gain=float(self.gain),
            min_range_m=float(self.r_min),
            range_step_m=float(self.step_m),
            num_cells=int(self.num_cells),
            log_candidates=np.ascontiguousarray([self.log_candidates[k] for k in idx]),
        )

    # --- ceiling, data scale, matched filter ------------------------------------------
    def refit(self, lo: int, *, local: bool) -> None:
        """Refit the ceiling and the data scale from wedges ``lo ..`` and redo every
        wedge's matched filter.

        ``local=True`` searches heights within 0.1 m of the current ceiling only
        (0.02 m steps); otherwise a 0.15 m grid over the gate, then 0.02 m about the best
        (as the batch initialisation).
        """
        hi = self.num_wedges
        fixed = self.nuisance(lo, hi)["fixed"]
        y = np.array(self.y[lo:hi]) - fixed  # as the batch: nuisance prior means removed
        w = np.array([self.inv_var(k) for k in range(lo, hi)])
        half = self.half_angles_rad()[lo:hi]
        g_ref = float(np.median(half))
        gate_idx = np.flatnonzero(self.gate)
        ranges = self.centres_m[gate_idx[0] : gate_idx[-1] : 3]
        ranges = ranges[(ranges >= self.r_min) & (ranges <= self.r_max)]
        z_lo, z_hi = max(1.2, self.r_min + 0.2), max(min(6.0, self.r_max - 0.3), 1.5)

        def score(z: float) -> tuple[float, float]:
            return _engine.ceiling_fit_score(
                y, w, g_ref, self.first_bin_s, self.bin_width_s, self.irf, ranges, z
            )

        if local and math.isfinite(self.ceiling_height_m):
            z0 = self.ceiling_height_m
            grid = np.arange(max(z_lo, z0 - 0.1), min(z_hi, z0 + 0.1) + 1e-9, 0.02)
        else:
            coarse = np.arange(z_lo, z_hi + 1e-9, 0.15)
            z0 = float(coarse[int(np.argmax([score(z)[0] for z in coarse]))])
            grid = np.arange(max(z_lo, z0 - 0.12), min(z_hi, z0 + 0.12) + 1e-9, 0.02)
        results = [score(z) for z in grid]
        j = int(np.argmax([r[0] for r in results]))
        self.ceiling_height_m = float(grid[j])
        self.ceiling_amp = max(results[j][1], 0.0)
        for k in range(self.num_wedges):
            self._matched_filter(k, fixed[k - lo] if k >= lo else None)
        strong = [self.best_amp[k] for k in range(lo, hi) if math.isfinite(self.best_range_m[k])]
        gain = float(np.median(strong)) if strong else 1.0
        self.gain = gain if gain > 0 else 1.0

    def _wall_templates(self, half: float) -> np.ndarray:
        key = (round(half, 12), self.ceiling_height_m)
        if key not in self._templates:
            if len(self._templates) > 8:
                self._templates.clear()
            self._templates[key] = _engine.wall_templates(
                self.score_r,
                0.95 * self.ceiling_height_m,
                half,
                self.first_bin_s,
                self.bin_width_s,
                self.num_bins,
                self.irf,
            )
        return self._templates[key]

    def _ceiling_response(self, half: float) -> np.ndarray:
        key = (round(half, 12), self.ceiling_height_m)
        if key not in self._ceiling_unit:
            if len(self._ceiling_unit) > 8:
                self._ceiling_unit.clear()
            self._ceiling_unit[key] = wedge_transient(
                np.zeros((0, 4)),
                (self.ceiling_height_m, 1.0),
                half,
                self.first_bin_s,
                self.bin_width_s,
                self.num_bins,
                self.irf if self.irf.size else None,
            )
        return self._ceiling_unit[key]

    def _matched_filter(self, k: int, fixed: np.ndarray | None = None) -> None:
        """Candidate-range distribution and best single facet of wedge ``k``.

        The score of range ``r`` is the whitened correlation
        ``<f_r, y_k - c_k>_w / sqrt(<f_r, f_r>_w)`` of the data, ceiling removed, with a
        unit wall's response ``f_r`` (docs/inference.md, section 1); the birth distribution is
        the squared positive score on the range cells mixed with a uniform floor. As in
        the batch, the nuisance terms' prior means (``fixed``, shape (T,); estimated from
        this wedge alone if not given) are removed from the data first.
        """
        if fixed is None:
            fixed = self.nuisance(k, k + 1)["fixed"][0]
        s = self.settings
        half = float(self.half_angles_rad()[k])
        Tm = self._wall_templates(half)
        w = self.inv_var(k)
        resid = self.y[k] - fixed - self.ceiling_amp * self._ceiling_response(half)
        num = Tm @ (resid * w)
        den = (Tm * Tm) @ w
        ok = den > 0
        scores = np.zeros(Tm.shape[0])
        amps = np.zeros(Tm.shape[0])
        scores[ok] = num[ok] / np.sqrt(den[ok])
        amps[ok] = num[ok] / den[ok]
        j = int(np.argmax(scores))
        strong = scores[j] > _STRONG_SCORE
        self.best_range_m[k] = float(self.score_r[j]) if strong else math.nan
        self.best_amp[k] = float(amps[j])
        G = self.num_cells
        q = np.maximum(scores, 0.0)[self.j_of_cell] ** 2
        total = q.sum()
        q = q / total if total > 0 else np.full(G, 1.0 / G)
        q = (1.0 - s.candidate_floor) * q + s.candidate_floor / G
        self.log_candidates[k] = np.log(q / q.sum())
