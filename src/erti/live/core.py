"""The live reconstruction: the map grows as the spots arrive.

After spot ``k + 1`` arrives, wedge ``k`` (the difference of spots ``k + 1`` and ``k``)
joins the map. Inference is incremental (docs/live.md):

1. the data preparation adds the new wedge only (:mod:`erti.live.data`);
2. the new wedge starts from its matched-filter facet; the sampler is warm-started
   from the current state and runs ``moves_per_spot`` moves over a **window**: the new
   wedge and the ``window_wedges - 1`` wedges before it (the prior couples adjacent
   wedges), with the ceiling held;
3. every ``refresh_every`` wedges, and whenever the number of wedges doubles (then the
   ceiling and the data scale are refitted first), a **refresh** samples all wedges and
   the ceiling;
4. each wedge keeps the posterior samples of the last run that sampled it, so that
   :meth:`LiveReconstruction.snapshot` reports the batch result's uncertainty fields
   (existence probability, posterior means and standard deviations).

Everything random draws from one generator seeded at construction, and the schedule
depends on the spot count only (never on time), so the same seed and the same spots
give the same snapshots.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from erti.errors import ErtiError
from erti.geometry import facet_endpoints
from erti.inference.assemble import facet_notes
from erti.live import _engine
from erti.live.data import LiveData
from erti.live.settings import LiveSettings
from erti.preprocess import (
    CORRUPTED_FIRST_WEDGE_NEIGHBOURS,
    WedgeSignals,
    detect_corrupted_first_wedge,
)
from erti.reconstruction import CeilingEstimate, FacetEstimate, Reconstruction, WedgeInfo

__all__ = ["LiveReconstruction", "SpotError", "WedgeCertainty"]

_KEYS = ("distance_m", "height_m", "albedo", "orientation_rad")


class SpotError(ErtiError):
    """A spot that cannot be used (wrong length, bad counts, bad dwell or angle)."""


class WedgeCertainty(NamedTuple):
    """How sure the posterior is about one wedge's nearest surface.

    Attributes
    ----------
    occupied_probability : float
        Fraction of the wedge's posterior samples with at least one facet.
    nearest_range_m : float
        Mean range of the nearest facet over the samples that have one (NaN if none).
    nearest_range_std_m : float
        Its standard deviation (NaN with fewer than two such samples).
    """

    occupied_probability: float
    nearest_range_m: float
    nearest_range_std_m: float


def _check_spot(index, histogram, dwell_s, angle, num_bins, previous_angle) -> np.ndarray:
    """The histogram as int64 after validation; raise :class:`SpotError` naming the spot."""
    name = f"spot {index}"
    h = np.asarray(histogram)
    if h.ndim != 1 or h.shape[0] != num_bins:
        raise SpotError(f"{name}: histogram must have {num_bins} bins, got shape {h.shape}")
    if h.dtype.kind == "f":
        if not np.all(np.isfinite(h)):
            raise SpotError(f"{name}: histogram contains NaN or infinite counts")
        if np.any(h != np.round(h)):
            raise SpotError(f"{name}: counts must be whole numbers of photons")
    elif h.dtype.kind not in "iub":
        raise SpotError(f"{name}: counts must be numeric, got dtype {h.dtype}")
    if np.any(h < 0):
        raise SpotError(f"{name}: histogram contains negative counts")
    try:
        dwell = float(dwell_s)
    except (TypeError, ValueError):
        raise SpotError(f"{name}: dwell must be a number of seconds, got {dwell_s!r}") from None
    if not math.isfinite(dwell) or dwell <= 0:
        raise SpotError(f"{name}: dwell must be a positive number of seconds, got {dwell_s!r}")
    if not math.isfinite(angle) or not -math.pi - 1e-9 <= angle <= 1e-9:
        raise SpotError(f"{name}: spot angle must lie in [-pi, 0] rad, got {angle!r}")
    if previous_angle is not None and not angle < previous_angle:
        raise SpotError(
            f"{name}: spot angle {angle:.6f} rad must be below the previous spot's "
            f"{previous_angle:.6f} rad (scan order)"
        )
    return h.astype(np.int64)


class LiveReconstruction:
    """A reconstruction that grows spot by spot.

    Parameters
    ----------
    settings : LiveSettings
    seed : int, Generator or None
        Randomness of every sampler run (``numpy.random.default_rng``).

    Examples
    --------
    >>> live = LiveReconstruction(LiveSettings.from_measurement(meas), seed=0)
    >>> for j in range(meas.num_spots):
    ...     live.add_spot(meas.counts[j], meas.dwell_s, meas.spot_angles_rad[j])
    >>> result = live.snapshot()
    """

    def __init__(self, settings: LiveSettings, *, seed=0) -> None:
        self.settings = settings
        self._seed = seed if isinstance(seed, (int, np.integer)) or seed is None else None
        self._rng = np.random.default_rng(seed)
        s = settings.reconstruction
        self._data = LiveData(
            settings.num_bins, settings.bin_width_s, settings.first_bin_s, settings.irf, s
        )
        self._F = np.zeros((0, 1, 4))
        self._n = np.zeros(0, np.int64)
        self._ceiling = (math.nan, math.nan)
        self._banks: list[list[np.ndarray]] = []
        self._trace_ceiling = np.zeros((0, 2))
        self._trace_lp = np.zeros(0)
        self._trace_n = np.zeros(0)
        self._first = 0
        self._notes: list[str] = []
        self._acceptance: dict[str, list[int]] = {}
        self._busy_s = 0.0
        self._last_update_s = math.nan
        self._refreshes = 0
        self._finished = False
        self._final_from: str | None = None
        self._dirty: set[int] = set()
        self._summary: dict[int, tuple[list[dict], bool]] = {}

    # --- sizes --------------------------------------------------------------------------
    @property
    def num_spots(self) -> int:
        """Spots received."""
        return self._data.num_spots

    @property
    def num_wedges(self) -> int:
        """Wedges formed so far (``num_spots - 1``, or 0)."""
        return self._data.num_wedges

    @property
    def dwell_s(self) -> tuple[float, ...]:
        """Dwell of every spot received (s)."""
        return tuple(self._data.dwell_s)

    @property
    def last_update_s(self) -> float:
        """Wall time of the last :meth:`add_spot` / :meth:`update_last_spot` (s)."""
        return self._last_update_s

    # --- input ----------------------------------------------------------------------------
    def add_spot(
        self, histogram: np.ndarray, dwell_s: float, spot_angle_rad: float | None = None
    ) -> None:
        """Add the next spot's histogram and update the map.

        Parameters
        ----------
        histogram : ndarray of shape (num_bins,)
            Photon counts (whole, non-negative).
        dwell_s : float
            Its acquisition time (s), > 0.
        spot_angle_rad : float, optional
            Floor polar angle of the spot in [-pi, 0], below the previous spot's; default
            ``-j * settings.default_step_rad`` for spot ``j``.

        Raises
        ------
        SpotError
            A bad spot (one line naming it); the reconstruction is left unchanged.
        """
        t0 = time.perf_counter()
        j = self.num_spots
        if spot_angle_rad is None:
            angle = (
                -j * self.settings.default_step_rad
                if j == 0
                else self._data.angles_rad[-1] - self._step_rad()
            )
        else:
            angle = float(spot_angle_rad)
        prev = self._data.angles_rad[-1] if j else None
        h = _check_spot(j, histogram, dwell_s, angle, self.settings.num_bins, prev)
        self._data.add_spot(h, float(dwell_s), angle)
        if self.num_wedges:
            self._new_wedge()
        self._done(t0)

    def update_last_spot(self, histogram: np.ndarray, dwell_s: float) -> None:
        """Replace the last spot by a longer integration at the same place (adaptive dwell).

        ``histogram`` holds all counts of the spot so far (``dwell_s`` in total); the
        newest wedge is sampled again from its current state.
        """
        if self.num_spots == 0:
            raise SpotError("no spot to update yet")
        t0 = time.perf_counter()
        j = self.num_spots - 1
        h = _check_spot(
            j, histogram, dwell_s, self._data.angles_rad[-1], self.settings.num_bins, None
        )
        self._data.replace_last_spot(h, float(dwell_s))
        if self.num_wedges:
            self._window_run(self.num_wedges - 1)
        self._done(t0)

    def finish(self, moves_per_wedge: int | None = None, *, restart: bool = True) -> None:
        """After the last spot: refit the ceiling locally and sample every wedge longer.

        ``moves_per_wedge`` defaults to ``settings.final_moves_per_wedge``. With
        ``restart`` (default), a second run starts afresh from every wedge's
        matched-filter facet (as the batch's initial state) and the map with the higher
        posterior is kept: the warm-started path can keep facets from early, poorly
        informed updates that a fresh chain does not.
        """
        if self.num_wedges == 0:
            return
        t0 = time.perf_counter()
        self._refit(local=True)
        moves = moves_per_wedge or self.settings.final_moves_per_wedge
        warm_lp = self._refresh(moves)
        if restart:
            kept = self._keep()
            for k in range(self._first, self.num_wedges):
                self._seed_wedge(k)
            if self._refresh(moves) < warm_lp:
                self._restore(kept)
                self._final_from = "warm chain"
            else:
                self._final_from = "fresh chain"
        else:
            self._final_from = "warm chain"
        self._finished = True
        self._done(t0)

    def _keep(self) -> tuple:
        return (
            self._F.copy(),
            self._n.copy(),
            self._ceiling,
            [list(b) for b in self._banks],
            self._trace_ceiling,
            self._trace_lp,
            self._trace_n,
        )

    def _restore(self, kept: tuple) -> None:
        F, n, self._ceiling, banks, self._trace_ceiling, self._trace_lp, self._trace_n = kept
        self._F, self._n, self._banks = F, n, banks
        self._dirty.update(range(self.num_wedges))

    def _done(self, t0: float) -> None:
        self._last_update_s = time.perf_counter() - t0
        self._busy_s += self._last_update_s

    def _step_rad(self) -> float:
        a = self._data.angles_rad
        if self.settings.spot_step_rad is None and len(a) >= 2:
            return a[-2] - a[-1]
        return self.settings.default_step_rad

    # --- the update schedule ------------------------------------------------------------
    def _new_wedge(self) -> None:
        d, s = self._data, self.settings
        L = d.num_wedges
        if self._F.shape[0] == 0:
            self._data.refit(0, local=False)  # the first ceiling, data scale and filter
            cap = _engine.make_posterior(d.level(0, 1), s.reconstruction).capacity
            self._F = np.zeros((0, cap, 4))
            self._ceiling = (d.ceiling_height_m, max(d.ceiling_amp / d.gain, 1e-3))
        self._F = np.concatenate([self._F, np.zeros((1,) + self._F.shape[1:])])
        self._n = np.append(self._n, 0)
        self._banks.append([])
        self._seed_wedge(L - 1)
        if (
            L == CORRUPTED_FIRST_WEDGE_NEIGHBOURS + 1
            and s.reconstruction.drop_corrupted_first_wedge
            and self._first == 0
            and self._first_wedge_corrupted()
        ):
            self._first = 1
            self._n[0] = 0
            self._banks[0] = []
            self._dirty.add(1)  # its neighbour left the map
            self._notes.append("first wedge corrupted by the wall edge: spot 0 left out")
        if L > 1 and L & (L - 1) == 0:  # the wedge count doubled
            self._refit(local=L != 8)
            self._refresh(s.refresh_moves_per_wedge)
        elif L % s.refresh_every == 0:
            self._refresh(s.refresh_moves_per_wedge)
        else:
            self._window_run(L - 1)

    def _first_wedge_corrupted(self) -> bool:
        d = self._data
        y = np.array(d.y)
        sig = WedgeSignals(
            y=y,
            variance=np.array(d.var),
            lower=np.zeros(y.shape, np.int64),
            upper=np.zeros(y.shape, np.int64),
            wedge_edges_rad=d.wedge_edges_rad(),
            wedge_index=np.arange(y.shape[0]),
            bin_width_s=d.bin_width_s,
            first_bin_s=d.first_bin_s,
        )
        return detect_corrupted_first_wedge(sig)

    def _seed_wedge(self, k: int) -> None:
        """Start wedge ``k`` from its matched-filter facet (as the batch's initial state)."""
        d = self._data
        r = d.best_range_m[k]
        self._n[k] = 0
        if math.isfinite(r):
            t = float(np.clip(round((r - d.r_min) / d.step_m), 0, d.num_cells - 1))
            albedo = float(np.clip(d.best_amp[k] / d.gain, 0.05, 20.0))
            self._F[k, 0] = [t, math.log(albedo), math.log(0.95 * self._ceiling[0]), 0.0]
            self._n[k] = 1

    def _refit(self, *, local: bool) -> None:
        """Refit the ceiling and data scale; keep the facets' physical albedos."""
        d = self._data
        g0 = d.gain
        d.refit(self._first, local=local)
        scale = g0 / d.gain  # albedos are relative to the gain: a -> a g0 / g1
        self._F[:, :, 1] += math.log(scale)
        self._ceiling = (d.ceiling_height_m, max(d.ceiling_amp / d.gain, 1e-3))
        self._dirty.update(range(d.num_wedges))

    def _window_run(self, k: int) -> None:
        lo = max(self._first, k - self.settings.window_wedges + 1)
        self._run(lo, k + 1, self.settings.moves_per_spot, with_ceiling=False)

    def _refresh(self, moves_per_wedge: int) -> float:
        lo, hi = self._first, self._data.num_wedges
        self._refreshes += 1
        return self._run(lo, hi, moves_per_wedge * (hi - lo), with_ceiling=True)

    def _run(self, lo: int, hi: int, num_moves: int, *, with_ceiling: bool) -> float:
        """Sample wedges ``lo .. hi - 1`` warm; returns the MAP's log posterior."""
        s = self.settings
        post = _engine.make_posterior(self._data.level(lo, hi), s.reconstruction)
        state = _engine.make_state(post, self._F[lo:hi], self._n[lo:hi], *self._ceiling)
        burn = int(s.burn_in_fraction * num_moves)
        thin = max((num_moves - burn) // s.samples_per_run, 1)
        run = _engine.run_moves(
            post,
            state,
            s.reconstruction,
            num_moves,
            self._rng,
            burn_in=burn,
            thin=thin,
            with_ceiling=with_ceiling,
        )
        best = run.map_state
        self._F[lo:hi] = best.F
        self._n[lo:hi] = best.n
        self._ceiling = (float(best.ceiling_height_m), float(best.ceiling_albedo))
        for k in range(lo, hi):
            self._banks[k] = [rows[idx == k - lo] for idx, rows in run.samples]
        self._dirty.update(range(lo, hi))
        if with_ceiling:
            self._trace_ceiling = run.trace_ceiling
            self._trace_lp = run.trace_log_posterior
            self._trace_n = run.trace_num_facets
        for kind, (acc, tot) in run.acceptance.items():
            a = self._acceptance.setdefault(kind, [0, 0])
            a[0] += acc
            a[1] += tot
        return float(post.log_posterior(best))

    # --- output -------------------------------------------------------------------------
    def _ceiling_trace(self, num: int) -> np.ndarray:
        """The last ``num`` ceiling samples (the current ceiling if fewer were recorded)."""
        if len(self._trace_ceiling) >= num:
            return self._trace_ceiling[len(self._trace_ceiling) - num :]
        return np.tile(np.array(self._ceiling), (num, 1))

    def _update_summaries(self) -> None:
        """Post-process and summarise the wedges changed since the last snapshot.

        Each contiguous run of changed wedges is summarised with one neighbour on either
        side as context (the orientation-sign rule looks at adjacent wedges); the other
        wedges keep their cached summaries.
        """
        lo, hi = self._first, self._data.num_wedges
        dirty = sorted(k for k in self._dirty if lo <= k < hi)
        self._dirty.clear()
        groups: list[list[int]] = []
        for k in dirty:
            if groups and k == groups[-1][-1] + 1:
                groups[-1].append(k)
            else:
                groups.append([k])
        for g in groups:
            a, b = max(lo, g[0] - 1), min(hi, g[-1] + 2)
            post = _engine.make_posterior(self._data.level(a, b), self.settings.reconstruction)
            state = _engine.make_state(post, self._F[a:b], self._n[a:b], *self._ceiling)
            num = min(len(self._banks[k]) for k in range(a, b))
            samples = []
            for i in range(num):
                rows = [self._banks[k][len(self._banks[k]) - num + i] for k in range(a, b)]
                idx = np.concatenate([np.full(r.shape[0], j) for j, r in enumerate(rows)])
                samples.append((idx.astype(np.int64), np.concatenate(rows).reshape(-1, 4)))
            _, stats, fallback = _engine.summarise(
                post, state, samples, self._ceiling_trace(num), self.settings.reconstruction
            )
            for k in g:
                self._summary[k] = (
                    [f for f in stats if f["wedge"] == k - a],
                    (k - a) in fallback,
                )

    def wedge_certainty(self, k: int | None = None) -> WedgeCertainty:
        """Posterior certainty of wedge ``k``'s nearest surface (default: the newest)."""
        if self.num_wedges == 0:
            raise ErtiError("no wedge yet: the first wedge needs two spots")
        k = self.num_wedges - 1 if k is None else int(k)
        bank = self._banks[k]
        nearest = np.array([rows[:, 0].min() for rows in bank if rows.shape[0]])
        d = self._data
        occupied = nearest.size / len(bank) if bank else 0.0
        r = d.r_min + d.step_m * nearest
        mean = float(r.mean()) if r.size else math.nan
        std = float(r.std(ddof=1)) if r.size >= 2 else math.nan
        return WedgeCertainty(occupied, mean, std)

    def pending_wedges_rad(self) -> np.ndarray:
        """ndarray of shape (m, 2): azimuth bounds of the wedges still to come (if the
        scan's spot count is known; extrapolated with the last angular step)."""
        N = self.settings.num_spots
        j = self.num_spots
        if N is None or j >= N or j == 0:
            return np.zeros((0, 2))
        step = self._step_rad()
        top = self._data.angles_rad[-1] + math.pi
        hi = top - step * np.arange(N - j)
        lo = hi - step
        return np.clip(np.stack([lo, hi], axis=1), 0.0, math.pi)

    def snapshot(self) -> Reconstruction:
        """The current map as a full :class:`~erti.reconstruction.Reconstruction`.

        Same JSON form and uncertainty fields as the batch result; the live state is in
        ``diagnostics["live"]`` (spots received and expected, the wedges still to come,
        per-spot dwell, the last update's time).
        """
        d, s = self._data, self.settings
        lo, hi = self._first, d.num_wedges
        live = {
            "spots_received": self.num_spots,
            "spots_expected": s.num_spots,
            "dwell_s": [float(x) for x in d.dwell_s],
            "total_dwell_s": float(sum(d.dwell_s)),
            "pending_wedges_rad": self.pending_wedges_rad().tolist(),
            "last_update_s": None if math.isnan(self._last_update_s) else self._last_update_s,
            "refreshes": self._refreshes,
            "finished": self._finished,
            "final_map_from": self._final_from,
        }
        settings = s.reconstruction.to_dict()
        settings["seed"] = self._seed
        settings["live"] = {
            "window_wedges": s.window_wedges,
            "moves_per_spot": s.moves_per_spot,
            "refresh_every": s.refresh_every,
            "refresh_moves_per_wedge": s.refresh_moves_per_wedge,
            "final_moves_per_wedge": s.final_moves_per_wedge,
            "samples_per_run": s.samples_per_run,
        }
        if hi - lo <= 0:
            return Reconstruction(
                input=s.source,
                wedges=(),
                ceiling=None,
                facets=(),
                runtime_s=self._busy_s,
                settings=settings,
                model={},
                diagnostics={"notes": list(self._notes), "live": live},
            )
        self._update_summaries()
        notes = list(self._notes) + [
            f"wedge {k}: posterior means did not fit, MAP values reported"
            for k in range(lo, hi)
            if self._summary[k][1]
        ]
        edges = d.wedge_edges_rad()
        wedges = tuple(WedgeInfo(k, float(edges[k, 0]), float(edges[k, 1])) for k in range(lo, hi))
        facets = []
        for k in range(lo, hi):
            for f in self._summary[k][0]:
                dist, height, albedo, phi = (float(x) for x in f["mean"])
                height = min(height, float(self._ceiling[0]))
                p0, p1 = facet_endpoints(dist, phi, float(edges[k, 0]), float(edges[k, 1]))
                facets.append(
                    FacetEstimate(
                        wedge=k,
                        distance_m=dist,
                        height_m=height,
                        albedo=albedo,
                        orientation_rad=phi,
                        p0=(float(p0[0]), float(p0[1])),
                        p1=(float(p1[0]), float(p1[1])),
                        existence_probability=float(f["existence"]),
                        std={key: float(v) for key, v in zip(_KEYS, f["std"], strict=True)},
                        map={key: float(v) for key, v in zip(_KEYS, f["map"], strict=True)},
                        diagnostics={"light": f["light"]},
                    )
                )
        notes += facet_notes(facets)
        trace_ceiling = self._ceiling_trace(self.settings.samples_per_run)
        tc = np.asarray(trace_ceiling)
        ceiling = CeilingEstimate(
            height_m=float(self._ceiling[0]),
            albedo=float(self._ceiling[1]),
            height_std_m=float(tc[:, 0].std()),
            albedo_std=float(tc[:, 1].std()),
        )
        r = s.reconstruction
        model = {
            "gain": float(d.gain),
            "bin_width_s": float(d.bin_width_s),
            "first_bin_s": float(d.first_bin_s),
            "time_rebin": int(r.time_rebin),
            "width_factor": float(r.width_factor),
            "irf_fwhm_s": r.irf_fwhm_s if s.irf is None and r.irf_fwhm_s else None,
            "irf_from_measurement": s.irf is not None,
            "min_range_m": float(d.r_min),
            "range_step_m": float(d.step_m),
            "likelihood": r.likelihood,
            "spots_left_out": [0] if self._first else [],
            "reference_dwell_s": float(d.reference_dwell_s),
        }
        diagnostics = {
            "rhat": {
                "num_facets": _engine.split_rhat([self._trace_n]),
                "ceiling_height_m": _engine.split_rhat([self._trace_ceiling[:, 0]]),
                "log_posterior": _engine.split_rhat([self._trace_lp]),
            },
            "acceptance": {k: (a / t if t else 0.0) for k, (a, t) in self._acceptance.items()},
            "num_samples": int(min(len(self._banks[k]) for k in range(lo, hi))),
            "notes": notes,
            "live": live,
        }
        return Reconstruction(
            input=s.source,
            wedges=wedges,
            ceiling=ceiling,
            facets=tuple(facets),
            runtime_s=float(self._busy_s),
            settings=settings,
            model=model,
            diagnostics=diagnostics,
        )
