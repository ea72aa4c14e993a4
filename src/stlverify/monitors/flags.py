"""The paper's flags (Def. 1): one saturating counter per sub-formula, the F-MDP's memory.

For ``φ_i = F[c,d] ϕ_i`` or ``G[c,d] ϕ_i`` the flag is ``k_i ∈ {0, …, d}`` (the paper's
``f_i = k_i / d``, so ``τ_i = d + 1`` values) and tests ϕ_i on the last ``d + 1`` states. That
decides the window exactly when every sub-formula is ``[0, H]``-aligned; otherwise it tests
each φ_i on a shifted window, which :attr:`FlagMonitor.is_exact` reports (docs/semantics.md,
"Flags (F-MDP)").
"""

from __future__ import annotations

from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET, CounterMonitor, Track
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition, decompose

__all__ = ["FlagMonitor"]


class FlagMonitor(CounterMonitor):
    """The paper's flag memory: a counter ``k_i ∈ {0, …, d_i}`` per sub-formula.

    Parameters
    ----------
    formula : Formula or Decomposition
        A formula of the paper's fragment, or its decomposition.
    memory_budget : int, optional
        Bytes the monitor may use (default 4 GiB).

    Raises
    ------
    FragmentError
        If `formula` is outside the fragment.
    SizeError
        If the monitor would not fit the memory budget.

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> flags = FlagMonitor(parse("G[0,12] (F[0,4] x > 1 & F[0,4] y > 1)"))
    >>> flags.n_states, flags.is_exact       # (4 + 1) * (4 + 1) flag values
    (25, True)
    >>> FlagMonitor(parse("F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)")).is_exact
    False
    """

    def __init__(
        self, formula: Formula | Decomposition, memory_budget: int = DEFAULT_MEMORY_BUDGET
    ) -> None:
        decomposition = formula if isinstance(formula, Decomposition) else decompose(formula)
        tracks = tuple(Track(sub.operator, sub.d, 0) for sub in decomposition.subformulas)
        super().__init__(decomposition, tracks, memory_budget)

    @property
    def is_exact(self) -> bool:
        """Whether ``sat`` equals window satisfaction: exactly when the formula is aligned."""
        return self.decomposition.is_aligned

    @property
    def flag_sizes(self) -> tuple[int, ...]:
        """``τ_i = d_i + 1``, the number of values of each flag."""
        return self.sizes
