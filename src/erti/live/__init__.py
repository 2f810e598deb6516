"""Live reconstruction: the map grows as the spots arrive (docs/live.md).

* :class:`LiveReconstruction` -- add spots one by one, take a snapshot at any time;
* :class:`LiveSettings` -- the instrument, the scan and the per-spot budget;
* :mod:`erti.live.spotfile` -- the per-spot file format of ``erti live --watch``;
* :mod:`erti.live.thinning` -- binomial thinning: a shorter dwell from a longer one;
* :mod:`erti.live.adaptive` -- the adaptive-dwell stopping rule.
"""

from erti.live.core import LiveReconstruction, SpotError, WedgeCertainty
from erti.live.settings import LiveSettings

__all__ = ["LiveReconstruction", "LiveSettings", "SpotError", "WedgeCertainty"]
