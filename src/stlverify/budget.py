"""A memory budget kept as a running total: every construction reserves its bytes before allocating.

Each solver, product and learner estimates what it is about to allocate — its arrays and
their temporaries — and reserves it here first; a reservation past the limit raises
:class:`~stlverify.errors.SizeError` naming the total it would need, so nothing past the
budget is ever allocated. Reservations add up across the phases of one computation (the
model, the product, the solve), which is what makes the budget bound the whole.

Examples
--------
>>> budget = MemoryBudget(1000)
>>> budget.reserve(600, "a table")
>>> budget.reserve(600, "another table")
Traceback (most recent call last):
...
stlverify.errors.SizeError: another table would need 1.2 KiB, over the memory budget of 1000 B
>>> budget.used
600
"""

from __future__ import annotations

import numbers
import sys

from stlverify.lazy import lazy_module
from stlverify.errors import SizeError, StlVerifyError

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = ["DEFAULT_MEMORY_BUDGET", "MemoryBudget", "check_budget", "model_bytes", "sparse_bytes"]

#: Bytes a computation may take unless told otherwise: 4 GiB.
DEFAULT_MEMORY_BUDGET = 4 * 2**30


def check_budget(memory_budget: object) -> int:
    """`memory_budget` as an int, or a :class:`StlVerifyError` unless a positive whole number.

    Examples
    --------
    >>> check_budget(2**20)
    1048576
    """
    numpy = sys.modules.get("numpy")  # a NumPy bool exists only once NumPy is imported
    if (
        isinstance(memory_budget, bool)
        or (numpy is not None and isinstance(memory_budget, numpy.bool_))
        or not isinstance(memory_budget, numbers.Integral)
        or memory_budget <= 0
    ):
        raise StlVerifyError(
            f"memory_budget: expected a positive number of bytes, got {memory_budget!r}"
        )
    return int(memory_budget)


def sparse_bytes(matrices) -> int:
    """Bytes held by sparse matrices' arrays (data, indices, indptr).

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> sparse_bytes([sp.identity(4, format="csr")])    # 4 · 8 + 4 · 4 + 5 · 4
    68
    """
    total = 0
    for matrix in matrices:
        if sp.issparse(matrix):
            total += sum(
                getattr(matrix, name).nbytes
                for name in ("data", "indices", "indptr")
                if hasattr(matrix, name)
            )
    return total


def model_bytes(mdp) -> int:
    """Bytes an MDP holds: its transition matrices and (built on first use) its state graph.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> model_bytes(MDP([[[1.0, 0.0], [0.0, 1.0]]], {}))    # 2 · 12 + 3 · 4, then 2 · 5 + 3 · 4
    58
    """
    if not getattr(mdp, "transitions_built", True):
        # a grid world builds its matrices on first use: counted as if built (it counts its
        # entries without them), so that the total does not change when they are
        entries = mdp.n_transitions
        transitions = entries * 12 + mdp.n_actions * (mdp.n_states + 1) * 4
    else:
        transitions = sparse_bytes(mdp.transitions)
        entries = sum(matrix.nnz for matrix in mdp.transitions)
    # the adjacency: at most every entry once, a bool and an int32 column each
    return transitions + entries * 5 + (mdp.n_states + 1) * 4


class MemoryBudget:
    """A limit in bytes and what has been reserved against it so far.

    Parameters
    ----------
    limit : int
        The budget, in bytes.
    used : int, optional
        Bytes already held (the model, a product built before).

    Attributes
    ----------
    limit, used : int
    peak : int
        The largest ``used`` has been.
    """

    def __init__(self, limit: int, used: int = 0) -> None:
        self.limit = check_budget(limit)
        self.used = int(used)
        self.peak = self.used

    def reserve(self, needed: int, what: str) -> None:
        """Reserve `needed` bytes for `what`, or raise :class:`SizeError` before it is allocated."""
        needed = int(needed)
        if self.used + needed > self.limit:
            raise SizeError(what, self.used + needed, self.limit)
        self.used += needed
        self.peak = max(self.peak, self.used)

    def release(self, freed: int) -> None:
        """Give back `freed` bytes (temporaries that have been dropped)."""
        self.used = max(0, self.used - int(freed))

    def __repr__(self) -> str:
        return f"MemoryBudget(limit={self.limit}, used={self.used}, peak={self.peak})"
