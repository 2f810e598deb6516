"""A ceiling is reported only where the data hold its light (docs/inference.md, section 6);
the library call checks the memory budget.

An empty scene (nothing hidden, no ceiling) used to come out with a ceiling at an
arbitrary height; a room with a ceiling must keep it. The support is the log-likelihood
the ceiling's light adds to the MAP state, compared with ``min_delta_loglik`` as for
facets.
"""

from __future__ import annotations

import dataclasses

from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.plotting.scene3d import plot_scene_3d
from erti.scene import Scene
from erti.simulate import load_scene, simulate

SETTINGS = ReconstructionSettings(iterations=200, chains=1)


def test_empty_scene_has_no_ceiling_and_a_room_keeps_its_own():
    _, acq = load_scene("empty_room")
    empty = simulate(Scene(name="nothing"), acq, rng=1)
    res = reconstruct(empty, SETTINGS, seed=0)
    assert res.diagnostics["ceiling_detected"] is False
    assert res.diagnostics["ceiling_delta_loglik"] < SETTINGS.min_delta_loglik
    assert res.detected_ceiling is None
    assert any("no ceiling light" in n for n in res.diagnostics["notes"])
    fig = plot_scene_3d(res)
    assert "ceiling" not in fig.axes[0].get_title()

    scene, acq = load_scene("empty_room")
    room = reconstruct(simulate(scene, acq, rng=1), SETTINGS, seed=0)
    assert room.diagnostics["ceiling_detected"] is True
    assert room.diagnostics["ceiling_delta_loglik"] > 100 * SETTINGS.min_delta_loglik
    assert room.detected_ceiling == room.ceiling
    # the flag survives the JSON form
    back = type(room).from_dict(room.to_dict())
    assert dataclasses.asdict(back.detected_ceiling) == dataclasses.asdict(room.ceiling)


def test_library_reconstruct_refuses_work_beyond_the_memory_budget(monkeypatch):
    # the library call, not only the command, checks the budget before any sampling
    import pytest

    from erti.errors import ErtiError

    scene, acq = load_scene("empty_room")
    meas = simulate(scene, acq, rng=1)
    monkeypatch.setenv("ERTI_MEMORY_BUDGET_GIB", str(100_000 / 1024**3))
    with pytest.raises(ErtiError, match="memory budget of 97.7 KiB"):
        reconstruct(meas, SETTINGS, seed=0)
