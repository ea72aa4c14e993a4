"""check_bound builds each product once, takes products built before, and agrees with the solvers.

The numbers check_bound reports are compared with the package's solvers run separately (Problem 1
also by the linear program, a second method), and the products it builds are counted.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from stlverify.errors import StlVerifyError
from stlverify.mdp.gridworld import GridWorld
from stlverify.policy import Policy
from stlverify.product import FlagMDP, Product, exact_product
from stlverify.solve import max_expected_reward, max_satisfaction, satisfaction_probability
from stlverify.strategies import instances
from stlverify.theorem import check_bound

FAST = settings(deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow])
ALIGNED = "F[0,6] G[0,1] (x>4 & y>4)"
MISALIGNED = "G[0,6] (F[0,2] (x>1 & x<2) | F[1,3] (y>2 & y<3))"


@pytest.fixture
def built(monkeypatch):
    """The monitor types of every product built while the test runs."""
    monitors = []
    original = Product.__init__

    def counting(self, mdp, monitor, *args, **kwargs):
        monitors.append(type(monitor).__name__)
        original(self, mdp, monitor, *args, **kwargs)

    monkeypatch.setattr(Product, "__init__", counting)
    return monitors


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        (ALIGNED, ["FlagMonitor", "ExactMonitor"]),  # the F-MDP judges its own policies
        (MISALIGNED, ["FlagMonitor", "ExactMonitor", "JointMonitor"]),
    ],
)
def test_each_product_is_built_once(built, spec, expected):
    world = GridWorld(6, 6)
    check_bound(world, spec, 50.0, world.cell_of(1.5, 1.5))
    assert sorted(built) == sorted(expected)


def test_learned_flag_policy_is_judged_on_the_same_products(built):
    world = GridWorld(4, 4)
    flags = FlagMDP(world, MISALIGNED)
    built.clear()
    policy = Policy("flags", np.ones((flags.decomposition.T, *flags.shape), np.int16))
    check = check_bound(world, MISALIGNED, 10.0, 0, learned=policy)
    assert sorted(built) == ["ExactMonitor", "FlagMonitor", "JointMonitor"]
    assert check.pr_learned == satisfaction_probability(world, MISALIGNED, policy, 0)


@pytest.mark.parametrize("spec", [ALIGNED, MISALIGNED])
def test_products_passed_in_are_used_and_give_the_same_check(built, spec):
    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    flags = FlagMDP(world, spec)
    products = {"flags": flags, "exact": exact_product(world, spec), "judged": flags.judged()}
    built.clear()
    for beta in (1.0, 50.0):
        given_products = check_bound(world, spec, beta, start, **products)
        assert given_products == check_bound(world, spec, beta, start)
    assert len(built) == 2 * (3 if spec == MISALIGNED else 2)  # only the calls without them


def test_products_of_another_model_or_formula_are_refused():
    world, other = GridWorld(4, 4), GridWorld(4, 4)
    flags = FlagMDP(world, MISALIGNED)
    with pytest.raises(StlVerifyError, match="flags: expected a product of the given mdp"):
        check_bound(other, MISALIGNED, 10.0, 0, flags=flags)
    with pytest.raises(StlVerifyError, match="exact: expected a product"):
        check_bound(world, MISALIGNED, 10.0, 0, exact=exact_product(world, ALIGNED))
    with pytest.raises(StlVerifyError, match="judged: expected a product"):
        check_bound(world, ALIGNED, 10.0, 0, judged=flags.judged())


@pytest.fixture
def no_local_constants(monkeypatch):
    """Pin the constants Hypothesis mixes into its draws from the local modules loaded (empty).

    Hypothesis (6.13x on) also draws literals found in every loaded module outside
    site-packages, so without this the derandomized draws below change whenever any module of
    the package or of the tests does, or another set of them is loaded: 13 of 60 uncertain
    draws run alone, 7 of 60 in the whole suite. Pinned, the draws are the same in any run.
    """
    providers = pytest.importorskip("hypothesis.internal.conjecture.providers")
    if hasattr(providers, "_get_local_constants") and hasattr(providers, "CONSTANTS_CACHE"):
        empty = providers.Constants()
        monkeypatch.setattr(providers, "_get_local_constants", lambda: empty)
        monkeypatch.setattr(providers, "CONSTANTS_CACHE", type(providers.CONSTANTS_CACHE)(1024))


def test_both_sides_agree_with_the_solvers(no_local_constants):
    uncertain = []

    @settings(FAST, max_examples=60, derandomize=True)  # the same draws: a stable share
    @given(instances(n_states=(2, 4), n_actions=(2, 3), max_bound=2, variables=("x", "y"),
                     sparsity=0.25))  # denser rows than the default: more gambles
    def check_instance(instance):
        mdp, formula, beta = instance
        check = check_bound(mdp, formula, beta)
        # Problem 1: the solver's reachable backward induction, and its linear program
        assert check.pr_optimal == max_satisfaction(mdp, formula).probability
        assert check.pr_optimal == pytest.approx(
            max_satisfaction(mdp, formula, method="lp").probability, abs=1e-7
        )
        surrogate = max_expected_reward(mdp, formula, beta, action_sets=True)
        assert check.expected_count == surrogate.expected_count
        # a policy taking Problem 3's first optimal action: its Pr is inside the range
        policy = Policy("flags", np.argmax(surrogate.optimal_actions, axis=-1).astype(np.int16))
        pr = satisfaction_probability(mdp, formula, policy)
        if check.range_exact:
            assert check.pr_lse_min - 1e-12 <= pr <= check.pr_lse_max + 1e-12
        uncertain.append(0.0 < check.pr_optimal < 1.0)

    check_instance()
    # Pr1 strictly between 0 and 1 in a good share of the draws: the numbers are not all 0 or 1
    assert sum(uncertain) >= 0.15 * len(uncertain), f"{sum(uncertain)} of {len(uncertain)}"


def test_bound_check_fields_are_unchanged_by_reuse_on_the_grid():
    # the case studies' numbers, with and without products passed in, field by field
    world = GridWorld(6, 6)
    flags = FlagMDP(world, MISALIGNED)
    alone = check_bound(world, MISALIGNED, 50.0, 7)
    reused = check_bound(world, MISALIGNED, 50.0, 7, flags=flags, judged=flags.judged())
    for field in dataclasses.fields(alone):
        assert getattr(alone, field.name) == getattr(reused, field.name), field.name
