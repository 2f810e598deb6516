"""Same seed, same input -> the same result, bit for bit; another seed -> another result."""

from __future__ import annotations

import json

import pytest

from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.reconstruction import Reconstruction
from erti.scene import Scene
from erti.simulate import Acquisition, simulate


@pytest.fixture(scope="module")
def measurement():
    scene = Scene.from_dict(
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
    return simulate(scene, Acquisition(num_spots=9, num_bins=1100), rng=0)


def _json(result) -> str:
    d = result.to_dict()
    del d["runtime_s"]
    return json.dumps(d, sort_keys=True)


@pytest.mark.parametrize("chains", [1, 2])
def test_same_seed_same_json_other_seed_other_result(measurement, chains):
    settings = ReconstructionSettings(iterations=40, chains=chains)
    a = reconstruct(measurement, settings, seed=3)
    b = reconstruct(measurement, settings, seed=3)
    c = reconstruct(measurement, settings, seed=4)
    assert _json(a) == _json(b)
    assert a.settings["seed"] == 3 and c.settings["seed"] == 4
    # not just the recorded seed: the samples, hence the posterior summaries, differ
    assert a.to_dict()["facets"] != c.to_dict()["facets"]
    assert a.diagnostics["chains_map_log_posterior"] != c.diagnostics["chains_map_log_posterior"]
    # diagnostics that cannot be computed (one chain: no R-hat) are None, not NaN, so the
    # result survives its JSON form unchanged
    assert Reconstruction.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    if chains == 1:
        assert a.diagnostics["rhat"]["log_posterior"] is None
