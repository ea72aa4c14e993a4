"""The exceptions stlverify raises for user mistakes.

Every error a user can cause is a subclass of :class:`StlVerifyError`, and also of
:class:`ValueError` where bad values are what it reports, so that ``except ValueError`` keeps
working in code that does not know this package.
"""

from __future__ import annotations

__all__ = [
    "StlVerifyError",
    "ParseError",
    "FormulaError",
    "FragmentError",
    "SignalError",
    "ModelError",
    "SizeError",
    "BuildLimitError",
    "OutputError",
    "ArgumentError",
    "UsageError",
    "PolicyError",
    "AgentError",
    "LearningError",
    "ScheduleError",
    "RolloutError",
    "LinearProgramError",
    "LinearProgramSizeError",
    "EnvError",
    "PlotError",
    "SweepError",
]


class StlVerifyError(Exception):
    """Base class of every error stlverify raises for bad input."""


class ParseError(StlVerifyError, ValueError):
    """A specification text that is not a formula.

    Parameters
    ----------
    message : str
        What was expected and what was found instead.
    text : str
        The whole text being parsed.
    position : int
        Offset into `text` of the offending character.

    Attributes
    ----------
    line, column : int
        1-based line and column of the offending character.

    Examples
    --------
    >>> err = ParseError("expected ')'", "F[0,3] (x > 1", 13)
    >>> print(err)
    1:14: expected ')'
      F[0,3] (x > 1
                   ^
    """

    def __init__(self, message: str, text: str, position: int) -> None:
        self.message = message
        self.text = text
        self.position = position
        before = text[:position]
        self.line = before.count("\n") + 1
        line_start = before.rfind("\n") + 1
        self.column = position - line_start + 1
        line_end = text.find("\n", line_start)
        self.source_line = text[line_start : None if line_end < 0 else line_end]
        super().__init__(str(self))

    def __str__(self) -> str:
        caret = " " * (self.column - 1) + "^"
        return f"{self.line}:{self.column}: {self.message}\n  {self.source_line}\n  {caret}"

    def one_line(self) -> str:
        """The message on a single line, as the command line prints it."""
        return f"{self.line}:{self.column}: {self.message} (in {self.source_line.strip()!r})"


class FormulaError(StlVerifyError, ValueError):
    """A formula built from invalid parts: a reversed or negative interval, a non-finite constant."""


class FragmentError(StlVerifyError, ValueError):
    """A formula outside the paper's fragment (eq. 1), naming the layer and the node.

    Parameters
    ----------
    layer : str
        ``"Phi"`` (outer temporal operator), ``"phi"`` (the and/or combination of
        sub-formulae) or ``"varphi"`` (state formula under a sub-formula's operator).
    node : object
        The offending sub-formula.
    reason : str
        What is wrong with it.
    """

    def __init__(self, layer: str, node: object, reason: str) -> None:
        self.layer = layer
        self.node = node
        self.reason = reason
        super().__init__(f"layer {layer}: {reason}: {node}")


class SignalError(StlVerifyError, ValueError):
    """A signal (trace) that cannot be monitored: missing variable, bad values, too short."""


class ModelError(StlVerifyError, ValueError):
    """An invalid MDP or model file; the message names the first bad entry."""


class SizeError(StlVerifyError, MemoryError):
    """A construction that would exceed the memory budget, refused before allocating.

    Parameters
    ----------
    what : str
        What would have been built.
    needed : int
        Bytes it would need.
    budget : int
        The budget in bytes.
    """

    def __init__(self, what: str, needed: int, budget: int) -> None:
        self.what = what
        self.needed = needed
        self.budget = budget
        super().__init__(
            f"{what} would need {format_bytes(needed)}, over the memory budget of "
            f"{format_bytes(budget)}"
        )


class BuildLimitError(StlVerifyError, MemoryError):
    """A model builder (Storm's) stopped at the memory budget or the timeout, the model
    unfinished; the message says how far it got and which flag raises the limit."""


class OutputError(StlVerifyError, ValueError):
    """An output path that must not or cannot be written: a device, a FIFO, a socket, a folder
    where a file was expected, a missing or unwritable folder; nothing has been written."""


class ArgumentError(StlVerifyError, ValueError):
    """A bad argument value: a count, a real number, β, a probability or a seed
    (:mod:`stlverify.validation`)."""


class UsageError(StlVerifyError):
    """Bad command-line usage; reported in one line with exit status 2."""


class PolicyError(StlVerifyError, ValueError):
    """A policy table that does not fit the model and formula it is applied to."""


class AgentError(PolicyError):
    """A black-box agent that cannot be evaluated: a bad ``module:callable`` spec, an import
    that fails, a call that raises, or actions of the wrong shape, out of range or disabled."""


class LearningError(StlVerifyError, ValueError):
    """A bad argument to a learner: product, episodes, β, γ, reward form."""


class ScheduleError(StlVerifyError, ValueError):
    """A schedule with bad parameters, or values outside the range its use allows."""


class RolloutError(StlVerifyError, ValueError):
    """Roll-out parameters that make no sense: no trajectories, a confidence outside (0, 1)."""


class LinearProgramError(StlVerifyError, RuntimeError):
    """The LP solver is unknown, not installed, or did not find the optimum.

    Attributes
    ----------
    status : str or None
        The solver's status (cvxpy's name for it), when it returned one.
    """

    def __init__(self, message: str, status: str | None = None) -> None:
        self.status = status
        super().__init__(message)


class LinearProgramSizeError(SizeError):
    """An unrolled product with more states than a linear program is built for.

    Attributes
    ----------
    n_states : int
        The states the program would have.
    max_states : int
        The limit.
    """

    def __init__(self, what: str, n_states: int, max_states: int) -> None:
        self.what = what
        self.n_states = n_states
        self.max_states = max_states
        # counted in states, not bytes: the limit is the solver's, not the memory budget
        self.needed = n_states
        self.budget = max_states
        StlVerifyError.__init__(
            self,
            f"{what} would have {n_states} states, over the linear program limit of "
            f"{max_states} (max_states); backward induction (method='backward') handles it",
        )


class EnvError(StlVerifyError, ValueError):
    """A bad argument to an environment, or a call out of order (step before reset)."""


class PlotError(StlVerifyError, ValueError):
    """Data a figure cannot show: a trajectory off the grid, probabilities outside [0, 1]."""


class SweepError(StlVerifyError, ValueError):
    """A bad run or sweep parameter, an unreadable journal, or a run that failed in a worker."""


def format_bytes(n: int) -> str:
    """Render a byte count with a binary unit, e.g. ``'4.0 GiB'``.

    Examples
    --------
    >>> format_bytes(4 * 2**30)
    '4.0 GiB'
    >>> format_bytes(512)
    '512 B'
    """
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if value < 1024 or unit == "TiB":
            return f"{int(value)} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")
