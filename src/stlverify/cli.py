"""The ``stlverify`` command.

Each subcommand prints a short human-readable report, or with ``--json`` one JSON object on
stdout. A user error (bad specification, model or trace, missing file) prints one line on
stderr and exits with status 2, never a traceback (``docs/semantics.md``, "Command-line
contract"; ``docs/cli.md`` for the conventions below).

Conventions shared by every subcommand: flags are never abbreviated and never given twice;
values may be negative numbers (``--beta -1`` reaches the check of β, not the parser);
``--out`` is checked before any work starts (:mod:`stlverify.files`); every input file is
read through :mod:`stlverify.inputs`, bounded by ``--max-input-size``; every product is built
within ``--memory-budget``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from stlverify import __version__
from stlverify.errors import ParseError, SignalError, SizeError, StlVerifyError, UsageError

__all__ = ["main"]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2


class _Once(argparse.Action):
    """Store a flag's value, refusing the flag a second time instead of letting the last win."""

    def __init__(self, option_strings, dest, nargs=None, const=None, **kwargs) -> None:
        self._flag = nargs == 0
        super().__init__(option_strings, dest, nargs=nargs, const=const, **kwargs)
        self._seen_in: argparse.Namespace | None = None

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        if self._seen_in is namespace:
            raise argparse.ArgumentError(self, "given more than once")
        self._seen_in = namespace
        setattr(namespace, self.dest, self.const if self._flag else values)


class _OnceTrue(_Once):
    """``store_true`` that refuses a repeated flag."""

    def __init__(self, option_strings, dest, default=False, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, const=True, default=default, **kwargs)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2.

    No abbreviated flags, no repeated flags, and a word such as ``-1``, ``-1e-3``, ``-.5``,
    ``-1,2``, ``-inf`` or ``-x>1`` is a value, not an unknown option.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self.register("action", None, _Once)
        self.register("action", "store", _Once)
        self.register("action", "store_true", _OnceTrue)
        # argparse takes only -N and -N.N for values; every flag of ours but -h starts with
        # "--", so any other word starting with one "-" is a value: -1e-3, -.5, -1,2, -inf,
        # and a formula such as -x>1 (a one-letter -o stays a flag, should one be added)
        self._negative_number_matcher = re.compile(r"^-(?:[^-A-Za-z]|[A-Za-z].)")

    def parse_known_args(self, args=None, namespace=None):
        parsed, extras = super().parse_known_args(args, namespace)
        if extras and " " in self.prog:  # a subcommand names its own unknown flags
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed, extras

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


_UNITS = {
    "": 1, "b": 1,
    "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12,
    "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40,
}


