"""Robustness profiles, exactly: ``r ↦ max_π Pr^π[ρ(Φ) ≥ r]`` as a step function of r.

docs/semantics.md, "Beyond the fragment". Put Φ in negation normal form
(:func:`negation_normal_form`): ``¬`` only on predicates, where it is absorbed (``¬(e > c)`` is
``e <= c``), so every atom has robustness ``g(x) = e(x) − c`` or ``c − e(x)`` and Φ's
robustness is a max/min tree over the atoms' values. Thresholds commute with max and min, so

    ``ρ(Φ) > r``  exactly when  ``Φ_r`` holds,

``Φ_r`` being the normal form with every atom replaced by ``g(x) > r`` (and ``ρ(Φ) ≥ r`` with
``g(x) ≥ r``). Along a trajectory ρ(Φ) is one of the atoms' values in its states, so with the
*breakpoints* ``v_1 < … < v_K`` — the distinct values ``g(x_s)`` over states s and atoms —

- ``max_π Pr^π[ρ(Φ) > r]`` is ``max_π Pr^π[Φ_{v_k}]`` for ``v_k <= r < v_{k+1}``, 1 below
  ``v_1`` and 0 from ``v_K`` on (right-continuous);
- ``max_π Pr^π[ρ(Φ) ≥ r]`` is ``max_π Pr^π[Φ_{v_{k−1}}]`` for ``v_{k−1} < r <= v_k``, 1 up to
  ``v_1`` and 0 above ``v_K`` (left-continuous) — the same K numbers, shifted by one.

Each is a non-increasing step function, computed exactly by K solves of Problem 1 on
MDP × compiled monitor (:mod:`stlverify.solve.backward`), the atoms' truth given as the
thresholded values (so no bound ``c + r`` is ever rounded).

**Convention for the comparison.** Robustness does not tell ``>`` from ``≥`` (both ``e − c``);
the Boolean semantics does, at ``e = c``. For every policy ``Pr[ρ > 0] <= Pr[Φ] <= Pr[ρ ≥ 0]``,
so ``greater_than(0) <= Pmax(Φ) <= at_least(0)``: Pmax(Φ) is ``greater_than(0)`` (the profile
just right of 0, ``at_least(0⁺)``) when every atom of the normal form is strict (``<``, ``>``,
``!=``), ``at_least(0)`` when every one is non-strict (``<=``, ``>=``, ``==``), and both when no
state has ``e(x_s) = c``. An equality ``e == c`` has robustness ``−|e − c| <= 0``: it never
counts for ``ρ > 0``, exactly as ``e >= c`` does not at ``e = c``. A Boolean atom ``b`` has
robustness ``±1/2`` (``b − 0.5``), never 0, so it is strict and non-strict at once.
``true`` and ``false`` (robustness ``±∞``) are folded away first
(:func:`~stlverify.stl.transform.simplify_constants`, which keeps ρ on every trajectory); a
formula that folds to a constant has no finite breakpoint and is refused.

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> world = GridWorld(6, 6)
>>> profile = robustness_profile(world, "F[0,6] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> profile.breakpoints.tolist()
[-3.5, -2.5, -1.5, -0.5, 0.5, 1.5]
>>> [round(p, 4) for p in profile.values.tolist()]
[1.0, 1.0, 1.0, 1.0, 0.9999, 0.9958]
>>> round(profile.greater_than(0), 6), profile.at_least(2.0)
(0.999887, 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.errors import FormulaError, StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.monitors.progression import atoms_of
from stlverify.policy import Policy
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import evaluate_probability, solve_probability
from stlverify.stl.ast import (
    Always,
    And,
    Constant,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    Predicate,
    Until,
)
from stlverify.stl.semantics import robustness_trace
from stlverify.stl.transform import negate_predicate, simplify_constants

__all__ = [
    "negation_normal_form",
    "atom_robustness",
    "RobustnessProfile",
    "RobustnessDistribution",
    "robustness_profile",
    "robustness_distribution",
]


def _as_formula(formula: Formula | str) -> Formula:
    if isinstance(formula, str):
        from stlverify.stl.parse import parse

        return parse(formula)
    if not isinstance(formula, Formula):
        raise FormulaError(f"expected a Formula or its text, got {formula!r}")
    return formula


def negation_normal_form(formula: Formula | str) -> Formula:
    """Φ without ``¬`` or ``->``: equal to Φ in the Boolean semantics and in robustness.

    ``¬`` is pushed to the predicates and absorbed there (``¬(e > c)`` is ``e <= c``, whose
    robustness ``c − e`` is ``−(e − c)``); ``¬F = G¬``, ``¬G = F¬``, De Morgan for ``&`` and
    ``|``, ``l -> r`` is ``¬l | r``. The negation of an until is its dual, written out over
    the interval: ``¬(l U[a,b] r) = &_{k=a..b} (F[k,k] ¬r | F[0,k−1] ¬l)`` (the second term
    absent for k = 0), which is ``min_k max(−ρ_r(t+k), max_{j<k} −ρ_l(t+j))`` in robustness.
    The horizon does not grow.

    Examples
    --------
    >>> print(negation_normal_form("!G[0,4] (x > 1 -> F[0,2] y >= 2)"))
    F[0,4] (x > 1 & G[0,2] (y < 2))
    >>> print(negation_normal_form("!(x > 1 U[1,2] y > 0)"))
    (F[1,1] (y <= 0) | F[0,0] (x <= 1)) & (F[2,2] (y <= 0) | F[0,1] (x <= 1))
    """
    return _normal(_as_formula(formula), False)


def _normal(formula: Formula, negated: bool) -> Formula:
    match formula:
        case Predicate():
            return negate_predicate(formula) if negated else formula
        case Not(operand):
            return _normal(operand, not negated)
        case And(left, right):
            join = Or if negated else And
            return join(_normal(left, negated), _normal(right, negated))
        case Or(left, right):
            join = And if negated else Or
            return join(_normal(left, negated), _normal(right, negated))
        case Implies(left, right):
            if negated:
                return And(_normal(left, False), _normal(right, True))
            return Or(_normal(left, True), _normal(right, False))
        case Eventually(a, b, operand):
            window = Always if negated else Eventually
            return window(a, b, _normal(operand, negated))
        case Always(a, b, operand):
            window = Eventually if negated else Always
            return window(a, b, _normal(operand, negated))
        case Until(a, b, left, right):
            if not negated:
                return Until(a, b, _normal(left, False), _normal(right, False))
            not_left, not_right = _normal(left, True), _normal(right, True)
            terms = []
            for k in range(a, b + 1):  # the dual, one conjunct per offset of the interval
                term = Eventually(k, k, not_right)
                terms.append(Or(term, Eventually(0, k - 1, not_left)) if k > 0 else term)
            result = terms[0]
            for term in terms[1:]:
                result = And(result, term)
            return result
    raise FormulaError(f"expected a Formula node, got {formula!r}")


def atom_robustness(atoms: tuple[Predicate, ...], mdp: MDP) -> np.ndarray:
    """Robustness ``g(x_s)`` of each atom in each state, shape ``(S, n_atoms)``.

    The arithmetic of :func:`stlverify.stl.semantics.robustness` (``e − c`` or ``c − e``), state
    by state.
    """
    signal = mdp.signal
    return np.stack([robustness_trace(atom, signal) for atom in atoms], axis=1)


@dataclass(frozen=True, eq=False)
class RobustnessProfile:
    """``r ↦ max_π Pr^π[ρ(Φ) ≥ r]`` (or ``min_π``), exactly, as a step function.

    Attributes
    ----------
    formula : Formula
        Φ.
    normal_form : Formula
        Its negation normal form, whose atoms are thresholded.
    breakpoints : ndarray of float64, shape ``(K,)``
        ``v_1 < … < v_K``, the atoms' robustness values over the states.
    values : ndarray of float64, shape ``(K,)``
        ``values[k] = max_π Pr^π[ρ(Φ) ≥ v_k]``; ``values[0] = 1``.
    greater_values : ndarray of float64, shape ``(K,)``
        ``greater_values[k] = max_π Pr^π[ρ(Φ) > v_k]``; the last is 0.
    maximise : bool
    initial : int
    monitor_states : tuple of int
        Size of the compiled monitor of ``Φ_{v_k}``, per breakpoint.
    """

    formula: Formula
    normal_form: Formula
    breakpoints: np.ndarray
    values: np.ndarray
    greater_values: np.ndarray
    maximise: bool
    initial: int
    monitor_states: tuple[int, ...]

    def at_least(self, r: float | np.ndarray) -> float | np.ndarray:
        """``max_π Pr^π[ρ(Φ) ≥ r]``: 1 up to ``v_1``, ``values[k]`` on ``(v_{k−1}, v_k]``, 0 above."""
        k = np.searchsorted(self.breakpoints, r, side="left")
        out = np.where(k < len(self.values), self.values[np.minimum(k, len(self.values) - 1)],
                       0.0)
        return float(out) if np.ndim(r) == 0 else out

    def greater_than(self, r: float | np.ndarray) -> float | np.ndarray:
        """``max_π Pr^π[ρ(Φ) > r]``: 1 below ``v_1``, ``greater_values[k]`` on ``[v_k, v_{k+1})``."""
        k = np.searchsorted(self.breakpoints, r, side="right")
        out = np.where(k > 0, self.greater_values[np.maximum(k - 1, 0)], 1.0)
        return float(out) if np.ndim(r) == 0 else out

    __call__ = at_least


@dataclass(frozen=True, eq=False)
class RobustnessDistribution:
    """The exact distribution of ρ(Φ) under one policy.

    Attributes
    ----------
    formula : Formula
    support : ndarray of float64, shape ``(K,)``
        The breakpoints: every value ρ(Φ) can take.
    probabilities : ndarray of float64, shape ``(K,)``
        ``Pr^π[ρ(Φ) = v_k]``; they sum to 1.
    greater_values : ndarray of float64, shape ``(K,)``
        ``Pr^π[ρ(Φ) > v_k]``.
    initial : int
    """

    formula: Formula
    support: np.ndarray
    probabilities: np.ndarray
    greater_values: np.ndarray
    initial: int

    def greater_than(self, r: float) -> float:
        """``Pr^π[ρ(Φ) > r]``."""
        return float(self.probabilities[self.support > r].sum())

    def at_least(self, r: float) -> float:
        """``Pr^π[ρ(Φ) ≥ r]``."""
        return float(self.probabilities[self.support >= r].sum())

    def mean(self) -> float:
        """``E^π[ρ(Φ)]``."""
        return float(self.probabilities @ self.support)


def _thresholds(mdp: MDP, formula: Formula | str) -> tuple[Formula, Formula, np.ndarray,
                                                             np.ndarray]:
    if not isinstance(mdp, MDP):
        raise StlVerifyError(f"mdp: expected a stlverify MDP, got {type(mdp).__name__}")
    formula = _as_formula(formula)
    normal = negation_normal_form(simplify_constants(formula))
    if isinstance(normal, Constant):
        raise FormulaError(
            f"{formula} is equivalent to {normal}: its robustness is "
            f"{'+' if normal.value else '-'}inf on every trajectory, so it has no robustness "
            f"profile (its probability is {int(normal.value)} under every policy)"
        )
    values = atom_robustness(atoms_of(normal), mdp)
    return formula, normal, values, np.unique(values)


def robustness_profile(
    mdp: MDP,
    formula: Formula | str,
    initial: int | None = None,
    maximise: bool = True,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> RobustnessProfile:
    """``r ↦ max_π Pr^π[ρ(Φ) ≥ r]`` exactly, over history-dependent policies.

    One Problem 1 per breakpoint: ``max_π Pr^π[Φ_{v_k}]`` on MDP × compiled monitor of the
    normal form, with atom i true in state s when ``g_i(x_s) > v_k`` (see the module docstring
    for the convention at the breakpoints and at 0).

    Parameters
    ----------
    mdp : MDP
    formula : Formula or str
        Any bounded formula.
    initial : int, optional
        The initial MDP state; defaults to ``mdp.initial``.
    maximise : bool
        ``max_π`` (default) or ``min_π`` (the best and the worst policy for each r apart).
    memory_budget : int, optional
        Bytes each of the K solves may take (default 4 GiB).

    Returns
    -------
    RobustnessProfile

    Raises
    ------
    ModelError
        For a bad initial state or a formula reading variables the model lacks.
    SizeError
        If a monitor, product or policy table would pass the memory budget.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=0)
    >>> profile = robustness_profile(coin, "F[0,2] x > 1")      # ρ is 1 or -1
    >>> profile.breakpoints.tolist(), profile.values.tolist()
    ([-1.0, 1.0], [1.0, 0.75])
    >>> profile.at_least(0.5), profile.greater_than(1.0)
    (0.75, 0.0)
    """
    formula, normal, robustness_values, breakpoints = _thresholds(mdp, formula)
    greater = np.empty(len(breakpoints))
    sizes = []
    start = None
    for k, level in enumerate(breakpoints):  # one exact solve per breakpoint
        product = AutomatonProduct(mdp, normal, truth=robustness_values > level,
                                   memory_budget=memory_budget)
        result = solve_probability(product, initial, maximise)
        greater[k] = result.probability
        sizes.append(product.shape[1])
        start = result.initial
    values = np.concatenate([[1.0], greater[:-1]])
    for array in (breakpoints, values, greater):
        array.flags.writeable = False
    return RobustnessProfile(
        formula=formula,
        normal_form=normal,
        breakpoints=breakpoints,
        values=values,
        greater_values=greater,
        maximise=maximise,
        initial=int(start),
        monitor_states=tuple(sizes),
    )


def robustness_distribution(
    mdp: MDP,
    formula: Formula | str,
    policy: Policy,
    initial: int | None = None,
    reads: AutomatonProduct | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> RobustnessDistribution:
    """The exact distribution of ρ(Φ) under a deterministic ``"automaton"`` policy.

    ``Pr^π[ρ(Φ) > v_k]`` for every breakpoint, each by exact evaluation
    (:func:`~stlverify.solve.backward.evaluate_probability`) on MDP × the policy's monitor ×
    the compiled monitor of ``Φ_{v_k}``; their differences are the point masses.

    Parameters
    ----------
    mdp : MDP
    formula : Formula or str
        Φ.
    policy : Policy
        Memory ``"automaton"``, e.g. the policy of
        :func:`~stlverify.solve.backward.max_probability` ``(mdp, formula)``.
    initial : int, optional
        Defaults to ``mdp.initial``.
    reads : AutomatonProduct, optional
        The product whose monitor `policy` reads (on `mdp`); by default
        ``AutomatonProduct(mdp, formula)``, the one of a policy solved for Φ itself.
    memory_budget : int, optional

    Returns
    -------
    RobustnessDistribution

    Raises
    ------
    StlVerifyError
        If `policy` is not an ``"automaton"`` policy or `reads` is on another MDP.
    PolicyError
        If the policy's table does not fit the monitor it reads.
    FormulaError
        If Φ folds to ``true`` or ``false`` (robustness ``±∞`` everywhere, no breakpoint).

    Notes
    -----
    Every atom's values are breakpoints as they are: ``e == c`` contributes ``−|e − c|`` (0 in
    the states where it holds), ``e != c`` ``|e − c|``, a Boolean atom ``±1/2``; so
    ``Pr[ρ > 0] <= Pr[Φ] <= Pr[ρ >= 0]`` as for the profile (the module docstring).

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> from stlverify.solve.backward import max_probability
    >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=0)
    >>> best = max_probability(coin, "F[0,2] x > 1")
    >>> robustness_distribution(coin, "F[0,2] x > 1", best.policy).probabilities.tolist()
    [0.25, 0.75]
    """
    formula, normal, robustness_values, breakpoints = _thresholds(mdp, formula)
    if reads is None:
        reads = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    greater = np.empty(len(breakpoints))
    for k, level in enumerate(breakpoints):  # one exact evaluation per breakpoint
        product = AutomatonProduct(mdp, normal, truth=robustness_values > level,
                                   memory_budget=memory_budget)
        greater[k] = evaluate_probability(product, policy, initial, reads=reads)
    above = np.concatenate([[1.0], greater[:-1]])
    probabilities = np.clip(above - greater, 0.0, 1.0)
    start = reads.initial_state(initial) // reads.shape[1]
    return RobustnessDistribution(
        formula=formula,
        support=breakpoints,
        probabilities=probabilities,
        greater_values=greater,
        initial=int(start),
    )
