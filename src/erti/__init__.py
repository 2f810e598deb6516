"""erti: edge-resolved transient imaging.

Seeing around a vertical edge: from time-resolved photon counts taken at the base of a
door frame or wall corner, erti reconstructs a 2.5D map of the hidden room (vertical
planar facets per angular wedge, plus the ceiling) by reversible-jump MCMC on a
closed-form light-transport model (Rapp et al., Nature Communications 11, 5929, 2020).

Frame (every part of erti uses it): origin at the base of the edge; the occluding wall
runs along +x at y = 0; the hidden scene is y > 0; z is up; metres, seconds, radians.
"""

from erti._numba_cache import invalidate_stale_cache as _invalidate_stale_cache
from erti._version import __version__
from erti.errors import ErtiError
from erti.measurement import Measurement, Provenance
from erti.scene import Ceiling, Cylinder, Scene, Wall

__all__ = [
    "Ceiling",
    "Cylinder",
    "ErtiError",
    "Measurement",
    "Provenance",
    "Scene",
    "Wall",
    "__version__",
]

_invalidate_stale_cache()  # before any cached kernel is loaded (docstring of _numba_cache)