def _byte_count(text: str) -> int:
    """A positive number of bytes: ``4294967296``, ``4e9``, ``4GiB``, ``500MB``, ``1.5 GiB``."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", text)
    unit = match.group(2).lower() if match else ""
    if match is None or unit not in _UNITS or len(match.group(1)) > 30:
        raise argparse.ArgumentTypeError(
            f"expected a number of bytes such as 4GiB, 500MB or 1000000, got {text!r}"
        )
    value = float(match.group(1)) * _UNITS[unit]
    if not 1 <= value < 2**63:
        raise argparse.ArgumentTypeError(
            f"expected a number of bytes from 1 to 2^63 - 1, got {text!r}"
        )
    return int(value)


def _budget(args: argparse.Namespace) -> dict[str, int]:
    """``memory_budget=`` for the library calls: the flag's value, or the library's default."""
    budget = getattr(args, "memory_budget", None)
    return {} if budget is None else {"memory_budget": budget}


def _add_limits(command: argparse.ArgumentParser, products: bool = True) -> None:
    """--max-input-size on a subcommand that reads files; --memory-budget if it builds products."""
    from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE

    command.add_argument(
        "--max-input-size", type=_byte_count, default=DEFAULT_MAX_INPUT_SIZE, metavar="BYTES",
        help="largest input file read, e.g. 1GiB (default 256MiB)",
    )
    if products:
        command.add_argument(
            "--memory-budget", type=_byte_count, default=None, metavar="BYTES",
            help="memory a product may take, e.g. 8GiB or 500MB (default 4GiB); larger "
            "products are refused before they are built",
        )


def _parse_spec(text: str, dt: float | None = None):
    from stlverify.stl.parse import parse

    return parse(text, dt=dt)


# -- monitor ---------------------------------------------------------------------------------


def _add_monitor(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "monitor",
        help="Boolean verdict and robustness of a formula on a trace",
        description="Evaluate an STL formula on a trace (CSV: a header of variable names, "
        "one row per time step, an optional 'time' column). Prints the verdict and the "
        "robustness at t = 0; --json adds the robustness at every time.",
    )
    command.add_argument("--spec", required=True, help="the STL formula")
    command.add_argument("--signal", required=True, metavar="FILE.csv", help="the trace")
    command.add_argument(
        "--dt", type=float, default=None,
        help="sampling period: time bounds in the spec are then real times, "
        "converted to steps by ceiling",
    )
    command.add_argument("--json", action="store_true", help="print one JSON object")
    _add_limits(command, products=False)
    command.set_defaults(run=_monitor, render=_render_monitor)


def _monitor(args: argparse.Namespace) -> dict[str, Any]:
    if args.dt is not None:
        _check_range(args.dt, "--dt", 0, math.inf)
    import numpy as np

    from stlverify.signals import read_signal_csv
    from stlverify.stl.semantics import robustness_trace, satisfaction_trace

    formula = _parse_spec(args.spec, args.dt)
    signal, time = read_signal_csv(args.signal, max_input_size=args.max_input_size)
    samples = len(next(iter(signal.values())))
    needed = formula.horizon + 1
    if samples < needed:
        raise SignalError(
            f"{args.signal}: the trace has {samples} samples; {formula} needs at least "
            f"{needed} (its horizon {formula.horizon} + 1)"
        )
    rho = robustness_trace(formula, signal)
    verdicts = satisfaction_trace(formula, signal)
    times = time[: len(rho)] if time is not None else np.arange(len(rho))
    return {
        "spec": str(formula),
        "satisfied": bool(verdicts[0]),
        "robustness": float(rho[0]),
        "horizon": formula.horizon,
        "samples": samples,
        "variables": sorted(formula.variables()),
        "time": times.tolist(),
        "robustness_trace": rho.tolist(),
        "satisfied_trace": verdicts.tolist(),
    }


def _render_monitor(result: dict[str, Any]) -> str:
    verdict = "satisfied" if result["satisfied"] else "violated"
    return (
        f"{result['spec']}\n"
        f"  {verdict} at t = 0, robustness {result['robustness']:.6g}\n"
        f"  horizon {result['horizon']}, {result['samples']} samples, "
        f"robustness known for t = 0..{len(result['robustness_trace']) - 1}"
    )


# -- models ----------------------------------------------------------------------------------


def _add_model_arguments(command: argparse.ArgumentParser) -> None:
    command.add_argument("--spec", required=True, help="the STL formula")
    source = command.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--grid", metavar="NXxNY",
        help="the paper's grid world of NX x NY cells, e.g. 6x6 (its slip model: "
        "docs/semantics.md, \"The paper's grid world\")",
    )
    source.add_argument("--model", metavar="FILE", help="a JSON model file")
    source.add_argument("--prism", metavar="FILE",
                        help="a PRISM program (mdp or dtmc), built by Storm (the storm extra)")
    source.add_argument("--jani", metavar="FILE", help="a JANI model, built by Storm")
    command.add_argument(
        "--constants", metavar="N=V,...",
        help="PRISM/JANI only: values of the constants the file leaves undefined",
    )
    command.add_argument(
        "--p-intended", type=float, default=0.93,
        help="grid only: probability that a move goes as intended (default 0.93)",
    )
    command.add_argument(
        "--init", metavar="I",
        help="initial state: an index, or x,y on a grid (the cell containing that point); "
        "default: the model's initial state",
    )
    command.add_argument("--json", action="store_true", help="print one JSON object")
    _add_limits(command)


def _load_world(args: argparse.Namespace):
    """The MDP named by --grid, --model, --prism or --jani, and the state named by --init."""
    from stlverify.errors import ModelError

    # sweep reads its models here too, without the PRISM flags
    prism, jani = getattr(args, "prism", None), getattr(args, "jani", None)
    constants = getattr(args, "constants", None)
    if constants is not None and prism is None and jani is None:
        raise UsageError("--constants needs --prism or --jani")
    if prism is not None or jani is not None:
        from stlverify.mdp.prism import load_jani, load_prism

        load, path = (load_prism, prism) if prism is not None else (load_jani, jani)
        mdp = load(path, constants, max_input_size=args.max_input_size)
    elif args.grid is not None:
        from stlverify.mdp.gridworld import GridWorld

        text = args.grid.lower().replace("×", "x")
        try:
            nx, ny = (int(part) for part in text.split("x"))
        except ValueError:
            raise UsageError(f"--grid: expected NXxNY such as 6x6, got {args.grid!r}") from None
        mdp = GridWorld(nx, ny, p_intended=args.p_intended)
    else:
        from stlverify.mdp.io import load_model

        mdp = load_model(args.model, max_input_size=args.max_input_size)
    return mdp, _initial_state(mdp, args.init, args.grid is not None, ModelError)


def _initial_state(mdp, text: str | None, on_grid: bool, error: type[Exception]) -> int:
    if text is None:
        if mdp.initial is None:
            raise error(
                "no initial state: pass --init"
                + ("" if on_grid else " (the model file has no \"initial\")")
            )
        return int(mdp.initial)
    parts = text.split(",")
    if len(parts) == 1:
        try:
            state = int(parts[0])
        except ValueError:
            raise UsageError(f"--init: expected a state index or x,y, got {text!r}") from None
        if not 0 <= state < mdp.n_states:
            raise error(f"--init: state {state} out of range 0..{mdp.n_states - 1}")
        return state
    if len(parts) == 2 and on_grid:
        try:
            x, y = (float(part) for part in parts)
        except ValueError:
            raise UsageError(f"--init: expected x,y as two numbers, got {text!r}") from None
        return int(mdp.cell_of(x, y))
    if len(parts) == 2:
        raise UsageError("--init x,y needs --grid; give a state index for a model file")
    raise UsageError(f"--init: expected a state index or x,y, got {text!r}")


# -- solve -----------------------------------------------------------------------------------


def _add_solve(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "solve",
        help="exact maximal (or minimal) satisfaction probability (Problem 1)",
        description="Compute max (or min) over policies of Pr[s_0..s_T satisfies SPEC] "
        "exactly: by backward induction on MDP x exact monitor x time, or as a linear "
        "program, for a formula of the paper's fragment; by backward induction on MDP x the "
        "monitor compiled from SPEC for any other bounded formula.",
    )
    _add_model_arguments(command)
    command.add_argument("--method", choices=("backward", "lp"), default="backward")
    command.add_argument("--min", action="store_true", help="the minimum over policies instead")
    command.add_argument(
        "--robustness-profile", action="store_true",
        help="also the exact step function r -> max (min) Pr[robustness >= r] and "
        "Pr[robustness > r] at its breakpoints",
    )
    command.set_defaults(run=_solve, render=_render_solve)


def _solve(args: argparse.Namespace) -> dict[str, Any]:
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **_budget(args))
    if args.min:
        result = problem.min_probability(method=args.method)
    else:
        result = problem.max_probability(method=args.method)
    report = {
        "spec": str(formula),
        "probability": result.probability,
        "optimum": "min" if args.min else "max",
        "initial": result.initial,
        "product_states": result.product_states,
        "mdp_states": mdp.n_states,
        "monitor_states": result.monitor_states,
        "monitor": "exact" if problem.in_fragment else "compiled",
        "horizon": result.horizon,
        "method": result.method,
        "seconds": result.seconds,
    }
    reachable = getattr(result, "reachable_states", None)
    if reachable is not None:
        report["reachable_states"] = reachable
    if args.robustness_profile:
        profile = problem.robustness_profile(maximise=not args.min)
        report["robustness_profile"] = {
            "breakpoints": profile.breakpoints.tolist(),
            "at_least": profile.values.tolist(),
            "greater_than": profile.greater_values.tolist(),
        }
    return report


def _render_solve(result: dict[str, Any]) -> str:
    text = (
        f"{result['optimum']} Pr[{result['spec']}] = {result['probability']:.12g}\n"
        f"  from state {result['initial']}; {result['mdp_states']} MDP states x "
        f"{result['monitor_states']} {result['monitor']} monitor states = "
        f"{result['product_states']} product states per step, T = {result['horizon']}; "
        f"{result['method']} in {result['seconds']:.3g} s"
    )
    if "reachable_states" in result:
        text += (f"\n  over the {result['reachable_states']} product states (t, s, m) the start "
                 "reaches with the formula undecided")
    profile = result.get("robustness_profile")
    if profile:
        text += f"\n  robustness profile, {result['optimum']} over policies:"
        for r, at_least, greater in zip(
            profile["breakpoints"], profile["at_least"], profile["greater_than"], strict=True
        ):
            text += f"\n    r = {r:<10.6g} Pr[rho >= r] = {at_least:.9f}   Pr[rho > r] = {greater:.9f}"
    return text


# -- export ----------------------------------------------------------------------------------


def _add_export(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "export",
        help="write the time-unrolled product for Storm (DRN) or PRISM (explicit files), or "
        "the optimal policy with its monitor",
        description="Write MDP x exact monitor x time, forward from the initial state, with "
        "absorbing 'accept' and 'reject' states once SPEC is decided, so that the maximal "
        "satisfaction probability is Pmax=? [F \"accept\"] from the state labelled 'init'. "
        "With --policy, write the optimal time-indexed policy and its monitor as JSON "
        "(docs/models.md, \"Policy files\"); with --policy and --format drn, the DRN file is "
        "the DTMC that policy induces, where P=? [F \"accept\"] is its probability.",
    )
    _add_model_arguments(command)
    command.add_argument("--format", choices=("drn", "prism"))
    command.add_argument(
        "--out", metavar="PATH",
        help="the DRN file, or for PRISM the prefix of PATH.tra, PATH.sta and PATH.lab",
    )
    command.add_argument(
        "--policy", metavar="OUT.json",
        help="also (or only) write the optimal policy with its monitor to this file",
    )
    command.set_defaults(run=_export, render=_render_export)


def _export(args: argparse.Namespace) -> dict[str, Any]:
    from stlverify.files import output_file

    if (args.format is None) != (args.out is None):
        raise UsageError("export: --format and --out go together")
    if args.policy is None and args.format is None:
        raise UsageError("export: expected --format and --out, or --policy OUT.json, or both")
    if args.policy is not None and args.format == "prism":
        raise UsageError("--policy with --format prism: the induced DTMC is written as DRN "
                         "only; use --format drn")
    if args.out is not None:
        output_file(
            args.out, "--out", (".tra", ".sta", ".lab") if args.format == "prism" else ("",)
        )
    if args.policy is not None:
        output_file(args.policy, "--policy")
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    from stlverify.mdp.io import export_drn, export_prism
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **_budget(args))
    report: dict[str, Any] = {"spec": str(formula), "initial": initial}
    if args.policy is not None:
        from stlverify.policy_io import export_induced_drn, save_policy

        best = problem.max_probability()
        try:
            written = save_policy(problem, best.policy, args.policy)
            if args.out is not None:
                n_states = export_induced_drn(problem, best.policy, args.out)
        except OSError as error:
            raise UsageError(f"cannot write: {error.strerror or error}") from None
        report.update({
            "policy": written.path,
            "policy_entries": written.entries,
            "monitor_states": written.monitor_states,
            "probability": best.probability,
        })
        if args.out is not None:
            report.update({"path": args.out, "files": [args.out], "format": "drn",
                           "states": n_states, "property": 'P=? [F "accept"]',
                           "model": "induced DTMC"})
        return report
    if problem.in_fragment:
        unrolled = problem.unrolled
    else:  # any other bounded formula: unrolled on the monitor compiled from it
        from stlverify.solve.general import unroll_automaton

        unrolled = unroll_automaton(problem.automaton_product, initial)
    try:
        if args.format == "drn":
            counts = export_drn(unrolled.mdp, args.out, unrolled.labels, **_budget(args))
        else:
            counts = export_prism(unrolled.mdp, args.out, unrolled.labels, **_budget(args))
    except OSError as error:  # the folder went away or filled up since the check
        raise UsageError(f"--out: cannot write {args.out}: {error.strerror or error}") from None
    return {
        "path": str(counts.paths[0]) if args.format == "drn" else args.out,
        "files": [str(path) for path in counts.paths],
        "format": args.format,
        "states": counts.states,
        "choices": counts.choices,
        "transitions": counts.transitions,
        "spec": str(formula),
        "initial": initial,
        "property": 'Pmax=? [F "accept"]',
    }


def _render_export(result: dict[str, Any]) -> str:
    lines = []
    if "policy" in result:
        lines.append(
            f"wrote {result['policy']}: the optimal policy (Pr = {result['probability']:.12g}), "
            f"{result['policy_entries']} entries, {result['monitor_states']} monitor states"
        )
    if "files" in result:
        files = ", ".join(result["files"])
        counts = f"{result['states']} states"
        if "choices" in result:
            counts += f", {result['choices']} choices, {result['transitions']} transitions"
        else:
            counts += " (the DTMC the policy induces)"
        lines.append(f"wrote {files}: {counts}")
        lines.append(f"  check {result['property']} from the state labelled init")
    return "\n".join(lines)


# -- evaluate --------------------------------------------------------------------------------


def _add_evaluate(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "evaluate",
        help="the exact probability that a policy file's policy satisfies SPEC",
        description="Read a policy written by 'stlverify export --policy' (docs/models.md, "
        "\"Policy files\"), check that it was written for this model, SPEC and initial state, "
        "and compute Pr[s_0..s_T satisfies SPEC] under it exactly.",
    )
    _add_model_arguments(command)
    command.add_argument("--policy", required=True, metavar="FILE",
                         help="the policy file")
    command.set_defaults(run=_evaluate, render=_render_evaluate)


def _evaluate(args: argparse.Namespace) -> dict[str, Any]:
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    from stlverify.policy_io import load_policy
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **_budget(args))
    policy = load_policy(args.policy, problem, max_input_size=args.max_input_size)
    return {
        "spec": str(formula),
        "initial": initial,
        "policy": args.policy,
        "memory": policy.memory.value,
        "probability": problem.probability(policy),
        "horizon": problem.horizon,
    }


def _render_evaluate(result: dict[str, Any]) -> str:
    return (
        f"Pr[{result['spec']}] = {result['probability']:.12g} under the policy of "
        f"{result['policy']} ({result['memory']} monitor), from state {result['initial']}"
    )


# -- learn -----------------------------------------------------------------------------------


def _add_learn(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "learn",
        help="Q-learning on the F-MDP, the tau-MDP or the compiled monitor, judged exactly",
        description="Learn a stationary policy by tabular Q-learning (the paper's eq. 5, reward "
        "e^(beta sat) at window times, on the F-MDP or the tau-MDP; or, for any bounded "
        "formula, reward 1 when the compiled monitor accepts, on MDP x monitor), then report "
        "its exact satisfaction probability, a roll-out estimate with a 95% interval, and the "
        "exact maximum.",
    )
    _add_model_arguments(command)
    command.add_argument("--episodes", type=int, required=True)
    command.add_argument("--beta", type=float, default=None,
                         help="log-sum-exp constant (required with --on fmdp or tau)")
    command.add_argument("--seed", type=int, required=True)
    command.add_argument(
        "--on", choices=("fmdp", "tau", "automaton"), default=None,
        help="learn on the F-MDP (the default in the paper's fragment), the tau-MDP, or the "
        "compiled monitor with reward 1 at acceptance (the default, and the only choice, "
        "outside the fragment)",
    )
    command.add_argument("--gamma", type=float, default=None,
                         help="discount (0.9999; 1 with --on automaton)")
    command.add_argument("--epsilon", type=float, default=0.1,
                         help="exploration rate, constant (0.1)")
    command.add_argument("--learning-rate", type=float, default=None,
                         help="constant learning rate (default: the paper's 0.95^k; 0.1 with "
                         "--on automaton)")
    command.add_argument("--rollouts", type=int, default=500,
                         help="trajectories for the Monte-Carlo estimate (500)")
    command.add_argument(
        "--reward", choices=("paper", "count"), default=None,
        help="paper: e^(beta sat) at window times (default); count: sat, which never "
        "overflows (docs/semantics.md, \"Rewards and the count form\"); F-MDP and tau-MDP only",
    )
    command.add_argument(
        "--policy", metavar="OUT.json",
        help="write the learned policy with its monitor (F-MDP only; docs/models.md, "
        "\"Policy files\")",
    )
    command.set_defaults(run=_learn, render=_render_learn)


def _check_range(
    value: float, flag: str, low: float, high: float, low_open: bool = True
) -> None:
    """Refuse a flag's number outside ``(low, high]`` (``[low, high]``) before any work."""
    inside = (value > low if low_open else value >= low) and value <= high
    if not inside or not math.isfinite(value):
        bracket = "(" if low_open else "["
        wanted = "a positive finite number" if (low, high) == (0, math.inf) else (
            f"a number in {bracket}{low:g}, {high:g}]"
        )
        raise UsageError(f"{flag}: expected {wanted}, got {value!r}")


