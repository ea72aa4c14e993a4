"""stlverify against Storm posed the way Storm's users pose it: a short PRISM program.

Usage::

    python benchmarks/bench_storm.py                 # issue instances, corners, scaling
    python benchmarks/bench_storm.py --quick         # only the two smallest instances
    python benchmarks/bench_storm.py --instances issue-40,corner-100 --repeat 3
    python benchmarks/bench_storm.py --large         # also 1000 x 1000, h = 20, T = 200
    python benchmarks/bench_storm.py --startup       # also: start-up time of the CLI, imports
    python benchmarks/bench_storm.py --list          # the instances, their regions and starts
    python benchmarks/bench_storm.py --scaling       # stlverify alone, h = 20, T = 200, to 1000^2
    python benchmarks/bench_storm.py --json OUT.json # also write every measurement

The problem is the patrolling specification ``Φ = G[0,T] (F[0,h] A & F[0,h] B)`` on the
paper's grid world (``stlverify.mdp.gridworld.GridWorld`` with its defaults: a move goes as
intended with 0.93 and slips with 0.07 / 3 each 45° to either side or not at all, an outcome
that would leave the grid leaves the agent where it is, ``stay`` is deterministic; cell
``(col, row)`` has the centroid ``(col + 0.5, row + 0.5)``). A and B are boxes of cells.

**Storm** gets the PRISM program a Storm user would write (:func:`prism_program`): one module
with the column ``x`` and the row ``y``, one counter per sub-formula (``kA``, ``kB`` in
``0..h``), one command per action, with the grid's boundary handled in the updates. The
counters are the paper's F-flags (docs/semantics.md, "Flags (F-MDP)"): they summarise the
states *before* the current one; on leaving a state in A, ``kA' = h``, otherwise
``kA' = max(kA - 1, 0)``; so ``label "sat" = (kA > 0 | inA) & (kB > 0 | inB)`` is "the window
ending at the current state satisfies ``F[0,h] A & F[0,h] B``". With ``H = h`` the windows
that Φ judges are ``t ∈ [0 + H, T + H]`` (docs/semantics.md, "Windows"), so Φ fails exactly
when some step in ``[h, T + h]`` reaches ``!"sat"`` and::

    Pmax[Φ] = 1 - Pmin=? [F[h,T+h] !"sat"]

Storm's own sparse builder explores the program from its initial state
(``stormpy.build_model``; ``build_sparse_model`` before stormpy 2) and its step-bounded MDP check computes ``Pmin``. The value
is Storm's alone: nothing of stlverify goes into the program or the check.

**stlverify** gets the formula and the grid: ``stlverify solve --spec Φ --grid NXxNY --init
x,y --json``, i.e. ``max_satisfaction(GridWorld(nx, ny), Φ, cell)``.

Each instance is measured, in the same run and alternating, in two ways:

- *whole process*: a fresh ``python -c`` running stormpy (import, parse, build, check), and the
  ``stlverify`` command; wall time from spawn to exit, and the child's peak resident memory
  (``ru_maxrss`` from ``os.wait4``, taken by a small launcher process so that the benchmark's
  own size does not leak into it; the launcher's floor of about 10 MiB is in both peaks);
- *in-process*: inside this one Python process, modules already imported: Storm's parse +
  build + check, and stlverify's ``GridWorld(...)`` + ``max_satisfaction`` (after one tiny
  warm-up solve, which loads the compiled kernels).

Every measurement is the best of ``--repeat`` runs (default 3). The two values must agree to
1e-9 (exit status 1 otherwise, and 1 if any run failed). Reachable-state counts mean different
things: Storm's is ``model.nr_states`` of the model it built, the distinct ``(x, y, kA, kB)``
reachable from the start (no time); stlverify's is what its result reports as
``product_states`` (see the printed note).

Instances (``--list`` prints them): with ``w = max(1, side // 50)`` (the shorter side), the *centred* layout puts
A (``w × w`` cells) up-left and B (``w × w``) down-right of the grid's centre cell ``(c, c)``,
``c = side // 2``, two free cells between them in both directions (A: columns ``c-w-1 … c-2``,
rows ``c+1 … c+w``; B: columns ``c+1 … c+w``, rows ``c-w-1 … c-2``), start at the centre cell,
or in A's lower-left cell ("start in A"). The *corner* layout (regions and start off-centre,
on the boundary, not symmetric under swapping x and y): A columns ``0 … w-1``, rows
``w+3 … 2w+2`` (on the left edge); B columns ``w+2 … 2w+1``, rows ``0 … w-1`` (on the bottom
edge); start in cell ``(w, w)``.

``--startup`` also times the smallest solve, ``stlverify solve --spec "F[0,6] G[0,1] (x>4 &
y>4)" --grid 6x6 --init 1.5,1.5 --json``, as a whole process (best of 5), and runs it once under
``python -X importtime``: import time by package (the own time of all its modules, so the
packages add up to the total) with the module that first imported each, our modules by
cumulative time, and the costliest single modules with the chain of imports that reached them.

Absolute times depend on the machine and its load; ratios of runs taken side by side much less.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import inspect
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from stlverify.mdp.gridworld import ACTIONS, MOVES

TOLERANCE = 1e-9

# ---------------------------------------------------------------------------------------------
# Instances


@dataclass(frozen=True)
class Box:
    """A rectangle of grid cells, columns ``col0 … col1`` and rows ``row0 … row1`` inclusive."""

    col0: int
    col1: int
    row0: int
    row1: int

    def stl(self) -> str:
        """The STL predicate over the centroid (x, y) that holds exactly on the box's cells."""
        return f"x > {self.col0} & x < {self.col1 + 1} & y > {self.row0} & y < {self.row1 + 1}"

    def prism(self) -> str:
        """The same set of cells as a PRISM expression over the column x and the row y."""
        return f"x >= {self.col0} & x <= {self.col1} & y >= {self.row0} & y <= {self.row1}"

    def __str__(self) -> str:
        return f"cols {self.col0}–{self.col1}, rows {self.row0}–{self.row1}"


