"""The unrolled interval product, its interval DRN, and Storm's robust answers on it."""

import numpy as np
import pytest
from conftest import extra, masked_instances, needs
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.certify.export import (
    export_interval_drn,
    read_interval_drn,
    robust_reachability,
    unrolled_interval_product,
)
from stlverify.certify.intervals import IntervalMDP, mdp_sampler, sample_interval_mdp
from stlverify.certify.robust import robust_satisfaction
from stlverify.solve import max_satisfaction
from stlverify.strategies import instances
from stlverify.solve.unrolled import unrolled_product

_DRAWN = instances(n_states=(2, 4), n_actions=(1, 3), max_bound=2, sparsity=0.3)


@st.composite
def _steered(draw):
    # of up to 8 draws, the first with 0 < Pmax < 1 (the share is asserted)
    for _ in range(8):
        mdp, formula, _ = draw(_DRAWN)
        if 0 < max_satisfaction(mdp, formula).probability < 1:
            break
    return mdp, formula, draw(st.integers(5, 200)), draw(st.integers(0, 2**32 - 1))


def _stormpy_with_intervals():
    stormpy = extra("stormpy")
    needs(hasattr(stormpy, "Interval") and hasattr(stormpy, "UncertaintyResolutionMode"),
          "this stormpy has no interval models (stormpy.Interval, "
          "UncertaintyResolutionMode): Storm >= 1.9 / stormpy 2 needed")
    return stormpy


def test_degenerate_unrolled_product_is_the_exact_one():
    @settings(max_examples=30, deadline=None)
    @given(_steered())
    def check(drawn):
        mdp, formula, _, _ = drawn
        exact = unrolled_product(mdp, formula)
        ours = unrolled_interval_product(IntervalMDP.exact(mdp), formula)
        assert ours.n_states == exact.n_states and ours.initial == exact.initial
        assert np.array_equal(ours.time, exact.time) and np.array_equal(ours.state, exact.state)
        for a in range(mdp.n_actions):
            expected = exact.mdp.transitions[a].toarray()
            assert np.allclose(ours.lower[a].toarray(), expected, atol=1e-15)
            assert np.allclose(ours.upper[a].toarray(), expected, atol=1e-15)

    check()


def test_robust_reachability_equals_robust_backward_induction_and_reads_back(tmp_path):
    nontrivial = []

    @settings(max_examples=40, deadline=None)
    @given(_steered())
    def check(drawn):
        mdp, formula, n, seed = drawn
        model = sample_interval_mdp(mdp_sampler(mdp), n, like=mdp, seed=seed)
        unrolled = unrolled_interval_product(model, formula)
        for maximise in (True, False):
            for pessimistic in (True, False):
                implicit = robust_satisfaction(model, formula, maximise=maximise,
                                               pessimistic=pessimistic).probability
                layered = robust_reachability(unrolled, maximise, pessimistic)[unrolled.initial]
                assert abs(implicit - layered) <= 1e-12
        path = tmp_path / "model.drn"
        export_interval_drn(unrolled, path)
        lower, upper, labels = read_interval_drn(path)
        for a in range(model.n_actions):
            assert (lower[a] != unrolled.lower[a]).nnz == 0
            assert (upper[a] != unrolled.upper[a]).nnz == 0
        for name in ("init", "accept", "reject"):
            assert np.array_equal(labels[name], unrolled.labels[name])
        low = robust_satisfaction(model, formula).probability
        high = robust_satisfaction(model, formula, pessimistic=False).probability
        nontrivial.append(high - low > 1e-6)

    check()
    assert np.mean(nontrivial) >= 0.3, np.mean(nontrivial)