def _learn(args: argparse.Namespace) -> dict[str, Any]:
    if args.beta is not None:
        _check_range(args.beta, "--beta", 0, math.inf)
    if args.gamma is not None:
        _check_range(args.gamma, "--gamma", 0, 1)
    _check_range(args.epsilon, "--epsilon", 0, 1, low_open=False)
    if args.learning_rate is not None:
        _check_range(args.learning_rate, "--learning-rate", 0, 1)
    if args.episodes < 1:
        raise UsageError(f"--episodes: expected a positive number, got {args.episodes}")
    if args.rollouts < 1:
        raise UsageError(f"--rollouts: expected a positive number, got {args.rollouts}")
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **_budget(args))
    on = args.on or ("fmdp" if problem.in_fragment else "automaton")
    automaton = on == "automaton"
    if automaton:
        for flag, value in (("--beta", args.beta), ("--reward", args.reward)):
            if value is not None:
                raise UsageError(
                    f"{flag}: learning on the compiled monitor rewards acceptance with 1; it "
                    f"takes no {flag}, got {value!r}"
                )
    elif not problem.in_fragment:
        raise UsageError(
            f"--on {on}: the {'F-MDP' if on == 'fmdp' else 'tau-MDP'} is the paper's "
            f"construction for its fragment, and {problem.formula} is outside it; use "
            "--on automaton (the default outside the fragment)"
        )
    elif args.beta is None:
        raise UsageError(f"--beta: expected a positive finite number with --on {on}, got none")
    if args.policy is not None:
        if on == "tau":
            raise UsageError("--policy: a tau-MDP policy reads whole histories; policy files "
                             "hold F-MDP and compiled-monitor policies (--on fmdp or automaton)")
        from stlverify.files import output_file

        output_file(args.policy, "--policy")
    # built first, so that an oversized product is refused before the learner is even loaded
    if automaton:
        product = problem.automaton_product
    else:
        product = problem.flag_mdp if on == "fmdp" else problem.tau_mdp
    from stlverify.learn import Constant, Exponential

    if automaton:
        gamma = 1.0 if args.gamma is None else args.gamma
        rate = Constant(0.1 if args.learning_rate is None else args.learning_rate)
        learned = problem.q_learning(
            args.episodes, None, gamma, rate, Constant(args.epsilon), args.seed, on=on,
        )
        q_entries = learned.q_entries
    else:
        gamma = 0.9999 if args.gamma is None else args.gamma
        rate = Exponential(0.95) if args.learning_rate is None else Constant(args.learning_rate)
        learned = problem.q_learning(
            args.episodes, args.beta, gamma, rate, Constant(args.epsilon), args.seed,
            on=on, reward=args.reward or "paper",
        )
        q_entries = product.n_q_entries
    exact = problem.probability(learned.policy)
    rolled = problem.rollout(learned.policy, args.rollouts, seed=args.seed + 1)
    best = problem.max_probability()
    written = {}
    if args.policy is not None:
        from stlverify.policy_io import save_policy

        try:
            entries = save_policy(problem, learned.policy, args.policy).entries
        except OSError as error:
            raise UsageError(f"--policy: cannot write {args.policy}: "
                             f"{error.strerror or error}") from None
        written = {"policy": args.policy, "policy_entries": entries}
    return {
        **written,
        "spec": str(formula),
        "on": on,
        "initial": initial,
        "pr_exact": exact,
        "pr_rollout": rolled.estimate,
        "rollout_interval": list(rolled.interval),
        "rollouts": rolled.n,
        "pmax": best.probability,
        "train_seconds": learned.train_seconds,
        "updates": learned.updates,
        "q_entries": q_entries,
        "product_states": product.n_states,
        "episodes": args.episodes,
        "beta": args.beta,
        "reward": learned.reward,
        "gamma": gamma,
        "epsilon": args.epsilon,
        "seed": args.seed,
    }