@dataclass(frozen=True)
class Instance:
    """One benchmark problem: ``G[0,T] (F[0,h] A & F[0,h] B)`` on an nx × ny grid from a cell."""

    name: str
    nx: int
    ny: int
    h: int
    T: int
    a: Box
    b: Box
    start: tuple[int, int]  # (col, row)
    note: str = ""

    def __post_init__(self) -> None:
        # Storm 2.0 builds a wrong model from this program when a grid dimension is 1 (the
        # variable x : [0..0] with the update x' = canW ? x - 1 : x moves the agent in y);
        # no benchmark needs such a grid, so it is refused rather than worked around.
        if self.nx < 2 or self.ny < 2:
            raise ValueError(
                f"{self.name}: expected a grid of at least 2x2, got {self.nx}x{self.ny}"
            )
        for what, box in (("A", self.a), ("B", self.b)):
            if not (0 <= box.col0 <= box.col1 < self.nx and 0 <= box.row0 <= box.row1 < self.ny):
                raise ValueError(f"{self.name}: region {what} ({box}) is not inside the grid")
        if not (0 <= self.start[0] < self.nx and 0 <= self.start[1] < self.ny):
            raise ValueError(f"{self.name}: start {self.start} is not a cell of the grid")
        if self.h < 1 or self.T < 0:
            raise ValueError(f"{self.name}: expected h >= 1 and T >= 0, got h={self.h}, T={self.T}")

    @property
    def spec(self) -> str:
        return f"G[0,{self.T}] (F[0,{self.h}] ({self.a.stl()}) & F[0,{self.h}] ({self.b.stl()}))"

    @property
    def init(self) -> str:
        """The start as the ``--init x,y`` point: the centroid of the start cell."""
        return f"{self.start[0] + 0.5},{self.start[1] + 0.5}"

    @property
    def violation(self) -> str:
        """Storm's property: the least probability that some judged window fails."""
        return f'Pmin=? [F[{self.h},{self.T + self.h}] !"sat"]'


