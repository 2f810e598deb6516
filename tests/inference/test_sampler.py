"""One sampler: both drivers give the same chain, the recording schedule, the registry.

* The Python loop and the compiled loop, from one seed, must give the same *whole*
  trace: every recorded sample, the log posterior / facet count / ceiling traces, the
  acceptance counts, the MAP and the final state (prior only on the tiny model, and
  with the Gaussian likelihood on a small simulated room).
* Sample ``j`` is the state after move ``burn_in + j * thin``: checked against a chain
  stopped there (an independent run from the same seed).
* A move defined here, outside the package, runs in both loops once it subclasses
  ``KernelMove``, and samples its target (a ceiling-height-only random walk must give
  the Gamma prior of the height).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import pytest
from scipy import stats
from tiny_model import CEILING_PRIOR, default_moves, tiny_posterior

from erti.inference.levels import (
    ChainJob,
    build_moves,
    build_posterior,
    initial_state,
    prepare_levels,
    run_chains,
)
from erti.inference.moves import MOVES, KernelMove
from erti.inference.moves.base import CEILING
from erti.inference.sampler import run_chain
from erti.inference.settings import ReconstructionSettings
from erti.scene import Scene
from erti.simulate import Acquisition, simulate


def _assert_same_chain(a, b) -> None:
    assert a.acceptance == b.acceptance
    np.testing.assert_array_equal(a.trace_num_facets, b.trace_num_facets)
    np.testing.assert_array_equal(a.trace_log_posterior, b.trace_log_posterior)
    np.testing.assert_array_equal(a.trace_ceiling, b.trace_ceiling)
    assert len(a.samples) == len(b.samples)
    for (ia, ra), (ib, rb) in zip(a.samples, b.samples, strict=True):
        np.testing.assert_array_equal(ia, ib)
        np.testing.assert_array_equal(ra, rb)
    assert a.map_log_posterior == b.map_log_posterior
    for x, y in ((a.final, b.final), (a.map_state, b.map_state)):
        np.testing.assert_array_equal(x.n, y.n)
        np.testing.assert_array_equal(x.F, y.F)
        np.testing.assert_array_equal(x.loglik, y.loglik)
        assert (x.ceiling_height_m, x.ceiling_albedo, x.log_prior) == (
            y.ceiling_height_m,
            y.ceiling_albedo,
            y.log_prior,
        )


def _both_loops(post, start, moves, weights, num_moves, seed, **kw):
    """The same chain (``run_chain``) from the Python loop and from the compiled loop."""
    return tuple(
        run_chain(post, start, moves, weights, num_moves, np.random.default_rng(seed),
                  compiled=compiled, **kw)
        for compiled in (False, True)
    )  # fmt: skip


def test_both_loops_same_whole_trace_prior_only():
    post = tiny_posterior()
    moves, weights = default_moves(post)
    a, b = _both_loops(
        post, post.empty_state(3.0, 2.0), moves, weights, 3000, 3, burn_in=100, thin=50
    )
    assert len(a.samples) == (3000 - 100) // 50
    assert a.trace_num_facets.max() > 0  # the chain did move
    _assert_same_chain(a, b)


@pytest.fixture(scope="module")
def small_room():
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
    meas = simulate(scene, Acquisition(num_spots=9, num_bins=1100), rng=0)
    s = ReconstructionSettings.from_mapping({"levels": 1, "move_weights": {"ceiling": 0.05}})
    data, guess = prepare_levels(meas, s).levels[-1]
    post = build_posterior(data, s)
    return post, initial_state(post, guess), s


def test_both_loops_same_whole_trace_with_likelihood(small_room):
    post, start, s = small_room
    moves, weights = build_moves(post, s)
    a, b = _both_loops(post, start, moves, weights, 1500, 11, burn_in=300, thin=40)
    assert a.acceptance["ceiling"][0] > 0 and a.acceptance["birth"][1] > 0
    _assert_same_chain(a, b)


def test_both_loops_same_whole_trace_with_the_tempered_wedge_move(small_room):
    post, start, s = small_room
    s = s.replace(move_weights={**s.move_weights, "tempered_wedge": 0.05})
    moves, weights = build_moves(post, s)
    a, b = _both_loops(post, start, moves, weights, 800, 12, burn_in=200, thin=40)
    assert a.acceptance["tempered"][1] > 0
    _assert_same_chain(a, b)


@pytest.mark.parametrize("compiled", [False, True], ids=["python-loop", "compiled-loop"])
def test_sample_j_is_the_state_after_move_burn_in_plus_j_thin(small_room, compiled):
    post, start, s = small_room
    moves, weights = build_moves(post, s)
    burn, thin = 70, 30
    full = run_chain(
        post,
        start,
        moves,
        weights,
        400,
        np.random.default_rng(5),
        burn_in=burn,
        thin=thin,
        compiled=compiled,
    )
    assert len(full.samples) == (400 - burn) // thin
    for j in (1, 4):
        stop = run_chain(
            post,
            start,
            moves,
            weights,
            burn + j * thin,
            np.random.default_rng(5),
            compiled=compiled,
        )
        idx, rows = full.samples[j - 1]
        np.testing.assert_array_equal(idx, np.repeat(np.arange(stop.final.n.size), stop.final.n))
        F = stop.final.F
        np.testing.assert_array_equal(
            rows, np.concatenate([F[k, : stop.final.n[k]] for k in range(F.shape[0])])
        )
        assert full.trace_log_posterior[j - 1] == pytest.approx(
            post.log_posterior(stop.final), abs=1e-6
        )


def test_registry_lists_every_built_in_move_and_settings_know_them():
    assert {"birth_death", "dilate_erode", "shift", "mark", "ceiling"} <= set(MOVES)
    for name, cls in MOVES.items():
        assert cls.name == name and cls.kinds and issubclass(cls.Params, tuple)
    # every default weight names a registered move
    assert set(ReconstructionSettings().move_weights) <= set(MOVES)


# --- a move defined outside the package ---------------------------------------------
class HeightWalkParams(NamedTuple):
    step: float


@numba.njit(cache=True)
def _height_walk_kernel(params, F, n, scalars, ctx, rng, scratch):
    dh = params.step * rng.standard_normal()
    scratch.out[0, 0] = scalars[0] * math.exp(dh)
    scratch.out[0, 1] = scalars[1]
    return CEILING, 0, dh, 0  # log-space walk: Jacobian z'/z


class HeightWalk(KernelMove):
    """Random walk of the ceiling height alone (log space)."""

    name = "test_height_walk"
    kinds = ("height_walk",)
    Params = HeightWalkParams
    kernel = _height_walk_kernel

    def __init__(self, step: float) -> None:
        self.params = HeightWalkParams(step)

    @classmethod
    def from_settings(cls, posterior, settings):
        return cls(0.3)


@pytest.mark.slow
def test_a_new_move_runs_in_both_loops_and_samples_its_target():
    post = tiny_posterior()
    moves, weights = [HeightWalk(0.4)], [1.0]
    assert MOVES["test_height_walk"] is HeightWalk
    a, b = _both_loops(
        post, post.empty_state(3.0, 2.0), moves, weights, 40_000, 2, burn_in=500, thin=10
    )
    _assert_same_chain(a, b)
    assert np.all(a.trace_ceiling[:, 1] == 2.0)  # the albedo never moves
    ks = stats.kstest(
        a.trace_ceiling[::5, 0], "gamma", args=(CEILING_PRIOR[0], 0, CEILING_PRIOR[1])
    )
    assert ks.pvalue > 1e-4, ks


@pytest.mark.slow
def test_spawned_workers_give_the_same_chains(small_room):
    """Spawn-safe: every input travels explicitly, so spawned workers give the chains
    of a serial run (and of forked workers)."""
    post, _, s = small_room
    meas = simulate(
        Scene.from_dict(
            {
                "name": "wall",
                "walls": [{"p0": [-1.0, 1.2], "p1": [1.2, 1.2], "height_m": 1.8}],
                "ceiling": {"height_m": 1.8, "albedo": 1.0},
            }
        ),
        Acquisition(num_spots=7, num_bins=1100),
        rng=1,
    )
    s = ReconstructionSettings(iterations=30)
    job = ChainJob(s, prepare_levels(meas, s).levels)
    serial = run_chains(job, 4, num_chains=2, workers=1)
    spawned = run_chains(job, 4, num_chains=2, workers=2, start_method="spawn")
    for x, y in zip(serial, spawned, strict=True):
        assert x.chain == y.chain
        for a, b in zip(x.levels, y.levels, strict=True):
            _assert_same_chain(a, b)


def test_annealed_burn_in_follows_its_schedule_and_records_at_temperature_one(
    small_room, monkeypatch
):
    from erti.inference import sampler

    post, start, s = small_room
    moves, weights = build_moves(post, s)
    seen = []  # (beta, moves, track) of every advance
    original = sampler.Walker.advance

    def spy(self, num_moves, *, track):
        seen.append((self.beta, num_moves, track))
        return original(self, num_moves, track=track)

    monkeypatch.setattr(sampler.Walker, "advance", spy)
    T0, anneal, burn = 20.0, 3000, 4500
    run_chain(
        post,
        start,
        moves,
        weights,
        5000,
        np.random.default_rng(2),
        burn_in=burn,
        thin=50,
        anneal_temperature=T0,
        anneal_moves=anneal,
    )
    done = 0
    for beta, count, track in seen:
        # T(i) = T0^(1 - i / anneal) at the segment's first move i, then 1
        expected = 1.0 / T0 ** (1 - done / anneal) if done < anneal else 1.0
        assert beta == pytest.approx(expected, rel=1e-12), (done, beta)
        assert track == (done >= burn)
        done += count
    assert done == 5000 and seen[0][0] == pytest.approx(1 / T0)


def test_no_annealing_gives_the_plain_chain(small_room):
    post, start, s = small_room
    moves, weights = build_moves(post, s)
    a, b = (
        run_chain(
            post,
            start,
            moves,
            weights,
            1200,
            np.random.default_rng(5),
            burn_in=600,
            thin=40,
            anneal_temperature=t,
            anneal_moves=m,
        )
        for t, m in ((1.0, 600), (50.0, 0))
    )
    plain = run_chain(
        post, start, moves, weights, 1200, np.random.default_rng(5), burn_in=600, thin=40
    )
    _assert_same_chain(a, plain)
    _assert_same_chain(b, plain)


def test_both_loops_same_trace_with_the_optional_moves(small_room):
    """relocate and group mark (off by default) with the likelihood: the same whole trace
    from both loops; group mark's global proposals reuse the cached log-likelihood of
    the wedges they leave unchanged, which must equal a fresh evaluation."""
    post, start, s = small_room
    s2 = ReconstructionSettings.from_mapping(
        {"levels": 1, "move_weights": {"ceiling": 0.05, "relocate": 0.1, "group_mark": 0.2}}
    )
    moves, weights = build_moves(post, s2)
    assert {m.name for m in moves} >= {"relocate", "group_mark"}
    a, b = _both_loops(post, start, moves, weights, 1500, 4, burn_in=300, thin=40)
    assert a.acceptance["relocate"][1] > 0 and sum(a.acceptance["group_orientation"]) > 0
    _assert_same_chain(a, b)
    final = a.final
    fresh = post.make_state(final.F, final.n, final.ceiling_height_m, final.ceiling_albedo)
    np.testing.assert_array_equal(final.loglik, fresh.loglik)