def _render_learn(result: dict[str, Any]) -> str:
    low, high = result["rollout_interval"]
    return (
        f"Q-learning on the "
        f"{ {'fmdp': 'F-MDP', 'tau': 'tau-MDP'}.get(result['on'], 'compiled monitor')} "
        f"({result['product_states']} states, {result['q_entries']} Q entries): "
        f"{result['episodes']} episodes, {result['updates']} updates in "
        f"{1000 * result['train_seconds']:.2f} ms\n"
        f"  learned policy: Pr = {result['pr_exact']:.6f} exactly, "
        f"{result['pr_rollout']:.4f} [{low:.4f}, {high:.4f}] over {result['rollouts']} roll-outs\n"
        f"  optimum: Pmax = {result['pmax']:.6f}"
        + (f"\n  wrote {result['policy']}: {result['policy_entries']} entries"
           if "policy" in result else "")
    )


# -- bound -----------------------------------------------------------------------------------


def _add_bound(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "bound",
        help="check the paper's Theorem 1 on one instance, with exact numbers",
        description="Compare Pr of the true optimum (Problem 1) with Pr of every policy optimal "
        "for the log-sum-exp surrogate on the F-MDP (Problem 3): Theorem 1 claims "
        "Pr1 - log(T - tau + 2)/beta <= Pr3 <= Pr1. Reports both sides and whether it holds "
        "for every Problem-3-optimal policy.",
    )
    _add_model_arguments(command)
    command.add_argument("--beta", type=float, required=True, help="log-sum-exp constant")
    _add_counterexample_replay(command)
    command.set_defaults(run=_bound, render=_render_bound)


