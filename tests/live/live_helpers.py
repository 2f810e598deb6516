"""Helpers of the live tests: a small simulated room and a small live budget."""

from __future__ import annotations

from erti.live import LiveSettings
from erti.scene import Scene
from erti.simulate import Acquisition, simulate


def box_scene() -> Scene:
    """A 2.2 m x 1.2 m box with a 1.8 m ceiling."""
    return Scene.from_dict(
        {
            "name": "box",
            "walls": [
                {"p0": [-1.0, 0.0], "p1": [-1.0, 1.2], "height_m": 1.8},
                {"p0": [-1.0, 1.2], "p1": [1.2, 1.2], "height_m": 1.8},
                {"p0": [1.2, 1.2], "p1": [1.2, 0.0], "height_m": 1.8},
            ],
            "ceiling": {"height_m": 1.8, "albedo": 1.0},
        }
    )


def box_measurement_9():
    """9 spots, 1100 bins of the box (seeded)."""
    return simulate(box_scene(), Acquisition(num_spots=9, num_bins=1100), rng=0)


def small_settings(meas, **changes) -> LiveSettings:
    """A budget small enough for unit tests."""
    base = {
        "moves_per_spot": 400,
        "refresh_every": 4,
        "refresh_moves_per_wedge": 40,
        "final_moves_per_wedge": 100,
        "samples_per_run": 20,
    }
    base.update(changes)
    return LiveSettings.from_measurement(meas, **base)
