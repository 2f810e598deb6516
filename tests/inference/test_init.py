"""The level initialisation (:mod:`erti.inference.init`) on rooms with known truth.

The initial ceiling height seeds every chain, and the chains rarely leave the ceiling
they start from (docs/inference.md, section 8.5), so it must be right on any room the
calibration study can draw: low ceilings, and objects nearer than the pedestal's
pre-hidden window. Truth: the room generator's ceiling, the data rendered by the
inference's own model (``erti.calibration.model_measurement``, no pedestal).
"""

from __future__ import annotations

import pytest

from erti.calibration import model_measurement, random_room, room_seeds
from erti.inference.init import prepare_level
from erti.inference.settings import ReconstructionSettings
from erti.simulate import Acquisition

#: Rooms of ``studies/sbc.py --seed 0`` (``erti.calibration.room_seeds(0, i)``).
ROOMS = tuple(range(16)) + (21, 24, 25, 37, 42, 43, 49)


def _room(i: int):
    seeds = room_seeds(0, i)
    scene = random_room(seeds.room)
    meas, _ = model_measurement(scene, Acquisition(), rng=seeds.noise)
    return scene, meas


@pytest.mark.parametrize("room", ROOMS)
def test_initial_ceiling_and_no_invented_pedestal(room):
    """Before the pedestal's fraction was robust to near objects and the ceiling search
    looked at the data's onsets, rooms 3, 13, 21, 24, 25, 37, 42, 43 and 49 started
    0.4-3.2 m from their ceiling."""
    scene, meas = _room(room)
    _, guess = prepare_level(meas, ReconstructionSettings())
    assert guess.ceiling_height_m == pytest.approx(scene.ceiling.height_m, abs=0.03)
    pedestal = guess.nuisance.estimates.get("pedestal")
    assert pedestal is None or pedestal["fraction"] < 0.05
