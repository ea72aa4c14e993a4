"""The paper's Theorem 1, checked against exact numbers.

Theorem 1 claims that a policy π3* optimal for Problem 3 (the log-sum-exp surrogate on the
F-MDP) loses at most ``log(T − τ + 2)/β`` of satisfaction probability against the true optimum
π1* of Problem 1 (τ = H + 1)::

    Pr^{π1*}[Φ] − log(T − τ + 2)/β  ≤  Pr^{π3*}[Φ]  ≤  Pr^{π1*}[Φ]

Its proof swaps an expectation and a logarithm, so the statement is treated as a claim to test.
Problem 3 usually has many optimal policies (ties), and they can differ in Pr[Φ], so the
check reports the whole range: the minimum and maximum of Pr[Φ] over every time-indexed
policy on the F-MDP that is optimal for Problem 3, each found by backward induction with the
actions restricted, at every state and time, to Problem 3's optimal ones. Problem 3's optimal
policies do not depend on β (docs/semantics.md, "Rewards and the count form"); only the
claimed gap does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stlverify.errors import StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.monitors import DEFAULT_MEMORY_BUDGET, JointMonitor
from stlverify.policy import Policy
from stlverify.product import FlagMDP, Product, TauMDP, as_decomposition, exact_product
from stlverify.solve.backward import (
    check_beta,
    evaluate_satisfaction,
    solve_reward,
    solve_satisfaction,
)
from stlverify.solve.reachable import reachable_restricted
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition

__all__ = ["TOLERANCE", "BoundCheck", "check_bound"]

#: Slack allowed in each inequality, for rounding in the exact numbers.
TOLERANCE = 1e-9


@dataclass(frozen=True)
class BoundCheck:
    """Both sides of Theorem 1 on one instance, and whether each inequality holds.

    Attributes
    ----------
    pr_optimal : float
        ``Pr^{π1*}[Φ]``, the exact maximum over all policies (Problem 1).
    pr_lse_min, pr_lse_max : float
        The least and greatest ``Pr[Φ]`` over the policies optimal for Problem 3.
    gap : float
        The claimed loss ``log(T − τ + 2)/β``.
    lower_bound : float
        ``pr_optimal − gap``.
    lower_holds : bool
        ``lower_bound ≤ pr_lse_min``: the claim holds for every Problem-3-optimal policy.
    lower_holds_for_some : bool
        ``lower_bound ≤ pr_lse_max``: it holds for at least one of them.
    upper_holds : bool
        ``pr_lse_max ≤ pr_optimal`` (true for any policy; a check of the numbers).
    holds : bool
        ``lower_holds and upper_holds``.
    range_exact : bool
        Whether ``[pr_lse_min, pr_lse_max]`` is exactly the range over F-MDP policies. True when
        the formula is aligned (the F-MDP state is all the exact judge needs). For a misaligned
        formula the range is computed on MDP × flags × exact monitor, over policies that may
        also read the exact monitor — an outer bound — and is exact when flag policies
        extracted from it attain both ends.
    aligned : bool
        Whether every sub-formula is ``[0, H]`` (then the paper's flags are exact).
    certain : bool
        Whether ``holds`` is certain for F-MDP policies: always for an exact range; for an outer
        one, when the bound holds on it, or when an extracted flag policy violates it.
    pr_lse_min_attained, pr_lse_max_attained : float
        Pr[Φ] of Problem-3-optimal flag policies extracted from the two bounds (equal to the
        bounds when the range is exact).
    beta, T, tau, n_windows, expected_count : float, int, int, int, float
        β; the horizon T = hrz(Φ); τ = H + 1; the number of windows; Problem 3's optimal
        expected number of satisfied windows.
    pr_learned : float or None
        The exact ``Pr[Φ]`` of a given learned policy, if one was passed.
    learned_lower_holds : bool or None
        ``lower_bound ≤ pr_learned``.
    """

    pr_optimal: float
    pr_lse_min: float
    pr_lse_max: float
    gap: float
    lower_bound: float
    lower_holds: bool
    lower_holds_for_some: bool
    upper_holds: bool
    holds: bool
    range_exact: bool
    aligned: bool
    certain: bool
    pr_lse_min_attained: float
    pr_lse_max_attained: float
    beta: float
    T: int
    tau: int
    n_windows: int
    expected_count: float
    initial: int
    pr_learned: float | None = None
    learned_lower_holds: bool | None = None


def _reader(judged: Product) -> np.ndarray | None:
    """The F-MDP state each state of the judged product's monitor reads, if it is a joint one."""
    if not isinstance(judged.monitor, JointMonitor):
        return None
    return judged.monitor.reader_state(np.arange(judged.shape[1]))


def _range_over_optimal(
    flags: FlagMDP, judged: Product, optimal: np.ndarray, initial: int
) -> tuple[float, float, float, float]:
    """min and max of Pr[Φ] over policies choosing, at every (t, s, k), an optimal action.

    Returns the two bounds and the exact Pr of two flag policies extracted from them (equal to
    the bounds when the formula is aligned; for a misaligned one the bounds may need to read
    the exact monitor, and the extracted policies say what a flag policy attains).
    """
    reader = _reader(judged)
    joint = reader is not None
    if not joint:
        reader = np.arange(judged.shape[1])
    start = judged.initial_state(initial)

    def allowed_of(t, s, m):
        return optimal[t][s, reader[m]]  # (n, A)

    bounds, attained = [], []
    for maximise in (False, True):
        # the one engine over the (t, s, m) the start reaches, actions restricted to the
        # optimal ones of Problem 3
        reached = reachable_restricted(judged, start, allowed_of, maximise)
        bounds.append(float(np.clip(reached.value, 0.0, 1.0)))
        if joint:
            # a flag policy: the first optimal action everywhere, the bound's choices where
            # the start reaches
            table = np.argmax(optimal, axis=-1).astype(np.int16)  # (T, S, M_flags)
            policy = reached.policy(judged.shape)
            for t in range(len(policy.layers)):  # a loop over time layers
                s, j, choice = policy.reached(t)
                table[t, s, reader[j]] = choice
            attained.append(
                evaluate_satisfaction(flags, Policy("flags", table), initial, judged=judged)
            )
        else:
            attained.append(bounds[-1])
    return bounds[0], bounds[1], attained[0], attained[1]


def _given(product, built, name: str, mdp: MDP, decomposition: Decomposition):
    """`product` if it was given and fits `mdp` and the formula, else the one `built` makes."""
    if product is None:
        return built()
    if product.mdp is not mdp or product.decomposition != decomposition:
        raise StlVerifyError(
            f"{name}: expected a product of the given mdp and formula, got {product!r} "
            f"for {product.decomposition.formula}"
        )
    return product


def check_bound(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    beta: float,
    initial: int | None = None,
    learned: Policy | None = None,
    tie_tolerance: float = 1e-12,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    *,
    flags: FlagMDP | None = None,
    exact: Product | None = None,
    judged: Product | None = None,
    tau_mdp: TauMDP | None = None,
) -> BoundCheck:
    """Check Theorem 1 on one instance: both sides, over every Problem-3-optimal policy.

    Three products are built, once each: the F-MDP (Problem 3), MDP × exact monitor
    (Problem 1) and MDP × flags × exact monitor, where flag policies are judged (the F-MDP
    itself when the formula is aligned). Problems 1 and 3 and the policies' values are computed
    by the solvers of :mod:`stlverify.solve.backward` on these products
    (:func:`~stlverify.solve.backward.solve_satisfaction`,
    :func:`~stlverify.solve.backward.solve_reward` with the optimal action sets,
    :func:`~stlverify.solve.backward.evaluate_satisfaction`); only the range over Problem 3's
    optimal policies is computed here. Products already built for `mdp` and `formula` can be
    passed in instead, and are then not built again; :class:`stlverify.Problem` does that.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    beta : float
        The log-sum-exp constant β > 0.
    initial : int, optional
        Defaults to ``mdp.initial``.
    learned : Policy, optional
        A learned policy (e.g. ``q_learning(...).policy``) to compare as well.
    tie_tolerance : float
        Problem 3's actions within this relative tolerance of the best count as optimal.
    memory_budget : int, optional
        Bytes each product and table may take (default 4 GiB); ignored for products passed in,
        which keep their own.
    flags : FlagMDP, optional
        ``FlagMDP(mdp, formula)``.
    exact : Product, optional
        ``exact_product(mdp, formula)``.
    judged : Product, optional
        ``flags.judged()``.
    tau_mdp : TauMDP, optional
        ``TauMDP(mdp, formula)``, where a learned ``"tau"`` policy is judged (built for it
        otherwise).

    Returns
    -------
    BoundCheck

    Raises
    ------
    StlVerifyError
        For a bad β, or a product passed in that was built for another model or formula.
    SizeError
        If a product or table would exceed the memory budget.

    Examples
    --------
    Two moves from state 0: a sure one to a state that satisfies one window of two, and a
    gamble that satisfies both (probability 0.4) or none. Problem 3 (expected number of
    satisfied windows: 1 against 0.8) takes the sure move, Problem 1 (probability that both
    are) the gamble:

    >>> import numpy as np
    >>> from stlverify.mdp.model import MDP
    >>> P = np.zeros((2, 4, 4))
    >>> P[0, 0, 1] = 1.0                       # sure: to state 1
    >>> P[1, 0, 2], P[1, 0, 3] = 0.4, 0.6      # gamble: to 2 (good) or 3 (bad)
    >>> P[:, 1, 3] = P[:, 2, 2] = P[:, 3, 3] = 1.0
    >>> mdp = MDP.from_dense(P, {"x": [1, 1, 1, 0]}, initial=0)
    >>> check = check_bound(mdp, "G[1,2] G[0,0] x > 0", beta=10)
    >>> check.pr_optimal, check.pr_lse_min, check.pr_lse_max
    (0.4, 0.0, 0.0)
    >>> round(check.gap, 4), check.holds                 # log(T - tau + 2)/beta = log(3)/10
    (0.1099, False)

    The products, built once, serve several checks:

    >>> from stlverify.product import FlagMDP, exact_product
    >>> flags = FlagMDP(mdp, "G[1,2] G[0,0] x > 0")
    >>> products = dict(flags=flags, exact=exact_product(mdp, flags.decomposition),
    ...                 judged=flags.judged())
    >>> [check_bound(mdp, flags.decomposition, beta, **products).holds for beta in (1, 10)]
    [True, False]
    """
    beta = check_beta(beta)
    decomposition = as_decomposition(formula)
    flags = _given(flags, lambda: FlagMDP(mdp, decomposition, memory_budget), "flags", mdp,
                   decomposition)
    exact = _given(exact, lambda: exact_product(mdp, decomposition, memory_budget), "exact",
                   mdp, decomposition)
    judged = _given(judged, flags.judged, "judged", mdp, decomposition)
    if tau_mdp is not None:
        tau_mdp = _given(tau_mdp, None, "tau_mdp", mdp, decomposition)
    start = flags.initial_state(initial)
    s0 = int(flags.decode(start)[0])
    pr_optimal = solve_satisfaction(exact, s0).probability
    surrogate = solve_reward(flags, beta, s0, action_sets=True, tie_tolerance=tie_tolerance)
    expected_count, optimal_actions = surrogate.expected_count, surrogate.optimal_actions
    low, high, low_attained, high_attained = _range_over_optimal(
        flags, judged, optimal_actions, s0
    )
    T, tau = decomposition.T, decomposition.H + 1
    gap = math.log(T - tau + 2) / beta
    lower_bound = pr_optimal - gap
    pr_learned = learned_holds = None
    if learned is not None:
        pr_learned = _learned_probability(
            learned, flags, exact, judged, tau_mdp, s0, memory_budget
        )
        learned_holds = lower_bound <= pr_learned + TOLERANCE
    lower_holds = lower_bound <= low + TOLERANCE
    upper_holds = high <= pr_optimal + TOLERANCE
    range_exact = decomposition.is_aligned or (
        abs(low - low_attained) <= TOLERANCE and abs(high - high_attained) <= TOLERANCE
    )
    # holds on the outer range is certain; a failure is certain if a flag policy shows it
    certain = range_exact or lower_holds or lower_bound > low_attained + TOLERANCE
    return BoundCheck(
        pr_optimal=pr_optimal,
        pr_lse_min=low,
        pr_lse_max=high,
        gap=gap,
        lower_bound=lower_bound,
        lower_holds=lower_holds,
        lower_holds_for_some=lower_bound <= high + TOLERANCE,
        upper_holds=upper_holds,
        holds=lower_holds and upper_holds,
        range_exact=range_exact,
        aligned=decomposition.is_aligned,
        certain=certain,
        pr_lse_min_attained=low_attained,
        pr_lse_max_attained=high_attained,
        beta=float(beta),
        T=T,
        tau=tau,
        n_windows=len(decomposition.window_times),
        expected_count=expected_count,
        initial=s0,
        pr_learned=pr_learned,
        learned_lower_holds=learned_holds,
    )


def _learned_probability(
    learned: Policy, flags: FlagMDP, exact: Product, judged: Product,
    tau_mdp: TauMDP | None, initial: int, memory_budget: int,
) -> float:
    """The exact Pr[Φ] of `learned`, on the product whose memory it reads."""
    if not isinstance(learned, Policy):
        return evaluate_satisfaction(flags, learned, initial)  # refuses it
    if learned.memory == "tau":
        if tau_mdp is None:  # built for this one evaluation
            tau_mdp = TauMDP(flags.mdp, flags.decomposition, memory_budget)
        return evaluate_satisfaction(tau_mdp, learned, initial)
    if learned.memory == "exact":
        return evaluate_satisfaction(exact, learned, initial)
    return evaluate_satisfaction(flags, learned, initial, judged=judged)
