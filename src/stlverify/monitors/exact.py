"""The exact monitor: the paper's counter on ``F[0,d−c] ϕ`` plus a delay line of ``H − d`` bits.

For a sub-formula ``φ_i = F[c,d] ϕ_i`` the window ending at t asks for ϕ_i somewhere in
``[t−H+c, t−H+d]``: the last ``d − c + 1`` states as they were ``H − d`` steps ago. A counter
with ``h = d − c`` gives that answer for the states ending now; a delay line of the last
``H − d`` answers gives it for ``H − d`` steps ago. The monitor has
``Π_i (d_i − c_i + 1) · 2^(H − d_i)`` states and is exact on the whole fragment
(docs/semantics.md, "Exact monitor"); for an aligned formula it is the paper's flags.
"""

from __future__ import annotations

from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET, CounterMonitor, Track
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition, decompose

__all__ = ["ExactMonitor"]


class ExactMonitor(CounterMonitor):
    """Counters on ``F[0, d_i − c_i] ϕ_i`` and delay lines of ``H − d_i`` bits; always exact.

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
    >>> aligned = parse("G[0,12] (F[0,4] x > 1 & F[0,4] y > 1)")
    >>> ExactMonitor(aligned).n_states          # the paper's 5 * 5 flags
    25
    >>> ExactMonitor(parse("F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)")).n_states  # 3 * (3 * 2)
    18
    """

    is_exact = True

    def __init__(
        self, formula: Formula | Decomposition, memory_budget: int = DEFAULT_MEMORY_BUDGET
    ) -> None:
        decomposition = formula if isinstance(formula, Decomposition) else decompose(formula)
        H = decomposition.H
        tracks = tuple(
            Track(sub.operator, sub.d - sub.c, H - sub.d) for sub in decomposition.subformulas
        )
        super().__init__(decomposition, tracks, memory_budget)
