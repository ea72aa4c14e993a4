"""stlverify against Storm on PRISM programs, both as whole processes, as their users pose them.

Usage::

    python benchmarks/bench_prism.py                  # every row (about 25), best of 1
    python benchmarks/bench_prism.py --quick          # the small models only, for development
    python benchmarks/bench_prism.py --rows grid-317-F100,csma-6-10-U200 --repeat 3
    python benchmarks/bench_prism.py --list           # the rows and exit
    python benchmarks/bench_prism.py --json OUT.json  # also write every measurement
    python benchmarks/bench_prism.py --report OUT.json  # print the tables of a saved run

The models are PRISM programs written for this benchmark (``benchmarks/models/``), each
scaled by its constants from hundreds to more than 100 000 states:

- ``grid.prism`` (navigation): the paper's kind of grid, N × N cells, four moves that slip
  45° or not at all; a goal square and a hazard wall;
- ``csma.prism`` (a protocol, an MDP): three stations share a bus, collide, back off for W
  slots and must each deliver D packets; the scheduler is the nondeterminism;
- ``brp.prism`` (a protocol, a DTMC): a BRP-like retransmission of N chunks over a lossy
  channel, at most MAX retries per chunk;
- ``gather.prism`` (planning): a robot fetches B items from a depot and stores them at home
  on an N × N field.

Each row poses one property to both tools:

- **Storm**, as its users pose it: a fresh ``python`` process running stormpy — parse the
  program, ``instantiate_constants``, parse ``Pmax=? [F<=k "label"]`` (``P=?`` on a DTMC),
  build with Storm's own builder for that property (``build_model(program, properties)``)
  and ``model_checking`` — with no stlverify in it. (No ``storm`` binary is installed here;
  stormpy runs the same builder and engine.)
- **stlverify**, as its users pose it: ``stlverify solve --prism M --constants C --spec S
  --json``, where S is the STL formula of the property (``F[0,k] label > 0.5``, ``a U[0,k]
  b``). Through the same Storm builder (in a child process, under ``--memory-budget``).

Both are timed from spawn to exit, and their peak resident memory is the child's
``ru_maxrss`` from ``os.wait4`` (which covers the process and every child it waited for: for
stlverify, Storm's builder), taken by a small launcher so that the benchmark's own size does
not leak into the figures. Each figure is the best of ``--repeat`` runs, Storm and stlverify
alternating. The values must agree to 1e-9 (exit status 1 otherwise).

Besides the whole processes, each row compares the parts:

- *solve*: stlverify's ``seconds`` (the solve after loading, from its JSON) against Storm's
  own ``model_checking`` time measured inside its process;
- *loading*: stlverify's ``load_prism`` against Storm's parse + build, both inside this
  benchmark process with every module imported, alternating (best of ``--repeat``); as
  ``solve`` loads, only as far as the formula needs (``terminal=``), where Storm's builder
  stops at the states that decide its property.

Rows named ``...-G...`` pose a formula Storm's property language cannot state,
``G[0,k] (a -> F[0,h] b)``: stlverify alone is timed there, and where the time-unrolled
product is small its value is checked by Storm on the product stlverify exports
(``stlverify export --format drn``; ``Pmax=? [F "accept"]``), a second computation.

The targets of issue 20 are printed next to the figures: whole process at most Storm's plus
0.15 s under 10 000 states, at most 1.4× Storm's above; the solve at most 1.5× Storm's check
from 20 000 states; peak memory at most 2× Storm's; doubling an until's horizon at most
doubles time and memory; loading at most 1.3× Storm's build; start-up (the 289-state grid) at
most Storm's whole process plus 0.1 s; and a model whose build exceeds ``--memory-budget``
exits 2 within 30 s, having stayed under the budget.

Absolute times depend on the machine and its load (printed); ratios of runs taken side by
side much less.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

MODELS = Path(__file__).resolve().parent / "models"
TOLERANCE = 1e-9


@dataclass(frozen=True)
class Row:
    """One benchmark row: a model, its constants, and one property posed to both tools."""

    name: str
    model: str           # a file of benchmarks/models
    constants: str
    spec: str            # the STL formula stlverify solves
    storm: str | None    # the same property for Storm; None: Storm cannot state it
    group: str = ""      # rows of one model whose horizons double (an until's doubling)

    @property
    def path(self) -> Path:
        return MODELS / self.model


def _reach(label: str, k: int, dtmc: bool = False) -> tuple[str, str]:
    return f"F[0,{k}] {label} > 0.5", f'P{"" if dtmc else "max"}=? [F<={k} "{label}"]'


def _until(avoid: str, label: str, k: int, dtmc: bool = False) -> tuple[str, str]:
    return (f"{avoid} < 0.5 U[0,{k}] {label} > 0.5",
            f'P{"" if dtmc else "max"}=? [!"{avoid}" U<={k} "{label}"]')


def _rows() -> list[Row]:
    rows: list[Row] = []

    def add(name, model, constants, posed, group=""):
        spec, storm = posed
        rows.append(Row(name, model, constants, spec, storm, group))

    # the grid: 289, 3 600, 22 500 and 100 489 states; the goal is 24 moves away
    for n in (17, 60, 150, 317):
        add(f"grid-{n}-F27", "grid.prism", f"N={n}", _reach("goal", 27))
    add("grid-17-F25", "grid.prism", "N=17", _reach("goal", 25))
    add("grid-317-F100", "grid.prism", "N=317", _reach("goal", 100))
    add("grid-317-F400", "grid.prism", "N=317", _reach("goal", 400))
    for k in (100, 200, 400):
        add(f"grid-317-U{k}", "grid.prism", "N=317", _until("hazard", "goal", k), "grid-317-U")
    add("grid-60-G100", "grid.prism", "N=60",
        ("F[0,100] goal > 0.5 & G[0,100] (hazard > 0.5 -> F[0,2] hazard < 0.5)", None))
    # CSMA-like: a few hundred to 101 521 states
    for d, w in ((1, 2), (2, 3), (4, 7), (6, 10)):
        add(f"csma-{d}-{w}-F100", "csma.prism", f"D={d},W={w}", _reach("delivered", 100))
    add("csma-6-10-F25", "csma.prism", "D=6,W=10", _reach("delivered", 25))
    for k in (100, 200):
        add(f"csma-6-10-U{k}", "csma.prism", "D=6,W=10", _until("backoff", "first", k),
            "csma-6-10-U")
    add("csma-2-3-G100", "csma.prism", "D=2,W=3",
        ("G[0,100] (backoff > 0.5 -> F[0,10] backoff < 0.5)", None))
    # BRP-like (a DTMC): 161 to 106 497 states
    for n, retries in ((16, 2), (512, 3), (8192, 3)):
        add(f"brp-{n}-{retries}-F100", "brp.prism", f"N={n},MAX={retries}",
            _reach("failed", 100, dtmc=True))
    for k in (200, 400):
        add(f"brp-8192-3-U{k}", "brp.prism", "N=8192,MAX=3",
            _until("failed", "retrying", k, dtmc=True), "brp-8192-3-U")
    # gathering (planning): 448 to 120 000 states
    for n, items, k in ((8, 3, 50), (50, 4, 60), (100, 5, 100)):
        add(f"gather-{n}-{items}-F{k}", "gather.prism", f"N={n},B={items}",
            _reach("success", k))
    add("gather-100-5-F400", "gather.prism", "N=100,B=5", _reach("success", 400))
    for k in (200, 400):
        add(f"gather-100-5-U{k}", "gather.prism", "N=100,B=5",
            (f"x < 4.5 U[0,{k}] success > 0.5", f'Pmax=? [x<=4 U<={k} "success"]'),
            "gather-100-5-U")
    add("gather-8-3-G100", "gather.prism", "N=8,B=3",
        ("F[0,100] success > 0.5 & G[0,100] (carrying > 0.5 -> F[0,8] home > 0.5)", None))
    return rows


ROWS = _rows()
QUICK = ["grid-17-F25", "grid-17-F27", "csma-1-2-F100", "brp-16-2-F100", "gather-8-3-F50",
         "gather-8-3-G100"]
#: The start-up row: about 300 states.
STARTUP = "grid-17-F25"
#: The build-budget row: the gathering model with 100 000 items, far too large to build.
BUDGET = Row("gather-budget", "gather.prism", "N=10,B=100000", "F[0,100] success > 0.5",
             None)
BUDGET_BYTES = 1 << 30
#: Rows whose unrolled product is at most this many states are checked by Storm on it.
EXPORT_LIMIT = 2_000_000


# ---------------------------------------------------------------------------------------------
# Storm


def storm_check(program_path: str, constants: str, prop: str) -> dict:
    """A Storm user's check: parse, define the constants, build for the property, check.

    Returns the value at the initial state, the built model's sizes, and the seconds of parse +
    build and of the check, measured inside this process.
    """
    import stormpy

    start = time.perf_counter()
    program = stormpy.parse_prism_program(program_path)
    if constants:
        program, _ = stormpy.instantiate_constants(program, constants)
    properties = stormpy.parse_properties(prop, program)
    model = stormpy.build_model(program, properties)
    built = time.perf_counter()
    result = stormpy.model_checking(model, properties[0])
    (initial,) = list(model.initial_states)
    value = result.at(initial) if hasattr(result, "at") else result.get_value(initial)
    done = time.perf_counter()
    return {
        "value": float(value),
        "states": model.nr_states,
        "choices": model.nr_choices,
        "transitions": model.nr_transitions,
        "build_seconds": built - start,
        "check_seconds": done - built,
    }


# The ``python -c`` program of the whole-process Storm run, without stlverify; taken once, at
# import, so that editing this file during a run cannot change it.
STORM_PROCESS = (
    "import sys, time, json\n"
    + inspect.getsource(storm_check)
    + "print(json.dumps(storm_check(sys.argv[1], sys.argv[2], sys.argv[3])))\n"
)


# ---------------------------------------------------------------------------------------------
# Processes


# A child's ru_maxrss starts from the resident size of the process that spawned it, so the
# children are spawned by this small launcher, not by the benchmark process, which grows.
LAUNCHER = """
import json, os, sys, time
start = time.perf_counter()
pid = os.posix_spawnp(sys.argv[2], sys.argv[2:], os.environ)
_, status, usage = os.wait4(pid, 0)
seconds = time.perf_counter() - start
with open(sys.argv[1], "w") as out:
    json.dump({"seconds": seconds, "peak_kib": usage.ru_maxrss,
               "returncode": os.waitstatus_to_exitcode(status)}, out)
