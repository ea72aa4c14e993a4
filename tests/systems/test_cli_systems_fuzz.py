"""Hostile system and controller files through ``stlverify abstract`` and ``simulate``.

The CLI fuzz contract of tests/test_cli_fuzz.py (exit status 2, exactly one line on stderr,
no traceback, under the hang guard and the memory ceiling) for the two subcommands of
continuous systems: malformed JSON, NaN and infinite entries, a covariance that is not
positive definite, a domain of zero width, absurd ``--cells``, dynamics callables that raise,
return the wrong shape or non-finite values, predicates that are not axis-aligned (named), and
controller files that do not fit. The representative cases run as child processes (peak RSS
measured); the drawn ones run in-process.
"""

from __future__ import annotations

import json
import re

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from test_cli_fuzz import (QUICK, assert_refused, flags_of, guard, refused,  # noqa: F401
                           run, run_child)

SYSTEM = {"states": ["x", "y"], "domain": [[0, 4], [0, 4]],
          "dynamics": {"A": [[0.9, 0.0], [0.0, 0.9]], "B": [[1, 0], [0, 1]]},
          "inputs": [[0, 0], [0.5, 0], [0, 0.5]], "noise": {"std": [0.2, 0.2]}}
SPEC = "F[0,3] (x > 3 & y > 3)"
INIT = "1,1"

MODULE = '''
import numpy as np

def good(x, u):
    return 0.9 * x + u

def bounds(lo, hi, u):
    return 0.9 * lo + u, 0.9 * hi + u

def raises(x, u):
    raise ZeroDivisionError("the user's bug")

def wrong_shape(x, u):
    return np.zeros((len(x), 3))

def not_finite(x, u):
    return np.full(x.shape, np.nan)

def scalar(x, u):
    return 1.0

def crossed(lo, hi, u):
    return 0.9 * hi + u + 1, 0.9 * lo + u

def shape_later(x, u):
    return 0.9 * x + u if len(x) == 1 else np.zeros((1, 2))
'''


