"""Mutation check: deliberate bugs, one at a time, against the test files that should catch them.

Each mutant is a list of textual edits (file, the exact old text, the new text). The script
adds a scratch git worktree of a commit (HEAD by default) in a temporary folder, runs every
mutant's test files once unmutated, each on its own (one that fails is reported and not run
against the mutants: "caught" by it would mean nothing), then for
each mutant: applies its edits, runs each of its test files with pytest (stopping at the
file's first failure), and restores the files. It prints a table: mutant, files run, caught,
which files caught it (with their first failing test), seconds. An edit whose old text is
not found exactly once is reported as a **stale mutant** and counts as a failure of this
script: the code moved on and the entry must be updated, never silently passed.

Adding a mutant is one entry in MUTANTS.

Run from the repository root (docs/testing.md)::

    python benchmarks/mutants.py                 # all mutants, against HEAD
    python benchmarks/mutants.py --list          # names and files only
    python benchmarks/mutants.py --only sprt     # the mutants whose name contains "sprt"
    python benchmarks/mutants.py --ref main      # against another commit
    python benchmarks/mutants.py --first         # stop at each mutant's first catching file
    python benchmarks/mutants.py --reverse       # from the end (a second process meets the first)

The exit status is 0 when every mutant was caught and every test file passed unmutated, 1
otherwise (a surviving mutant, a stale one, or a baseline failure).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Edit:
    """Replace `old` (which must occur exactly once) by `new` in `path`."""

    path: str
    old: str
    new: str


@dataclass(frozen=True)
class Mutant:
    name: str
    edits: tuple[Edit, ...]
    tests: tuple[str, ...]
    note: str = field(default="", compare=False)


def mutant(name, tests, *edits, note=""):
    return Mutant(name, tuple(Edit(*edit) for edit in edits), tuple(tests), note)


ROBUST = "src/stlverify/certify/kernels.py"
CERTIFY_TESTS = ("tests/certify/test_certify_robust.py",
                 "tests/certify/test_certify_policy_value.py")

MUTANTS = [
    # -- the eight of issue 24 (five caught at 70807aa, three not) ------------------------------
    mutant(
        "robust greedy: sort flipped", CERTIFY_TESTS,
        (ROBUST, "instead.\n    \"\"\"\n    k = values.shape[0]\n    if pessimistic:",
         "instead.\n    \"\"\"\n    k = values.shape[0]\n    if not pessimistic:"),
        (ROBUST, "# pragma: no cover\n    k = values.shape[0]\n    if pessimistic:",
         "# pragma: no cover\n    k = values.shape[0]\n    if not pessimistic:"),
    ),
    mutant(
        "Clopper-Pearson level without its union bound",
        ("tests/certify/test_certify_intervals.py",),
        ("src/stlverify/certify/intervals.py",
         "level = delta_intervals / n_entries  # both tails together, per entry",
         "level = delta_intervals  # both tails together, per entry"),
    ),
    mutant(
        "exact monitor: counter window one longer",
        ("tests/monitors/test_counter_monitors.py", "tests/test_product.py"),
        ("src/stlverify/monitors/exact.py",
         "Track(sub.operator, sub.d - sub.c, H - sub.d)",
         "Track(sub.operator, sub.d - sub.c + 1, H - sub.d)"),
    ),
    mutant(
        "robust evaluation: policy table read one step late", CERTIFY_TESTS,
        ("src/stlverify/certify/robust.py",
         "table = np.asarray(policy.table(t), np.int64)",
         "table = np.asarray(policy.table(max(t - 1, 0)), np.int64)"),
    ),
    mutant(
        "reachable policy: unreached states take action 0",
        ("tests/solve/test_enabled.py", "tests/solve/test_reachable.py",
         "tests/test_policy_io.py"),
        ("src/stlverify/solve/reachable.py",
         "if not self.local.mdp.all_enabled and not found.all():",
         "if False:"),
    ),
    mutant(
        "automaton Q-table starts at 0 on disabled actions",
        ("tests/learn/test_qlearning_automaton.py", "tests/solve/test_enabled.py",
         "tests/learn/test_automaton_masks.py"),
        ("src/stlverify/learn/qlearning.py",
         "tables = build_automaton_tables(product)\n    q = tables.initial_q()",
         "tables = build_automaton_tables(product)\n"
         "    q = np.zeros(tables.n_states * tables.n_actions)"),
    ),
    mutant(
        "greedy automaton policy unmasked, AutomatonEnv.step unchecked",
        ("tests/learn/test_qlearning_automaton.py", "tests/test_envs_automaton.py",
         "tests/test_envs.py", "tests/solve/test_enabled.py", "tests/mdp/test_prism.py",
         "tests/test_policy_io.py", "tests/learn/test_automaton_masks.py"),
        ("src/stlverify/learn/qlearning.py",
         "actions = np.where(enabled, q, -np.inf).argmax(axis=1)",
         "actions = q.argmax(axis=1)"),
        ("src/stlverify/envs.py", '''        if not self.mdp.enabled[s, action]:
            raise EnvError(f"step at t = {self._t}: {self.mdp.disabled_message(s, action)} "
                           "(info['action_mask'])")
''', ""),
    ),
    mutant(
        "SPRT: Ville's thresholds loosened by a quarter",
        ("tests/certify/test_certify_sequential.py", "tests/certify/test_sprt_power.py"),
        ("src/stlverify/certify/sequential.py",
         "self.upper = math.log(1.0 / self.alpha)",
         "self.upper = 0.75 * math.log(1.0 / self.alpha)"),
        ("src/stlverify/certify/sequential.py",
         "self.lower = math.log(self.beta)",
         "self.lower = 0.75 * math.log(self.beta)"),
    ),
    # -- one per module of the third phase -------------------------------------------------------
    mutant(
        "cli abstract: --intervals not passed to the induction",
        ("tests/systems/test_cli_systems_power.py",),
        ("src/stlverify/cli/abstract.py",
         "result = certify_system(model, formula, intervals=args.intervals, memory_budget=limit)",
         "result = certify_system(model, formula, memory_budget=limit)"),
    ),
    mutant(
        "cli simulate: --seed not passed to the simulation",
        ("tests/systems/test_cli_systems_power.py",),
        ("src/stlverify/cli/simulate.py",
         "runs=args.runs, seed=args.seed,", "runs=args.runs,"),
    ),
    mutant(
        "comparison table: 'reached' counts every seed",
        ("tests/learn/test_comparison_power.py",),
        ("src/stlverify/experiments/curves.py",
         '"reached": len(settled)}', '"reached": len(reached)}'),
    ),
    mutant(
        "agent policy: the enabled-action check dropped",
        ("tests/learn/test_agents.py",),
        ("src/stlverify/learn/agents.py",
         "offered = mdp.enabled[states, actions]", "offered = np.ones(len(states), bool)"),
    ),
    mutant(
        "certified learner: fixed-n Clopper-Pearson intervals for the confidence sequence",
        ("tests/learn/test_certified_power.py", "tests/learn/test_certified.py"),
        ("src/stlverify/learn/certified.py",
         'method="confidence-sequence", support=mask,',
         'method="clopper-pearson", support=mask,'),
    ),
    mutant(
        "learning curve: episodes-to-epsilon from the first close checkpoint",
        ("tests/learn/test_curves.py",),
        ("src/stlverify/learn/curves.py",
         "first = 0 if len(outside) == 0 else int(outside[-1]) + 1",
         "first = 0 if len(outside) == 0 else int(outside[0]) + 1"),
    ),
    mutant(
        "ChoiceMDP.rows: an action a state does not offer reads choice 0",
        ("tests/mdp/test_prism.py", "tests/mdp/test_choices_power.py"),
        ("src/stlverify/mdp/choices.py",
         "degree = np.where(offered, self._branches[choice + 1].astype(np.int64) - start, 0)",
         "degree = self._branches[choice + 1].astype(np.int64) - start"),
    ),
    mutant(
        "UMB reader: an integer variable's offset forgotten",
        ("tests/mdp/test_prism.py",
         "tests/test_doctests.py::test_docstring_examples[stlverify.mdp.umb]"),
        ("src/stlverify/mdp/umb.py",
         "return value + np.int64(offset)", "return value"),
    ),
    mutant(
        "counter layers: the last layer's verdict one step early",
        ("tests/solve/test_engine.py", "tests/solve/test_reachable.py"),
        ("src/stlverify/product/layers.py",
         "            last = t == self.horizon\n            if last not in kinds:\n"
         "                kinds[last] = verdict(decomposition, t, product.sat_table)",
         "            last = t == self.horizon - 1\n            if last not in kinds:\n"
         "                kinds[last] = verdict(decomposition, t, product.sat_table)"),
    ),
    mutant(
        "Storm property: F<k read as F<=k",
        ("tests/stl/test_storm_property.py",),
        ("src/stlverify/stl/storm_property.py",
         "                k -= 1\n", ""),
    ),
    mutant(
        "abstraction: the rest's upper bound from the wrong side",
        ("tests/systems/test_gaussian.py",),
        ("src/stlverify/systems/abstraction.py",
         "rest[r, 1] = min(max(np.nextafter(1.0 - w_lo, np.inf), 0.0), 1.0)",
         "rest[r, 1] = min(max(np.nextafter(1.0 - w_hi, np.inf), 0.0), 1.0)"),
    ),
    mutant(
        "controller file: a point on a lower edge goes to the cell below",
        ("tests/systems/test_cells_power.py",),
        ("src/stlverify/systems/controller.py",
         '            k = np.searchsorted(e, x[:, i], side="right") - 1\n'
         "            k[x[:, i] == e[-1]] = len(e) - 2\n",
         '            k = np.searchsorted(e, x[:, i], side="left") - 1\n'
         "            k[x[:, i] == e[-1]] = len(e) - 2\n"),
    ),
    mutant(
        "Gaussian box bounds: max for min at the ends",
        ("tests/systems/test_gaussian.py",),
        ("src/stlverify/systems/gaussian.py",
         "    lo = min(low_at_lo, low_at_hi)", "    lo = max(low_at_lo, low_at_hi)"),
    ),
    mutant(
        "system induction: the next layer's column looked up in this layer",
        ("tests/systems/test_induction_power.py", "tests/systems/test_soundness.py"),
        ("src/stlverify/systems/induction.py",
         "following_layer = monitor.layers[t + 1]", "following_layer = monitor.layers[t]"),
    ),
    mutant(
        "system kernel: the rest worth 0 on the optimistic side",
        ("tests/systems/test_induction_power.py", "tests/systems/test_soundness.py"),
        ("src/stlverify/systems/kernels.py",
         "                group[k] = sink\n", "                group[k] = 0.0\n"),
    ),
    mutant(
        "partition: the domain's upper edge not closed",
        ("tests/systems/test_cells_power.py",),
        ("src/stlverify/systems/partition.py",
         "            k[x[:, i] == e[-1]] = len(e) - 2  # closed at the upper end\n", ""),
    ),
    mutant(
        "refinement: splits the slabs of least gap",
        ("tests/systems/test_refine_power.py",),
        ("src/stlverify/systems/refine.py",
         'np.argsort(-score, kind="stable")', 'np.argsort(score, kind="stable")'),
    ),
    mutant(
        "refinement: the upper bound's controller's paths not scored",
        ("tests/systems/test_refine_power.py",),
        ("src/stlverify/systems/refine.py",
         "([result.upper_table] if result.upper_table is not None else [])", "[]"),
    ),
    mutant(
        "refinement: a cell scored by its own gap, not its contribution from x0",
        ("tests/systems/test_refine_power.py",),
        ("src/stlverify/systems/refine.py",
         "        chosen = slabs_to_split(partition, score, max_cells)",
         "        chosen = slabs_to_split(partition, result.upper - result.lower, max_cells)"),
    ),
    mutant(
        "Monte Carlo interval: both tails at the full level",
        ("tests/systems/test_induction_power.py", "tests/systems/test_soundness.py"),
        ("src/stlverify/systems/simulate.py",
         "float(beta_distribution.ppf(alpha / 2, successes,",
         "float(beta_distribution.ppf(alpha, successes,"),
        ("src/stlverify/systems/simulate.py",
         "float(beta_distribution.ppf(1 - alpha / 2,", "float(beta_distribution.ppf(1 - alpha,"),
    ),
    mutant(
        "affine image: the products' lower ends taken as the minimum",
        ("tests/systems/test_gaussian.py", "tests/systems/test_system_power.py"),
        ("src/stlverify/systems/system.py",
         "low = np.minimum(products_lo, products_hi).sum(axis=2)",
         "low = products_lo.sum(axis=2)"),
    ),
]


# ---------------------------------------------------------------------------------------------
# Running


def git(*args, cwd=ROOT, check=True):
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=check)


def pytest_run(checkout, files, seed):
    """Run `files` in `checkout`: ``(passed, first failing test or the error's last line)``."""
    environment = dict(os.environ, PYTHONPATH=str(checkout / "src"), PYTHONDONTWRITEBYTECODE="1")
    environment.pop("CI", None)  # a skip for a missing extra is reported, not failed, here
    shutil.rmtree(checkout / ".hypothesis", ignore_errors=True)  # no replay across mutants
    command = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
               f"--hypothesis-seed={seed}", *files]
    result = subprocess.run(command, cwd=checkout, env=environment, capture_output=True,
                            text=True, check=False)
    if result.returncode == 0:
        return True, ""
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", result.stdout, re.MULTILINE)
    lines = (result.stdout + result.stderr).strip().splitlines()
    return False, failed[0] if failed else (lines[-1] if lines else f"exit {result.returncode}")