"""


def run_process(argv: list[str], timeout: float = 900) -> dict:
    """Run a command to its end: wall seconds, peak RSS (MiB, the process and its children),
    exit status, stdout and stderr."""
    with (
        tempfile.TemporaryFile("w+") as out,
        tempfile.TemporaryFile("w+") as err,
        tempfile.TemporaryDirectory() as folder,
    ):
        measured = Path(folder) / "measured.json"
        subprocess.run([sys.executable, "-c", LAUNCHER, str(measured), *argv],
                       stdout=out, stderr=err, check=True, timeout=timeout)
        usage = json.loads(measured.read_text())
        out.seek(0)
        err.seek(0)
        return {"seconds": usage["seconds"], "peak_mib": usage["peak_kib"] / 1024,
                "returncode": usage["returncode"], "stdout": out.read(), "stderr": err.read()}


def _result(run: dict, what: str) -> dict:
    if run["returncode"] != 0:
        tail = run["stderr"].strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{what} exited with {run['returncode']}: {tail[0]}")
    return json.loads(run["stdout"])


def stlverify_command() -> list[str]:
    """The installed ``stlverify`` script (next to this interpreter, else on PATH)."""
    import shutil

    beside = Path(sys.executable).with_name("stlverify")
    found = str(beside) if beside.exists() else shutil.which("stlverify")
    if found is None:
        raise SystemExit("the stlverify command is not installed (pip install -e .)")
    return [found]


def solve_argv(row: Row, *extra: str) -> list[str]:
    return [*stlverify_command(), "solve", "--prism", str(row.path), "--constants",
            row.constants, "--spec", row.spec, "--json", *extra]


def byte_compile() -> None:
    """Write stlverify's bytecode, as ``pip install`` does (an editable install under
    ``PYTHONDONTWRITEBYTECODE=1`` never does, and each process would compile it again)."""
    import compileall

    import stlverify

    compileall.compile_dir(str(Path(stlverify.__file__).parent), quiet=1)


# ---------------------------------------------------------------------------------------------
# Measuring


def load_in_process(row: Row) -> dict:
    """stlverify's loading and Storm's parse + build, in this process, modules imported."""
    from stlverify.mdp.prism import load_prism
    from stlverify.stl.parse import parse

    formula = parse(row.spec)
    start = time.perf_counter()  # as `solve` loads: only as far as the formula needs, and
    mdp = load_prism(row.path, row.constants, signals=formula.variables(), terminal=formula,
                     action_names=False)  # no choice labels (it writes no policy)
    ours = time.perf_counter() - start
    return {"load_seconds": ours, "mdp_states": mdp.n_states}


def storm_build_in_process(row: Row) -> float:
    import stormpy

    prop = row.storm or 'P=? [F "deadlock"]'
    start = time.perf_counter()
    program = stormpy.parse_prism_program(str(row.path))
    program, _ = stormpy.instantiate_constants(program, row.constants)
    properties = stormpy.parse_properties(prop, program)
    stormpy.build_model(program, properties)
    return time.perf_counter() - start


def export_check(row: Row, folder: Path) -> float | None:
    """Storm's Pmax of ``F "accept"`` on the unrolled product stlverify exports (None when the
    product is too large): a second computation of a formula Storm cannot state itself."""
    import stormpy

    from stlverify.mdp.prism import load_prism
    from stlverify.stl.parse import parse

    formula = parse(row.spec)
    mdp = load_prism(row.path, row.constants)
    if mdp.n_states * (formula.horizon + 1) * 4 > EXPORT_LIMIT:
        return None
    path = folder / f"{row.name}.drn"
    run = run_process([*stlverify_command(), "export", "--prism", str(row.path), "--constants",
                       row.constants, "--spec", row.spec, "--format", "drn", "--out",
                       str(path)])
    if run["returncode"] != 0:
        raise RuntimeError(f"stlverify export exited with {run['returncode']}: "
                           f"{run['stderr'].strip()}")
    model = stormpy.build_model_from_drn(str(path))
    properties = stormpy.parse_properties('Pmax=? [F "accept"]')
    result = stormpy.model_checking(model, properties[0])
    (initial,) = list(model.initial_states)
    return float(result.at(initial) if hasattr(result, "at") else result.get_value(initial))


def measure(row: Row, repeat: int, folder: Path) -> dict:
    """Time one row both ways, each figure the best of `repeat`, Storm and stlverify
    alternating; a tool that fails is recorded in ``errors`` and not run again."""
    best: dict[str, float] = {}
    values: dict[str, float] = {}
    facts: dict[str, object] = {}
    errors: dict[str, str] = {}

    def keep(key: str, value: float) -> None:
        best[key] = min(best.get(key, float("inf")), value)

    def storm() -> None:
        run = run_process([sys.executable, "-c", STORM_PROCESS, str(row.path), row.constants,
                           row.storm])
        result = _result(run, "the Storm process")
        keep("storm_seconds", run["seconds"])
        keep("storm_peak_mib", run["peak_mib"])
        keep("storm_build_seconds", result["build_seconds"])
        keep("storm_check_seconds", result["check_seconds"])
        values["storm"] = result["value"]
        facts.update(storm_states=result["states"], storm_choices=result["choices"])
        keep("storm_build_inprocess_seconds", storm_build_in_process(row))

    def ours() -> None:
        run = run_process(solve_argv(row))
        result = _result(run, "stlverify solve")
        keep("ours_seconds", run["seconds"])
        keep("ours_peak_mib", run["peak_mib"])
        keep("ours_solve_seconds", result["seconds"])
        if "load_seconds" in result:
            keep("ours_load_process_seconds", result["load_seconds"])
        values["stlverify"] = result["probability"]
        facts.update(mdp_states=result["mdp_states"],
                     reachable_states=result.get("reachable_states"),
                     monitor=result["monitor"], monitor_states=result["monitor_states"])
        keep("ours_load_inprocess_seconds", load_in_process(row)["load_seconds"])

    tools = [("storm", storm), ("stlverify", ours)] if row.storm else [("stlverify", ours)]
    for _ in range(repeat):
        for tool, runs in tools:
            if tool in errors:
                continue
            try:
                runs()
            except Exception as error:  # noqa: BLE001 - any failure is a result to report
                errors[tool] = f"{type(error).__name__}: {error}".splitlines()[0]
    if row.storm is None and "stlverify" not in errors:
        try:
            second = export_check(row, folder)
        except Exception as error:  # noqa: BLE001
            errors["export check"] = f"{type(error).__name__}: {error}".splitlines()[0]
        else:
            if second is not None:
                values["storm on the exported product"] = second
    out = {"row": asdict(row), "values": values, "errors": errors, **facts, **best}
    if len(values) > 1 and not errors:
        out["difference"] = max(values.values()) - min(values.values())
        out["agree"] = out["difference"] <= TOLERANCE
    return out


def budget_row() -> dict:
    """The gathering model with 100 000 items under a 1 GiB budget: refused, how fast, how big."""
    started = time.perf_counter()
    run = run_process(solve_argv(BUDGET, "--memory-budget", str(BUDGET_BYTES)), timeout=120)
    return {
        "row": asdict(BUDGET), "budget_mib": BUDGET_BYTES / 2**20,
        "returncode": run["returncode"], "seconds": run["seconds"],
        "peak_mib": run["peak_mib"], "stderr": run["stderr"].strip(),
        "wall_seconds": time.perf_counter() - started,
    }


# ---------------------------------------------------------------------------------------------
# Reporting


def _ok(condition: bool | None) -> str:
    return "—" if condition is None else ("yes" if condition else "**no**")


def targets(row: dict) -> dict[str, bool | None]:
    """Issue 20's targets on one measured row (None where a target does not apply)."""
    checks: dict[str, bool | None] = {"process": None, "solve": None, "memory": None,
                                      "loading": None}
    if "storm_seconds" not in row or "ours_seconds" not in row:
        return checks
    states = row.get("storm_states", 0)
    if states < 10_000:
        checks["process"] = row["ours_seconds"] <= row["storm_seconds"] + 0.15
    else:
        checks["process"] = row["ours_seconds"] <= 1.4 * row["storm_seconds"]
    if row.get("mdp_states", 0) >= 20_000:
        checks["solve"] = row["ours_solve_seconds"] <= 1.5 * row["storm_check_seconds"]
    checks["memory"] = row["ours_peak_mib"] <= 2 * row["storm_peak_mib"]
    checks["loading"] = (row["ours_load_inprocess_seconds"]
                         <= 1.3 * row["storm_build_inprocess_seconds"])
    return checks