def centred(name: str, side: int, h: int, T: int, start_in_a: bool = False) -> Instance:
    """The centred layout of the module docstring on a side × side grid."""
    w, c = max(1, side // 50), side // 2
    a = Box(c - w - 1, c - 2, c + 1, c + w)
    b = Box(c + 1, c + w, c - w - 1, c - 2)
    start = (a.col0, a.row0) if start_in_a else (c, c)
    return Instance(name, side, side, h, T, a, b, start, "start in A" if start_in_a else "")


def corner(name: str, nx: int, ny: int, h: int, T: int) -> Instance:
    """The corner layout of the module docstring: regions on the boundary, start off-centre."""
    w = max(1, min(nx, ny) // 50)
    a = Box(0, w - 1, w + 3, 2 * w + 2)
    b = Box(w + 2, 2 * w + 1, 0, w - 1)
    return Instance(name, nx, ny, h, T, a, b, (w, w), "regions on the boundary")


INSTANCES: list[Instance] = [
    # the four instances of the issue's table
    centred("issue-40", 40, 10, 60, start_in_a=True),
    centred("issue-100", 100, 10, 50),
    centred("issue-200", 200, 10, 100),
    centred("issue-200-h20", 200, 20, 100),
    # regions and start off-centre, one grid not square
    corner("corner-100", 100, 100, 10, 50),
    corner("corner-300x120", 300, 120, 10, 100),
    # scaling in the grid's side, h = 10, T = 100
    *(centred(f"scale-{side}", side, 10, 100) for side in (50, 100, 150, 200, 300, 500)),
]
LARGE = [centred("large-1000-h20", 1000, 20, 200)]
# the scaling table of docs/benchmarks.md: h = 20, T = 200, up to 10^6 cells (stlverify only)
SCALING = [centred(f"scaling-{side}-h20", side, 20, 200) for side in (100, 200, 500, 1000)]
QUICK = ["issue-40", "scale-50"]


# ---------------------------------------------------------------------------------------------
# The PRISM program a Storm user writes


def _rotate(action: str, degrees: int) -> tuple[int, int]:
    """The (dx, dy) of ``action`` turned by ``degrees`` (counterclockwise positive)."""
    names = list(MOVES)  # counterclockwise from north, 45° apart
    return MOVES[names[(names.index(action) + degrees // 45) % len(names)]]


def _condition(dx: int, dy: int) -> str:
    """PRISM condition under which the agent may move by (dx, dy) without leaving the grid."""
    parts = []
    if dx > 0:
        parts.append("x < NX - 1")
    if dx < 0:
        parts.append("x > 0")
    if dy > 0:
        parts.append("y < NY - 1")
    if dy < 0:
        parts.append("y > 0")
    return " & ".join(parts)


def _direction_name(dx: int, dy: int) -> str:
    return next(name for name, offset in MOVES.items() if offset == (dx, dy))


def _update(dx: int, dy: int) -> str:
    """One outcome's update: move by (dx, dy) unless that leaves the grid; advance counters."""
    parts = []
    if (dx, dy) != (0, 0):
        can = f"can{_direction_name(dx, dy)}"
        if dx:
            parts.append(f"(x' = {can} ? x {'+' if dx > 0 else '-'} 1 : x)")
        if dy:
            parts.append(f"(y' = {can} ? y {'+' if dy > 0 else '-'} 1 : y)")
    parts += ["(kA' = kA_next)", "(kB' = kB_next)"]
    return " & ".join(parts)


def prism_program(instance: Instance) -> str:
    """The PRISM MDP for `instance`, as a Storm user would write it by hand.

    State: column ``x``, row ``y``, counters ``kA``, ``kB``. Commands: one per action of the
    paper's grid world; a move's four outcomes (intended ``p``, 45° either side and staying put
    ``q`` each) each stay in place when they would leave the grid. Label ``"sat"``: the
    sub-formula conjunction ``F[0,h] A & F[0,h] B`` at the current state.
    """
    i = instance
    lines = [
        f"// G[0,{i.T}] (F[0,{i.h}] A & F[0,{i.h}] B) on the paper's {i.nx} x {i.ny} grid world",
        "// (written by stlverify's benchmarks/bench_storm.py)",
        "mdp",
        "",
        f"const int NX = {i.nx};",
        f"const int NY = {i.ny};",
        f"const int h = {i.h};",
        "const double p = 0.93;        // a move goes as intended",
        "const double q = (1 - p) / 3; // or slips 45 degrees left, 45 degrees right, or not at all",
        "",
        "// the regions, in cells: x is the column, y the row",
        f"formula inA = {i.a.prism()};",
        f"formula inB = {i.b.prism()};",
        "// counters on leaving the current state: h after a visit, then counting down to 0",
        "formula kA_next = inA ? h : max(kA - 1, 0);",
        "formula kB_next = inB ? h : max(kB - 1, 0);",
        "// whether a step in each direction stays on the grid",
    ]
    lines += [f"formula can{name} = {_condition(*offset)};" for name, offset in MOVES.items()]
    lines += [
        "",
        "module agent",
        f"  x : [0..NX - 1] init {i.start[0]};",
        f"  y : [0..NY - 1] init {i.start[1]};",
        "  kA : [0..h] init 0;",
        "  kB : [0..h] init 0;",
        "",
    ]
    for action in ACTIONS:
        if action == "stay":
            lines.append(f"  [stay] true -> {_update(0, 0)};")
            continue
        outcomes = [
            ("p", MOVES[action]),
            ("q", _rotate(action, 45)),
            ("q", _rotate(action, -45)),
            ("q", (0, 0)),
        ]
        body = "\n      + ".join(f"{prob} : {_update(*offset)}" for prob, offset in outcomes)
        lines.append(f"  [{action}] true -> {body};")
    lines += [
        "endmodule",
        "",
        "// the window ending here satisfies F[0,h] A & F[0,h] B",
        'label "sat" = (kA > 0 | inA) & (kB > 0 | inB);',
        "",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Storm


def storm_check(program_path: str | Path, prop: str) -> dict:
    """Parse, build (Storm's sparse builder, from the initial state) and check, in this process.

    Returns the value of `prop` at the initial state, the built model's sizes, and the seconds
    taken by parse + build and by the check.
    """
    import stormpy

    # stormpy 1.x names, then stormpy 2.x names
    parse = getattr(stormpy, "parse_properties_for_prism_program", stormpy.parse_properties)
    build = getattr(stormpy, "build_sparse_model", None) or stormpy.build_model
    start = time.perf_counter()
    program = stormpy.parse_prism_program(str(program_path))
    properties = parse(prop, program)
    model = build(program, properties)
    built = time.perf_counter()
    result = stormpy.model_checking(model, properties[0])
    (initial,) = list(model.initial_states)
    value = result.get_value(initial) if hasattr(result, "get_value") else result.at(initial)
    done = time.perf_counter()
    return {
        "value": float(value),
        "states": model.nr_states,
        "choices": model.nr_choices,
        "transitions": model.nr_transitions,
        "build_seconds": built - start,
        "check_seconds": done - built,
    }


# The ``python -c`` program of the whole-process Storm run: the same function, without
# stlverify. Taken once, at import, so that editing this file during a run cannot change it.
STORM_PROCESS = (
    "import sys, time, json\n"
    "from pathlib import Path\n"
    + inspect.getsource(storm_check)
    + "print(json.dumps(storm_check(sys.argv[1], sys.argv[2])))\n"
)


# ---------------------------------------------------------------------------------------------
# stlverify


def stlverify_solve(instance: Instance) -> dict:
    """Build the grid and solve Problem 1 in this process, the way the CLI does."""
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.solve import max_satisfaction

    start = time.perf_counter()
    world = GridWorld(instance.nx, instance.ny)
    built = time.perf_counter()
    result = max_satisfaction(world, instance.spec, world.state_of(*instance.start))
    done = time.perf_counter()
    return {
        "value": float(result.probability),
        "product_states": int(result.product_states),
        "reachable_states": result.reachable_states,
        "build_seconds": built - start,
        "solve_seconds": done - built,
    }


def warm_up() -> None:
    """One tiny solve on the compiled kernels, so that the in-process timings exclude loading
    them (with them loaded, every in-process solve runs on them)."""
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.product import exact_product
    from stlverify.solve.reachable import reachable_satisfaction

    world = GridWorld(6, 6)
    product = exact_product(world, centred("warm-up", 6, 2, 3).spec)
    reachable_satisfaction(product, product.initial_state(0), compiled=True)


def solve_arguments(instance: Instance) -> list[str]:
    """The ``stlverify solve ... --json`` arguments that pose `instance`."""
    grid = f"{instance.nx}x{instance.ny}"
    return ["solve", "--spec", instance.spec, "--grid", grid, "--init", instance.init, "--json"]


def byte_compile() -> None:
    """Write the bytecode of stlverify's modules, as ``pip install`` does for a package.

    An editable install under ``PYTHONDONTWRITEBYTECODE=1`` (this machine's setting) never
    writes it, and every fresh process would compile the sources again (about 0.1 s); stormpy,
    installed from a wheel, has its bytecode. Reading bytecode changes no result.
    """
    import compileall

    import stlverify

    compileall.compile_dir(str(Path(stlverify.__file__).parent), quiet=1)


def stlverify_command() -> list[str]:
    """The installed ``stlverify`` script (next to this interpreter, else on PATH)."""
    beside = Path(sys.executable).with_name("stlverify")
    found = str(beside) if beside.exists() else shutil.which("stlverify")
    if found is None:
        raise SystemExit("the stlverify command is not installed (pip install -e .)")
    return [found]


# ---------------------------------------------------------------------------------------------
# Measuring


# A child's ru_maxrss starts from the resident size of the process that spawned it (Linux keeps
# the spawner's high-water mark across the fork and exec), so the children are spawned by this
# small launcher, not by the benchmark process, whose own size grows with every in-process
# solve. The launcher's own floor, about 10 MiB, is in every peak (`true` shows 9.6 MiB).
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


def run_process(argv: list[str]) -> dict:
    """Run a command to its end: wall seconds, the child's peak RSS (MiB), exit status, stdout.

    The wall time runs from spawning the command to its exit, as the launcher sees it.
    """
    with (
        tempfile.TemporaryFile("w+") as out,
        tempfile.TemporaryFile("w+") as err,
        tempfile.TemporaryDirectory() as folder,
    ):
        measured = Path(folder) / "measured.json"
        subprocess.run(
            [sys.executable, "-c", LAUNCHER, str(measured), *argv],
            stdout=out,
            stderr=err,
            check=True,
        )
        usage = json.loads(measured.read_text())
        out.seek(0)
        err.seek(0)
        return {
            "seconds": usage["seconds"],
            "peak_mib": usage["peak_kib"] / 1024,  # KiB on Linux
            "returncode": usage["returncode"],
            "stdout": out.read(),
            "stderr": err.read(),
        }


def _process_result(run: dict, what: str) -> dict:
    if run["returncode"] != 0:
        tail = run["stderr"].strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{what} exited with {run['returncode']}: {tail[0]}")
    return json.loads(run["stdout"])


def _describe_error(error: BaseException) -> str:
    return f"{type(error).__name__}: {error}".splitlines()[0]


def measure(instance: Instance, repeat: int, folder: Path) -> dict:
    """Time one instance both ways, each the best of `repeat`, alternating Storm and stlverify.

    A tool that fails (a crash, a refusal such as stlverify's ``SizeError``, running out of
    memory) is recorded in ``errors`` and not run again; the other tool's figures are kept.
    """
    program = folder / f"{instance.name}.prism"
    program.write_text(prism_program(instance))
    storm_argv = [sys.executable, "-c", STORM_PROCESS, str(program), instance.violation]
    ours_argv = stlverify_command() + solve_arguments(instance)
    best: dict[str, float] = {}
    values: dict[str, list[float]] = {}
    facts: dict[str, object] = {}
    errors: dict[str, str] = {}

    def keep(key: str, value: float) -> None:
        best[key] = min(best.get(key, float("inf")), value)

    def storm_runs() -> None:
        run = run_process(storm_argv)
        storm = _process_result(run, "the Storm process")
        keep("storm_process_seconds", run["seconds"])
        keep("storm_process_peak_mib", run["peak_mib"])
        inside = storm_check(program, instance.violation)
        keep("storm_build_seconds", inside["build_seconds"])
        keep("storm_check_seconds", inside["check_seconds"])
        keep("storm_inprocess_seconds", inside["build_seconds"] + inside["check_seconds"])
        # Storm checks the violation: Pmax[Φ] = 1 - Pmin[F[h,T+h] !"sat"]
        values.setdefault("storm, whole process", []).append(1 - storm["value"])
        values.setdefault("storm, in-process", []).append(1 - inside["value"])
        facts.update(
            storm_states=storm["states"],
            storm_choices=storm["choices"],
            storm_transitions=storm["transitions"],
        )

    def stlverify_runs() -> None:
        run = run_process(ours_argv)
        ours = _process_result(run, "stlverify solve")
        keep("stlverify_process_seconds", run["seconds"])
        keep("stlverify_process_peak_mib", run["peak_mib"])
        solved = stlverify_solve(instance)
        keep("stlverify_grid_seconds", solved["build_seconds"])
        keep("stlverify_solve_seconds", solved["solve_seconds"])
        keep("stlverify_inprocess_seconds", solved["build_seconds"] + solved["solve_seconds"])
        values.setdefault("stlverify, whole process", []).append(ours["probability"])
        values.setdefault("stlverify, in-process", []).append(solved["value"])
        facts.update(
            stlverify_product_states=ours["product_states"],
            stlverify_reachable_states=ours.get("reachable_states"),
            stlverify_json={key: value for key, value in ours.items() if key != "spec"},
        )

    for _ in range(repeat):
        for tool, runs in (("storm", storm_runs), ("stlverify", stlverify_runs)):
            if tool in errors:
                continue
            try:
                runs()
            except Exception as error:  # noqa: BLE001 - any failure is a result to report
                errors[tool] = _describe_error(error)
    row: dict = {
        "instance": asdict(instance),
        "spec": instance.spec,
        "storm_property": instance.violation,
        "values": values,
        "errors": errors,
        **facts,
        **best,
    }
    if values:
        every = [value for runs in values.values() for value in runs]
        row["pmax"] = every[0]
    if not errors:
        row["difference"] = max(every) - min(every)
        row["agree"] = row["difference"] <= TOLERANCE
        for what in ("process_seconds", "inprocess_seconds", "process_peak_mib"):
            row[f"ratio_{what}"] = row[f"storm_{what}"] / row[f"stlverify_{what}"]
    return row


#: What the two state counts of the table mean.
STATE_COUNT_NOTE = (
        "Storm states: `model.nr_states` of the model Storm built, the distinct (x, y, kA, kB) "
        "reachable from the start (no time in the state). stlverify states: `reachable_states` "
        "of `stlverify solve --json`, the product states (t, s, m) the start reaches with Φ "
        "undecided, summed over the T + h + 1 time layers (a state reached at ten times counts "
        "ten times); a state where Φ is decided is a leaf, so none after a violation is "
        "explored, while Storm's model keeps every state the agent can reach. `product_states` "
        "(MDP states × monitor states, one whole layer) is in the JSON."
)


# ---------------------------------------------------------------------------------------------
# Tables


def instance_table(instances: list[Instance]) -> str:
    lines = [
        "| instance | grid | h | T | A | B | start cell | |",
        "|---|---|---:|---:|---|---|---|---|",
    ]
    lines += [
        f"| {i.name} | {i.nx}×{i.ny} | {i.h} | {i.T} | {i.a} | {i.b} | "
        f"({i.start[0]}, {i.start[1]}) | {i.note} |"
        for i in instances
    ]
    return "\n".join(lines)


def _cell(row: dict, key: str, fmt: str) -> str:
    """``row[key]`` formatted (a trailing ``×`` is kept as a suffix), or a dash if missing."""
    if key not in row:
        return "—"
    return format(row[key], fmt.removesuffix("×")) + ("×" if fmt.endswith("×") else "")


def target_checks(row: dict) -> list[str]:
    """Each target of issue 12 for one measured row: "met" or "MISSED", with the figure."""
    if row["errors"] or "ratio_process_seconds" not in row:
        return []
    instance = row["instance"]
    large = min(instance["nx"], instance["ny"]) >= 150
    wanted = 1.5 if large else 1.0
    checks = [
        ("whole process", row["ratio_process_seconds"], wanted),
        ("in-process", row["ratio_inprocess_seconds"], 5.0),
        ("memory", row["ratio_process_peak_mib"], 1 / 1.5),
    ]
    out = [f"{what} {ratio:.2f}× {'met' if ratio >= bound else 'MISSED'} (≥ {bound:.2f}×)"
           for what, ratio, bound in checks]
    out.append(f"values {'met' if row['agree'] else 'MISSED'}")
    return out


def result_table(rows: list[dict]) -> str:
    lines = [
        (
            "| instance | Pmax | max abs. difference | Storm states | stlverify states (t, s, m) "
            "| whole process: Storm / stlverify (s) | ratio "
            "| in-process: Storm build + check / stlverify (s) | ratio "
            "| peak memory: Storm / stlverify (MiB) | ratio |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        c = functools.partial(_cell, row)
        lines.append(
            f"| {row['instance']['name']} | {c('pmax', '.9f')} | {c('difference', '.1e')} | "
            f"{c('storm_states', ',')} | {c('stlverify_reachable_states', ',')} | "
            f"{c('storm_process_seconds', '.2f')} / {c('stlverify_process_seconds', '.2f')} | "
            f"{c('ratio_process_seconds', '.2f×')} | "
            f"{c('storm_build_seconds', '.2f')} + {c('storm_check_seconds', '.2f')} / "
            f"{c('stlverify_inprocess_seconds', '.2f')} | {c('ratio_inprocess_seconds', '.2f×')} | "
            f"{c('storm_process_peak_mib', '.0f')} / {c('stlverify_process_peak_mib', '.0f')} | "
            f"{c('ratio_process_peak_mib', '.2f×')} |"
        )
    lines += ["", "Targets (issue 12): whole process at least as fast as Storm's (1.5× on grids "
              "of 150 × 150 and larger), in-process at least 5× faster than Storm's build + "
              "check, peak memory at most 1.5× Storm's, values within 1e-9:", ""]
    for row in rows:
        lines.append(f"- {row['instance']['name']}: {', '.join(target_checks(row)) or 'not measured'}")
    failures = [
        f"{row['instance']['name']}, {tool}: {message}"
        for row in rows
        for tool, message in row["errors"].items()
    ]
    if failures:
        lines += ["", "Failed runs:", *(f"- {failure}" for failure in failures)]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Start-up of the command line

STARTUP_ARGS = [
    "solve", "--spec", "F[0,6] G[0,1] (x>4 & y>4)", "--grid", "6x6", "--init", "1.5,1.5", "--json",
]  # fmt: skip


@dataclass
class Import:
    """One line of ``python -X importtime``: a module, its own and cumulative seconds."""

    name: str
    own: float
    cumulative: float
    depth: int
    parent: Import | None = None

    @property
    def package(self) -> str:
        return self.name.split(".")[0]


def importtime(argv: list[str]) -> list[Import]:
    """The imports of ``stlverify ARGV`` as ``python -X importtime`` lists them, parents linked."""
    if importlib.util.find_spec("stlverify.__main__") is not None:
        command = [sys.executable, "-X", "importtime", "-m", "stlverify", *argv]
    else:  # no ``python -m stlverify`` yet: run the installed script under -X importtime
        command = [sys.executable, "-X", "importtime", *stlverify_command(), *argv]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    imports: list[Import] = []
    waiting: list[Import] = []  # listed before their parent (post-order)
    for line in done.stderr.splitlines():
        match = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if not match:
            continue
        own, cumulative, indent, name = match.groups()
        node = Import(name, int(own) / 1e6, int(cumulative) / 1e6, len(indent) // 2)
        while waiting and waiting[-1].depth == node.depth + 1:
            waiting.pop().parent = node
        waiting.append(node)
        imports.append(node)
    return imports


def import_costs(imports: list[Import], top: int = 12) -> dict:
    """Import time by package (own time of all its modules) and which module imported it."""
    packages: dict[str, dict] = {}
    for node in imports:
        entry = packages.setdefault(node.package, {"seconds": 0.0, "imported_by": None})
        entry["seconds"] += node.own
        # the first import of a package from outside it: who pulled it in?
        if entry["imported_by"] is None and (
            node.parent is None or node.parent.package != node.package
        ):
            entry["imported_by"] = node.parent.name if node.parent else "(top level)"
    ranked = sorted(packages.items(), key=lambda item: -item[1]["seconds"])
    ours: dict[str, Import] = {}
    for node in imports:  # a module listed twice (an import re-entered) counts once, the larger
        if node.package == "stlverify" and node.cumulative > getattr(
            ours.get(node.name), "cumulative", -1
        ):
            ours[node.name] = node
    return {
        "seconds": sum(node.own for node in imports),
        "packages": [{"package": name, **entry} for name, entry in ranked[:top]],
        "stlverify_modules": [
            {"module": n.name, "cumulative": n.cumulative, "own": n.own}
            for n in sorted(ours.values(), key=lambda n: -n.cumulative)[:top]
        ],
        "modules": [
            {"module": n.name, "own": n.own, "chain": import_chain(n)}
            for n in sorted(imports, key=lambda n: -n.own)[:top]
        ],
    }


def import_chain(node: Import) -> str:
    """How a module came to be imported: the ancestors either side of a change of package."""
    chain = [node]
    while chain[-1].parent is not None:
        chain.append(chain[-1].parent)
    chain.reverse()
    kept = [
        n.name
        for i, n in enumerate(chain)
        if i in (0, len(chain) - 1)
        or n.package != chain[i - 1].package
        or n.package != chain[i + 1].package
    ]
    return " → ".join(name for i, name in enumerate(kept) if i == 0 or name != kept[i - 1])


KERNEL_SOLVE = INSTANCES[0]


def startup(repeat: int = 5) -> dict:
    """Whole-process time of a tiny ``stlverify solve`` (best of `repeat`) and its imports."""
    runs = [run_process(stlverify_command() + STARTUP_ARGS) for _ in range(repeat)]
    for run in runs:
        _process_result(run, "stlverify solve")
    return {
        "command": "stlverify " + " ".join(STARTUP_ARGS),
        "seconds_best": min(run["seconds"] for run in runs),
        "seconds_all": [run["seconds"] for run in runs],
        "peak_mib": min(run["peak_mib"] for run in runs),
        "imports": import_costs(importtime(STARTUP_ARGS)),
        # the tiny solve never loads the compiled kernel; a solve that does pays for numba too
        "kernel_solve": {
            "instance": KERNEL_SOLVE.name,
            "imports": import_costs(importtime(solve_arguments(KERNEL_SOLVE))),
        },
    }


def startup_report(result: dict) -> str:
    imports = result["imports"]
    lines = [
        (
            f"`{result['command']}`: best of {len(result['seconds_all'])}: "
            f"{result['seconds_best']:.2f} s whole process (target ≤ 0.5 s), peak "
            f"{result['peak_mib']:.0f} MiB; imports take {imports['seconds']:.2f} s of it "
            "(one `-X importtime` run, which slows imports a little)."
        ),
        "",
        "| package | import time, all its modules (s) | first imported by |",
        "|---|---:|---|",
        *(
            f"| {entry['package']} | {entry['seconds']:.3f} | {entry['imported_by']} |"
            for entry in imports["packages"]
        ),
        "",
        "| stlverify module | cumulative (s) | own (s) |",
        "|---|---:|---:|",
        *(
            f"| {entry['module']} | {entry['cumulative']:.3f} | {entry['own']:.3f} |"
            for entry in imports["stlverify_modules"]
        ),
        "",
        "| module, own time only | s | imported through |",
        "|---|---:|---|",
        *(
            f"| {entry['module']} | {entry['own']:.3f} | {entry['chain']} |"
            for entry in imports["modules"]
        ),
    ]
    kernel = result["kernel_solve"]
    lines += [
        "",
        (
            f"A solve that runs the compiled kernel ({kernel['instance']}) imports for "
            f"{kernel['imports']['seconds']:.2f} s:"
        ),
        "",
        "| package | import time, all its modules (s) | first imported by |",
        "|---|---:|---|",
        *(
            f"| {entry['package']} | {entry['seconds']:.3f} | {entry['imported_by']} |"
            for entry in kernel["imports"]["packages"][:8]
        ),
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Command line


def select(args: argparse.Namespace) -> list[Instance]:
    known = {instance.name: instance for instance in INSTANCES + LARGE}
    if args.instances:
        names = [name.strip() for name in args.instances.split(",") if name.strip()]
        unknown = [name for name in names if name not in known]
        if unknown:
            raise SystemExit(
                f"--instances: unknown {', '.join(unknown)}; expected some of {', '.join(known)}"
            )
        return [known[name] for name in names]
    if args.quick:
        return [known[name] for name in QUICK]
    return INSTANCES + (LARGE if args.large else [])


def machine() -> str:
    import numpy
    import stormpy

    load = ", ".join(f"{value:.1f}" for value in os.getloadavg())
    return (
        f"{platform.machine()}, {os.cpu_count()} cores, load average {load} at the start; "
        f"Python {platform.python_version()}, numpy {numpy.__version__}, "
        f"stormpy {getattr(stormpy, '__version__', '?')}"
    )


def scaling(repeat: int) -> list[dict]:
    """stlverify alone on :data:`SCALING`: whole-process time and peak memory, best of `repeat`."""
    rows = []
    for instance in SCALING:
        best = None
        for _ in range(repeat):
            run = run_process(stlverify_command() + solve_arguments(instance))
            result = _process_result(run, "stlverify solve")
            if best is None or run["seconds"] < best["seconds"]:
                best = {"instance": instance.name, "side": instance.nx, "h": instance.h,
                        "T": instance.T, "seconds": run["seconds"], "peak_mib": run["peak_mib"],
                        "solve_seconds": result["seconds"], "pmax": result["probability"],
                        "reachable_states": result.get("reachable_states"),
                        "product_states": result["product_states"]}
        rows.append(best)
        print(json.dumps(best), file=sys.stderr)
    return rows


def scaling_table(rows: list[dict]) -> str:
    lines = [
        "| grid | h | T | (s, m) pairs per layer | states (t, s, m) reached | Pmax | whole process (s) "
        "| of which solving (s) | peak memory (MiB) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['side']}×{row['side']} | {row['h']} | {row['T']} | "
            f"{row['product_states']:,} | {row['reachable_states']:,} | {row['pmax']:.12f} | "
            f"{row['seconds']:.2f} | {row['solve_seconds']:.2f} | {row['peak_mib']:.0f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="only the two smallest instances")
    parser.add_argument("--large", action="store_true", help="also the 1000 x 1000 instance")
    parser.add_argument("--instances", metavar="NAME,...", help="these instances only")
    parser.add_argument("--repeat", type=int, default=3, metavar="N", help="best of N (3)")
    parser.add_argument("--json", metavar="OUT", help="write every measurement here")
    parser.add_argument(
        "--startup", action="store_true", help="also time a tiny `stlverify solve` and its imports"
    )
    parser.add_argument("--list", action="store_true", help="print the instances and exit")
    parser.add_argument(
        "--scaling", action="store_true",
        help="only stlverify's scaling series (h = 20, T = 200, grids up to 1000 x 1000)",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f"--repeat: expected a positive number of runs, got {args.repeat}")
    instances = select(args)
    if args.list:
        print(instance_table(INSTANCES + LARGE))
        return 0

    print(f"Machine: {machine()}; best of {args.repeat}.", file=sys.stderr)
    report = {"machine": machine(), "repeat": args.repeat, "rows": []}
    byte_compile()
    if args.scaling:
        report["scaling"] = scaling(args.repeat)
        print(f"Machine: {report['machine']}. Best of {args.repeat} runs.\n")
        print(scaling_table(report["scaling"]))
        if args.json:
            Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
        return 0
    warm_up()
    failed = False
    with tempfile.TemporaryDirectory() as folder:
        for instance in instances:
            row = measure(instance, args.repeat, Path(folder))
            failed |= bool(row["errors"]) or not row.get("agree", False)
            report["rows"].append(row)
            print(json.dumps(row), file=sys.stderr)
            if args.json:  # after every instance, so that a crash keeps what was measured
                Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    rows = report["rows"]
    print(f"Machine: {report['machine']}. Best of {args.repeat} runs.\n")
    print(instance_table(instances) + "\n")
    print(result_table(rows) + "\n")
    complete = [row for row in rows if not row["errors"]]
    if complete:
        print(STATE_COUNT_NOTE)
    print("Ratios are Storm / stlverify: above 1, stlverify is faster (or smaller).")
    for row in complete:
        if not row["agree"]:
            print(f"VALUES DISAGREE on {row['instance']['name']}: {row['values']}", file=sys.stderr)
    if args.startup:
        report["startup"] = startup()
        print("\n" + startup_report(report["startup"]))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
