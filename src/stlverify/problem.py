"""One problem — a model, a formula Φ, an initial state — and every answer the toolkit gives.

A :class:`Problem` owns the products its questions need: MDP × exact monitor (Problem 1 and
exact-monitor policies), the F-MDP (Problem 3, Q-learning, flag policies), MDP × flags × exact
monitor (where flag policies are judged when Φ is misaligned), the τ-MDP (its Q-learning and
history policies) and the time-unrolled MDP × exact monitor (the linear programs). Each is
built on first use and kept, so a script that asks for Pmax, Pmin, Problem 3, Theorem 1, a
learned policy and its exact value builds each product once.

Every method runs the solver the matching free function runs, on the same product built the
same way, so each answer is exactly the free function's:

| ``Problem`` method | free function |
|---|---|
| ``max_probability()`` | :func:`~stlverify.solve.backward.max_satisfaction` |
| ``min_probability()`` | :func:`~stlverify.solve.backward.min_satisfaction` |
| ``max_probability(method="lp")`` | :func:`~stlverify.solve.lp.max_satisfaction_lp` |
| ``min_probability(method="lp")`` | ``max_satisfaction_lp(..., maximise=False)`` |
| ``probability(policy)`` | :func:`~stlverify.solve.backward.satisfaction_probability` |
| ``max_expected_reward(beta)`` | :func:`~stlverify.solve.backward.max_expected_reward` |
| ``check_bound(beta)`` | :func:`~stlverify.theorem.check.check_bound` |
| ``q_learning(episodes, beta)`` | :func:`~stlverify.learn.qlearning.q_learning` |
| ``q_learning(episodes, on="automaton")`` | :func:`~stlverify.learn.qlearning.q_learning_automaton` |
| ``rollout(policy, n)`` | :func:`~stlverify.learn.rollout.rollout` |

Examples
--------
Case study 1 of the paper:

>>> from stlverify import GridWorld, Problem
>>> world = GridWorld(6, 6)
>>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> best = problem.max_probability()
>>> round(best.probability, 6), best.product_states
(0.999887, 72)
>>> problem
Problem(F[0,6] G[0,1] (x > 4 & y > 4) on GridWorld(6 x 6), initial=7, horizon=7, built=exact_product)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET, check_budget
from stlverify.errors import FragmentError, LearningError, ModelError, StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import (
    FlagMDP,
    Product,
    TauMDP,
    as_decomposition,
    check_initial_state,
    check_variables,
    exact_product,
)
from stlverify.solve.backward import evaluate_satisfaction, solve_reward, solve_satisfaction
from stlverify.solve.objective import RewardResult, SatisfactionResult, check_beta
from stlverify.solve.reachable import EvaluationCache
from stlverify.solve.unrolled import UnrolledProduct, unroll
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition

if TYPE_CHECKING:  # the learner and the theorem are imported when first asked for
    from stlverify.product.automaton import AutomatonProduct
    from stlverify.solve.robustness import RobustnessDistribution, RobustnessProfile
    from stlverify.learn.curves import LearningCurve
    from stlverify.learn.qlearning import QLearningResult
    from stlverify.learn.rollout import RolloutResult
    from stlverify.learn.schedules import Schedule
    from stlverify.theorem.check import BoundCheck

__all__ = ["Problem", "PRODUCTS"]


def _as_formula(formula: Formula | str) -> Formula:
    if isinstance(formula, str):
        from stlverify.stl.parse import parse

        return parse(formula)
    if isinstance(formula, Decomposition):
        return formula.formula
    if not isinstance(formula, Formula):
        raise StlVerifyError(f"formula: expected a Formula or its text, got {formula!r}")
    return formula

#: The products a :class:`Problem` builds on first use, in the order :attr:`Problem.built` lists.
PRODUCTS = ("exact_product", "flag_mdp", "judged", "tau_mdp", "unrolled", "automaton_product")

#: Where Q-learning runs: ``"fmdp"``, the paper's F-MDP, ``"tau"``, the τ-MDP, or
#: ``"automaton"``, MDP × compiled monitor (any bounded formula).
LEARN_ON = ("fmdp", "tau", "automaton")

# the product whose memory a policy reads, by its Policy.memory
_PRODUCT_READ = {"exact": "exact_product", "flags": "flag_mdp", "tau": "tau_mdp",
                 "automaton": "automaton_product"}


class Problem:
    """A model, a formula Φ and an initial state, with the products built once for every question.

    Parameters
    ----------
    model : MDP
        The model, e.g. a :class:`~stlverify.mdp.gridworld.GridWorld`.
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    initial : int, optional
        The initial MDP state; the model's own by default.
    memory_budget : int, optional
        Bytes (default 4 GiB) each product, and each solve on it, may take — the limit the
        free functions apply to each call, so that every answer, and every
        :class:`~stlverify.errors.SizeError`, is the free function's whatever was asked
        before. (One running total over all the products would make an answer depend on the
        order of the questions: a τ-MDP built for a roll-out would make a later linear program
        refuse to run.) The products built are held together: :attr:`built` says which.

    Attributes
    ----------
    model : MDP
    formula : Formula
        Φ.
    decomposition : Decomposition
        Φ in the fragment's layers.
    horizon : int
        T = hrz(Φ); trajectories are ``s_0 … s_T``.
    initial : int
        The initial MDP state, checked once.
    memory_budget : int

    Raises
    ------
    ModelError
        If `model` is not an MDP, its states lack a variable Φ reads, or there is no initial
        state or it is out of range.
    ParseError, FragmentError
        If `formula` is not a formula of the fragment.
    StlVerifyError
        If `memory_budget` is not a positive number of bytes.

    Examples
    --------
    Case study 1 (the numbers of :mod:`stlverify`'s own example): the optimum, by backward
    induction and as a linear program, the minimum, Problem 3 and Theorem 1.

    >>> from stlverify import GridWorld, Problem
    >>> world = GridWorld(6, 6)
    >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    >>> best = problem.max_probability()
    >>> round(best.probability, 6), round(problem.max_probability(method="lp").probability, 6)
    (0.999887, 0.999887)
    >>> problem.min_probability().probability, problem.min_probability(method="lp").probability
    (0.0, 0.0)
    >>> round(problem.probability(best.policy), 6)
    0.999887
    >>> surrogate = problem.max_expected_reward(beta=50)
    >>> surrogate.n_windows, round(surrogate.expected_count, 6)
    (7, 3.781479)
    >>> check = problem.check_bound(beta=50)
    >>> round(check.pr_optimal, 6), check.holds
    (0.999887, True)

    Q-learning on the F-MDP with the paper's parameters, the learned policy's exact value, and
    500 roll-outs of it:

    >>> learned = problem.q_learning(2000, beta=50, seed=1)
    >>> exact = problem.probability(learned.policy)
    >>> exact <= best.probability
    True
    >>> problem.rollout(learned.policy, 500, seed=1).n
    500
    >>> problem.built
    ('exact_product', 'flag_mdp', 'judged', 'unrolled')
    """

    def __init__(
        self,
        model: MDP,
        formula: Formula | Decomposition | str,
        initial: int | None = None,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ) -> None:
        if not isinstance(model, MDP):
            raise ModelError(f"model: expected a stlverify MDP, got {type(model).__name__}")
        self.model = model
        self.memory_budget = check_budget(memory_budget)
        try:
            self.decomposition: Decomposition | None = as_decomposition(formula)
        except FragmentError as error:
            # any bounded formula: solved exactly on the compiled monitor; the paper's
            # constructions (F-MDP, τ-MDP, Problem 3, Theorem 1) need the fragment
            self.decomposition, self._outside_fragment = None, error
            self.formula = _as_formula(formula)
            self.horizon = self.formula.horizon
            missing = sorted(self.formula.variables() - set(model.variables))
            if missing:
                raise ModelError(
                    f"the formula reads variable {missing[0]!r}, which the model's states do "
                    f"not have (they have {', '.join(map(repr, model.variables)) or 'none'})"
                ) from None
        else:
            self.formula = self.decomposition.formula
            self.horizon = self.decomposition.T
            check_variables(model, self.decomposition)
        self.initial = check_initial_state(model, initial)
        #: the forward exploration :meth:`probability` keeps to evaluate the next policy on
        #: the same product, the values the same to the bit: within each evaluation's memory
        #: budget, and at most half the budget in all (the problem's other solves do not
        #: count what it keeps, so it leaves them the other half)
        self.evaluations = EvaluationCache(limit=self.memory_budget // 2)

    @property
    def in_fragment(self) -> bool:
        """Whether Φ is in the paper's fragment, where the F-MDP, the τ-MDP, Problem 3 and
        Theorem 1 are defined; every formula is solved exactly either way."""
        return self.decomposition is not None

    def _fragment(self, what: str) -> Decomposition:
        if self.decomposition is None:
            raise FragmentError(
                self._outside_fragment.layer, self._outside_fragment.node,
                f"{what} is the paper's construction for its fragment; "
                f"{self._outside_fragment.reason}",
            )
        return self.decomposition

    # -- the products, each built on first use --------------------------------------------------

    @cached_property
    def exact_product(self) -> Product:
        """MDP × exact monitor (:func:`~stlverify.product.exact_product`); the fragment only."""
        return exact_product(self.model, self._fragment("the exact monitor"), self.memory_budget)

    @cached_property
    def flag_mdp(self) -> FlagMDP:
        """The paper's F-MDP (:class:`~stlverify.product.FlagMDP`)."""
        return FlagMDP(self.model, self._fragment("the F-MDP"), self.memory_budget)

    @cached_property
    def judged(self) -> Product:
        """MDP × flags × exact monitor, where flag policies are judged (:meth:`FlagMDP.judged`).

        The F-MDP itself when Φ is aligned.
        """
        return self.flag_mdp.judged()

    @cached_property
    def tau_mdp(self) -> TauMDP:
        """The τ-MDP (:class:`~stlverify.product.TauMDP`)."""
        return TauMDP(self.model, self._fragment("the τ-MDP"), self.memory_budget)

    @cached_property
    def unrolled(self) -> UnrolledProduct:
        """MDP × exact monitor unrolled in time from the initial state, for the linear programs.

        :func:`~stlverify.solve.unrolled.unroll` of :attr:`exact_product`.
        """
        return unroll(self.exact_product, self.initial, self.memory_budget)

    @cached_property
    def automaton_product(self) -> AutomatonProduct:
        """MDP × the monitor compiled from Φ (:class:`~stlverify.product.automaton.
        AutomatonProduct`): how a formula outside the fragment is solved."""
        from stlverify.product.automaton import AutomatonProduct

        return AutomatonProduct(self.model, self.formula, memory_budget=self.memory_budget)

    @property
    def built(self) -> tuple[str, ...]:
        """The names of the products built so far, in the order of :data:`PRODUCTS`."""
        return tuple(name for name in PRODUCTS if name in vars(self))

    # -- Problem 1 ------------------------------------------------------------------------------

    def max_probability(
        self, method: str = "backward", every_state: bool = False, *, solver: str | None = None
    ) -> SatisfactionResult:
        """Problem 1: ``max_π Pr^π[s_{0:T} ⊨ Φ]`` over all policies, exactly.

        Parameters
        ----------
        method : {"backward", "lp"}
            Backward induction on :attr:`exact_product`
            (:func:`~stlverify.solve.backward.solve_satisfaction`), or the linear program on
            :attr:`unrolled` (:func:`~stlverify.solve.lp.satisfaction_lp`).
        every_state : bool
            As for :func:`~stlverify.solve.backward.max_satisfaction` (backward only).
        solver : str, optional
            The linear program's cvxpy solver (:func:`~stlverify.solve.lp.max_satisfaction_lp`).

        Returns
        -------
        SatisfactionResult
            Equal, field by field but ``seconds``, to ``max_satisfaction(model, formula,
            initial, method, memory_budget, every_state)``.

        Raises
        ------
        StlVerifyError
            For an unknown `method`, or ``every_state`` with the linear program.
        SizeError, LinearProgramError
            As the solvers raise them.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        >>> round(problem.max_probability().probability, 6)
        0.999887
        """
        return self._satisfaction(True, method, every_state, solver)

    def min_probability(
        self, method: str = "backward", every_state: bool = False, *, solver: str | None = None
    ) -> SatisfactionResult:
        """``min_π Pr^π[s_{0:T} ⊨ Φ]``, by backward induction or the linear program.

        As :meth:`max_probability`, for the minimum: equal to ``min_satisfaction(...)``, and
        with ``method="lp"`` to ``max_satisfaction_lp(..., maximise=False)``.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", 0)
        >>> problem.min_probability().probability      # stay put in the corner
        0.0
        """
        return self._satisfaction(False, method, every_state, solver)

    def _satisfaction(
        self, maximise: bool, method: str, every_state: bool, solver: str | None
    ) -> SatisfactionResult:
        if method not in ("backward", "lp"):
            raise StlVerifyError(f"method: expected 'backward' or 'lp', got {method!r}")
        if method == "lp" and every_state:
            raise StlVerifyError(
                "every_state=True needs method='backward': the LP is posed on the states "
                "the initial state reaches"
            )
        if not self.in_fragment:
            if method == "lp":
                from stlverify.solve.lp import satisfaction_lp

                # on MDP × compiled monitor unrolled in time from the initial state
                return satisfaction_lp(self.automaton_product, self.initial, maximise,
                                       solver=solver, memory_budget=self.memory_budget)
            from stlverify.solve.backward import solve_probability

            return solve_probability(
                self.automaton_product, self.initial, maximise, self.memory_budget, every_state
            )
        if method == "lp":
            from stlverify.solve.lp import satisfaction_lp

            return satisfaction_lp(
                self.exact_product, self.initial, maximise, solver=solver,
                unrolled=self.unrolled, memory_budget=self.memory_budget,
            )
        if method != "backward":
            raise StlVerifyError(f"method: expected 'backward' or 'lp', got {method!r}")
        return solve_satisfaction(
            self.exact_product, self.initial, maximise, every_state, self.memory_budget
        )

    def probability(
        self,
        policy: Policy | Callable[[Any], Any],
        *,
        observation: str | None = None,
        time_in_observation: bool = False,
    ) -> float:
        """The exact ``Pr^π[s_{0:T} ⊨ Φ]`` of a deterministic policy, or of a black-box agent.

        Evaluated on the product whose memory it reads: :attr:`exact_product` for an
        ``"exact"`` policy, :attr:`flag_mdp` judged on :attr:`judged` for ``"flags"``,
        :attr:`tau_mdp` for ``"tau"`` (:func:`~stlverify.solve.backward.evaluate_satisfaction`).

        An agent — a callable from a batch of observations to a batch of actions, a deep-RL
        library's ``predict`` — is run forward over the reached product states, called once
        per time layer, and the policy it followed is evaluated exactly
        (:func:`~stlverify.learn.agents.agent_policy`, whose docstring gives the observation
        encoding).

        Parameters
        ----------
        policy : Policy or callable
            A policy, or an agent ``agent(observations) -> actions``.
        observation : {"fmdp", "tau", "automaton"}, optional
            For an agent: the environment whose observations it reads (the F-MDP's by default
            in the fragment, the compiled monitor's outside it).
        time_in_observation : bool
            For an agent: observations ``{"state": ..., "t": ...}``.

        Returns
        -------
        float
            Equal to ``satisfaction_probability(model, formula, policy, initial)``.

        Raises
        ------
        StlVerifyError
            If `policy` is not a :class:`~stlverify.policy.Policy`.
        PolicyError
            If its table does not fit the product.

        Examples
        --------
        >>> import numpy as np
        >>> from stlverify import GridWorld, Policy, Problem
        >>> world = GridWorld(6, 6)
        >>> spec, stay = "F[0,6] G[0,1] (x>4 & y>4)", Policy("flags", np.full((36, 2), 8))
        >>> Problem(world, spec, world.cell_of(4.5, 4.5)).probability(stay)   # in the goal
        1.0
        >>> Problem(world, spec, world.cell_of(1.5, 1.5)).probability(stay)   # far from it
        0.0
        """
        if not isinstance(policy, Policy) and callable(policy):  # an agent
            from stlverify.learn.agents import agent_policy

            followed = agent_policy(self, policy, observation,
                                    time_in_observation=time_in_observation)
            return self.probability(followed.policy)
        if not isinstance(policy, Policy):
            raise StlVerifyError(
                f"policy: expected a stlverify.policy.Policy, got {type(policy).__name__}"
            )
        if policy.memory == "automaton":
            from stlverify.solve.backward import evaluate_probability

            return evaluate_probability(self.automaton_product, policy, self.initial,
                                        cache=self.evaluations)
        if policy.memory == "tau":
            return evaluate_satisfaction(self.tau_mdp, policy, self.initial)
        if policy.memory == "exact":
            return evaluate_satisfaction(self.exact_product, policy, self.initial,
                                         cache=self.evaluations)
        return evaluate_satisfaction(self.flag_mdp, policy, self.initial, judged=self.judged,
                                     cache=self.evaluations)

    # -- Problem 3 and Theorem 1 ----------------------------------------------------------------

    def max_expected_reward(
        self,
        beta: float = 1.0,
        action_sets: bool = False,
        tie_tolerance: float = 1e-12,
        method: str = "backward",
        *,
        solver: str | None = None,
    ) -> RewardResult:
        """Problem 3: ``max_π E^π[Σ_t r_t]`` on the F-MDP, the paper's log-sum-exp surrogate.

        Parameters
        ----------
        beta : float
            The log-sum-exp constant β > 0; it scales the reported reward, not the policy.
        action_sets, tie_tolerance
            As for :func:`~stlverify.solve.backward.max_expected_reward` (backward only).
        method : {"backward", "lp"}
            Backward induction (:func:`~stlverify.solve.backward.solve_reward`) or the linear
            program (:func:`~stlverify.solve.lp.reward_lp`), both on :attr:`flag_mdp`.
        solver : str, optional
            The linear program's cvxpy solver.

        Returns
        -------
        RewardResult
            Equal, but ``seconds``, to ``max_expected_reward(model, formula, beta, initial,
            action_sets, tie_tolerance, memory_budget)`` (``max_expected_reward_lp`` for the
            linear program).

        Raises
        ------
        StlVerifyError
            For a β that is not positive and finite (before anything is built), an unknown
            `method`, or ``action_sets`` with the linear program.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        >>> round(problem.max_expected_reward(50).expected_count, 6)
        3.781479
        """
        beta = check_beta(beta)
        if method == "lp":
            from stlverify.solve.lp import reward_lp

            if action_sets:
                raise StlVerifyError("action_sets=True needs method='backward'")
            return reward_lp(
                self.flag_mdp, beta, self.initial, solver=solver, memory_budget=self.memory_budget
            )
        if method != "backward":
            raise StlVerifyError(f"method: expected 'backward' or 'lp', got {method!r}")
        return solve_reward(
            self.flag_mdp, beta, self.initial, action_sets, tie_tolerance, self.memory_budget
        )

    def check_bound(
        self, beta: float, learned: Policy | None = None, tie_tolerance: float = 1e-12
    ) -> BoundCheck:
        """Theorem 1 on this instance (:func:`~stlverify.theorem.check.check_bound`).

        Run on :attr:`flag_mdp`, :attr:`exact_product` and :attr:`judged` (and :attr:`tau_mdp`
        for a learned ``"tau"`` policy).

        Parameters
        ----------
        beta : float
            The log-sum-exp constant β > 0.
        learned : Policy, optional
            A learned policy to compare as well.
        tie_tolerance : float
            Problem 3's actions within this relative tolerance of the best count as optimal.

        Returns
        -------
        BoundCheck
            Equal to ``check_bound(model, formula, beta, initial, learned, tie_tolerance,
            memory_budget)``.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        >>> check = problem.check_bound(50)            # gap log(T - tau + 2)/beta = log(7)/50
        >>> round(check.pr_optimal, 6), round(check.gap, 6), check.holds
        (0.999887, 0.038918, True)
        """
        from stlverify.theorem.check import check_bound

        beta = check_beta(beta)  # before any product is built
        reads_tau = isinstance(learned, Policy) and learned.memory == "tau"
        return check_bound(
            self.model, self._fragment("Theorem 1"), beta, self.initial, learned, tie_tolerance,
            self.memory_budget, flags=self.flag_mdp, exact=self.exact_product,
            judged=self.judged, tau_mdp=self.tau_mdp if reads_tau else None,
        )

    # -- learning and sampling ------------------------------------------------------------------

    def q_learning(
        self,
        episodes: int,
        beta: float | None = None,
        gamma: float | None = None,
        learning_rate: float | Schedule | None = None,
        epsilon: float | Schedule | None = None,
        seed: int | np.random.Generator | None = None,
        *,
        on: str | None = None,
        reward: str = "paper",
        evaluate_every: int | None = None,
        progress: bool = False,
        compiled: bool = True,
        checkpoints: Iterable[int] | None = None,
        evaluate: Callable[[Policy], float] | None = None,
    ) -> QLearningResult:
        """Tabular Q-learning on :attr:`flag_mdp`, :attr:`tau_mdp` or :attr:`automaton_product`.

        Parameters
        ----------
        episodes, beta, seed, reward, evaluate_every, progress, compiled, checkpoints, evaluate
            As for :func:`~stlverify.learn.qlearning.q_learning`; every episode starts in
            :attr:`initial`, and the memory budget is the problem's. `beta` is required on
            the F-MDP and the τ-MDP, and refused on the automaton (its reward is 1 at
            acceptance), as is a `reward` other than ``"paper"``.
        gamma, learning_rate, epsilon : optional
            None leaves the learner's default: the paper's γ = 0.9999 and α_k = 0.95^k, ε = 0.1
            on the F-MDP and the τ-MDP; γ = 1, α = 0.1, ε = 0.1 on the automaton
            (:func:`~stlverify.learn.qlearning.q_learning_automaton`).
        on : {"fmdp", "tau", "automaton"}, optional
            Learn on the paper's F-MDP (the default for a formula of the fragment), the τ-MDP,
            or MDP × compiled monitor with reward 1 at acceptance (the default, and the only
            choice, for a formula outside the fragment).

        Returns
        -------
        QLearningResult
            Equal to ``q_learning(FlagMDP(model, formula, memory_budget), ..., initial=initial)``
            (or a ``TauMDP``), or to ``q_learning_automaton(AutomatonProduct(model, formula,
            memory_budget=memory_budget), ..., initial=initial)``, with the same arguments. An
            ``"automaton"`` policy learned is evaluated exactly by :meth:`probability`.

        Raises
        ------
        LearningError
            For an unknown `on`, ``"fmdp"`` or ``"tau"`` for a formula outside the fragment,
            a missing `beta` (F-MDP, τ-MDP) or one given (automaton), or as the learners raise.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        >>> learned = problem.q_learning(200, beta=50, seed=0, on="tau")
        >>> learned.policy.memory, learned.q.shape == (problem.tau_mdp.n_states, 9)
        ('tau', True)

        A formula outside the fragment learns on the compiled monitor:

        >>> general = Problem(world, "!F[0,3] x>4", world.cell_of(3.5, 1.5))
        >>> learned = general.q_learning(5000, seed=0)
        >>> learned.policy.memory, round(general.probability(learned.policy), 4)
        ('automaton', 0.9979)
        >>> general.max_probability().probability
        1.0
        """
        from stlverify.learn.qlearning import q_learning, q_learning_automaton

        if on is None:
            on = "fmdp" if self.in_fragment else "automaton"
        if on not in LEARN_ON:
            raise LearningError(f"on: expected one of {LEARN_ON}, got {on!r}")
        given = {"gamma": gamma, "learning_rate": learning_rate, "epsilon": epsilon}
        chosen = {name: value for name, value in given.items() if value is not None}
        if on == "automaton":
            if beta is not None:
                raise LearningError(
                    f"beta: the automaton learner's reward is 1 at acceptance, it takes no β; "
                    f"expected None, got {beta!r}"
                )
            if reward != "paper":
                raise LearningError(
                    f"reward: the automaton learner's reward is 1 at acceptance; expected the "
                    f"default, got {reward!r}"
                )
            return q_learning_automaton(
                self.automaton_product, episodes, seed=seed, initial=self.initial,
                evaluate_every=evaluate_every, progress=progress, compiled=compiled,
                memory_budget=self.memory_budget, checkpoints=checkpoints, evaluate=evaluate,
                **chosen,
            )
        if not self.in_fragment:
            raise LearningError(
                f"on={on!r}: the {'F-MDP' if on == 'fmdp' else 'τ-MDP'} is the paper's "
                f"construction for its fragment, and {self.formula} is outside it "
                f"({self._outside_fragment.reason}); use on='automaton'"
            )
        if beta is None:
            raise LearningError(
                f"beta: expected a positive number for on={on!r} (the paper's reward "
                "e^(β·sat)), got None"
            )
        product = self.flag_mdp if on == "fmdp" else self.tau_mdp
        return q_learning(
            product, episodes, beta, seed=seed, initial=self.initial, reward=reward,
            evaluate_every=evaluate_every, progress=progress, compiled=compiled,
            memory_budget=self.memory_budget, checkpoints=checkpoints, evaluate=evaluate,
            **chosen,
        )

    def learning_curve(self, episodes: int, **options: Any) -> LearningCurve:
        """Q-learning with the greedy policy's exact value at checkpoints: a learning curve.

        See :func:`~stlverify.learn.curves.learning_curve`, which it runs on this problem:
        ``checkpoints=K`` (or the episodes, or ``every=n``, ``spacing="log"``), and the
        learner's arguments of :meth:`q_learning` (``on``, ``beta``, ``gamma``,
        ``learning_rate``, ``epsilon``, ``seed``, ``reward``). Each value is
        :meth:`probability` of the greedy policy at that checkpoint; checkpoints change no
        number of the training.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        >>> curve = problem.learning_curve(2000, checkpoints=4, beta=50, learning_rate=0.1,
        ...                                seed=1)
        >>> curve.episodes.tolist(), round(curve.pmax, 6)
        ([500, 1000, 1500, 2000], 0.999887)
        """
        from stlverify.learn.curves import learning_curve

        return learning_curve(self, episodes, **options)

    def rollout(
        self,
        policy: Policy,
        n: int = 500,
        seed: int | np.random.Generator | None = None,
        confidence: float = 0.95,
        interval: str = "wilson",
    ) -> RolloutResult:
        """Simulate `n` trajectories of `policy` from :attr:`initial` and estimate its Pr[Φ].

        The policy's memory is read from the cached product it needs
        (:func:`~stlverify.learn.rollout.rollout` with ``product=``); satisfaction is judged by
        STL's semantics on the trajectories. An ``"automaton"`` policy (of
        :meth:`max_probability` or :meth:`q_learning` for a formula outside the fragment)
        reads :attr:`automaton_product`, for any bounded formula.

        Parameters
        ----------
        policy : Policy
        n, seed, confidence, interval
            As for :func:`~stlverify.learn.rollout.rollout`.

        Returns
        -------
        RolloutResult
            Equal to ``rollout(model, formula, policy, n, seed, initial, confidence,
            interval)``.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        >>> best = problem.max_probability()
        >>> problem.rollout(best.policy, 500, seed=1).contains(best.probability)
        True
        """
        from stlverify.learn.rollout import rollout

        product = None
        if isinstance(policy, Policy):  # anything else is refused by rollout
            product = getattr(self, _PRODUCT_READ[policy.memory])
        # an "automaton" policy reads the compiled monitor: any bounded formula
        reads_automaton = isinstance(policy, Policy) and policy.memory == "automaton"
        formula = self.formula if reads_automaton else self._fragment("rollout")
        return rollout(
            self.model, formula, policy, n, seed, self.initial, confidence,
            interval, product=product,
        )

    # -- robustness -----------------------------------------------------------------------------

    def robustness_profile(self, maximise: bool = True) -> RobustnessProfile:
        """``r ↦ max_π Pr^π[ρ(Φ) ≥ r]`` exactly, as a step function of r (any bounded Φ).

        See :func:`~stlverify.solve.robustness.robustness_profile`, which it equals, for the
        convention at the breakpoints.

        Examples
        --------
        >>> from stlverify import GridWorld, Problem
        >>> world = GridWorld(6, 6)
        >>> profile = Problem(world, "F[0,6] (x>4 & y>4)", world.cell_of(1.5, 1.5)).robustness_profile()
        >>> round(profile.greater_than(0), 6), round(profile.at_least(0.5), 6)
        (0.999887, 0.999887)
        """
        from stlverify.solve.robustness import robustness_profile

        return robustness_profile(
            self.model, self.formula, self.initial, maximise, self.memory_budget
        )

    def robustness_distribution(self, policy: Policy) -> RobustnessDistribution:
        """The exact distribution of ρ(Φ) under an ``"automaton"`` policy (one that
        :meth:`max_probability` returns for a formula outside the fragment, or any policy
        reading :attr:`automaton_product`'s monitor); see
        :func:`~stlverify.solve.robustness.robustness_distribution`."""
        from stlverify.solve.robustness import robustness_distribution

        return robustness_distribution(
            self.model, self.formula, policy, self.initial, memory_budget=self.memory_budget
        )

    def __repr__(self) -> str:
        model = self.model
        shape = getattr(model, "nx", None), getattr(model, "ny", None)
        if None in shape:
            name = f"{type(model).__name__}({model.n_states} states, {model.n_actions} actions)"
        else:
            name = f"{type(model).__name__}({shape[0]} x {shape[1]})"
        return (
            f"Problem({self.formula} on {name}, initial={self.initial}, horizon={self.horizon}, "
            f"built={', '.join(self.built) or 'nothing'})"
        )