def table(rows: list[dict]) -> str:
    lines = [
        "| row | property | states (Storm / ours) | value | Δ | whole process s, Storm / ours "
        "| target | check / solve s | ≤ 1.5× | build / load s | ≤ 1.3× | peak MiB, Storm / ours "
        "| ≤ 2× |",
        "|---|---|---:|---:|---:|---:|---|---:|---|---:|---|---:|---|",
    ]
    for row in rows:
        spec = row["row"]["storm"] or row["row"]["spec"]
        value = row["values"].get("stlverify")
        value_text = "error" if value is None else f"{value:.12g}"
        if row["errors"]:
            value_text += " (" + "; ".join(f"{k}: {v}" for k, v in row["errors"].items()) + ")"
        difference = row.get("difference")
        checks = targets(row)

        def pair(a: str, b: str, fmt: str = ".2f") -> str:
            left = format(row[a], fmt) if a in row else "—"
            right = format(row[b], fmt) if b in row else "—"
            return f"{left} / {right}"

        lines.append(
            f"| {row['row']['name']} | `{spec}` | {row.get('storm_states', '—')} / "
            f"{row.get('mdp_states', '—')} | {value_text} | "
            f"{'—' if difference is None else f'{difference:.1e}'} | "
            f"{pair('storm_seconds', 'ours_seconds')} | {_ok(checks['process'])} | "
            f"{pair('storm_check_seconds', 'ours_solve_seconds', '.3f')} | "
            f"{_ok(checks['solve'])} | "
            f"{pair('storm_build_inprocess_seconds', 'ours_load_inprocess_seconds')} | "
            f"{_ok(checks['loading'])} | {pair('storm_peak_mib', 'ours_peak_mib', '.0f')} | "
            f"{_ok(checks['memory'])} |"
        )
    return "\n".join(lines)