def _exists(checkout, test):
    """Whether a test file (or the file of a node id ``file::test``) is in the checkout."""
    return (checkout / test.split("::")[0]).exists()


def apply(checkout, edits):
    """Apply `edits`; the originals to restore, or the first stale edit's description."""
    originals = {}
    for edit in edits:
        path = checkout / edit.path
        if not path.exists():
            return originals, f"{edit.path} does not exist"
        text = path.read_text(encoding="utf-8")
        originals.setdefault(path, text)
        count = text.count(edit.old)
        if count != 1:
            first = edit.old.strip().splitlines()[0][:60]
            return originals, f"{edit.path}: old text found {count} times: {first!r}"
        path.write_text(text.replace(edit.old, edit.new), encoding="utf-8")
    return originals, None


def restore(originals):
    for path, text in originals.items():
        path.write_text(text, encoding="utf-8")


def table(rows):
    headers = ("mutant", "files run", "caught", "caught by (first failing test)", "s")
    widths = [max(len(str(row[i])) for row in [headers, *rows]) for i in range(len(headers))]
    lines = [" | ".join(str(cell).ljust(width) for cell, width in zip(headers, widths))]
    lines.append("-|-".join("-" * width for width in widths))
    lines += [" | ".join(str(cell).ljust(width) for cell, width in zip(row, widths))
              for row in rows]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ref", default="HEAD", help="the commit to mutate (default HEAD)")
    parser.add_argument("--only", default="", help="run the mutants whose name contains this")
    parser.add_argument("--list", action="store_true", help="list the mutants and stop")
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed (default 0)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the unmutated run of the test files")
    parser.add_argument("--first", action="store_true",
                        help="stop at a mutant's first file that catches it (faster; the "
                        "table then names one catcher)")
    parser.add_argument("--reverse", action="store_true",
                        help="the mutants in reverse order (to split a run over two processes)")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTANTS if args.only.lower() in m.name.lower()]
    if args.reverse:
        chosen.reverse()
    if args.list:
        for m in chosen:
            print(f"{m.name}: {', '.join(m.tests)}")
        return 0
    if not chosen:
        print(f"no mutant matches {args.only!r}", file=sys.stderr)
        return 1
    # a background job ignores SIGINT: a TERM must still restore the files and the worktree
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    scratch = Path(tempfile.mkdtemp(prefix="stlverify-mutants-"))
    checkout = scratch / "checkout"
    git("worktree", "add", "--detach", str(checkout), args.ref)
    try:
        status = 0
        broken = {}  # test file -> its first failure without any mutant
        if not args.no_baseline:
            files = sorted({f for m in chosen for f in m.tests if _exists(checkout, f)})
            start = time.perf_counter()
            for f in files:  # each on its own: one broken file must not hide the others
                passed, why = pytest_run(checkout, [f], args.seed)
                if not passed:
                    broken[f] = why
                    print(f"  baseline FAIL {f}: {why}", flush=True)
            print(f"baseline ({len(files)} files, {time.perf_counter() - start:.0f} s): "
                  f"{len(files) - len(broken)} pass, {len(broken)} fail unmutated "
                  "(not counted as catching)", flush=True)
            status = int(bool(broken))
        rows = []
        for m in chosen:
            start = time.perf_counter()
            originals, stale = apply(checkout, m.edits)
            try:
                if stale:
                    caught, by = "STALE MUTANT", stale
                else:
                    # each file on its own, so that the table says which of them catch it
                    catchers = []
                    for f in m.tests:
                        if _exists(checkout, f) and f not in broken:
                            passed, first = pytest_run(checkout, [f], args.seed)
                            if not passed:
                                catchers.append(first.split("::")[-1][:50] if "::" in first
                                                else f"{Path(f).name}: {first[:50]}")
                                catchers[-1] = f"{Path(f).name} ({catchers[-1]})"
                                if args.first:
                                    break
                    caught = "yes" if catchers else "no"
                    by = "; ".join(catchers)
            finally:
                restore(originals)
            files = ", ".join(Path(f).name + (" (fails unmutated)" if f in broken else "")
                              for f in m.tests if _exists(checkout, f))
            rows.append((m.name, files, caught, by, f"{time.perf_counter() - start:.0f}"))
            print(f"  {m.name}: {caught} {by}", flush=True)
            status |= caught != "yes"
        print()
        print(table(rows))
        return status
    finally:
        git("worktree", "remove", "--force", str(checkout), check=False)
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
