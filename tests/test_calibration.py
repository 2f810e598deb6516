"""The SBC machinery (erti.calibration) against known distributions, and the pipeline.

Expected values come from analytic results (conjugate normal posteriors, the ESS of an
AR(1) process, the coverage of a too-narrow normal interval) or from independent code
(erti.evaluate's ray casting for the facet form of a room), never from the code under
test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from erti.calibration import (
    RoomPrior,
    calibrate_room,
    central_interval,
    coverage,
    effective_sample_size,
    facet_truth,
    facetize,
    fractional_rank,
    model_measurement,
    overconfident,
    random_room,
    reconstruct_with_draws,
    summarise,
    thin_to_independent,
    uniformity_test,
    wedge_edges_rad,
)
from erti.calibration.pipeline import _read_samples
from erti.errors import ErtiError
from erti.evaluate import ray_distances
from erti.geometry import ray_hit_distance_m
from erti.inference.settings import ReconstructionSettings
from erti.io.samples import ChainSamples, write_samples_file
from erti.simulate import Acquisition


def _conjugate_ranks(num_sims: int, std_factor: float, bias_sd: float, rng) -> np.ndarray:
    """theta ~ N(0, 1), y ~ N(theta, 0.5^2); posterior N(y / 1.25, 0.2), 99 draws each,
    with the posterior's std multiplied by ``std_factor`` and its mean shifted by
    ``bias_sd`` posterior stds."""
    post_var = 1.0 / (1.0 + 1.0 / 0.25)
    ranks = np.empty(num_sims)
    for i in range(num_sims):
        theta = rng.normal()
        y = rng.normal(theta, 0.5)
        mean = post_var * y / 0.25 + bias_sd * math.sqrt(post_var)
        draws = rng.normal(mean, std_factor * math.sqrt(post_var), size=99)
        ranks[i] = fractional_rank(theta, draws, rng)
    return ranks


def test_exact_conjugate_posterior_gives_uniform_ranks():
    u = _conjugate_ranks(1000, 1.0, 0.0, np.random.default_rng(1))
    t = uniformity_test(u)
    assert t.num_bins == 20 and t.bin_counts.sum() == 1000
    assert t.chi2_p_value > 1e-3 and t.ks_p_value > 1e-3


@pytest.mark.parametrize(("std_factor", "bias_sd"), [(0.5, 0.0), (2.0, 0.0), (1.0, 0.5)])
def test_miscalibrated_posterior_fails(std_factor, bias_sd):
    u = _conjugate_ranks(1000, std_factor, bias_sd, np.random.default_rng(2))
    t = uniformity_test(u)
    assert t.chi2_p_value < 1e-6 and t.ks_p_value < 1e-4


def test_ranks_of_continuous_statistic_are_exact_for_small_L():
    # with L = 1 draw the discrete rank has two values; u must still be uniform
    rng = np.random.default_rng(3)
    u = np.array([fractional_rank(rng.normal(), rng.normal(size=1), rng) for _ in range(2000)])
    assert uniformity_test(u).ks_p_value > 1e-3


def test_ties_and_infinite_draws():
    rng = np.random.default_rng(4)
    # every draw equals the truth: the rank is uniform among the L + 1 positions
    u = np.array([fractional_rank(1.0, np.ones(9), rng) for _ in range(2000)])
    assert uniformity_test(u).ks_p_value > 1e-3
    # a draw without a facet is +inf: a finite truth ranks below it
    assert fractional_rank(2.0, np.full(9, np.inf), rng) < 0.1
    assert fractional_rank(np.inf, np.array([1.0, 2.0, 3.0]), rng) > 0.75


def test_central_interval_with_infinite_draws():
    draws = np.concatenate([np.linspace(1.0, 2.0, 91), np.full(10, np.inf)])
    lo, hi = central_interval(draws, 0.68)
    # inverted CDF: the smallest draw whose empirical CDF reaches 0.16 (0.84): 17th (85th)
    assert lo == np.sort(draws)[16] and hi == np.sort(draws)[84]
    lo, hi = central_interval(draws, 0.95)
    assert hi == math.inf and not math.isnan(lo)
    with pytest.raises(ErtiError):
        central_interval(draws, 1.0)


def test_coverage_of_exact_and_too_narrow_intervals():
    rng = np.random.default_rng(5)
    n = 2000
    truth = rng.normal(size=n)
    for factor, level in ((1.0, 0.68), (1.0, 0.95), (0.5, 0.68), (0.5, 0.95)):
        hits = []
        for t in truth:
            draws = rng.normal(0.0, factor, size=400)  # posterior N(0, 1) scaled by factor
            lo, hi = central_interval(draws, level)
            hits.append(lo <= t <= hi)
        c = coverage(np.array(hits), level)
        # analytic coverage of the interval +-z(level) * factor for a N(0, 1) truth
        expected = 2 * stats.norm.cdf(factor * stats.norm.ppf(0.5 + level / 2)) - 1
        assert abs(c.fraction - expected) < 4 * math.sqrt(expected * (1 - expected) / n) + 0.01
        if factor == 1.0:
            assert c.p_value > 1e-3
        else:
            assert c.p_value < 1e-10


def _ar1(rho: float, num_chains: int, n: int, rng) -> np.ndarray:
    """Stationary AR(1) chains with N(0, 1) marginals."""
    x = np.empty((num_chains, n))
    x[:, 0] = rng.normal(size=num_chains)
    eps = rng.normal(scale=math.sqrt(1 - rho**2), size=(num_chains, n))
    for t in range(1, n):
        x[:, t] = rho * x[:, t - 1] + eps[:, t]
    return x


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_effective_sample_size_of_ar1(rho):
    x = _ar1(rho, 4, 20000, np.random.default_rng(6))
    expected = x.size * (1 - rho) / (1 + rho)  # integrated autocorrelation time of AR(1)
    assert effective_sample_size(x) == pytest.approx(expected, rel=0.1)


def test_effective_sample_size_edge_cases():
    assert math.isnan(effective_sample_size(np.ones((2, 100))))
    with pytest.raises(ErtiError):
        effective_sample_size(np.ones(10))
    # infinite draws are ranks like any other value
    x = _ar1(0.0, 2, 5000, np.random.default_rng(7))
    x[x > 1.0] = np.inf
    assert effective_sample_size(x) == pytest.approx(10000, rel=0.1)


def test_thinning_removes_the_autocorrelation_artefact():
    # prior = posterior = N(0, 1) (no data), draws from a slowly mixing exact chain
    rng = np.random.default_rng(8)
    raw, thinned = [], []
    for _ in range(400):
        theta = rng.normal()
        chains = _ar1(0.999, 2, 1000, rng)
        raw.append(fractional_rank(theta, chains.ravel(), rng))
        thinned.append(fractional_rank(theta, thin_to_independent(chains), rng))
    assert uniformity_test(np.array(raw)).chi2_p_value < 1e-4  # Talts et al., section 5.1
    t = uniformity_test(np.array(thinned))
    assert t.chi2_p_value > 1e-3 and t.ks_p_value > 1e-3


def test_uniformity_test_rejects_bad_input():
    with pytest.raises(ErtiError):
        uniformity_test(np.array([0.2, 1.0]))
    with pytest.raises(ErtiError):
        coverage(np.array([], bool), 0.68)


# --- rooms ------------------------------------------------------------------------------
def _distance_to_segment(p, a, b):
    a, b, p = (np.asarray(v, float) for v in (a, b, p))
    e = b - a
    s = np.clip((p - a) @ e / (e @ e), 0, 1)
    return float(np.linalg.norm(a + s * e - p))


def test_random_room_is_reproducible_and_respects_its_generator():
    prior = RoomPrior()
    assert random_room(3) == random_room(3)
    assert random_room(3) != random_room(4)
    heights = []
    num_objects = 0
    for seed in range(300):
        room = random_room(seed, prior)
        zc = room.ceiling.height_m
        heights.append(zc)
        assert prior.ceiling_range_m[0] <= zc <= prior.ceiling_range_m[1]
        room_walls = room.walls[:3]
        objects = list(room.walls[3:]) + list(room.cylinders)
        num_objects += len(objects)
        for obj in objects:
            assert obj.height_m <= 0.9 * zc + 1e-12
            pts = (
                [obj.center]
                if hasattr(obj, "center")
                else [np.linspace(obj.p0, obj.p1, 9)[i] for i in range(9)]
            )
            pad = getattr(obj, "radius_m", 0.0)
            for p in pts:
                for w in room_walls:
                    assert _distance_to_segment(p, w.p0, w.p1) >= prior.clearance_m + pad - 1e-9
                assert p[1] >= prior.clearance_m + pad - 1e-9  # occluding wall at y = 0
    assert 200 < num_objects < 400  # uniform on 0..2 per room (mean 1), a few dropped
    lo, hi = prior.ceiling_range_m
    g = stats.gamma(prior.ceiling_shape, scale=prior.ceiling_scale_m)
    ks = stats.kstest(heights, lambda x: (g.cdf(x) - g.cdf(lo)) / (g.cdf(hi) - g.cdf(lo)))
    assert ks.pvalue > 1e-3


def test_facetize_reproduces_the_bisector_hits():
    edges = wedge_edges_rad(45)
    for seed in range(20):
        room = random_room(seed)
        facets = facetize(room, edges, orientation_cap_rad=1.2, hard_core_m=0.45)
        for (lo, hi), f in zip(edges, facets, strict=True):
            beta = 0.5 * (lo + hi)
            hits = np.sort(ray_distances(room, np.array([beta]))[:, 0])
            hits = hits[np.isfinite(hits)]
            assert f.shape[0] >= 1 and np.all(np.diff(f[:, 0]) >= 0.45)
            assert np.all(np.abs(f[:, 3]) <= 1.2 + 1e-12)
            assert np.all(f[:, 1] <= room.ceiling.height_m + 1e-12)
            along = ray_hit_distance_m(f[:, 0], f[:, 3], lo, hi, beta)
            # every facet crosses the bisector where a true surface does
            assert np.all(np.min(np.abs(along[:, None] - hits[None, :]), axis=1) < 1e-9)
            # the nearest surface is always kept
            assert along[0] == pytest.approx(hits[0], abs=1e-9)


def test_model_measurement_spot_zero_sees_no_hidden_light():
    acq = Acquisition(num_spots=9, dwell_s=30.0)
    meas, facets = model_measurement(random_room(1), acq, rng=0)
    assert meas.counts.shape == (9, acq.num_bins) and len(facets) == 8
    flat = acq.dwell_s * (acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s)
    n = acq.num_bins
    assert abs(meas.counts[0].mean() - flat) < 5 * math.sqrt(flat / n)
    # each further spot sees one more wedge: more light on average
    assert np.all(np.diff(meas.counts.sum(axis=1)) > 0)
    again, _ = model_measurement(random_room(1), acq, rng=0)
    assert np.array_equal(again.counts, meas.counts)


def test_overconfident_scales_counts():
    acq = Acquisition(num_spots=5, num_bins=200)
    meas, _ = model_measurement(random_room(2), acq, rng=0)
    assert np.array_equal(overconfident(meas, 4).counts, 4 * meas.counts)
    with pytest.raises(ErtiError):
        overconfident(meas, 0)


def test_read_samples_nearest_range(tmp_path):
    # two chains, two draws each, wedges 3 and 4 (numbered as the reconstruction's)
    path = tmp_path / "s.h5"
    chains = []
    for c, (offsets, wedge, dist, height) in enumerate(
        [
            ([0, 3, 4], [3, 3, 4, 4], [2.0, 1.5, 3.0, 2.5], [2.0, 1.0, 2.0, 2.0]),
            ([0, 1, 3], [4, 3, 3], [1.0, 1.2, 0.9], [0.05, 2.0, 2.0]),
        ]
    ):
        chains.append(
            ChainSamples(
                offsets=np.array(offsets),
                wedge=np.array(wedge),
                facets=np.column_stack([dist, height, np.ones(len(dist)), np.zeros(len(dist))]),
                log_posterior=np.zeros(2),
                num_facets=np.diff(offsets),
                ceiling=np.array([[3.0, 1.0], [3.1, 1.0]]) + c,
            )
        )
    write_samples_file(path, chains)
    d = _read_samples(path, np.array([3, 4]), min_height_m=0.1)
    assert d.ceiling_height_m.tolist() == [[3.0, 3.1], [4.0, 4.1]]
    expected = [[[1.5, 3.0], [math.inf, 2.5]], [[math.inf, math.inf], [0.9, math.inf]]]
    assert d.nearest_range_m.tolist() == expected


# --- the whole pipeline ------------------------------------------------------------------
@pytest.mark.slow
def test_pipeline_calibration_and_negative_control():
    """The whole pipeline on model-consistent data; the over-confident control must fail.

    Reduced settings (24 rooms, 13 spots = 12 wedges, 10 s dwell, 1000 moves per wedge per
    level): about 48 x 1 s of reconstruction on a free 2-core machine, plus numba's
    compilation when cold. At this budget the chains barely mix (median ESS of a
    wedge's nearest range ~2, measured when writing this test), so the honest intervals are not
    asserted to be calibrated (they are not: 57-72 % for 95 %); what is asserted is that
    the truth is paired with the right draws (an honest coverage far above what
    misaligned wedges would give) and that a likelihood claiming a quarter of the true
    noise (counts x 16: the study's x 4 construction made stronger for a small test) is
    caught.
    """
    acq = Acquisition(num_spots=13, dwell_s=10.0)
    settings = ReconstructionSettings(iterations=1000)
    rooms = {"as measured": [], "counts x16": []}
    for i in range(24):
        room = random_room(100 + i)
        meas, facets = model_measurement(room, acq, rng=200 + i)
        for control, m in (("as measured", meas), ("counts x16", overconfident(meas, 16))):
            result, draws = reconstruct_with_draws(m, settings, seed=i)
            assert draws.nearest_range_m.shape[2] == len(result.wedges) >= 11  # wedge 0 may go
            ceiling, nearest = facet_truth(room, facets, result, settings.min_height_m)
            rooms[control].append(calibrate_room(result, draws, ceiling, nearest, rng=i))
    good, bad = (summarise(rooms[c], rng=0).nearest_coverage[1] for c in rooms)
    assert good.num_intervals == sum(r.nearest_rank.size for r in rooms["as measured"])
    # a guard on the pairing of truths and draws (misaligned wedges cover a few %), not a
    # calibration claim: the honest coverage is ~0.6-0.7 at this budget and sampler
    assert good.fraction > 0.3
    assert bad.fraction < 0.75  # nominal 95 %
    table = [
        [good.num_covered, good.num_intervals - good.num_covered],
        [bad.num_covered, bad.num_intervals - bad.num_covered],
    ]
    assert stats.fisher_exact(table, alternative="greater").pvalue < 1e-3


def test_room_seeds_are_the_documented_streams():
    """``room_seeds(seed, room)``: the four streams of SeedSequence([seed, room]).spawn(4),
    distinct within a room and between rooms."""
    from erti.calibration import room_seeds

    streams = np.random.SeedSequence([3, 7]).spawn(4)
    assert tuple(room_seeds(3, 7)) == tuple(int(s.generate_state(1)[0]) for s in streams)
    assert len(set(room_seeds(3, 7))) == 4
    assert room_seeds(3, 7) != room_seeds(3, 8) and room_seeds(3, 7) != room_seeds(4, 7)
