"""Counterexamples to Theorem 1: the shrunk instance, its numbers, its files and their replay.

A :class:`Counterexample` is written as two files in a folder, each atomically: ``model.json``
(the model) and ``case.json`` (the formula, β, the initial state, the ``stlverify bound``
command that replays the check and the numbers it must print). :func:`load_counterexample`
reads them back; ``stlverify bound --counterexample FOLDER`` re-checks them and prints the
report the stored command prints.

Examples
--------
>>> import tempfile
>>> import numpy as np
>>> from stlverify.mdp.model import MDP
>>> from stlverify.theorem import check_bound
>>> P = np.zeros((2, 3, 3))
>>> P[0, 0, 0] = P[0, 0, 1] = 0.5        # risky: stay in the good state 0, or fall into the trap 1
>>> P[1, 0, 2] = 1.0                     # a detour through the bad state 2 ...
>>> P[0, 2, 0] = P[:, 1, 1] = P[1, 2, 2] = 1.0          # ... and back
>>> mdp = MDP.from_dense(P, {"x": [1, 0, 0]}, initial=0)
>>> spec = "G[0,2] G[0,0] (x > 0.5)"
>>> case = Counterexample(mdp, spec, 10.0, 0, check_bound(mdp, spec, 10.0))
>>> case.check.holds, case.loss                  # Pr1 = 1/4 (risky twice), Problem 3 detours
(False, 0.25)
>>> folder = case.write(tempfile.mkdtemp())
>>> again = load_counterexample(folder)
>>> again.spec == case.spec and again.check == case.check == again.recheck()
True
"""

from __future__ import annotations

import json
import math
import os
import shlex
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from stlverify.errors import ModelError
from stlverify.files import write_atomically
from stlverify.mdp.io import load_model, save_model
from stlverify.mdp.model import MDP
from stlverify.product import as_decomposition
from stlverify.solve.backward import check_beta
from stlverify.stl.ast import Formula
from stlverify.stl.parse import parse
from stlverify.theorem.check import BoundCheck, check_bound

__all__ = ["Counterexample", "load_counterexample"]


@dataclass(frozen=True, eq=False)
class Counterexample:
    """An instance on which Theorem 1 fails, shrunk, with its numbers and how to replay them.

    Attributes
    ----------
    mdp : MDP
        The model; its initial state is `initial`.
    spec : str
        Φ as text; ``parse(spec)`` gives the formula back exactly.
    beta : float
        The smallest β of the search's `betas` at which the check fails (the largest claimed
        gap ``log(T − τ + 2)/β`` that the loss still exceeds).
    initial : int
        The initial state (0 after shrinking).
    check : BoundCheck
        ``check_bound(mdp, spec, beta, initial)``.
    draws : tuple of int
        The indices of the random draws that shrank to this instance.
    """

    mdp: MDP
    spec: str
    beta: float
    initial: int
    check: BoundCheck
    draws: tuple[int, ...] = ()

    @property
    def formula(self) -> Formula:
        """Φ, parsed from :attr:`spec`."""
        return parse(self.spec)

    def recheck(self) -> BoundCheck:
        """Check the instance again: ``check_bound(mdp, spec, beta, initial)``, computed now."""
        return check_bound(self.mdp, self.spec, self.beta, self.initial)

    @property
    def loss(self) -> float:
        """``Pr^{π1*} − min Pr^{π3*}``: the probability the worst Problem-3-optimal policy loses.

        For a misaligned formula ``pr_lse_min`` is the minimum over an outer range, so this is
        an upper bound of the loss of the worst F-MDP policy.
        """
        return self.check.pr_optimal - self.check.pr_lse_min

    @property
    def fails_for_all(self) -> bool:
        """Whether the lower inequality fails for every Problem-3-optimal policy."""
        return not self.check.lower_holds_for_some

    @property
    def beta_threshold(self) -> float:
        """The β above which the lower inequality fails: ``log(T − τ + 2)/loss``.

        The loss does not depend on β (Problem 3's optimal policies do not), while the claimed
        gap shrinks like 1/β, so the check fails for every β beyond this one (up to
        :data:`~stlverify.theorem.check.TOLERANCE`); 0 when ``T − τ + 2 = 1`` (the claimed gap is 0 for every β), and
        ``inf`` when nothing is lost (an upper-inequality failure). For a misaligned formula
        the loss taken is ``pr_optimal − pr_lse_max``, the one certain for every F-MDP policy.
        """
        check = self.check
        loss = check.pr_optimal - (check.pr_lse_min if check.range_exact else check.pr_lse_max)
        if loss <= 0.0:
            return math.inf
        return math.log(check.T - check.tau + 2) / loss

    def arguments(self, model: str | os.PathLike[str] = "model.json") -> list[str]:
        """The ``stlverify`` arguments that replay this check, reading the model from `model`.

        Examples
        --------
        >>> from stlverify.theorem import search_counterexamples
        >>> cases = search_counterexamples(n=20, seed=50, specs=["G[0,2] G[0,0] (x > 0.5)"],
        ...                                max_states=4, max_actions=2, values=(0, 1),
        ...                                denominator=4, betas=(10.0,))
        >>> cases[0].arguments("case/model.json")  # doctest: +NORMALIZE_WHITESPACE
        ['bound', '--model', 'case/model.json', '--spec', 'G[0,2] G[0,0] (x > 0.5)',
         '--beta', '10.0', '--init', '0', '--json']
        """
        return [
            "bound", "--model", os.fspath(model), "--spec", self.spec,
            "--beta", repr(float(self.beta)), "--init", str(self.initial), "--json",
        ]

    def command(self, model: str | os.PathLike[str] = "model.json") -> str:
        """:meth:`arguments` as one shell command line."""
        return shlex.join(["stlverify", *self.arguments(model)])

    def write(self, folder: str | os.PathLike[str]) -> Path:
        """Write ``model.json`` and ``case.json`` into `folder` (created if missing).

        ``model.json`` is the model (:func:`~stlverify.mdp.io.save_model`); ``case.json`` has
        the spec, β, the initial state, the command line that replays the check and the numbers
        it must print (``expected``, the fields of :class:`BoundCheck`). Each file is written
        atomically (:func:`~stlverify.files.write_atomically`): a reader sees the old file or
        the new one, never half of one.

        Returns
        -------
        pathlib.Path
            `folder`.

        Raises
        ------
        OutputError
            If a file cannot be written there (a device, a folder in its place, …).
        """
        path = Path(folder)
        path.mkdir(parents=True, exist_ok=True)
        save_model(self.mdp.with_initial(self.initial), path / "model.json")
        case = {
            "spec": self.spec,
            "beta": float(self.beta),
            "initial": self.initial,
            "command": self.command(path / "model.json"),
            "beta_threshold": self.beta_threshold,
            "loss": self.loss,
            "draws": list(self.draws),
            "expected": asdict(self.check),
        }
        write_atomically(path / "case.json", json.dumps(case, indent=2, allow_nan=True) + "\n")
        return path


