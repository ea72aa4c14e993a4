"""A search for counterexamples to Theorem 1 among small random MDPs and formulas.

:func:`search_counterexamples` draws small random MDPs and fragment formulas, checks each with
:func:`~stlverify.theorem.check.check_bound`, and shrinks every violation to a small instance
(:class:`~stlverify.theorem.counterexample.Counterexample`), which can be written out and
replayed with ``stlverify bound``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from stlverify.errors import StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.product import as_decomposition
from stlverify.stl.ast import Always, Eventually, Formula, Not, Predicate
from stlverify.stl.transform import (
    and_or_prunings,
    negate_predicate,
    rename_variable,
    replacements_by_child,
    substitute,
)
from stlverify.theorem.check import TOLERANCE, BoundCheck, check_bound
from stlverify.theorem.counterexample import Counterexample
from stlverify.theorem.draw import NumpyChoices, draw_fragment_formula, draw_state_formula

__all__ = ["search_counterexamples"]


@dataclass(frozen=True)
class _Space:
    """What the search draws from; every shrinking step stays inside it."""

    max_states: int
    max_actions: int
    max_bound: int
    max_subformulas: int
    outer: str | None
    aligned: bool | None
    from_zero: bool
    deterministic: bool
    max_windows: int | None
    specs: tuple[Formula, ...]
    variables: tuple[str, ...]
    values: tuple[float, ...]
    denominator: int
    state_depth: int

    @property
    def thresholds(self) -> tuple[float, ...]:
        # midpoints between consecutive values: every predicate x > θ splits the values
        return tuple((low + high) / 2 for low, high in itertools.pairwise(self.values))


class _Instance:
    """An MDP with probabilities ``numerators / denominator``, initial state 0, and a formula."""

    __slots__ = ("denominator", "formula", "key", "numerators", "valuations")

    def __init__(
        self,
        numerators: np.ndarray,
        denominator: int,
        valuations: dict[str, np.ndarray],
        formula: Formula,
    ) -> None:
        self.numerators = numerators
        self.denominator = denominator
        self.valuations = valuations
        self.formula = formula
        self.key = (
            numerators.shape,
            numerators.tobytes(),
            tuple((name, values.tobytes()) for name, values in valuations.items()),
            str(formula),
        )

    def mdp(self) -> MDP:
        return MDP.from_dense(self.numerators / self.denominator, self.valuations, initial=0)


def _check_positive(value: object, name: str, least: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise StlVerifyError(f"{name}: expected an integer >= {least}, got {value!r}")
    return int(value)


def _make_space(
    max_states, max_actions, max_bound, max_subformulas, outer, aligned, from_zero,
    deterministic, max_windows, specs, variables, values, denominator, state_depth,
) -> _Space:
    from stlverify.stl.parse import parse

    if outer not in (None, "F", "G"):
        raise StlVerifyError(f"outer: expected None, 'F' or 'G', got {outer!r}")
    if aligned not in (None, True, False):
        raise StlVerifyError(f"aligned: expected None, True or False, got {aligned!r}")
    denominator = _check_positive(denominator, "denominator", 2)
    if denominator & (denominator - 1):
        raise StlVerifyError(
            f"denominator: expected a power of two (rows then sum to 1 exactly), "
            f"got {denominator}"
        )
    if isinstance(variables, str) or not variables or not all(
        isinstance(name, str) and name for name in variables
    ):
        raise StlVerifyError(f"variables: expected a non-empty list of names, got {variables!r}")
    distinct = tuple(sorted({float(value) for value in values}))
    if len(distinct) < 2:
        raise StlVerifyError(
            f"values: expected at least two distinct numbers (so that predicates split "
            f"states), got {values!r}"
        )
    parsed = tuple(parse(spec) if isinstance(spec, str) else spec for spec in specs or ())
    for formula in parsed:
        as_decomposition(formula)  # FragmentError for anything outside the fragment
        missing = formula.variables() - set(variables)
        if missing:
            raise StlVerifyError(
                f"specs: {formula} reads {', '.join(sorted(missing))}, expected only the "
                f"variables {', '.join(variables)}"
            )
    space = _Space(
        max_states=_check_positive(max_states, "max_states"),
        max_actions=_check_positive(max_actions, "max_actions"),
        max_bound=_check_positive(max_bound, "max_bound", 0),
        max_subformulas=_check_positive(max_subformulas, "max_subformulas"),
        outer=outer,
        aligned=aligned,
        from_zero=bool(from_zero),
        deterministic=bool(deterministic),
        max_windows=None if max_windows is None else _check_positive(max_windows, "max_windows"),
        specs=parsed,
        variables=tuple(dict.fromkeys(variables)),
        values=distinct,
        denominator=denominator,
        state_depth=_check_positive(state_depth, "state_depth", 0),
    )
    if aligned is False and not parsed:
        if space.max_bound < 1:
            raise StlVerifyError("aligned=False needs max_bound >= 1")
        if space.from_zero and space.max_subformulas < 2:
            raise StlVerifyError(
                "aligned=False with from_zero=True needs max_subformulas >= 2 (a single "
                "sub-formula [0, d] is aligned)"
            )
    return space


# -- drawing ---------------------------------------------------------------------------------


def _draw_formula(rng: np.random.Generator, space: _Space) -> Formula:
    if space.specs:
        return space.specs[int(rng.integers(len(space.specs)))]
    choices = NumpyChoices(rng)
    return draw_fragment_formula(
        choices,
        lambda: draw_state_formula(choices, space.variables, space.thresholds, space.state_depth),
        max_bound=space.max_bound,
        max_subformulas=space.max_subformulas,
        outer=space.outer,
        aligned=space.aligned,
        from_zero=space.from_zero,
        max_windows=space.max_windows,
    )


def _draw_instance(rng: np.random.Generator, space: _Space) -> _Instance:
    # one state or one action: every policy induces the same trajectories, nothing to find
    S = int(rng.integers(min(2, space.max_states), space.max_states + 1))
    A = int(rng.integers(min(2, space.max_actions), space.max_actions + 1))
    D = space.denominator
    numerators = np.zeros((A, S, S), np.int64)
    for a in range(A):  # tiny models: loops over rows are fine here
        for s in range(S):
            # half the rows deterministic: sure moves against gambles make counterexamples
            k = 1 if space.deterministic or S == 1 or rng.random() < 0.5 else int(
                rng.integers(2, min(S, D) + 1)
            )
            support = rng.choice(S, size=k, replace=False)
            cuts = np.sort(rng.choice(np.arange(1, D), size=k - 1, replace=False))
            numerators[a, s, support] = np.diff(np.concatenate(([0], cuts, [D])))
    values = np.array(space.values)
    valuations = {name: rng.choice(values, size=S) for name in space.variables}
    formula = _draw_formula(rng, space)
    return _Instance(numerators, D, _used_valuations(valuations, formula, space), formula)


def _used_valuations(
    valuations: dict[str, np.ndarray], formula: Formula, space: _Space
) -> dict[str, np.ndarray]:
    # the model keeps every variable of the space that the formula reads, at least one
    read = formula.variables()
    kept = {name: column for name, column in valuations.items() if name in read}
    return kept or dict([next(iter(valuations.items()))])


# -- judging ---------------------------------------------------------------------------------


def _fails(check: BoundCheck, beta: float) -> bool:
    """Whether `check`'s instance violates Theorem 1 at `beta`, certified for F-MDP policies.

    The numbers do not depend on β, so one check serves every β; the comparisons are
    :func:`check_bound`'s. For a misaligned formula the range is an outer bound of the
    F-MDP policies' range, so only a failure for every policy in it (``pr_lse_max`` below
    the bound) is certain.
    """
    if not check.upper_holds:
        return True
    gap = math.log(check.T - check.tau + 2) / beta
    lower_bound = check.pr_optimal - gap
    worst = check.pr_lse_min if check.range_exact else check.pr_lse_max
    return not lower_bound <= worst + TOLERANCE


class _Judge:
    """check_bound at one reference β, cached by instance."""

    def __init__(self, beta: float) -> None:
        self.beta = beta
        self.cache: dict[tuple, BoundCheck] = {}

    def __call__(self, instance: _Instance) -> BoundCheck:
        check = self.cache.get(instance.key)
        if check is None:
            check = check_bound(instance.mdp(), instance.formula, self.beta, 0)
            self.cache[instance.key] = check
        return check


# -- shrinking -------------------------------------------------------------------------------


def _simplicity(instance: _Instance) -> tuple:
    """The shrinking order: smaller is simpler, compared left to right."""
    parts = as_decomposition(instance.formula)
    A, S, _ = instance.numerators.shape
    D = instance.denominator
    nonzero = instance.numerators[instance.numerators > 0]
    fineness = int(sum((D // math.gcd(int(n), D)).bit_length() for n in nonzero))
    bounds = parts.a + parts.b + sum(sub.c + sub.d for sub in parts.subformulas)
    values = sum(float(column.sum()) for column in instance.valuations.values())
    return (
        S,
        A,
        parts.T,
        not parts.is_aligned,
        sum(1 for _ in instance.formula.walk()),
        len(instance.formula.variables()),
        bounds,
        len(instance.valuations),
        tuple(sorted(instance.valuations)),
        len(nonzero),
        fineness,
        int(np.count_nonzero(instance.numerators)) - int(
            np.count_nonzero(np.diagonal(instance.numerators, axis1=1, axis2=2))
        ),
        sum(node.bound for node in instance.formula.walk() if isinstance(node, Predicate)),
        values,
    )


def _in_space(instance: _Instance, space: _Space) -> bool:
    parts = as_decomposition(instance.formula)
    if space.specs:
        return instance.formula in space.specs
    if space.outer is not None and parts.outer != space.outer:
        return False
    if space.aligned is not None and parts.is_aligned != space.aligned:
        return False
    if space.from_zero and (parts.a != 0 or any(sub.c for sub in parts.subformulas)):
        return False
    if space.max_windows is not None and len(parts.window_times) > space.max_windows:
        return False
    if space.deterministic and not (np.count_nonzero(instance.numerators, axis=2) == 1).all():
        return False
    return not instance.formula.variables() - set(instance.valuations)


def _formula_candidates(formula: Formula, space: _Space) -> Iterator[Formula]:
    operators = {"F": Eventually, "G": Always}
    parts = as_decomposition(formula)
    outer, inner = operators[parts.outer], parts.inner
    # φ's tree without some sub-formulae
    for smaller in and_or_prunings(inner):
        yield outer(parts.a, parts.b, smaller)
    # Φ's interval
    a, b = parts.a, parts.b
    for a2, b2 in ((a, b - 1), (a - 1, b - 1), (a - 1, b)):
        if 0 <= a2 <= b2:
            yield outer(a2, b2, inner)
    # the sub-formulae's intervals and state formulas
    for sub in parts.subformulas:
        operator = operators[sub.operator]
        replacements = [
            operator(c, d, sub.state_formula)
            for c, d in ((sub.c, sub.d - 1), (sub.c - 1, sub.d - 1), (sub.c - 1, sub.d))
            if 0 <= c <= d
        ]
        replacements += [operator(sub.c, sub.d, smaller)
                         for smaller in replacements_by_child(sub.state_formula)]
        # !(x > θ) is x < θ: no value equals a threshold
        replacements += [
            operator(sub.c, sub.d, substitute(
                sub.state_formula, node, negate_predicate(node.operand, strict=True)
            ))
            for node in sub.state_formula.walk()
            if isinstance(node, Not) and isinstance(node.operand, Predicate)
            and node.operand.op in (">", "<") and node.operand.bound in space.thresholds
        ]
        replacements += [
            operator(sub.c, sub.d, substitute(sub.state_formula, node, Predicate(
                node.terms, node.op, lower
            )))
            for node in sub.state_formula.walk()
            if isinstance(node, Predicate)
            for lower in space.thresholds
            if lower < node.bound
        ]
        read = sorted(formula.variables())
        replacements += [
            operator(sub.c, sub.d, substitute(sub.state_formula, predicate, renamed))
            for predicate in sub.state_formula.walk()
            if isinstance(predicate, Predicate)
            for name in read
            if name not in predicate.variables()  # read one variable fewer, if it still fails
            for renamed in [Predicate.of({name: 1.0}, predicate.op, predicate.bound)]
        ]
        for replacement in replacements:
            yield outer(a, b, substitute(inner, sub.formula, replacement))


def _candidates(instance: _Instance, space: _Space) -> Iterator[_Instance]:
    """Smaller neighbours of `instance`, the biggest simplifications first."""
    P, D, valuations, formula = (
        instance.numerators, instance.denominator, instance.valuations, instance.formula
    )
    A, S, _ = P.shape

    def with_(numerators=P, values=valuations, spec=formula) -> _Instance:
        return _Instance(numerators, D, values, spec)

    # 1. fewer states: merge state s (never the initial one) into state t
    for s in range(S - 1, 0, -1):
        for t in range(S):
            if t != s:
                merged = P.copy()
                merged[:, :, t] += merged[:, :, s]
                merged = np.delete(np.delete(merged, s, axis=1), s, axis=2)
                yield with_(merged, {n: np.delete(v, s) for n, v in valuations.items()})
    # 2. fewer actions
    if A > 1:
        for a in range(A):
            yield with_(np.delete(P, a, axis=0))
    # 3. a simpler formula: fewer sub-formulae, smaller intervals, smaller state formulas
    if not space.specs:
        for smaller in _formula_candidates(formula, space):
            yield with_(spec=smaller)
    # 4. fewer variables, and the first names of the space (renaming changes nothing else)
    read = formula.variables()
    if len(valuations) > 1:
        for name in valuations:
            if name not in read:
                yield with_(values={n: v for n, v in valuations.items() if n != name})
    if not space.specs:
        for name in sorted(valuations):
            for new in space.variables:
                if new < name and new not in valuations:
                    renamed = {new if n == name else n: v for n, v in valuations.items()}
                    yield with_(values=renamed, spec=rename_variable(formula, name, new))
    # 5. fewer transitions: move one successor's mass onto another; then coarser fractions
    for a in range(A):
        for s in range(S):
            support = np.flatnonzero(P[a, s])
            for i in support:
                for j in support:
                    if i != j:
                        moved = P.copy()
                        moved[a, s, j] += moved[a, s, i]
                        moved[a, s, i] = 0
                        yield with_(moved)
    for a in range(A):  # a self-loop where the row is not needed (e.g. once Φ is decided)
        for s in range(S):
            if P[a, s, s] != D:
                loop = P.copy()
                loop[a, s] = 0
                loop[a, s, s] = D
                yield with_(loop)
    for a in range(A):
        for s in range(S):
            coarser = _coarsen(P[a, s], D)
            if coarser is not None:
                moved = P.copy()
                moved[a, s] = coarser
                yield with_(moved)
    # 6. smaller values
    for name, column in valuations.items():
        for s in range(S):
            for value in space.values:
                if value < column[s]:
                    changed = dict(valuations)
                    changed[name] = column.copy()
                    changed[name][s] = value
                    yield with_(values=changed)


def _coarsen(row: np.ndarray, D: int) -> np.ndarray | None:
    """The row on a grid twice as coarse (largest remainders), or None if already on 1/2."""
    step = 2 * math.gcd(*(int(n) for n in row[row > 0]), D)
    if step > D:
        return None
    quotient = row / step
    result = np.floor(quotient).astype(np.int64)
    missing = D // step - int(result.sum())
    order = np.argsort(-(quotient - result), kind="stable")
    result[order[:missing]] += 1
    return result * step


def _shrink(instance: _Instance, beta: float, space: _Space, judge: _Judge) -> _Instance:
    """Greedy first-improvement descent in :func:`_simplicity`, keeping the failure at β."""
    current, order = instance, _simplicity(instance)
    improved = True
    while improved:
        improved = False
        for candidate in _candidates(current, space):
            if not _in_space(candidate, space):
                continue
            rank = _simplicity(candidate)
            if rank >= order or not _fails(judge(candidate), beta):
                continue
            current, order, improved = candidate, rank, True
            break
    return current


def _canonical(instance: _Instance) -> _Instance:
    """The same instance up to renaming: states 1… reordered, actions sorted per state.

    A policy picks an action per state (and time and flags), so permuting the actions of one
    state alone maps the policies one to one and changes no number; nor does renaming the
    states other than the initial one.
    """
    P = instance.numerators
    S = P.shape[1]
    if math.factorial(S - 1) > 40320:
        return instance
    best = None
    for rest in itertools.permutations(range(1, S)):
        order = np.array((0, *rest))
        relabelled = P[:, order][:, :, order]
        # per state, the action rows in decreasing lexicographic order
        for s in range(S):
            rows = sorted(map(tuple, relabelled[:, s]), reverse=True)
            relabelled[:, s] = np.array(rows)
        values = tuple(tuple(column[order]) for column in instance.valuations.values())
        rank = (values, tuple(-relabelled.ravel()))
        if best is None or rank < best[0]:
            best = (rank, order, relabelled)
    _, order, numerators = best
    valuations = {name: column[order] for name, column in instance.valuations.items()}
    return _Instance(np.ascontiguousarray(numerators), instance.denominator, valuations,
                     instance.formula)


def search_counterexamples(
    n: int = 200,
    seed: int = 0,
    *,
    max_states: int = 4,
    max_actions: int = 3,
    max_bound: int = 2,
    max_subformulas: int = 2,
    betas: Sequence[float] = (1.0, 10.0, 50.0, 1000.0),
    outer: str | None = None,
    aligned: bool | None = None,
    from_zero: bool = True,
    deterministic: bool = False,
    max_windows: int | None = None,
    specs: Sequence[str | Formula] | None = None,
    variables: Sequence[str] = ("x", "y"),
    values: Sequence[float] = (0.0, 1.0, 2.0),
    denominator: int = 8,
    state_depth: int = 1,
    shrink: bool = True,
) -> list[Counterexample]:
    """Look for instances violating Theorem 1 among small random MDPs and formulas; shrink them.

    Draw `n` instances — an MDP with 2 to `max_states` states and 2 to `max_actions` actions
    (fewer only if the maximum is 1: with one state or one action all policies are equal),
    probabilities multiples of ``1/denominator``, valuations from `values`, initial state 0,
    and a fragment formula whose predicates ``x > θ``, ``x < θ`` cut between `values` — and
    :func:`check_bound` each. An instance fails at β if its upper inequality fails, or its
    lower one fails for every Problem-3-optimal policy in the checked range (for a misaligned
    formula the range is an outer bound, so then only ``pr_lse_max`` below the bound counts).
    Every failing draw is shrunk, failing at the smallest β of `betas` at which the draw
    fails, to a local minimum of the order: fewest states, fewest actions, smallest
    ``T = hrz(Φ)``, aligned before misaligned, fewest formula nodes, fewest variables read,
    smallest interval bounds, fewest variables (then the first names), fewest transitions,
    coarsest probabilities, most self-loops, lowest thresholds, smallest values. Equal shrunk
    instances (up to renaming states, and actions state by state) are reported once.

    Draw i uses ``numpy.random.default_rng([seed, i])``: the result depends on the
    arguments only.

    Parameters
    ----------
    n : int
        Number of random draws.
    seed : int
    max_states, max_actions : int
        Largest model.
    max_bound : int
        Largest interval end, for Φ's ``[a, b]`` and the sub-formulae's ``[c, d]``.
    max_subformulas : int
        Most sub-formulae under Φ.
    betas : sequence of float
        The β values to test; a counterexample reports the smallest one at which it fails.
    outer : {"F", "G"} or None
        Fix Φ's operator.
    aligned : bool or None
        Only aligned formulas (True), only misaligned ones (False) or both (None).
    from_zero : bool
        Intervals ``[0, b]`` and ``[0, d_i]`` only: the theorem's own hypothesis
        (``Φ = F[0,.]φ`` or ``G[0,.]φ``, sub-formulae ``F[0,t]ϕ``).
    deterministic : bool
        Every action has a single successor.
    max_windows : int, optional
        At most this many windows ``b − a + 1``.
    specs : sequence of str or Formula, optional
        Draw Φ from these only (and do not shrink it).
    variables : sequence of str
        The state variables, each drawn from `values`.
    values : sequence of float
        The values a state variable takes (at least two distinct).
    denominator : int
        Probabilities are multiples of ``1/denominator``, a power of two, so that each row
        sums to 1 exactly.
    state_depth : int
        Most connectives in a state formula ϕ_i.
    shrink : bool
        Shrink the failing draws (True) or report them as drawn.

    Returns
    -------
    list of Counterexample
        Simplest first.

    Raises
    ------
    StlVerifyError
        For a bad argument, named.

    Examples
    --------
    Theorem 1 for ``G[0,2] ϕ`` on models of up to 4 states, 2 actions, probabilities in
    quarters: two of the first 20 draws of seed 50 violate it, and both shrink to the same
    3-state instance, failing from β = 10 of the default β values (Pr1 = 1/4, every
    Problem-3-optimal policy 0, claimed gap log(3)/10):

    >>> cases = search_counterexamples(n=20, seed=50, specs=["G[0,2] G[0,0] (x > 0.5)"],
    ...                                max_states=4, max_actions=2, values=(0, 1),
    ...                                denominator=4)
    >>> [(case.mdp.n_states, case.mdp.n_actions, case.draws, case.beta) for case in cases]
    [(3, 2, (4, 10), 10.0)]
    >>> check = cases[0].check
    >>> check.pr_optimal, check.pr_lse_max, round(check.lower_bound, 4), check.holds
    (0.25, 0.0, 0.1401, False)
    >>> search_counterexamples(n=30, seed=1, max_actions=1)     # one policy: nothing to lose
    []
    """
    n = _check_positive(n, "n", 0)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise StlVerifyError(f"seed: expected a non-negative integer, got {seed!r}")
    try:
        grid = sorted({float(beta) for beta in betas})
    except (TypeError, ValueError):
        raise StlVerifyError(f"betas: expected positive numbers, got {betas!r}") from None
    if not grid or not all(beta > 0 and math.isfinite(beta) for beta in grid):
        raise StlVerifyError(f"betas: expected positive finite numbers, got {betas!r}")
    space = _make_space(
        max_states, max_actions, max_bound, max_subformulas, outer, aligned, from_zero,
        deterministic, max_windows, specs, variables, values, denominator, state_depth,
    )
    judge = _Judge(grid[-1])
    found: dict[tuple, tuple[_Instance, list[int]]] = {}
    for draw in range(n):
        instance = _draw_instance(np.random.default_rng([int(seed), draw]), space)
        failing = [beta for beta in grid if _fails(judge(instance), beta)]
        if not failing:
            continue
        if shrink:
            instance = _shrink(instance, failing[0], space, judge)
        instance = _canonical(instance)
        found.setdefault(instance.key, (instance, []))[1].append(draw)
    cases = []
    for instance, draws in found.values():
        beta = next(beta for beta in grid if _fails(judge(instance), beta))
        mdp = instance.mdp()
        check = check_bound(mdp, instance.formula, beta, 0)
        cases.append(
            (_simplicity(instance), beta, Counterexample(
                mdp=mdp, spec=str(instance.formula), beta=beta, initial=0, check=check,
                draws=tuple(draws),
            ))
        )
    cases.sort(key=lambda entry: (entry[0], entry[1], entry[2].draws))
    return [case for _, _, case in cases]
