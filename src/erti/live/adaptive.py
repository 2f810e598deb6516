"""Adaptive dwell: integrate at a spot only while its new wedge is still uncertain.

**Stopping rule.** After every ``step_s`` of integration at spot ``j + 1`` the live
reconstruction samples the new wedge ``j`` again and the spot stops when the posterior
is sure about the wedge's *nearest surface* -- the quantity a map of free space needs
and the one the accuracy measures score:

* **occupied and located**: at least ``min_probability`` of the wedge's posterior
  samples hold a facet, and the nearest facet's range has a posterior standard
  deviation of at most ``max_range_std_m``; or
* **empty**: at most ``1 - min_probability`` of the samples hold a facet;

or when ``max_dwell_s`` is reached. The first spot (which forms no wedge alone) takes
``first_dwell_s``.

Replaying a measurement with the rule uses binomial thinning
(:mod:`erti.live.thinning`): each spot's histogram is thinned to the nested ladder
``step_s, 2 step_s, ..., max_dwell_s``, an exact sample of what the detector would have
counted after each step of one integration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from erti.errors import ErtiError
from erti.live.core import LiveReconstruction, WedgeCertainty
from erti.live.thinning import dwell_ladder
from erti.measurement import Measurement

__all__ = ["MAX_CHECKS_PER_SPOT", "AdaptivePolicy", "is_sure", "replay_adaptive"]

#: Most checks of the stopping rule per spot (``step_s >= max_dwell_s / this``).
MAX_CHECKS_PER_SPOT = 1000


@dataclass(frozen=True)
class AdaptivePolicy:
    """The adaptive-dwell stopping rule (see the module docstring).

    Attributes
    ----------
    max_dwell_s : float
        Longest integration per spot (s).
    step_s : float
        Integration between two checks (s); also the shortest dwell; in
        ``[max_dwell_s / MAX_CHECKS_PER_SPOT, max_dwell_s]``.
    first_dwell_s : float or None
        Dwell of the first spot (s); default ``max_dwell_s / 2``.
    min_probability : float
        Posterior probability needed to call a wedge occupied (or, from the other side,
        empty).
    max_range_std_m : float
        Posterior std of the nearest facet's range below which it counts as located (m).
    """

    max_dwell_s: float = 60.0
    step_s: float = 5.0
    first_dwell_s: float | None = None
    min_probability: float = 0.9
    max_range_std_m: float = 0.01

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_dwell_s) and self.max_dwell_s > 0):
            raise ErtiError(f"max dwell must be positive, got {self.max_dwell_s}")
        lo = self.max_dwell_s / MAX_CHECKS_PER_SPOT  # each check samples the wedge again
        if not lo <= self.step_s <= self.max_dwell_s:
            raise ErtiError(
                f"dwell step must lie in [{lo:g}, {self.max_dwell_s:g}] s (at most "
                f"{MAX_CHECKS_PER_SPOT} checks per spot), got {self.step_s}"
            )
        if self.first_dwell_s is not None and not 0 < self.first_dwell_s <= self.max_dwell_s:
            raise ErtiError(f"first dwell must lie in (0, {self.max_dwell_s}] s")
        if not 0.5 < self.min_probability < 1:
            raise ErtiError(f"min_probability must lie in (0.5, 1), got {self.min_probability}")
        if not self.max_range_std_m > 0:
            raise ErtiError("max_range_std_m must be positive")

    def ladder_s(self) -> np.ndarray:
        """The checked dwells ``step_s, 2 step_s, ..., max_dwell_s`` (s)."""
        num = int(math.ceil(self.max_dwell_s / self.step_s - 1e-9))
        return np.minimum(self.step_s * np.arange(1, num + 1), self.max_dwell_s)

    @property
    def first_s(self) -> float:
        """Dwell of the first spot (s)."""
        return self.first_dwell_s if self.first_dwell_s is not None else self.max_dwell_s / 2


def is_sure(c: WedgeCertainty, policy: AdaptivePolicy) -> bool:
    """Whether the stopping rule stops on this wedge's certainty."""
    if c.occupied_probability <= 1.0 - policy.min_probability:
        return True
    return (
        c.occupied_probability >= policy.min_probability
        and math.isfinite(c.nearest_range_std_m)
        and c.nearest_range_std_m <= policy.max_range_std_m
    )


def replay_adaptive(
    meas: Measurement,
    live: LiveReconstruction,
    policy: AdaptivePolicy,
    rng=None,
    *,
    on_spot: Callable[[int], None] | None = None,
) -> list[float]:
    """Replay ``meas`` into ``live`` with adaptive dwell per spot (thinned counts).

    Parameters
    ----------
    meas : Measurement
        Measured at a dwell of at least ``policy.max_dwell_s``.
    live : LiveReconstruction
        Receives the spots (empty at the start).
    policy : AdaptivePolicy
    rng : Generator, int or None
        Randomness of the thinning.
    on_spot : callable, optional
        Called with the spot index after each spot's last update.

    Returns
    -------
    list of float
        The dwell chosen for each spot (s).
    """
    if policy.max_dwell_s > meas.dwell_s * (1 + 1e-12):
        raise ErtiError(
            f"max dwell {policy.max_dwell_s:g} s exceeds the measurement's dwell "
            f"{meas.dwell_s:g} s: thinning can only shorten it"
        )
    rng = np.random.default_rng(rng)
    ladder = policy.ladder_s()
    chosen = []
    for j in range(meas.num_spots):
        angle = float(meas.spot_angles_rad[j])
        if j == 0:
            counts = dwell_ladder(meas.counts[0], meas.dwell_s, [policy.first_s], rng)[0]
            live.add_spot(counts, policy.first_s, angle)
            chosen.append(policy.first_s)
        else:
            hist = dwell_ladder(meas.counts[j], meas.dwell_s, ladder, rng)
            live.add_spot(hist[0], ladder[0], angle)
            i = 0
            while i + 1 < ladder.size and not is_sure(live.wedge_certainty(), policy):
                i += 1
                live.update_last_spot(hist[i], ladder[i])
            chosen.append(float(ladder[i]))
        if on_spot is not None:
            on_spot(j)
    return chosen