def test_storm_robust_values_equal_stlverify(tmp_path):
    _stormpy_with_intervals()
    from stlverify.certify.export import check_interval_drn

    nontrivial = []

    @settings(max_examples=25, deadline=None)
    @given(_steered())
    def check(drawn):
        mdp, formula, n, seed = drawn
        # Storm needs positive lower bounds (graph preservation): the observed support gives
        # them; this checks the file's arithmetic, not the support's assumption
        model = sample_interval_mdp(mdp_sampler(mdp), n, like=mdp, seed=seed,
                                    support="observed")
        path = tmp_path / "model.drn"
        export_interval_drn(unrolled_interval_product(model, formula), path)
        values = {}
        for maximise in (True, False):
            for pessimistic in (True, False):
                ours = robust_satisfaction(model, formula, maximise=maximise,
                                           pessimistic=pessimistic).probability
                storm = check_interval_drn(path, maximise, pessimistic)
                assert abs(ours - storm) <= 1e-9, (maximise, pessimistic, ours, storm)
                values[maximise, pessimistic] = ours
        # Storm's relative modes: robust = nature against the policy, cooperative = with it
        for maximise in (True, False):
            robust = check_interval_drn(path, maximise, resolution="robust")
            cooperative = check_interval_drn(path, maximise, resolution="cooperative")
            assert abs(robust - values[maximise, maximise]) <= 1e-9
            assert abs(cooperative - values[maximise, not maximise]) <= 1e-9
        nontrivial.append(values[True, False] - values[True, True] > 1e-6)

    check()
    assert np.mean(nontrivial) >= 0.3, np.mean(nontrivial)


def test_disabled_actions_make_no_interval_choice_and_storm_agrees(tmp_path):
    # masked random models (tests/conftest.py), sampled into interval MDPs
    _stormpy_with_intervals()
    from stlverify.certify.export import check_interval_drn

    @settings(max_examples=15, deadline=None)
    @given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
           st.integers(20, 200), st.integers(0, 2**32 - 1))
    def check(drawn, n, seed):
        mdp, formula, _ = drawn
        model = sample_interval_mdp(mdp_sampler(mdp), n, like=mdp, seed=seed,
                                    support="observed")  # positive lower bounds, for Storm
        unrolled = unrolled_interval_product(model, formula)
        path = tmp_path / "model.drn"
        counts = export_interval_drn(unrolled, path)
        _, upper, _ = read_interval_drn(path)
        assert counts.choices == sum(int((np.diff(u.indptr) > 0).sum()) for u in unrolled.upper)
        assert all((u != v).nnz == 0 for u, v in zip(upper, unrolled.upper))
        for maximise in (True, False):
            ours = robust_satisfaction(model, formula, maximise=maximise).probability
            assert abs(ours - check_interval_drn(path, maximise, True)) <= 1e-9

    check()


def test_the_file_names_its_assumptions_and_storm_is_not_given_zero_lower_bounds(tmp_path):
    from stlverify.certify.export import check_interval_drn
    from stlverify.errors import StlVerifyError
    from stlverify.mdp.model import MDP

    coin = MDP([[[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]], {"x": [0.0, 1.0, 2.0]},
               initial=0)
    for support, named in (("all", "support all: no assumption"),
                           ("declared", "support declared: ASSUMED"),
                           ("observed", "support observed: ASSUMED")):
        model = sample_interval_mdp(mdp_sampler(coin), 300, like=coin, seed=1, support=support)
        unrolled = unrolled_interval_product(model, "F[0,1] G[0,0] x > 1.5")
        path = tmp_path / f"{support}.drn"
        export_interval_drn(unrolled, path)
        header = [line for line in path.read_text().splitlines() if line.startswith("//")]
        assumed = [line.removeprefix("// assumption: ") for line in header[2:]]
        assert assumed == list(model.assumptions) and any(named in line for line in assumed)
        # the file reads back whatever its comments say
        lower, upper, _ = read_interval_drn(path)
        assert all((u != v).nnz == 0 for u, v in zip(upper, unrolled.upper))
        if support == "all":  # 0 -> 2 is possible but unseen: a zero lower bound
            assert min(float(m.data.min()) for m in lower) == 0.0
            with pytest.raises(StlVerifyError, match=r"lower bound 0 .*graph preservation"):
                check_interval_drn(path)
