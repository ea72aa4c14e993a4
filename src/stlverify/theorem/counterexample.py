"""Counterexamples to Theorem 1: the shrunk instance, its numbers, its files and their replay.

A :class:`Counterexample` is written as two files in a folder, ``model.json`` (the model) and
``case.json`` (the formula, β, the initial state, the ``stlverify bound`` command that replays
the check and the numbers it must print).
"""

from __future__ import annotations

import json
import math
import os
import shlex
from dataclasses import asdict, dataclass
from pathlib import Path

from stlverify.mdp.model import MDP
from stlverify.stl.ast import Formula
from stlverify.theorem.check import BoundCheck

__all__ = ["Counterexample"]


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
        from stlverify.stl.parse import parse

        return parse(self.spec)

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
        it must print (``expected``, the fields of :class:`BoundCheck`).

        Returns
        -------
        pathlib.Path
            `folder`.
        """
        from stlverify.mdp.io import save_model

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
        (path / "case.json").write_text(
            json.dumps(case, indent=2, allow_nan=True) + "\n", encoding="utf-8"
        )
        return path

