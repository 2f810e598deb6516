"""Prior recovery: with the likelihood off, the sampler must reproduce the prior.

This checks every move's proposal ratio and Jacobian at once: the configuration
distribution is compared with the exact one from enumerating all 36^3 configurations of
a 3-wedge x 10-cell grid, the marks with direct ancestral simulation of the Gaussian
Markov chain, the ceiling with its Gamma prior. Monte Carlo errors are estimated by
batch means. A negative control (a birth move whose ratio is off by log 1.5) must fail
the same test. The prior with the visibility condition (no facet hidden entirely by
nearer ones) is checked against rejection sampling: exact draws of the unconditioned
prior, kept when every facet is visible; a sampler that ignored the condition must fail.
The moves are the registered kernel moves (:data:`erti.inference.moves.MOVES`), run by
both the Python and the compiled loop (``tests/inference/test_sampler.py`` checks that
both give the same trace).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from tiny_model import (
    CEILING_PRIOR,
    PHI_MAX,
    R0_M,
    STEP_M,
    ancestral_marks,
    default_moves,
    exact_configurations,
    tempered_wedge,
    tiny_posterior,
    tiny_posterior_with_data,
)

from erti.forward import hidden_facets
from erti.inference.moves import BirthDeath, Relocate, Turn, Twin
from erti.inference.posterior import Posterior
from erti.inference.sampler import run_chain

NUM_MOVES = 240_000
THIN = 20
Z_LIMIT = 4.5


def _batch_z(samples: np.ndarray, expected: float, batches: int = 40) -> float:
    """z-score of the sample mean against ``expected``, with a batch-means error."""
    x = np.asarray(samples, float)
    x = x[: len(x) // batches * batches].reshape(batches, -1).mean(axis=1)
    se = x.std(ddof=1) / math.sqrt(batches)
    return abs(x.mean() - expected) / max(se, 1e-12)


def _reference(soft_core: bool = False):
    configs, p = exact_configurations(soft_core=soft_core)
    counts = np.array([sum(len(c) for c in combo) for combo in configs])
    cell_sums = np.array([sum(sum(c) for c in combo) for combo in configs])
    occupied0 = np.array([len(combo[0]) > 0 for combo in configs])
    rng = np.random.default_rng(12345)
    draws = rng.choice(len(configs), size=60_000, p=p)
    marks = [m for i in draws for wedge in ancestral_marks(configs[i], rng) for m in wedge]
    marks = np.array(marks)
    return {
        "mean_n": float(p @ counts),
        "mean_cell_sum": float(p @ cell_sums),
        "p_n": np.array([p[counts == m].sum() for m in range(counts.max() + 1)]),
        "p_occupied0": float(p @ occupied0),
        "marks": marks,
    }


def _visible_reference():
    """Exact draws of the prior kept when no facet is hidden (rejection sampling).

    The configuration from the enumeration, the marks by ancestral simulation, the
    ceiling from its Gamma prior; a draw is kept when no facet of any wedge is hidden
    entirely by nearer ones, with heights capped at the drawn ceiling and the tiny
    model's half-angle (0.07 rad).
    """
    configs, p = exact_configurations()
    rng = np.random.default_rng(54321)
    kept_n, kept_cells, kept_ceiling, kept_marks = [], [], [], []
    draws = rng.choice(len(configs), size=60_000, p=p)
    heights = rng.gamma(CEILING_PRIOR[0], CEILING_PRIOR[1], size=draws.size)
    for i, ceiling in zip(draws, heights, strict=True):
        combo = configs[i]
        marks = ancestral_marks(combo, rng)
        visible = True
        for cells, row in zip(combo, marks, strict=True):
            if len(cells) > 1:
                m = np.array(row)
                phys = _physical(cells, m[:, 0], m[:, 1], m[:, 2], ceiling)
                if hidden_facets(phys, 0.07).any():
                    visible = False
                    break
        if visible:
            kept_n.append(sum(len(c) for c in combo))
            kept_cells.append(sum(sum(c) for c in combo))
            kept_ceiling.append(ceiling)
            kept_marks.extend(m for row in marks for m in row)
    kept_n = np.array(kept_n)
    return {
        "kept": len(kept_n) / draws.size,
        "mean_n": float(kept_n.mean()),
        "mean_cell_sum": float(np.mean(kept_cells)),
        "p_n": np.bincount(kept_n) / len(kept_n),
        "ceiling": np.array(kept_ceiling),
        "marks": np.array(kept_marks),
    }


def _run(moves, weights, seed=7, compiled=None, post=None):
    post = tiny_posterior() if post is None else post
    state = post.empty_state(3.0, 2.0)
    return run_chain(
        post,
        state,
        moves,
        weights,
        NUM_MOVES,
        np.random.default_rng(seed),
        burn_in=2000,
        thin=THIN,
        compiled=compiled,
    )


def _z_scores(res, ref) -> dict[str, float]:
    pooled = np.concatenate([rows for _, rows in res.samples])
    wedge0 = np.array([np.any(idx == 0) for idx, _ in res.samples], float)
    # per-sample mean of each mark (NaN-free: use samples with at least one facet)
    z = {
        "num_facets": _batch_z(res.trace_num_facets, ref["mean_n"]),
        "cell_sum": _batch_z(
            np.array([rows[:, 0].sum() for _, rows in res.samples]), ref["mean_cell_sum"]
        ),
        "wedge0_occupied": _batch_z(wedge0, ref["p_occupied0"]),
        "ceiling_height": _batch_z(res.trace_ceiling[:, 0], CEILING_PRIOR[0] * CEILING_PRIOR[1]),
        "ceiling_albedo": _batch_z(res.trace_ceiling[:, 1], CEILING_PRIOR[2] * CEILING_PRIOR[3]),
    }
    for c, name in enumerate(("log_albedo", "log_height", "orientation"), start=1):
        ref_m = ref["marks"][:, c - 1]
        z[f"{name}_mean"] = _batch_z(pooled[:, c], ref_m.mean())
        z[f"{name}_var"] = _batch_z((pooled[:, c] - ref_m.mean()) ** 2, ref_m.var())
    return z


def _assert_count_distribution(res, p: np.ndarray) -> None:
    """Chi-square of the number of facets (thinned samples) against probabilities ``p``."""
    n = res.trace_num_facets[::10]
    observed = np.bincount(n, minlength=len(p))[: len(p)]
    keep = p * len(n) > 5
    chi2 = stats.chisquare(observed[keep], p[keep] / p[keep].sum() * observed[keep].sum())
    assert chi2.pvalue > 1e-4, (observed, p * len(n))


def _physical(t, a, h, o, ceiling_m) -> np.ndarray:
    """Tiny-model rows in physical units (written here, independently of erti)."""
    return np.column_stack(
        [
            R0_M + STEP_M * np.asarray(t, float),
            np.minimum(np.exp(h), ceiling_m),
            np.exp(a),
            PHI_MAX * np.tanh(o),
        ]
    )


@pytest.fixture(scope="module")
def reference():
    return _reference()


@pytest.mark.slow
@pytest.mark.parametrize("compiled", [False, True], ids=["python-loop", "compiled-loop"])
def test_sampler_recovers_the_prior(reference, compiled):
    post = tiny_posterior()
    moves, weights = default_moves(post)
    res = _run(moves, weights, compiled=compiled)
    z = _z_scores(res, reference)
    bad = {k: round(v, 2) for k, v in z.items() if v > Z_LIMIT}
    assert not bad, f"prior not recovered: {bad} (all z: {z})"
    # the full distribution of the number of facets: chi-square on thinned samples
    _assert_count_distribution(res, reference["p_n"])
    # the marks' full marginal: two-sample KS against ancestral simulation (thinned)
    pooled = np.concatenate([rows for _, rows in res.samples[::10]])
    for c in (1, 2, 3):
        ks = stats.ks_2samp(pooled[:, c], reference["marks"][:, c - 1])
        assert ks.pvalue > 1e-4, (c, ks)
    # a ceiling move's Jacobian: the height's whole marginal against its Gamma prior
    ks = stats.kstest(
        res.trace_ceiling[::10, 0], "gamma", args=(CEILING_PRIOR[0], 0, CEILING_PRIOR[1])
    )
    assert ks.pvalue > 1e-4, ks


@pytest.mark.slow
def test_sampler_recovers_the_prior_with_a_soft_core():
    """The soft core (``soft_core_penalty`` per pair of one wedge's facets closer than
    ``soft_core_m``) against the enumeration with that penalty written out; it binds
    (fewer facets on average than without it)."""
    ref = _reference(soft_core=True)
    assert ref["mean_n"] < _reference()["mean_n"] - 0.05
    post = tiny_posterior(soft_core=True)
    moves, weights = default_moves(post)
    res = _run(moves, weights, compiled=True, post=post)
    z = _z_scores(res, ref)
    bad = {k: round(v, 2) for k, v in z.items() if v > Z_LIMIT}
    assert not bad, f"prior with a soft core not recovered: {bad} (all z: {z})"
    _assert_count_distribution(res, ref["p_n"])


class _WrongBirth(BirthDeath):
    """A birth/death move whose ratio is off by log(1.5): detailed balance broken."""

    def propose(self, state, rng):
        prop = super().propose(state, rng)
        if prop is None:
            return None
        bias = math.log(1.5) if prop.kind == "birth" else -math.log(1.5)
        return prop._replace(log_ratio=prop.log_ratio + bias)


class _WrongRelocate(Relocate):
    """A relocate whose albedo map is not its own reverse (+0.2 in log albedo each time)."""

    def propose(self, state, rng):
        prop = super().propose(state, rng)
        if prop is None:
            return None
        rows = prop.rows.copy()
        moved = np.flatnonzero(rows[:, 0] != state.wedge_rows(prop.wedge)[:, 0])
        rows[moved, 1] += 0.2
        return prop._replace(rows=rows)


class _WrongTurn(Turn):
    """A turn whose albedo map is not its own reverse: ``a' = a - log cos(phi')`` only."""

    def propose(self, state, rng):
        prop = super().propose(state, rng)
        if prop is None:
            return None
        rows = prop.rows.copy()
        old = state.wedge_rows(prop.wedge)
        i = int(np.flatnonzero(rows[:, 3] != old[:, 3])[0])
        phi_max = tiny_posterior().prior.orientation_max_rad
        rows[i, 1] -= math.log(math.cos(phi_max * math.tanh(old[i, 3])))
        return prop._replace(rows=rows)


class _RelocateWithoutRatio(Relocate):
    """A relocate that forgets its proposal ratio log q(t) - log q(t')."""

    def propose(self, state, rng):
        prop = super().propose(state, rng)
        return None if prop is None else prop._replace(log_ratio=0.0)


@pytest.mark.slow
@pytest.mark.parametrize(
    "wrong",
    [_WrongRelocate, _RelocateWithoutRatio, _WrongTurn],
    ids=["albedo-map-not-reversible", "proposal-ratio-forgotten", "turn-not-reversible"],
)
def test_negative_control_wrong_relocate_or_turn_fails(reference, wrong):
    """The wrong move must fail the test the right one passes: some statistic of
    :func:`_z_scores` beyond ``Z_LIMIT``. Measured with every move of ``default_moves``:
    the log albedo's mean at z 14 and 35 for the two albedo maps; the number of facets
    at z 7.3 (the cell sum 4.4) for the forgotten ratio."""
    post = tiny_posterior()
    moves, weights = default_moves(post)
    base = Turn if issubclass(wrong, Turn) else Relocate
    index = next(i for i, m in enumerate(moves) if type(m) is base)
    moves[index] = wrong(0.5, post) if base is Turn else wrong(post)
    weights = list(weights)
    weights[index] = 0.6  # the wrong move must carry enough weight to show
    res = _run(moves, weights)
    z = _z_scores(res, reference)
    assert max(z.values()) > Z_LIMIT, z


class _TwinWithoutOffsetChoice(Twin):
    """A twin move whose proposal density forgets the offset's probability ``1/2D``."""

    def propose(self, state, rng):
        prop = super().propose(state, rng)
        if prop is None:
            return None
        shift = math.log(2 * self.D)
        return prop._replace(log_ratio=prop.log_ratio + (-shift if prop.kind == "twin" else shift))


@pytest.mark.slow
def test_negative_control_wrong_twin_fails(reference):
    """The twin move with its proposal density wrong must fail the prior's reference
    (the correct move is in every run of ``default_moves``)."""
    post = tiny_posterior()
    moves, weights = default_moves(post)
    index = next(i for i, m in enumerate(moves) if type(m) is Twin)
    moves[index] = _TwinWithoutOffsetChoice(post, moves[index].D)
    weights = list(weights)
    weights[index] = 0.6
    res = _run(moves, weights)
    z = _z_scores(res, reference)
    assert z["num_facets"] > Z_LIMIT, z


@pytest.mark.slow
def test_negative_control_wrong_ratio_fails(reference):
    post = tiny_posterior()
    moves, weights = default_moves(post)
    moves[0] = _WrongBirth(post)
    res = _run(moves, weights)  # a Move subclass the compiled loop does not know: Python loop
    z = _z_scores(res, reference)
    assert z["num_facets"] > Z_LIMIT, z


@pytest.fixture(scope="module")
def visible_reference():
    return _visible_reference()


def _visible_z_scores(res, ref) -> dict[str, float]:
    pooled = np.concatenate([rows for _, rows in res.samples])
    z = {
        "num_facets": _batch_z(res.trace_num_facets, ref["mean_n"]),
        "cell_sum": _batch_z(
            np.array([rows[:, 0].sum() for _, rows in res.samples]), ref["mean_cell_sum"]
        ),
        "ceiling_height": _batch_z(res.trace_ceiling[:, 0], ref["ceiling"].mean()),
    }
    for c, name in enumerate(("log_albedo", "log_height", "orientation"), start=1):
        z[f"{name}_mean"] = _batch_z(pooled[:, c], ref["marks"][:, c - 1].mean())
    return z


@pytest.mark.slow
@pytest.mark.parametrize("compiled", [False, True], ids=["python-loop", "compiled-loop"])
def test_sampler_recovers_the_prior_with_the_visibility_condition(visible_reference, compiled):
    ref = visible_reference
    assert 0.2 < ref["kept"] < 0.9  # the condition binds in the tiny model
    post = tiny_posterior(visible_only=True)
    moves, weights = default_moves(post)
    res = _run(moves, weights, compiled=compiled, post=post)
    # no recorded sample holds a hidden facet
    for (idx, rows), ceiling in zip(res.samples[::25], res.trace_ceiling[::25, 0], strict=True):
        for k in np.unique(idx):
            r = rows[idx == k]
            phys = _physical(r[:, 0], r[:, 1], r[:, 2], r[:, 3], ceiling)
            assert not hidden_facets(phys, 0.07).any()
    z = _visible_z_scores(res, ref)
    bad = {k: round(v, 2) for k, v in z.items() if v > Z_LIMIT}
    assert not bad, f"restricted prior not recovered: {bad} (all z: {z})"
    _assert_count_distribution(res, ref["p_n"])
    ks = stats.ks_2samp(res.trace_ceiling[::10, 0], ref["ceiling"])
    assert ks.pvalue > 1e-4, ks


@pytest.mark.slow
@pytest.mark.parametrize("guided", [False, True], ids=["births-from-q_k", "guided-births"])
def test_sampler_with_the_tempered_wedge_move_recovers_the_prior(visible_reference, guided):
    """The tempered wedge move's inner births, deaths, shifts and mark steps, with the
    likelihood off (its tempering is checked with the likelihood on in
    ``test_tempered_wedge.py``); the compiled loop (both loops give the same trace).
    Guided births draw their range from the residual of the state: with the likelihood
    off the data do not change the target, only this proposal, so the guided variant runs
    on the data of ``tiny_posterior_with_data`` (one facet's light), where the residual,
    and so the birth distribution, changes with the state; the reverse death must
    evaluate it at the state after the death."""
    post = tiny_posterior(visible_only=True)
    if guided:
        data = tiny_posterior_with_data().data
        post = Posterior(
            data, post.prior, ceiling_prior=CEILING_PRIOR, use_likelihood=False, capacity=4
        )
    moves, weights = default_moves(post, tempered=True)
    if guided:
        moves[-1] = tempered_wedge(post, guided=True)
    weights[-1] = 0.6  # enough tempered transitions to matter
    res = _run(moves, weights, compiled=True, post=post)
    assert res.acceptance["tempered"][0] > 1000
    z = _visible_z_scores(res, visible_reference)
    bad = {k: round(v, 2) for k, v in z.items() if v > Z_LIMIT}
    assert not bad, f"restricted prior not recovered: {bad} (all z: {z})"
    _assert_count_distribution(res, visible_reference["p_n"])


@pytest.mark.slow
def test_negative_control_the_unconditioned_sampler_fails_the_visibility_reference(
    visible_reference,
):
    post = tiny_posterior()  # the condition off: samples the unconditioned prior
    moves, weights = default_moves(post)
    res = _run(moves, weights, compiled=True, post=post)
    z = _visible_z_scores(res, visible_reference)
    assert max(z.values()) > Z_LIMIT, z
