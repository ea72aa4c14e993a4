"""``stlverify export``: the unrolled product for Storm or PRISM, or the optimal policy, to files."""

from __future__ import annotations

import argparse
from typing import Any

from stlverify.cli.common import add_model_arguments, formula_of, load_world, memory_budget
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``export`` subcommand's parser, added to `commands`."""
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
    add_model_arguments(command)
    command.add_argument("--format", choices=("drn", "prism"))
    command.add_argument(
        "--out", metavar="PATH",
        help="the DRN file, or for PRISM the prefix of PATH.tra, PATH.sta and PATH.lab",
    )
    command.add_argument(
        "--policy", metavar="OUT.json",
        help="also (or only) write the optimal policy with its monitor to this file",
    )
    command.add_argument(
        "--min", action="store_true",
        help="with --policy: the policy attaining the minimum over policies (as solve --min) "
        "instead of the maximum",
    )
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify export`` on the parsed `args`: the result, ready for JSON."""
    from stlverify.files import output_file

    if (args.format is None) != (args.out is None):
        raise UsageError("export: --format and --out go together")
    if args.policy is None and args.format is None:
        raise UsageError("export: expected --format and --out, or --policy OUT.json, or both")
    if args.min and args.policy is None:
        raise UsageError("export: --min chooses the policy written by --policy; expected "
                         "--policy OUT.json with it")
    if args.policy is not None and args.format == "prism":
        raise UsageError("--policy with --format prism: the induced DTMC is written as DRN "
                         "only; use --format drn")
    if args.out is not None:
        output_file(
            args.out, "--out", (".tra", ".sta", ".lab") if args.format == "prism" else ("",)
        )
    if args.policy is not None:
        output_file(args.policy, "--policy")
    formula, direction = formula_of(args)
    if args.min and direction == "max":
        raise UsageError("--min contradicts the Pmax=? of --property; leave one out")
    minimise = args.min or direction == "min"
    mdp, initial = load_world(args)
    from stlverify.mdp.io import export_drn, export_prism
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **memory_budget(args))
    report: dict[str, Any] = {"spec": str(formula), "initial": initial}
    if args.policy is not None:
        from stlverify.policy_io import export_induced_drn, save_policy

        # the optimum's policy, kept on the states the start reaches: those the file lists
        best = problem.min_probability() if minimise else problem.max_probability()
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
            "optimum": "min" if minimise else "max",
        })
        if args.out is not None:
            report.update({"path": args.out, "files": [args.out], "format": "drn",
                           "states": n_states, "property": 'P=? [F "accept"]',
                           "model": "induced DTMC"})
        return report
    if problem.in_fragment:
        unrolled = problem.unrolled
    else:  # any other bounded formula: unrolled on the monitor compiled from it
        from stlverify.solve.unrolled import unroll_automaton

        unrolled = unroll_automaton(problem.automaton_product, initial)
    try:
        if args.format == "drn":
            counts = export_drn(unrolled.mdp, args.out, unrolled.labels, **memory_budget(args))
        else:
            counts = export_prism(unrolled.mdp, args.out, unrolled.labels, **memory_budget(args))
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
        "property": f'P{"min" if minimise else "max"}=? [F "accept"]',
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify export`` prints without ``--json``."""
    lines = []
    if "policy" in result:
        lines.append(
            f"wrote {result['policy']}: the {'minimising' if result['optimum'] == 'min' else 'optimal'}"
            f" policy (Pr = {result['probability']:.12g}), "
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