def _write(root, name, content):
    path = root / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def _changed(**changes):
    data = json.loads(json.dumps(SYSTEM))
    for key, value in changes.items():
        data[key] = value
    return data


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Every hostile file, and a good system with its controller."""
    root = tmp_path_factory.mktemp("systems")
    (root / "dyn.py").write_text(MODULE)
    (root / "broken_import.py").write_text("raise RuntimeError('import-time failure')\n")
    f = {"root": root}
    f["good"] = _write(root, "good.json", SYSTEM)
    f["truncated"] = _write(root, "truncated.json", json.dumps(SYSTEM)[:-7])
    f["nan"] = _write(root, "nan.json", json.dumps(SYSTEM).replace("0.9,", "NaN,", 1))
    f["infinity"] = _write(root, "inf.json", json.dumps(SYSTEM).replace("[0, 4]]", "[0, Infinity]]"))
    f["overflow"] = _write(root, "overflow.json", json.dumps(SYSTEM).replace("0.2]", "1e999]"))
    f["not_pd"] = _write(root, "not_pd.json", _changed(noise={"cov": [[1.0, 2.0], [2.0, 1.0]]}))
    f["not_symmetric"] = _write(root, "asym.json",
                                _changed(noise={"cov": [[1.0, 0.1], [0.2, 1.0]]}))
    f["zero_std"] = _write(root, "zero_std.json", _changed(noise={"std": [0.2, 0.0]}))
    f["zero_width"] = _write(root, "zero_width.json", _changed(domain=[[0, 4], [2, 2]]))
    f["missing"] = _write(root, "missing.json", {k: v for k, v in SYSTEM.items() if k != "noise"})
    f["unknown"] = _write(root, "unknown.json", _changed(colour="red"))
    f["shape"] = _write(root, "shape.json", _changed(dynamics={"A": [[1, 0, 0]], "B": [[1]]}))
    f["no_inputs"] = _write(root, "no_inputs.json", _changed(inputs=[]))
    f["deep"] = _write(root, "deep.json", "[" * 100_000 + "]" * 100_000)
    f["array"] = _write(root, "array.json", "[1, 2, 3]")
    for name in ("raises", "wrong_shape", "not_finite", "scalar", "shape_later"):
        f[name] = _write(root, f"{name}.json",
                         _changed(dynamics={"f": f"dyn:{name}", "lipschitz": 0.9}))
    f["crossed"] = _write(root, "crossed.json",
                          _changed(dynamics={"f": "dyn:good", "bounds": "dyn:crossed"}))
    f["no_module"] = _write(root, "no_module.json",
                            _changed(dynamics={"f": "no_such_module_here:f", "lipschitz": 1}))
    f["broken_import"] = _write(root, "broken_import.json",
                                _changed(dynamics={"f": "broken_import:f", "lipschitz": 1}))
    f["no_function"] = _write(root, "no_function.json",
                              _changed(dynamics={"f": "dyn:absent", "lipschitz": 1}))
    f["bad_lipschitz"] = _write(root, "bad_lipschitz.json",
                                _changed(dynamics={"f": "dyn:good", "lipschitz": -1}))
    # a controller of the good system, and broken copies of it
    from stlverify.cli import main

    f["controller"] = root / "controller.json"
    assert main(["abstract", "--system", str(f["good"]), "--spec", SPEC, "--cells", "8,8",
                 "--init", INIT, "--controller", str(f["controller"]), "--json"]) == 0
    document = json.loads(f["controller"].read_text())

    def broken(name, change):
        data = json.loads(json.dumps(document))
        change(data)
        f[name] = _write(root, f"{name}.json", data)

    f["c_truncated"] = _write(root, "c_truncated.json", f["controller"].read_text()[:-9])
    broken("c_format", lambda d: d.update(format="stlverify-controller/0"))
    broken("c_index", lambda d: d["table"][0][d["monitor"]["initial"]].__setitem__(0, 99))
    broken("c_float_index", lambda d: d["table"][0][d["monitor"]["initial"]].__setitem__(0, 1.5))
    broken("c_nan_edges", lambda d: d["edges"][0].__setitem__(1, float("nan")))
    broken("c_states", lambda d: d.update(states=["y", "x"]))
    broken("c_huge_monitor", lambda d: d.update(
        predicates=[f"x > {k}" for k in range(24)],
        monitor={"initial": 0, "next": [{}] * 64, "verdict": ["open"] * 64}, table=[]))
    broken("c_cells", lambda d: d["table"][0].__setitem__(d["monitor"]["initial"], [0, 1]))
    return f


def abstract_args(f, name="good", spec=SPEC, cells="8,8", init=INIT, *extra):
    return ["abstract", "--system", f[name], "--spec", spec, "--cells", cells, "--init", init,
            *extra]


def simulate_args(f, controller, spec=SPEC, init=INIT, *extra):
    return ["simulate", "--system", f["good"], "--controller", f[controller], "--spec", spec,
            "--init", init, "--runs", "100", *extra]


def child_cases(f):
    """(name, argv, pattern of the one error line), run as child processes."""
    return [
        ("malformed JSON", abstract_args(f, "truncated"), r"truncated\.json: not JSON: "),
        ("NaN entry", abstract_args(f, "nan"), r"nan\.json: expected finite numbers, got NaN"),
        ("infinite entry", abstract_args(f, "infinity"), r"expected finite numbers, got Infinity"),
        ("1e999", abstract_args(f, "overflow"), r"noise\.std\[1\]: expected a finite number"),
        ("covariance not PD", abstract_args(f, "not_pd"),
         r"noise\.cov: expected a positive definite matrix, got one with smallest eigenvalue -1"),
        ("domain of zero width", abstract_args(f, "zero_width"),
         r"domain\[1\]: expected lo < hi, got \[2\.0, 2\.0\] \(a domain of zero width\)"),
        ("absurd --cells", abstract_args(f, "good", SPEC, "99999999999999,8"),
         r"cells: expected whole numbers from 1 to 1000000000"),
        ("cells past the budget", abstract_args(f, "good", SPEC, "30000,30000"),
         r"the abstraction of 900000000 cells x 3 inputs.*memory budget"),
        ("edges past the budget", abstract_args(f, "good", SPEC, "500000000,2"),
         r"the edges of a partition of 500000000 x 2 cells.*memory budget"),
        ("dynamics raise", abstract_args(f, "raises"),
         r"dynamics f raised ZeroDivisionError: the user's bug"),
        ("dynamics wrong shape", abstract_args(f, "wrong_shape"),
         r"dynamics f returned shape \(1, 3\), expected \(1, 2\)"),
        ("wrong shape on a chunk", abstract_args(f, "shape_later"),
         r"dynamics f returned shape \(1, 2\), expected \(\d+, 2\)"),
        ("not axis-aligned", abstract_args(f, "good", "F[0,3] (x + y > 3)"),
         r"predicate 'x \+ y > 3' is not axis-aligned"),
        ("deep JSON", abstract_args(f, "deep"), r"deep\.json: .*(nested too deeply|expected)"),
        ("controller not JSON", simulate_args(f, "c_truncated"), r"c_truncated\.json: not JSON"),
        ("controller input index", simulate_args(f, "c_index"),
         r"table\[0\]\[\d+\]: expected input indices in \[0, 3\)"),
        ("controller monitor past the budget", simulate_args(f, "c_huge_monitor"),
         r"the monitor table of .*c_huge_monitor\.json \(64 states x 2\^24 letters\).*budget"),
        ("controller NaN edge", simulate_args(f, "c_nan_edges"),
         r"edges\[0\]: expected at least two increasing finite numbers"),
        ("absurd --runs", simulate_args(f, "controller", SPEC, INIT, "--runs", "10" * 30),
         r"--runs"),
    ]


CHILD_CASES = 19


def test_the_child_cases_are_counted(files):
    assert len(child_cases(files)) == CHILD_CASES


@pytest.mark.parametrize("index", range(CHILD_CASES))
def test_hostile_system_or_controller_in_a_child_process(files, index):
    _, argv, pattern = child_cases(files)[index]
    assert_refused(run_child(argv, files["root"]), pattern)


IN_PROCESS = [
    ("not_symmetric", None, r"noise\.cov: expected a symmetric matrix"),
    ("zero_std", None, r"noise\.std: expected positive numbers"),
    ("missing", None, r"missing field 'noise'"),
    ("unknown", None, r"unknown field 'colour'"),
    ("shape", None, r"dynamics\.A: expected a 2 x 2 matrix, got shape \(1, 3\)"),
    ("no_inputs", None, r"inputs: expected a non-empty list of input vectors"),
    ("array", None, r"expected a JSON object, got list"),
    ("not_finite", None, r"dynamics f returned a non-finite value"),
    ("scalar", None, r"dynamics f returned shape \(\), expected \(1, 2\)"),
    ("crossed", None, r"dynamics bounds returned lo > hi"),
    ("no_module", None, r"cannot import module 'no_such_module_here'"),
    ("broken_import", None, r"cannot import module 'broken_import': RuntimeError: import-time"),
    ("no_function", None, r"module 'dyn' has no function 'absent'"),
    ("bad_lipschitz", None, r"dynamics\.lipschitz: expected a finite number >= 0, got -1"),
    ("good", "F[0,3] (z > 3)", r"predicate 'z > 3' reads 'z', which is not a state"),
    ("good", "F[0,3] (2 * x - y > 1)", r"predicate '.*' is not axis-aligned"),
]


@pytest.mark.parametrize("name, spec, pattern", IN_PROCESS)
def test_hostile_system_files_in_process(files, name, spec, pattern, capsys, guard):
    refused(run(abstract_args(files, name, spec or SPEC), capsys), pattern)


@pytest.mark.parametrize("name, pattern", [
    ("c_format", r"format: expected 'stlverify-controller/1'"),
    ("c_float_index", r"table\[0\]\[\d+\]: expected integers"),
    ("c_states", r"controller: states \['y', 'x'\] are not the system's"),
    ("c_cells", r"table\[0\]\[\d+\]: expected null or 64 input indices"),
])
def test_hostile_controller_files_in_process(files, name, pattern, capsys, guard):
    refused(run(simulate_args(files, name), capsys), pattern)


def test_a_controller_for_another_horizon_is_refused(files, capsys, guard):
    refused(run(simulate_args(files, "controller", "F[0,5] (x > 3 & y > 3)"), capsys),
            r"controller: it has 3 steps, the formula .* needs hrz = 5")


@QUICK
@given(text=st.one_of(
    st.text(alphabet="0123456789,.-+eE x", max_size=12),
    st.sampled_from(["0", "0,8", "-3,8", "1.5,8", "8,8,8", "", ",", "1e9,1e9", "nan,8"])))
def test_drawn_cells_end_in_a_result_or_one_line(files, text, capsys):
    try:  # a valid partition of thousands of cells is slow, not hostile: not drawn
        counts = [int(c) for c in text.split(",")]
        assume(len(counts) not in (1, 2) or min(counts) < 1 or
               not 400 < counts[0] * counts[-1] <= 10**6)
    except ValueError:
        pass
    status, out, err = run(abstract_args(files, "good", SPEC, text, INIT, "--json"), capsys)
    if status == 0:
        result = json.loads(out)
        assert 0 <= result["lower"] <= result["upper"] <= 1
        counts = [int(c) for c in text.split(",")]
        assert result["cells"] >= (counts[0] * counts[-1])
    else:
        refused((status, out, err), r"--cells|cells: |memory budget|abstraction of")


@QUICK
@given(x=st.floats(allow_nan=True, allow_infinity=True), y=st.floats(-10, 10))
def test_drawn_initial_states_end_in_a_result_or_one_line(files, x, y, capsys):
    status, out, err = run(abstract_args(files, "good", SPEC, "4,4", f"{x!r},{y!r}", "--json"),
                           capsys)
    inside = 0 <= x <= 4 and 0 <= y <= 4
    if status == 0:
        assert inside and json.loads(out)["init"] == [x, y]
    else:
        assert not inside or x in (3.0,) or y in (3.0,), err  # outside, or on a threshold
        refused((status, out, err), r"--init|init: ")


@pytest.mark.parametrize("command", ["abstract", "simulate"])
def test_no_flag_can_be_abbreviated_or_given_twice(files, command, capsys, guard):
    argv = [str(a) for a in (abstract_args(files, "good", SPEC, "4,4", INIT, "--json")
                             if command == "abstract"
                             else simulate_args(files, "controller", SPEC, INIT, "--json"))]
    flags = [i for i, a in enumerate(argv) if a.startswith("--")]
    for i in flags:
        flag = argv[i]
        for prefix in {flag[:3], flag[: len(flag) // 2 + 1], flag[:-1]}:
            if len(prefix) < 3 or prefix in flags_of(command):
                continue
            changed = argv[:i] + [prefix] + argv[i + 1:]
            refused(run(changed, capsys),
                    rf"unrecognized arguments: {re.escape(prefix)}( |$| \(see)|"
                    rf"required: .*{re.escape(flag)}|{re.escape(flag)} .*is required")
        takes_value = i + 1 < len(argv) and not argv[i + 1].startswith("--")
        again = argv[i: i + 2] if takes_value else argv[i: i + 1]
        refused(run([*argv, *again], capsys), rf"argument {re.escape(flag)}: given more than once")