def doubling(rows: list[dict]) -> list[str]:
    """Doubling an until's horizon at most doubles stlverify's time and peak memory."""
    lines = []
    groups: dict[str, list[dict]] = {}
    for row in rows:
        if row["row"]["group"] and "ours_seconds" in row:
            groups.setdefault(row["row"]["group"], []).append(row)
    for name, members in groups.items():
        for short, long in zip(members, members[1:]):
            time_ratio = long["ours_seconds"] / short["ours_seconds"]
            solve_ratio = long["ours_solve_seconds"] / max(short["ours_solve_seconds"], 1e-9)
            memory_ratio = long["ours_peak_mib"] / short["ours_peak_mib"]
            reached = long["reachable_states"] / max(short["reachable_states"], 1)
            storm = ""
            if "storm_seconds" in long and "storm_seconds" in short:
                whole = long["storm_seconds"] / short["storm_seconds"]
                check = long["storm_check_seconds"] / max(short["storm_check_seconds"], 1e-9)
                storm = f"; Storm: whole process ×{whole:.2f}, check ×{check:.2f}"
            lines.append(
                f"- {short['row']['name']} → {long['row']['name']}: whole process ×"
                f"{time_ratio:.2f}, solve ×{solve_ratio:.2f}, peak memory ×{memory_ratio:.2f} "
                f"(target ≤ 2: {_ok(time_ratio <= 2 and memory_ratio <= 2)}); reached "
                f"product states ×{reached:.2f}{storm}"
            )
    return lines