def load_counterexample(path: str | os.PathLike[str]) -> Counterexample:
    """Read a counterexample written by :meth:`Counterexample.write`.

    Parameters
    ----------
    path : str or path-like
        The folder, or its ``case.json``; the model is the ``model.json`` beside it.

    Returns
    -------
    Counterexample
        As written: ``check`` holds the numbers stored in ``case.json`` (``expected``);
        :meth:`Counterexample.recheck` computes them again.

    Raises
    ------
    ModelError
        If a file cannot be read, is not JSON, or lacks an entry (the message names it).
    ParseError, FragmentError
        If the stored formula is not one of the fragment.
    StlVerifyError
        If the stored β is not a positive finite number.

    Examples
    --------
    See the module's example.
    """
    case_file = Path(path)
    if case_file.is_dir():
        case_file = case_file / "case.json"
    name = os.fspath(case_file)
    try:
        text = case_file.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ModelError(f"{name}: not UTF-8 text (byte {error.start})") from None
    except OSError as error:
        raise ModelError(
            f"cannot read counterexample file {name}: {error.strerror or error}"
        ) from None
    try:
        case = json.loads(text)
    except json.JSONDecodeError as error:
        raise ModelError(
            f"{name}:{error.lineno}:{error.colno}: not JSON: {error.msg}"
        ) from None
    if not isinstance(case, dict):
        raise ModelError(f"{name}: expected a JSON object, got {type(case).__name__}")
    entries = {"spec": str, "beta": (int, float), "initial": int, "expected": dict}
    for key, kind in entries.items():
        if key not in case:
            raise ModelError(f"{name}: expected an entry {key!r}")
        if isinstance(case[key], bool) or not isinstance(case[key], kind):
            raise ModelError(f"{name}: {key}: expected {_kind_name(kind)}, got {case[key]!r}")
    draws = case.get("draws", [])
    if not isinstance(draws, list) or not all(
        isinstance(draw, int) and not isinstance(draw, bool) for draw in draws
    ):
        raise ModelError(f"{name}: draws: expected a list of integers, got {draws!r}")
    stored, names = case["expected"], [field.name for field in fields(BoundCheck)]
    missing = [field for field in names if field not in stored]
    unknown = sorted(set(stored) - set(names))
    if missing or unknown:
        what = f"missing {missing[0]!r}" if missing else f"unknown {unknown[0]!r}"
        raise ModelError(f"{name}: expected: expected the fields of a BoundCheck, {what}")
    as_decomposition(case["spec"])  # ParseError, FragmentError: the file's formula is bad
    beta = check_beta(case["beta"])
    mdp = load_model(case_file.parent / "model.json")
    if not 0 <= case["initial"] < mdp.n_states:
        raise ModelError(
            f"{name}: initial: state {case['initial']} out of range 0..{mdp.n_states - 1}"
        )
    return Counterexample(
        mdp=mdp, spec=case["spec"], beta=beta, initial=case["initial"],
        check=BoundCheck(**stored), draws=tuple(draws),
    )


def _kind_name(kind: type | tuple[type, ...]) -> str:
    return {str: "a string", int: "an integer", dict: "an object"}.get(kind, "a number")