def _bound(args: argparse.Namespace) -> dict[str, Any]:
    if args.counterexample is not None:
        return _replay_counterexample(args)
    _check_range(args.beta, "--beta", 0, math.inf)
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    from dataclasses import asdict

    from stlverify.problem import Problem

    check = Problem(mdp, formula, initial, **_budget(args)).check_bound(args.beta)
    if not math.isfinite(check.gap):
        # log(T - tau + 2) / beta overflows only for a subnormal beta: no bound to check
        raise UsageError(
            f"--beta: the gap log(T - tau + 2)/beta is not a finite number for beta = "
            f"{args.beta!r}; expected beta >= "
            f"{math.log(check.T - check.tau + 2) / sys.float_info.max:.3g}"
        )
    return {"spec": str(formula), **asdict(check)}


class _CounterexampleFile(argparse.Action):
    """``--counterexample FILE``: the file names the model, Φ, β and the initial state."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, values)
        # what the file gives is no longer required on the command line (_bound refuses it)
        for action in parser._actions:
            action.required = False
        for group in parser._mutually_exclusive_groups:
            group.required = False


def _add_counterexample_replay(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--counterexample", metavar="FILE", action=_CounterexampleFile,
        help="re-check a counterexample written by the search (its folder, or its case.json) "
        "instead of --model/--grid, --spec, --beta and --init",
    )


def _replay_counterexample(args: argparse.Namespace) -> dict[str, Any]:
    from dataclasses import asdict

    from stlverify.theorem.counterexample import load_counterexample

    given = [option for option, value in (("--spec", args.spec), ("--grid", args.grid),
                                          ("--model", args.model), ("--beta", args.beta),
                                          ("--init", args.init)) if value is not None]
    if given:
        raise UsageError(
            f"--counterexample: the file gives the model, spec, beta and initial state; "
            f"expected none of them on the command line, got {given[0]}"
        )
    case = load_counterexample(args.counterexample)
    return {"spec": str(case.formula), **asdict(case.recheck())}


def _render_bound(result: dict[str, Any]) -> str:
    verdict = "holds" if result["holds"] else "FAILS"
    some = "" if result["holds"] or not result["lower_holds_for_some"] else (
        " (it holds for some Problem-3-optimal policies)"
    )
    exact = "" if result["range_exact"] else (
        "\n  the formula is misaligned: the range is over policies that may read the exact "
        "monitor too; flag policies attain ["
        f"{result['pr_lse_min_attained']:.9f}, {result['pr_lse_max_attained']:.9f}]"
        + ("" if result["certain"] else "; the verdict is not certain for flag policies")
    )
    return (
        f"Theorem 1 on {result['spec']} from state {result['initial']}, beta = "
        f"{result['beta']:g}: {verdict}{some}\n"
        f"  Pr(pi1*) = {result['pr_optimal']:.9f}, gap log(T - tau + 2)/beta = "
        f"{result['gap']:.6g}, lower bound {result['lower_bound']:.9f}\n"
        f"  Pr(pi3*) over Problem-3-optimal policies: [{result['pr_lse_min']:.9f}, "
        f"{result['pr_lse_max']:.9f}]" + exact
    )


# -- sweep -----------------------------------------------------------------------------------



def _add_sweep(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "sweep",
        help="many independent learning runs on a local pool or a Dask cluster",
        description="Run R independent Q-learning runs (seeds x parameters), each judged by "
        "its exact satisfaction probability, on a local process pool (default) or a Dask "
        "cluster. Results are journalled as they finish (OUT.jsonl) and a rerun with the same "
        "--out resumes without redoing finished runs; the table goes to OUT.csv and OUT.json. "
        "A journal that holds runs of other parameters is refused unless --append.",
    )
    what = command.add_mutually_exclusive_group(required=True)
    what.add_argument("--figure-2b", action="store_true",
                      help="the paper's Fig. 2b: case study 2, h = 2, F-MDP and tau-MDP")
    what.add_argument("--spec", help="the STL formula, on --grid or --model")
    where = command.add_mutually_exclusive_group()
    where.add_argument("--grid", metavar="NXxNY", help="grid world (default 6x6)")
    where.add_argument("--model", metavar="FILE", help="a JSON model file instead of a grid")
    command.add_argument("--init", default=None, metavar="I",
                         help="initial state: index, or x,y on a grid (default 1.5,1.5 on a "
                         "grid, the model's initial state for --model)")
    command.add_argument("--on", default="fmdp,tau", help="memories: fmdp, tau or both")
    command.add_argument("--runs", type=int, default=75, help="seeds per configuration (75)")
    command.add_argument("--first-seed", type=int, default=0)
    command.add_argument("--episodes", type=int, default=10_000)
    command.add_argument("--beta", type=float, default=50.0)
    command.add_argument("--executor", choices=("local", "dask", "serial"), default="local")
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="a Dask scheduler address scheme://host:port "
                         "(implies --executor dask)")
    command.add_argument("--workers", type=int, default=None)
    command.add_argument("--out", metavar="PATH", help="journal and table stem")
    command.add_argument("--append", action="store_true",
                         help="add to an --out journal that holds runs of other parameters")
    _add_limits(command)
    command.add_argument("--histogram", action="store_true", help="also draw Fig. 2b")
    command.add_argument("--no-progress", action="store_true")
    command.add_argument("--json", action="store_true", help="print one JSON object")
    command.set_defaults(run=_sweep, render=_render_sweep)


def _sweep(args: argparse.Namespace) -> dict[str, Any]:
    from stlverify.experiments.case_studies import (
        TUNED_EPSILON,
        TUNED_LEARNING_RATE,
        figure_2b_runs,
    )
    from stlverify.sweep import plan, run_sweep, summary
    from stlverify.sweep.executors import check_scheduler_address
    from stlverify.sweep.journal import output_paths

    # everything the user typed is checked before anything is planned, run or written
    for flag, value, low in (("--runs", args.runs, 1), ("--episodes", args.episodes, 1),
                             ("--first-seed", args.first_seed, 0),
                             ("--workers", args.workers, 1)):
        if value is not None and value < low:
            bound = "a positive" if low == 1 else "a non-negative"
            raise UsageError(f"{flag}: expected {bound} integer, got {value}")
    if not (math.isfinite(args.beta) and args.beta > 0):
        raise UsageError(f"--beta: expected a positive finite number, got {args.beta}")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler, "--scheduler")
    if args.out is not None:
        output_paths(args.out, option="--out", histogram=args.histogram)
    elif args.histogram or args.append:
        raise UsageError(f"{'--histogram' if args.histogram else '--append'} needs --out")
    if args.figure_2b:
        if args.grid is not None or args.model is not None or args.init is not None:
            raise UsageError("--figure-2b is the paper's 6x6 grid from (1.5, 1.5); it takes no "
                             "--grid, --model or --init")
        runs = figure_2b_runs(args.runs, args.episodes, args.first_seed)
    else:
        formula = _parse_spec(args.spec)
        if args.model is None:
            args.grid = args.grid or "6x6"
            args.init = args.init or "1.5,1.5"
        elif os.path.exists(args.model) and not os.path.isfile(args.model):
            # a device or a FIFO would be read forever (or block) by the model reader
            raise UsageError(f"--model: {args.model} is not a regular file")
        args.p_intended = 0.93  # the grid of a Run has the paper's defaults
        mdp, initial = _load_world(args)
        memories = [part.strip() for part in args.on.split(",") if part.strip()]
        runs = plan(
            spec=str(formula), initial=initial,
            seed=range(args.first_seed, args.first_seed + args.runs),
            episodes=args.episodes, memory=memories, beta=args.beta,
            learning_rate={"kind": "constant", "value": TUNED_LEARNING_RATE},
            epsilon={"kind": "linear", "start": TUNED_EPSILON[0], "end": TUNED_EPSILON[1]},
            **({"grid": (mdp.nx, mdp.ny)} if args.model is None else {"model": args.model}),
        )
    executor = "dask" if args.scheduler else args.executor
    budget = _budget(args)
    try:
        results = run_sweep(runs, executor=executor, scheduler=args.scheduler,
                            workers=args.workers, out=args.out,
                            progress=not args.no_progress, histogram=args.histogram,
                            append=args.append, **budget)
    except OSError as error:
        if error.filename is None:
            raise UsageError(f"cannot run the sweep: {error.strerror or error}") from None
        raise UsageError(f"--out: cannot write {error.filename}: {error.strerror or error}"
                         ) from None
    return {
        "runs": len(results),
        "executor": executor,
        "out": args.out,
        "model": args.model,
        "summary": summary(results),
    }


def _render_sweep(result: dict[str, Any]) -> str:
    lines = [f"{result['runs']} runs on the {result['executor']} executor"]
    for row in result["summary"]:
        lines.append("  " + ", ".join(f"{key} {value}" for key, value in row.items()))
    return "\n".join(lines)


# -- reproduce -------------------------------------------------------------------------------


def _add_reproduce(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "reproduce",
        help="the paper's case studies end to end, exact numbers beside the learned ones",
        description="Run case study 1 and case study 2 (h = 2, 4, 5) on the paper's 6x6 grid: "
        "exact Pmax, Q-learning on the F-MDP and the tau-MDP with the paper's parameters, the "
        "learned policy's exact and roll-out satisfaction probability, sizes, times; then the "
        "histogram of Fig. 2b. With --out, a Markdown table, JSON and figures go to DIR.",
    )
    command.add_argument("--quick", action="store_true", help="a tenth of the work")
    command.add_argument("--out", metavar="DIR", help="folder for results.md, .json, figures")
    command.add_argument("--seed", type=int, default=0, help="base seed (0)")
    command.add_argument("--json", action="store_true", help="print one JSON object")
    command.add_argument(
        "--memory-budget", type=_byte_count, default=None, metavar="BYTES",
        help="memory each product, solve and learning run may take (default 4GiB)",
    )
    command.set_defaults(run=_reproduce, render=_render_reproduce)


def _reproduce(args: argparse.Namespace) -> dict[str, Any]:
    if args.out is not None:
        from stlverify.files import output_folder

        output_folder(args.out, "--out")
    from stlverify.experiments import reproduce

    try:
        report = reproduce(quick=args.quick, out=args.out, seed=args.seed, **_budget(args))
    except OSError as error:
        raise UsageError(f"--out: cannot write to {args.out}: {error.strerror or error}") from None
    return report.as_json()


def _render_reproduce(result: dict[str, Any]) -> str:
    from stlverify.experiments.reproduce import Report, markdown_table

    report = Report(**result)
    files = f"\nwrote {', '.join(result['files'])}" if result["files"] else ""
    return markdown_table(report) + f"\n{result['seconds']:.1f} s" + files


# -- certify and test ------------------------------------------------------------------------


def _check_open_unit(value: float, flag: str) -> None:
    """Refuse an error probability outside the open interval (0, 1)."""
    if not 0 < value < 1:
        raise UsageError(f"{flag}: expected a number in (0, 1), got {value!r}")


def _add_certify(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "certify",
        help="certified bounds on Pmax and on a policy from sampled transitions",
        description="Sample N transitions per (state, action) of the model, build an interval "
        "MDP at joint confidence 1 - DELTA, and certify by robust backward induction: a lower "
        "and an upper bound on Pmax, the robust policy's certified lower bound and the "
        "certified optimality gap. The model being known here, the exact Pmax and the "
        "certified policy's exact probability are printed beside (docs/certify.md).",
    )
    _add_model_arguments(command)
    command.add_argument("--samples", type=int, required=True,
                         help="transitions sampled per (state, action) pair")
    command.add_argument("--delta", type=float, required=True,
                         help="the bounds hold jointly with probability 1 - DELTA")
    command.add_argument("--seed", type=int, required=True, help="seed of the sampling")
    command.add_argument("--method", choices=("clopper-pearson", "hoeffding", "l1"),
                         default="clopper-pearson",
                         help="interval per entry (Clopper-Pearson, Hoeffding; union bound) or "
                         "an L1 ball per pair (default clopper-pearson)")
    command.add_argument("--support", choices=("observed", "all"), default="observed",
                         help="successors an interval may give mass to: those observed "
                         "(default) or every state")
    command.add_argument("--policy", metavar="FILE",
                         help="certify this policy file's policy (from 'stlverify export "
                         "--policy') instead of the robust one")
    command.set_defaults(run=_certify, render=_render_certify)


def _certify(args: argparse.Namespace) -> dict[str, Any]:
    if args.samples < 1:
        raise UsageError(f"--samples: expected a positive integer, got {args.samples}")
    _check_open_unit(args.delta, "--delta")
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    import time

    import numpy as np

    from stlverify.certify import certify_known
    from stlverify.solve import satisfaction_probability

    given = None
    if args.policy is not None:
        from stlverify.policy_io import load_policy
        from stlverify.problem import Problem

        problem = Problem(mdp, formula, initial, **_budget(args))
        given = load_policy(args.policy, problem, max_input_size=args.max_input_size)
        if given.memory not in ("exact", "flags"):
            raise UsageError(
                f"--policy: certify takes a policy of the exact monitor or the flags (a "
                f"formula of the paper's fragment), got a {given.memory.value!r} policy"
            )
    start = time.perf_counter()
    check = certify_known(
        mdp, formula, args.samples, given, initial, delta=args.delta, method=args.method,
        support=None if args.support == "observed" else "all", seed=args.seed,
    )
    certificate = check.certificate
    if given is None:
        # the certified policy is the robust one, which attains the lower bound on Pmax
        policy_lower = certificate.lower
        robust_exact = satisfaction_probability(mdp, formula, certificate.robust_policy, initial)
    else:
        policy_lower, robust_exact = certificate.policy_lower, check.policy_exact
    return {
        "spec": str(formula),
        "initial": initial,
        "lower": certificate.lower,
        "upper": certificate.upper,
        "policy_lower": policy_lower,
        "gap": certificate.upper - policy_lower,
        "samples": args.samples,
        "samples_total": int(np.sum(certificate.samples)),
        "delta": certificate.delta,
        "method": args.method,
        "support": args.support,
        "pmax_exact": check.pmax_exact,
        "policy_exact": robust_exact,
        "contains_pmax": certificate.lower - 1e-12 <= check.pmax_exact
        <= certificate.upper + 1e-12,
        "policy_bound_holds": policy_lower <= robust_exact + 1e-12,
        "policy": "robust" if given is None else args.policy,
        "seconds": time.perf_counter() - start,
    }


def _render_certify(result: dict[str, Any]) -> str:
    which = "robust" if result["policy"] == "robust" else "given"
    return (
        f"Pmax[{result['spec']}] in [{result['lower']:.6f}, {result['upper']:.6f}] with "
        f"confidence {1 - result['delta']:g} ({result['samples']} samples per pair, "
        f"{result['method']})\n"
        f"  {which} policy: Pr >= {result['policy_lower']:.6f}, certified gap "
        f"{result['gap']:.6f}\n"
        f"  exactly (the model is known): Pmax = {result['pmax_exact']:.6f}, the {which} "
        f"policy's Pr = {result['policy_exact']:.6f}"
    )


def _add_test(commands: argparse._SubParsersAction) -> None:
    command = commands.add_parser(
        "test",
        help="Wald's sequential test of Pr >= THRESHOLD on roll-outs of the optimal policy",
        description="Run Wald's SPRT of Pr >= THRESHOLD against Pr <= THRESHOLD - EPSILON "
        "with error probabilities ALPHA and BETA on roll-outs of a policy (the exact optimum "
        "of Problem 1, or with --learn N the greedy policy of N episodes of Q-learning on "
        "the F-MDP), stopping as soon as it can decide; the policy's exact probability is "
        "printed beside.",
    )
    _add_model_arguments(command)
    command.add_argument("--threshold", type=float, required=True, help="θ in [0, 1]")
    command.add_argument("--epsilon", type=float, default=0.05,
                         help="indifference region: Pr <= θ - ε is the alternative (0.05)")
    command.add_argument("--alpha", type=float, default=0.05,
                         help="probability of rejecting when Pr >= θ (0.05)")
    command.add_argument("--beta", type=float, default=0.05,
                         help="probability of accepting when Pr <= θ - ε (0.05)")
    command.add_argument("--seed", type=int, required=True, help="seed of the roll-outs")
    command.add_argument("--max-samples", type=int, default=1_000_000,
                         help="roll-outs at most before giving up undecided (1000000)")
    command.add_argument("--learn", type=int, default=None, metavar="EPISODES",
                         help="test a Q-learned policy instead of the optimum")
    command.set_defaults(run=_test, render=_render_test)


def _test(args: argparse.Namespace) -> dict[str, Any]:
    _check_range(args.threshold, "--threshold", 0, 1, low_open=False)
    for flag, value in (("--alpha", args.alpha), ("--beta", args.beta)):
        _check_open_unit(value, flag)
    _check_range(args.epsilon, "--epsilon", 0, 1)
    if args.epsilon > args.threshold:
        raise UsageError(
            f"--epsilon: expected at most --threshold ({args.threshold:g}) so that "
            f"θ - ε >= 0, got {args.epsilon!r}"
        )
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.max_samples < 1:
        raise UsageError(f"--max-samples: expected a positive integer, got {args.max_samples}")
    if args.learn is not None and args.learn < 1:
        raise UsageError(f"--learn: expected a positive number of episodes, got {args.learn}")
    formula = _parse_spec(args.spec)
    mdp, initial = _load_world(args)
    from stlverify.certify import policy_sampler, sprt
    from stlverify.solve import max_satisfaction, satisfaction_probability

    if args.learn is None:
        policy = max_satisfaction(mdp, formula, initial, **_budget(args)).policy
        which = "optimal"
    else:
        from stlverify.experiments.case_studies import TUNED_EPSILON, TUNED_LEARNING_RATE
        from stlverify.learn import Constant, Linear, q_learning
        from stlverify.product import FlagMDP

        learned = q_learning(
            FlagMDP(mdp, formula, **_budget(args)), args.learn, 50.0, 0.9999,
            Constant(TUNED_LEARNING_RATE), Linear(*TUNED_EPSILON), seed=args.seed,
            initial=initial, progress=False,
        )
        policy, which = learned.policy, "learned"
    result = sprt(
        policy_sampler(mdp, formula, policy, initial), args.threshold, args.epsilon,
        args.alpha, args.beta, seed=args.seed, max_samples=args.max_samples,
    )
    decision = {True: "accept", False: "reject", None: "undecided"}[result.accepted]
    return {
        "spec": str(formula),
        "initial": initial,
        "policy": which,
        "threshold": args.threshold,
        "epsilon": args.epsilon,
        "alpha": args.alpha,
        "beta": args.beta,
        "decision": decision,
        "samples": result.samples,
        "successes": result.successes,
        "estimate": result.successes / result.samples if result.samples else 0.0,
        "policy_exact": satisfaction_probability(mdp, formula, policy, initial),
    }


def _render_test(result: dict[str, Any]) -> str:
    verdict = {
        "accept": f"Pr >= {result['threshold']:g} accepted",
        "reject": f"Pr <= {result['threshold'] - result['epsilon']:g} accepted "
                  f"(Pr >= {result['threshold']:g} rejected)",
        "undecided": "undecided",
    }[result["decision"]]
    return (
        f"SPRT on the {result['policy']} policy for {result['spec']}: {verdict} after "
        f"{result['samples']} roll-outs ({result['successes']} satisfied; alpha "
        f"{result['alpha']:g}, beta {result['beta']:g})\n"
        f"  the policy's exact Pr = {result['policy_exact']:.6f}"
    )


# -- entry point -----------------------------------------------------------------------------

_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_reproduce,
    _add_solve,
    _add_learn,
    _add_bound,
    _add_sweep,
    _add_monitor,
    _add_export,
    _add_evaluate,
    _add_certify,
    _add_test,
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``stlverify`` command."""
    parser = _Parser(
        prog="stlverify",
        description="Verify and learn Signal Temporal Logic objectives on Markov decision "
        "processes.",
    )
    parser.add_argument("--version", action="version", version=f"stlverify {__version__}")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND", parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(commands)
    return parser