def startup(rows: list[dict]) -> str | None:
    for row in rows:
        if row["row"]["name"] == STARTUP and "ours_seconds" in row and "storm_seconds" in row:
            extra = row["ours_seconds"] - row["storm_seconds"]
            return (f"- start-up ({STARTUP}, {row.get('mdp_states')} states): Storm "
                    f"{row['storm_seconds']:.2f} s, stlverify {row['ours_seconds']:.2f} s, "
                    f"{extra:+.2f} s (target ≤ +0.10: {_ok(extra <= 0.10)})")
    return None


def machine() -> str:
    import numpy
    import stormpy

    load = ", ".join(f"{value:.1f}" for value in os.getloadavg())
    return (f"{platform.machine()}, {os.cpu_count()} cores, load average {load}; Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, stormpy "
            f"{getattr(stormpy, '__version__', '?')}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="the small models only")
    parser.add_argument("--rows", metavar="NAME,...", help="these rows only")
    parser.add_argument("--repeat", type=int, default=1, metavar="N", help="best of N (1)")
    parser.add_argument("--no-budget", action="store_true", help="skip the build-budget row")
    parser.add_argument("--json", metavar="OUT", help="write every measurement here")
    parser.add_argument("--list", action="store_true", help="print the rows and exit")
    parser.add_argument("--report", metavar="SAVED", help="print the tables of a --json run")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat: expected a positive number, got {args.repeat}")
    known = {row.name: row for row in ROWS}
    if args.list:
        for row in ROWS:
            print(f"{row.name:22} {row.model:13} {row.constants:14} {row.storm or row.spec}")
        return 0
    names = ([name.strip() for name in args.rows.split(",") if name.strip()] if args.rows
             else QUICK if args.quick else list(known))
    unknown = [name for name in names if name not in known]
    if unknown:
        parser.error(f"--rows: unknown {', '.join(unknown)} (see --list)")
    if args.report:
        return summarise(json.loads(Path(args.report).read_text()))
    byte_compile()
    report: dict = {"machine_start": machine(), "repeat": args.repeat, "rows": []}
    print(f"Machine: {report['machine_start']}; best of {args.repeat}.", file=sys.stderr)
    with tempfile.TemporaryDirectory() as folder:
        for name in names:
            row = measure(known[name], args.repeat, Path(folder))
            report["rows"].append(row)
            print(json.dumps(row), file=sys.stderr)
            if args.json:  # after every row, so that a crash keeps what was measured
                Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    if not args.no_budget and not args.quick:
        report["budget"] = budget_row()
    report["machine_end"] = machine()
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return summarise(report)


def summarise(report: dict) -> int:
    """Print the tables of a run; 1 if a value disagrees, a tool failed or the budget row
    missed its target."""
    failed = any(row["errors"] or row.get("agree") is False for row in report["rows"])
    print(f"Machine: {report['machine_start']} at the start; {report.get('machine_end')} at "
          f"the end. Best of {report['repeat']}.\n")
    print(table(report["rows"]) + "\n")
    for line in doubling(report["rows"]):
        print(line)
    line = startup(report["rows"])
    if line:
        print(line)
    budget = report.get("budget")
    if budget:
        ok = (budget["returncode"] == 2 and budget["seconds"] <= 30
              and budget["peak_mib"] <= budget["budget_mib"])
        failed |= not ok
        print(f"- build budget ({BUDGET.constants}, --memory-budget 1GiB): exit "
              f"{budget['returncode']} after {budget['seconds']:.1f} s, peak "
              f"{budget['peak_mib']:.0f} MiB (target: exit 2 within 30 s under the budget: "
              f"{_ok(ok)}); {budget['stderr']}")
    for row in report["rows"]:
        if row.get("agree") is False:
            print(f"VALUES DISAGREE on {row['row']['name']}: {row['values']}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
