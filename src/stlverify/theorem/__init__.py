"""The paper's Theorem 1: its check on one instance, counterexamples, and a search for them.

- :mod:`stlverify.theorem.check` — :func:`check_bound`, both sides of the theorem on one
  instance, over every policy optimal for Problem 3;
- :mod:`stlverify.theorem.counterexample` — :class:`Counterexample`, a violating instance, its
  files (:func:`load_counterexample`) and their replay;
- :mod:`stlverify.theorem.search` — :func:`search_counterexamples`, random instances checked
  and shrunk;
- :mod:`stlverify.theorem.draw` — the random formulas the search and
  :mod:`stlverify.strategies` draw.
"""

from stlverify.theorem.check import TOLERANCE, BoundCheck, check_bound
from stlverify.theorem.counterexample import Counterexample, load_counterexample
from stlverify.theorem.search import search_counterexamples

__all__ = [
    "BoundCheck",
    "check_bound",
    "TOLERANCE",
    "Counterexample",
    "load_counterexample",
    "search_counterexamples",
]
