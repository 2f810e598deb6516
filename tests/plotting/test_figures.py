"""Every figure renders from a real reconstruction and real data, and is not blank."""

from __future__ import annotations

import io
from dataclasses import replace

import matplotlib.image
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from erti.errors import ErtiError
from erti.io.read import read_measurement
from erti.io.reference2020 import read_reference_reconstruction
from erti.plotting import plot_fit, plot_measurement, plot_plan_view, plot_scene_3d
from erti.plotting.fit import _weighted_gain
from erti.plotting.plan import range_band_polygon
from erti.scene import Cylinder, Scene, Wall


def ink_fraction(fig: Figure) -> float:
    """Fraction of pixels that are not (near) white, from the saved PNG."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=60)
    buf.seek(0)
    rgb = matplotlib.image.imread(buf, format="png")[..., :3]
    return float(np.mean(np.any(rgb < 0.95, axis=-1)))


@pytest.fixture(scope="module")
def ref(data_dir):
    return read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")


@pytest.fixture(scope="module")
def staircase(data_dir):
    return read_measurement(data_dir / "staircase_30s.mat")


def test_blank_check_has_teeth():
    fig = Figure(figsize=(4, 3))
    fig.add_subplot().set_axis_off()
    assert ink_fraction(fig) < 0.01


@pytest.mark.parametrize("color_by", ["albedo", "range"])
def test_scene_3d(ref, color_by):
    fig = plot_scene_3d(ref, color_by=color_by)
    assert len(fig.axes) == 2  # the 3D axes and its colour bar
    assert fig.axes[0].name == "3d"
    assert ink_fraction(fig) > 0.08
    with pytest.raises(ErtiError, match="color_by"):
        plot_scene_3d(ref, color_by="height")


def test_plan_view_with_truth(ref):
    truth = Scene(
        walls=(Wall((-2.0, 0.5), (-2.0, 3.0), 2.5),),
        cylinders=(Cylinder((0.5, 1.5), 0.2, 1.7),),
    )
    fig = plot_plan_view(ref, truth=truth)
    assert len(fig.axes) == 2
    ax = fig.axes[0]
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == 1 and circles[0].radius == pytest.approx(0.2)
    # Rays: two per wedge; facet segments: one per facet.
    counts = sorted(len(c.get_segments()) for c in ax.collections if hasattr(c, "get_segments"))
    assert 2 * len(ref.wedges) in counts and len(ref.facets) in counts
    assert ink_fraction(fig) > 0.05


def test_range_band_scales_end_points():
    band = range_band_polygon((1.0, 1.0), (0.0, 2.0), 2.0, 0.5)
    assert np.allclose(band, [[0.75, 0.75], [0.0, 1.5], [0.0, 2.5], [1.25, 1.25]])


def test_measurement_image(staircase):
    for scale in ("log", "sqrt"):
        fig = plot_measurement(staircase, scale=scale)
        assert len(fig.axes) == 2
        ax = fig.axes[0]
        assert "range" in ax.get_xlabel() and "spot" in ax.get_ylabel()
        assert ax.images[0].get_array().shape == (45, 3124)
        assert ink_fraction(fig) > 0.3


def test_weighted_gain_recovers_a_known_scale():
    rng = np.random.default_rng(0)
    m = rng.uniform(0, 1, size=(3, 50))
    var = rng.uniform(0.5, 2.0, size=m.shape)
    assert _weighted_gain(3.5 * m, var, m) == pytest.approx(3.5)


def test_fit_panels(ref, staircase):
    fig = plot_fit(ref, staircase)
    assert len(fig.axes) == 44  # one panel per wedge
    assert "fitted here by weighted least squares" in fig._suptitle.get_text()
    ax = fig.axes[12]  # a staircase wedge
    lines = ax.get_lines()
    data, model = lines[0].get_ydata(), lines[1].get_ydata()
    assert data.shape == model.shape
    # The x axis is range in metres at the x4-rebinned resolution (64 ps -> 9.6 mm).
    x = lines[0].get_xdata()
    assert np.diff(x)[0] == pytest.approx(299_792_458.0 * 64e-12 / 2, rel=1e-6)
    # The model places light where the data have it: the step's peak near 1.1 m.
    assert abs(x[np.argmax(model)] - x[np.argmax(data)]) < 0.1
    assert ink_fraction(fig) > 0.05


def test_fit_uses_a_given_gain(ref, staircase):
    fig = plot_fit(replace(ref, model={**ref.model, "gain": 1.0e6}), staircase)
    assert "1e+06 counts m^2 (from the result)" in fig._suptitle.get_text()


def test_fit_rejects_mismatched_wedges(ref, staircase):
    coarse = replace(ref, wedges=ref.wedges[:22], facets=[f for f in ref.facets if f.wedge < 22])
    with pytest.raises(ErtiError, match="44 wedges in the data but 22"):
        plot_fit(coarse, staircase)


def test_plan_view_marks_the_facets_seen_only_by_their_shadow(ref):
    import dataclasses

    light = {"own_counts": 5.0, "shadow_counts": 300.0, "bin_noise_counts": 30.0}
    marked = dataclasses.replace(ref.facets[0], diagnostics={"light": light})
    assert marked.shadow_only
    result = dataclasses.replace(ref, facets=(marked, *ref.facets[1:]))
    ax = plot_plan_view(result).axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "seen only by its shadow" in labels
    assert 1 in [len(c.get_segments()) for c in ax.collections if hasattr(c, "get_segments")]
    plain = [t.get_text() for t in plot_plan_view(ref).axes[0].get_legend().get_texts()]
    assert "seen only by its shadow" not in plain