def _one_line(error: BaseException) -> str:
    text = error.one_line() if isinstance(error, ParseError) else str(error)
    return " ".join(text.split())


#: Advice in library messages that names a keyword argument, and the flag that does the same;
#: where the subcommand has no such flag, the advice is dropped rather than left pointing at
#: nothing.
_HINTS = (
    ("dt", "; pass dt= to convert real times to steps", "; pass --dt to convert real times to steps"),
    ("reward", "use reward='count'", "use --reward count"),
    ("max_input_size", ", or max_input_size= in Python", ""),
)


def _for_the_command_line(text: str, error: BaseException, args: argparse.Namespace | None) -> str:
    """`text` with library advice turned into the subcommand's flags (see _HINTS)."""
    for dest, library, flag in _HINTS:
        if library in text:
            text = text.replace(library, flag if hasattr(args, dest) else "")
    if isinstance(error, SizeError) and hasattr(args, "memory_budget"):
        text += " (raise it with --memory-budget)"
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 1 internal error)."""
    args = None
    try:
        args = build_parser().parse_args(argv)
        if not hasattr(args, "run"):
            raise UsageError("expected a command (see stlverify --help)")
        result = args.run(args)
        text = (
            json.dumps(_finite(result), allow_nan=False) if args.json else args.render(result)
        )
    except StlVerifyError as error:
        message = _for_the_command_line(_one_line(error), error, args)
        print(f"stlverify: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except (MemoryError, RecursionError, OverflowError) as error:
        # a last line of defence: sizes are checked before allocating where they can be
        print(
            f"stlverify: error: the input is too large to handle here "
            f"({type(error).__name__}: {_one_line(error) or 'no detail'})",
            file=sys.stderr,
        )
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("stlverify: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # a bug, not a user mistake: say so in one line
        if os.environ.get("STLVERIFY_DEBUG"):
            raise
        print(
            f"stlverify: internal error: {type(error).__name__}: {_one_line(error)} "
            "(set STLVERIFY_DEBUG=1 for the traceback, and please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader went away (e.g. `| head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return EXIT_OK


def _finite(value: Any, where: str = "") -> Any:
    """`value`, checked to hold only finite numbers: JSON has no infinities or NaN, and a null
    where a number is documented would be read as a number that is missing, not one that
    overflowed."""
    if isinstance(value, float) and not math.isfinite(value):
        raise UsageError(
            f"--json: the result's {where or 'value'} is {value} (an overflow), which JSON "
            "cannot carry; the text output (without --json) shows it"
        )
    if isinstance(value, dict):
        return {key: _finite(item, key if not where else f"{where}.{key}")
                for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item, f"{where}[{i}]") for i, item in enumerate(value)]
    return value


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
