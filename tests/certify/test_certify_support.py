"""Support modes: trying to break each certificate on models with rare successors.

Every certificate claims, with probability at least 1 − δ under the assumptions it names,
``lower ≤ Pmax ≤ upper`` and ``policy_lower ≤ Pr^π``. The property test draws small models
whose rows have a rare successor (down to 10⁻⁴) into a trap, certifies each with every support
mode over many seeds, and counts the wrong certificates against the exact values of the
backward induction (and, for the models' Pmax, the LP as a second solver). Pooled over draws,
the runs are independent, each wrong with probability at most δ where the assumption holds,
so the count is compared with a binomial quantile. ``observed`` without its assumption is
shown failing far more often than δ: the reason it is not the default.
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import RARE_FORMULAS, TRAP, TRAP_SPEC, Tally, rare_successor_mdps
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binom

from stlverify.certify import certify, interval_mdp_from_counts, mdp_sampler, sample_interval_mdp
from stlverify.errors import ArgumentError
from stlverify.mdp.model import MDP
from stlverify.solve import max_satisfaction, satisfaction_probability
from stlverify.solve.lp import max_satisfaction_lp

TALLY = Tally()
DELTA = 0.2  # large, so that the intervals are narrow and a wrong certificate is likelier
SEEDS = 15  # per drawn model and mode
#: The formulas: reach the goal and stay (the rare trap breaks it), or avoid the trap.
FORMULAS = RARE_FORMULAS


@st.composite
def rare_models(draw):
    """A model of :func:`conftest.rare_successor_mdps`, a formula and the samples per pair."""
    mdp = draw(rare_successor_mdps())
    return mdp, draw(st.sampled_from(FORMULAS)), draw(st.sampled_from((100, 1000, 10_000)))


def _miss_bound(mdp, n):
    """``Σ_(s,a,j) (1 − p_j)^n`` over true successors: bounds Pr[some successor unseen]."""
    p = np.concatenate([matrix.data for matrix in mdp.transitions])
    return float(np.minimum(np.sum((1 - p[p > 0]) ** n), 1.0))


def _wrong(certificate, pmax, policy_exact, robust_exact):
    tolerance = 1e-9
    return (certificate.lower > pmax + tolerance or certificate.upper < pmax - tolerance
            or certificate.policy_lower > policy_exact + tolerance
            or certificate.lower > robust_exact + tolerance)


RUNS = {"all": [0, 0], "declared": [0, 0], "min-probability": [0, 0], "observed": [0, 0]}
OBSERVED_BOUND = [0.0]  # Σ over observed runs of δ + Pr[a successor unseen]


def test_no_mode_is_wrong_more_often_than_its_delta_allows():
    @settings(max_examples=8, deadline=None)
    @given(rare_models(), st.booleans())
    def check(drawn, keep_trivial):
        mdp, formula, n = drawn
        best = max_satisfaction(mdp, formula)
        assert abs(best.probability - max_satisfaction_lp(mdp, formula).probability) < 1e-9
        pmax = best.probability
        smallest = min(float(m.data[m.data > 0].min()) for m in mdp.transitions)
        missed_somewhere = False
        for mode in RUNS:
            support = {"min-probability": "all"}.get(mode, mode)
            P = smallest if mode == "min-probability" else None
            samples = n
            if P is not None:  # enough samples that missing a successor costs at most δ/2:
                # 4 states per pair, (1 − P)^n each, over every pair
                pairs = mdp.n_states * mdp.n_actions
                samples = max(n, math.ceil(math.log(8 * pairs / DELTA) / -math.log1p(-P)))
            for seed in range(SEEDS):
                model = sample_interval_mdp(mdp_sampler(mdp), samples, like=mdp, delta=DELTA,
                                            support=support, min_probability=P, seed=seed)
                assert model.delta_support <= DELTA / 2 + 1e-12
                certificate = certify(model, formula, best.policy)
                robust_exact = satisfaction_probability(mdp, formula,
                                                        certificate.robust_policy)
                RUNS[mode][0] += 1
                RUNS[mode][1] += _wrong(certificate, pmax, pmax, robust_exact)
                if mode == "observed":
                    seen = [model.upper[a] > 0 for a in range(mdp.n_actions)]
                    missed_somewhere |= any(((m > 0) > s).nnz for m, s in
                                            zip(mdp.transitions, seen))
                    OBSERVED_BOUND[0] += DELTA + _miss_bound(mdp, n)
        # non-trivial: the observed support's assumption failed in some seed
        TALLY.steer("rare successor unseen", missed_somewhere, keep_trivial)

    check()
    for mode in ("all", "declared", "min-probability"):
        runs, wrong = RUNS[mode]
        # each run is wrong with probability <= δ, independently: Bin(runs, δ) dominates
        assert wrong <= binom.ppf(1 - 1e-6, runs, DELTA), (mode, wrong, runs)
    assert RUNS["all"][0] == RUNS["min-probability"][0] >= 8 * SEEDS, RUNS
    runs, wrong = RUNS["observed"]
    # observed holds only with its assumption: wrong at most δ + Pr[a successor unseen]
    slack = math.sqrt(runs * math.log(1e6) / 2)  # Hoeffding, for the sum of Bernoullis
    assert wrong <= OBSERVED_BOUND[0] + slack, (wrong, OBSERVED_BOUND[0])


def test_observed_without_its_assumption_is_wrong_far_more_often_than_delta():
    # the report: 200 samples, the trap (0.001) unseen with probability 0.999^200
    pmax = max_satisfaction_lp(TRAP, TRAP_SPEC).probability
    assert abs(pmax - 0.999) < 1e-12
    wrong = {"observed": 0, "all": 0, "declared": 0}
    for seed in range(100):
        for mode in wrong:
            model = sample_interval_mdp(mdp_sampler(TRAP), 200, like=TRAP, delta=0.05,
                                        support=mode, seed=seed)
            certificate = certify(model, TRAP_SPEC)
            wrong[mode] += not certificate.lower <= pmax <= certificate.upper
    # Pr[trap unseen] = 0.999^200 = 0.819; then lower = upper = 1 > 0.999
    assert wrong["observed"] >= binom.ppf(1e-6, 100, 0.999**200) > 5 * 0.05 * 100
    assert wrong["all"] == wrong["declared"] == 0


def test_every_certificate_names_its_assumptions():
    counts = [sp.csr_matrix(np.array([[0, 20000, 0], [0, 20000, 0], [0, 0, 20000]]))]
    lines = {}
    for mode, P in (("all", None), ("declared", None), ("observed", None), ("all", 1e-3),
                    ("declared", 1e-3)):
        model = interval_mdp_from_counts(counts, like=TRAP, delta=0.05, support=mode,
                                         min_probability=P)
        certificate = certify(model, TRAP_SPEC)
        assert certificate.assumptions == model.assumptions
        lines[mode, P] = "\n".join(certificate.assumptions)
        assert "samples: independent draws" in lines[mode, P]
        assert f"support {mode}" in lines[mode, P]
        assert "Clopper-Pearson" in lines[mode, P] and "delta 0.05" in lines[mode, P]
    assert "ASSUMED" not in lines["all", None]
    assert "ASSUMED that every true successor was observed" in lines["observed", None]
    # with P: the share of δ spent on missing a successor, (1 − P)^n per true successor, at
    # most min(candidates, ⌊1/P⌋) of them per pair: 3 per pair with "all", 2, 1, 1 declared
    assert "probability >= 0.001" in lines["all", 1e-3]
    model = interval_mdp_from_counts(counts, like=TRAP, delta=0.05, min_probability=1e-3)
    assert model.delta_support == pytest.approx(3 * 3 * (1 - 1e-3) ** 20000, rel=1e-9)
    declared = interval_mdp_from_counts(counts, like=TRAP, support="declared",
                                        min_probability=1e-3)
    assert declared.delta_support == pytest.approx(4 * (1 - 1e-3) ** 20000, rel=1e-9)


def test_declared_support_is_the_models_and_unseen_declared_successors_keep_mass():
    counts = [sp.csr_matrix(np.array([[0, 200, 0], [0, 200, 0], [0, 0, 200]]))]
    declared = interval_mdp_from_counts(counts, like=TRAP, delta=0.05, support="declared")
    assert declared.n_entries == 4  # 0 -> 1, 0 -> 2, 1 -> 1, 2 -> 2
    # 0 -> 2 unseen in 200: Clopper–Pearson's upper end for 0 of 200 at level δ/4
    assert declared.upper[0][0, 2] == pytest.approx(1 - (0.05 / 4 / 2) ** (1 / 200), rel=1e-9)
    assert declared.lower[0][0, 2] == 0.0 and declared.upper[0][1, 0] == 0.0
    full = interval_mdp_from_counts(counts, like=TRAP, delta=0.05)  # the default: "all"
    assert full.support == "all" and full.n_entries == 9 and full.upper[0][1, 0] > 0
    with pytest.raises(ArgumentError, match=r"support='declared': expected like=MDP"):
        interval_mdp_from_counts(counts, valuations={"x": [0, 1, 0]}, support="declared")
    with pytest.raises(ArgumentError, match=r"got None \(the observed support is an assumption"):
        interval_mdp_from_counts(counts, like=TRAP, support=None)


def test_min_probability_excludes_the_unseen_raises_the_seen_and_refuses_too_few_samples():
    counts = [sp.csr_matrix(np.array([[0, 9990, 10], [0, 10000, 0], [0, 0, 10000]]))]
    model = interval_mdp_from_counts(counts, like=TRAP, delta=0.05, min_probability=1e-3)
    assert model.n_entries == 4 and model.upper[0][1, 0] == 0.0  # unseen: excluded
    # the seen 0 -> 2 (10 of 10 000, Clopper–Pearson's lower end ~4.8e-4) is raised to P
    assert model.lower[0][0, 2] == pytest.approx(1e-3)
    # (1 − 10⁻³)^200 = 0.82 per successor: far above δ, refused with the samples needed
    few = [sp.csr_matrix(np.array([[0, 200, 0], [0, 200, 0], [0, 0, 200]]))]
    with pytest.raises(ArgumentError, match=r"min_probability 0\.001: .* expected about \d+ "):
        interval_mdp_from_counts(few, like=TRAP, min_probability=1e-3)
    # data against the assumption: three successors seen, at most two of probability >= 0.4
    against = [sp.csr_matrix(np.array([[300, 300, 400], [0, 1000, 0], [0, 0, 1000]]))]
    with pytest.raises(ArgumentError, match=r"the assumption is false for these data"):
        interval_mdp_from_counts(against, like=TRAP, min_probability=0.4)
    with pytest.raises(ArgumentError, match=r"expected the 'all' or a declared support"):
        interval_mdp_from_counts(counts, like=TRAP, support="observed", min_probability=1e-3)


def test_non_trivial_draws():
    TALLY.assert_share(0.3, least=5)


def test_the_interval_mdp_stays_within_its_estimate_and_a_larger_one_is_refused():
    import tracemalloc

    from stlverify.certify.intervals import interval_bytes, sample_counts
    from stlverify.errors import SizeError
    from stlverify.mdp.gridworld import GridWorld

    world = GridWorld(10, 10)
    counts = sample_counts(mdp_sampler(world), world.n_states, world.n_actions, 100, seed=0)
    pairs = int(world.enabled.sum())
    declared = sum(int(m.nnz) for m in world.transitions)
    for support, entries in (("all", pairs * world.n_states), ("declared", declared),
                             ("observed", pairs * world.n_states)):
        for method in ("clopper-pearson", "confidence-sequence", "l1"):
            tracemalloc.start()  # the allocations themselves, measured: a second way
            interval_mdp_from_counts(counts, like=world, support=support, method=method)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            assert peak <= interval_bytes(world.n_states, entries), (support, method, peak)
    # the default support on 40 000 states: S entries per pair, refused before sampling
    calls = []

    def sampler(s, a, n, rng):
        calls.append((s, a))
        return np.eye(40_000, dtype=np.int64)[s] * n

    big = GridWorld(200, 200)
    with pytest.raises(SizeError, match="sampled interval MDP of 40000 states"):
        sample_interval_mdp(sampler, 10, like=big, memory_budget=2**30)
    assert calls == []


def test_certify_refuses_an_interval_mdp_past_the_memory_budget_in_one_line(capsys):
    from stlverify.cli import main

    status = main(["certify", "--grid", "300x300", "--init", "0.5,0.5", "--spec",
                   "F[0,4] G[0,0] (x > 20)", "--samples", "10", "--delta", "0.05", "--seed",
                   "0", "--memory-budget", "500MB"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert "interval MDP of 90000 states x 9 actions would need" in err[0]
    assert "--memory-budget" in err[0]
