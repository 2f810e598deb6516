"""Can the data determine the instrument response's width? A profile at the MAP.

The 2020 files carry no instrument response (IRF); erti convolves its transients with a
Gaussian of ``irf_fwhm_s`` (100 ps by default, docs/model.md (M9)). This study asks
whether that width could be estimated from the data instead. After a reconstruction at
the default width it evaluates the fine level's log-likelihood (N.4) of the MAP state
(facets, ceiling; nuisance terms marginalised as in the fit) with Gaussian IRFs of
other widths:

    profile(w) = sum_k log p(y_k | MAP facets, MAP ceiling, IRF = Gaussian(w))

on a grid of FWHMs (40-300 ps in 10 ps steps), and reports the maximising width
(parabola-refined) and the gain over the width used. This is a *conditional* profile:
the facets stay where the fit with 100 ps put them.

It runs on simulations whose IRF is known (the built-in empty room rendered with 100 ps
and with 200 ps, the IRF then removed from the measurement as the 2020 files carry
none) and on the six 30 s files. Prints a Markdown table (docs/model.md quotes it).

Run from the repo root: ``.venv/bin/python studies/irf_identifiability.py`` (about a
minute on 2 cores).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from erti.inference.levels import build_posterior
from erti.inference.posterior import Posterior
from erti.inference.settings import ReconstructionSettings
from erti.inference.state import State
from erti.irf import gaussian_irf

#: Grid of Gaussian IRF widths (FWHM, s) of the profile.
PROFILE_FWHM_S = np.round(np.arange(40e-12, 300.1e-12, 10e-12), 15)

#: Where the estimate comes from (written into the result).
SOURCE = (
    "profile of the fine level's Gaussian log-likelihood over the FWHM of a Gaussian IRF, "
    "at the MAP state (facets and ceiling fixed; erti.inference.irf_profile)"
)


@dataclass(frozen=True)
class IrfProfile:
    """The log-likelihood of the MAP state against the IRF width.

    Attributes
    ----------
    fwhm_s : ndarray of shape (G,)
        The widths evaluated (s), increasing.
    delta_loglik : ndarray of shape (G,)
        Log-likelihood at each width minus that at the width used.
    best_fwhm_s : float
        The maximising width (s), parabola-refined; at a grid end if the maximum is there.
    used_fwhm_s : float
        The width of the fit (s).
    """

    fwhm_s: np.ndarray
    delta_loglik: np.ndarray
    best_fwhm_s: float
    used_fwhm_s: float

    @property
    def best_delta_loglik(self) -> float:
        """Largest log-likelihood gain over the width used (>= 0)."""
        return float(np.max(self.delta_loglik))

    def to_dict(self) -> dict:
        """The JSON object written into ``model.irf_profile``."""
        return {
            "fwhm_s": self.best_fwhm_s,
            "used_fwhm_s": self.used_fwhm_s,
            "delta_loglik": self.best_delta_loglik,
            "grid_fwhm_s": [float(w) for w in self.fwhm_s],
            "grid_delta_loglik": [float(v) for v in self.delta_loglik],
            "source": SOURCE,
        }


def _total_loglik(post: Posterior, state: State) -> float:
    n = state.n
    return float(
        sum(
            post.wedge_loglik(k, state.F[k, : n[k]], state.ceiling_height_m, state.ceiling_albedo)
            for k in range(post.data.num_wedges)
        )
    )


def irf_profile(
    post: Posterior,
    state: State,
    settings: ReconstructionSettings,
    used_fwhm_s: float,
    fwhm_s: np.ndarray = PROFILE_FWHM_S,
) -> IrfProfile:
    """Profile the log-likelihood of ``state`` over the width of a Gaussian IRF.

    Parameters
    ----------
    post : Posterior
        The fine level's posterior (its data's ``irf`` is replaced per width).
    state : State
        The MAP state.
    settings : ReconstructionSettings
        For :func:`erti.inference.levels.build_posterior`.
    used_fwhm_s : float
        The FWHM (s) the fit used (included in the grid).
    fwhm_s : ndarray, optional
        Grid of FWHMs (s).
    """
    widths = np.unique(np.append(np.asarray(fwhm_s, float), float(used_fwhm_s)))
    bw = float(post.data.bin_width_s)
    ll = np.array(
        [
            _total_loglik(
                build_posterior(post.data._replace(irf=gaussian_irf(float(w), bw)), settings),
                state,
            )
            for w in widths
        ]
    )
    delta = ll - ll[int(np.flatnonzero(widths == float(used_fwhm_s))[0])]
    i = int(np.argmax(ll))
    best = float(widths[i])
    if 0 < i < widths.size - 1:  # the parabola through the maximum and its neighbours
        x, y = widths[i - 1 : i + 2], ll[i - 1 : i + 2]
        a, b, _ = np.polyfit(x - x[1], y, 2)
        if a < 0:
            best = float(np.clip(x[1] - b / (2 * a), x[0], x[2]))
    return IrfProfile(widths, delta, best, float(used_fwhm_s))


def main() -> None:
    import dataclasses
    from pathlib import Path

    from erti.inference.assemble import summarise_fine_level
    from erti.inference.levels import ChainJob, prepare_levels, run_chains
    from erti.io.read import read_measurement
    from erti.simulate import Acquisition, load_scene, simulate

    data = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "erti2020"
    s = ReconstructionSettings()
    cases = []
    scene, _ = load_scene("empty_room")
    for true_s in (100e-12, 200e-12):
        meas = simulate(scene, Acquisition(irf_fwhm_s=true_s), rng=3)
        cases.append((f"simulated empty_room, true IRF {1e12 * true_s:.0f} ps", meas))
    for name in ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase"):
        cases.append((f"{name}_30s (IRF unknown)", read_measurement(data / f"{name}_30s.mat")))
    print(
        "| data | profile maximum (ps) | log-likelihood gain over 100 ps | at 60 / 150 / 200 ps |"
    )
    print("|---|---|---|---|")
    for label, meas in cases:
        meas = dataclasses.replace(meas, irf=None)
        prep = prepare_levels(meas, s)
        outs = run_chains(ChainJob(s, prep.levels), 0, num_chains=s.chains)
        fs = summarise_fine_level(prep, outs, s)
        prof = irf_profile(fs.posterior, fs.state, s, float(s.irf_fwhm_s))
        at = {round(1e12 * w): v for w, v in zip(prof.fwhm_s, prof.delta_loglik, strict=True)}
        print(
            f"| {label} | {1e12 * prof.best_fwhm_s:.0f} | {prof.best_delta_loglik:+.1f} | "
            f"{at[60]:+.1f} / {at[150]:+.1f} / {at[200]:+.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
