"""The command line on PRISM and JANI models (--prism, --jani, --constants) and policy files
(export --policy, evaluate, certify --policy); values checked against Storm."""

import json
import math
from pathlib import Path

import pytest
from conftest import extra

from stlverify.cli import main

stormpy = extra("stormpy")

MODELS = Path(__file__).resolve().parent / "models"
DELIVERY = str(MODELS / "delivery.prism")
COUNTER = str(MODELS / "counter.jani")
GRID = str(MODELS / "grid6x6.prism")
CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"


def run(argv, capsys):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def refused(outcome, pattern):
    import re

    status, out, err = outcome
    assert status == 2, err
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(pattern, err), err


def storm_value(path, constants, prop):
    """Storm's own answer on the file at its initial state."""
    from fractions import Fraction

    from stlverify.storm import storm_environment

    if path.endswith(".jani"):
        description, _ = stormpy.parse_jani_model(path)
    else:
        description = stormpy.parse_prism_program(path, prism_compatibility=True)
    manager = description.expression_manager
    definitions = {
        description.get_constant(name).expression_variable:
            manager.integer(int(value)) if value.isdigit()
            else manager.rational(stormpy.Rational(Fraction(value)))
        for name, value in (pair.split("=") for pair in constants.split(","))
    }
    model = stormpy.build_model(description.define_undefined_constants(definitions))
    result = stormpy.model_checking(model, stormpy.parse_properties(prop)[0],
                                    environment=storm_environment())
    return result.get_value(model.initial_states[0])


@pytest.mark.parametrize("path, constants, label, k", [
    (DELIVERY, "N=3,p=0.7", "goal", 8), (DELIVERY, "N=2,p=0.5", "done", 9),
    (COUNTER, "K=3", "goal", 6),
])
def test_solve_on_prism_and_jani_equals_storm(capsys, path, constants, label, k):
    flag = "--jani" if path.endswith(".jani") else "--prism"
    values = {}
    for optimum in ("max", "min"):
        status, out, err = run(["solve", flag, path, "--constants", constants, "--spec",
                                f"F[0,{k}] {label} > 0.5", "--json",
                                *(["--min"] if optimum == "min" else [])], capsys)
        assert status == 0, err
        result = json.loads(out)
        assert result["initial"] == 0  # the model's initial state, without --init
        values[optimum] = result["probability"]
        expected = storm_value(path, constants, f'P{optimum}=? [F<={k} "{label}"]')
        assert abs(values[optimum] - expected) <= 1e-9
    assert 0 <= values["min"] < values["max"] < 1


def test_init_picks_another_state_of_a_prism_model(capsys):
    status, out, err = run(["solve", "--prism", GRID, "--spec", "F[0,6] G[0,1] goal > 0.5",
                            "--json"], capsys)
    from_model = json.loads(out)["probability"]
    status, out, err = run(["solve", "--grid", "6x6", "--init", "1.5,1.5", "--spec", CASE_1,
                            "--json"], capsys)
    assert abs(json.loads(out)["probability"] - from_model) <= 1e-12
    # a state index of the PRISM model: a goal cell, where staying is certain
    from stlverify.mdp.prism import load_prism

    mdp = load_prism(GRID)
    goal = int(next(s for s in range(mdp.n_states) if mdp.signal["goal"][s]))
    status, out, err = run(["solve", "--prism", GRID, "--init", goal, "--spec",
                            "F[0,6] G[0,1] goal > 0.5", "--json"], capsys)
    assert status == 0, err
    assert json.loads(out)["probability"] == 1.0  # staying in the goal cell satisfies it


def test_every_model_subcommand_takes_prism(capsys, tmp_path):
    # the PRISM grid and GridWorld give each subcommand's exact numbers alike
    on_cells = "F[0,6] G[0,1] ((col+0.5)>4 & (row+0.5)>4)"
    prism = ["--prism", GRID, "--spec", on_cells, "--json"]
    grid = ["--grid", "6x6", "--init", "1.5,1.5", "--spec", CASE_1, "--json"]
    for command, extra, key in (
        ("learn", ["--episodes", "20", "--beta", "5", "--seed", "0", "--rollouts", "20"],
         "pmax"),
        ("bound", ["--beta", "5"], "pr_optimal"),
        ("export", ["--format", "drn", "--out", tmp_path / "x.drn"], "states"),
        ("certify", ["--samples", "50", "--delta", "0.1", "--seed", "0"], "pmax_exact"),
        ("test", ["--threshold", "0.5", "--seed", "0", "--max-samples", "50"],
         "policy_exact"),
    ):
        status, out, err = run([command, *prism, *extra], capsys)
        assert status == 0, (command, err)
        ours = json.loads(out)
        status, out, err = run([command, *grid, *extra], capsys)
        theirs = json.loads(out)
        assert ours[key] == pytest.approx(theirs[key], abs=1e-12), command
        assert ours["initial"] == 0 and theirs["initial"] == 7


def test_learn_and_bound_take_a_prism_model_with_disabled_actions(capsys):
    common = ["--prism", DELIVERY, "--constants", "N=2,p=0.5", "--spec",
              "F[0,6] G[0,0] goal > 0.5", "--json"]
    status, out, err = run(["learn", *common, "--episodes", "5000", "--beta", "5", "--seed",
                            "0", "--rollouts", "20", "--learning-rate", "0.1", "--epsilon",
                            "0.3", "--reward", "count"], capsys)
    assert status == 0, err
    learned = json.loads(out)
    pmax = storm_value(DELIVERY, "N=2,p=0.5", 'Pmax=? [F<=6 "goal"]')
    assert abs(learned["pmax"] - pmax) <= 1e-9
    status, out, err = run(["bound", *common, "--beta", "5"], capsys)
    assert status == 0, err
    bound = json.loads(out)
    assert abs(bound["pr_optimal"] - pmax) <= 1e-9
    # Theorem 1's gap log(T − τ + 2)/β with T = 6, τ = 1; it holds on this instance
    assert bound["gap"] == pytest.approx(math.log(7) / 5, abs=1e-12)
    assert bound["pr_lse_max"] <= pmax + 1e-12 and bound["holds"]
    assert bound["pr_lse_min"] >= pmax - math.log(7) / 5 - 1e-12
    # the learned policy, judged exactly, is near the optimum: 0.7468 against 0.8048 with this
    # seed (a policy that learned nothing gets 0.107 or 0.487)
    assert pmax - 0.1 <= learned["pr_exact"] <= pmax + 1e-12


def test_export_policy_then_evaluate_and_storm(capsys, tmp_path):
    from stlverify.storm import check_drn

    for spec in ("F[0,8] goal > 0.5", "F[0,8] G[0,0] goal > 0.5"):
        model = ["--prism", DELIVERY, "--constants", "N=3,p=0.7", "--spec", spec]
        policy, drn = tmp_path / "policy.json", tmp_path / "induced.drn"
        status, out, err = run(["export", *model, "--policy", policy, "--format", "drn",
                                "--out", drn, "--json"], capsys)
        assert status == 0, err
        exported = json.loads(out)
        assert exported["policy_entries"] > 10
        status, out, err = run(["evaluate", *model, "--policy", policy, "--json"], capsys)
        assert status == 0, err
        evaluated = json.loads(out)["probability"]
        storm = check_drn(drn, 'P=? [F "accept"]').value
        pmax = storm_value(DELIVERY, "N=3,p=0.7", 'Pmax=? [F<=8 "goal"]')
        assert abs(storm - pmax) <= 1e-9
        assert abs(evaluated - pmax) <= 1e-9
        assert abs(exported["probability"] - pmax) <= 1e-9


def test_export_policy_alone_writes_only_the_policy(capsys, tmp_path):
    status, out, err = run(["export", "--grid", "6x6", "--init", "1.5,1.5", "--spec", CASE_1,
                            "--policy", tmp_path / "p.json"], capsys)
    assert status == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]
    assert "93 entries" in out


def test_certify_a_policy_file(capsys, tmp_path):
    model = ["--grid", "6x6", "--init", "1.5,1.5", "--spec", CASE_1]
    run(["export", *model, "--policy", tmp_path / "p.json"], capsys)
    status, out, err = run(["evaluate", *model, "--policy", tmp_path / "p.json", "--json"],
                           capsys)
    exact = json.loads(out)["probability"]
    status, out, err = run(["certify", *model, "--policy", tmp_path / "p.json", "--samples",
                            "5000", "--delta", "0.05", "--seed", "1", "--support", "declared",
                            "--json"], capsys)
    assert status == 0, err
    result = json.loads(out)
    assert result["policy"].endswith("p.json")
    assert result["policy_exact"] == pytest.approx(exact, abs=1e-12)
    # a certified lower bound, and an informative one with the grid's successor sets
    # declared: 0.99962 against 0.99989 measured
    assert result["policy_exact"] - 0.01 <= result["policy_lower"] <= result["policy_exact"]
    assert result["gap"] == pytest.approx(result["upper"] - result["policy_lower"], abs=1e-15)
    # the optimal policy is certified no higher than the optimum's certified lower bound
    assert result["policy_lower"] <= result["lower"] + 1e-12


def test_certify_refuses_a_general_formulas_policy(capsys, tmp_path):
    model = ["--grid", "6x6", "--init", "0", "--spec", "!F[0,3] x>4"]
    run(["export", *model, "--policy", tmp_path / "p.json"], capsys)
    refused(run(["certify", *model, "--policy", tmp_path / "p.json", "--samples", "10",
                 "--delta", "0.1", "--seed", "0"], capsys),
            r"--policy: certify takes a policy of the exact monitor or the flags")


@pytest.fixture
def bad_models(tmp_path):
    files = {}
    files["syntax"] = tmp_path / "syntax.prism"
    files["syntax"].write_text("mdp\nmodule m\n  x : [0..1] init 0;\n  [a] true -> true\n"
                               "endmodule\n")
    files["ctmc"] = tmp_path / "rates.prism"
    files["ctmc"].write_text("ctmc\nmodule m\n  x : [0..1] init 0;\n  [] x=0 -> 2.5 : (x'=1);\n"
                             "endmodule\n")
    files["clash"] = tmp_path / "clash.prism"
    files["clash"].write_text("mdp\nmodule m\n  x : [0..1] init 0;\n  [a] true -> (x'=1-x);\n"
                              "endmodule\nlabel \"x\" = x=1;\n")
    files["jani"] = tmp_path / "broken.jani"
    files["jani"].write_text('{"jani-version": 1, "type": "mdp"}')
    files["policy"] = tmp_path / "policy.json"
    files["policy"].write_text('{"format": "stlverify-policy", "version": 1, "memory": "tau"}')
    return files


def test_every_malformed_model_exits_2_with_one_line(capsys, bad_models):
    spec = ["--spec", "F[0,3] x > 0.5"]
    cases = [
        (["--prism", bad_models["syntax"]], r"syntax\.prism: Parsing error at 5:1"),
        (["--prism", DELIVERY], (r"undefined constants N \(int\), p \(double\): give them a "
                                 r"value \(constants= in Python, --constants NAME=VALUE")),
        (["--prism", DELIVERY, "--constants", "N=3"], r"undefined constant p \(double\)"),
        (["--prism", DELIVERY, "--constants", "N=3,p=0.5,M=1"], r"unknown constant 'M'"),
        (["--prism", DELIVERY, "--constants", "N"], r"constants: expected NAME=VALUE"),
        (["--prism", bad_models["ctmc"]], r"unsupported model type: a CTMC"),
        (["--prism", bad_models["clash"]], r"label 'x' has the name of a variable"),
        (["--jani", bad_models["jani"]], r"broken\.jani: "),
        (["--grid", "6x6", "--constants", "N=3"], r"--constants needs --prism or --jani"),
        (["--prism", MODELS / "missing.prism"], r"cannot read PRISM file"),
    ]
    for model, pattern in cases:
        refused(run(["solve", *spec, *model], capsys), pattern)


def test_a_bad_policy_file_exits_2_with_one_line(capsys, bad_models, tmp_path):
    model = ["--grid", "6x6", "--init", "7", "--spec", CASE_1]
    refused(run(["evaluate", *model, "--policy", bad_models["policy"]], capsys),
            r"policy\.json: memory: expected 'exact', 'automaton' or 'flags', got 'tau'")
    refused(run(["evaluate", *model, "--policy", tmp_path / "none.json"], capsys),
            r"cannot read policy file")
    run(["export", *model, "--policy", tmp_path / "p.json"], capsys)
    refused(run(["evaluate", "--grid", "6x6", "--init", "8", "--spec", CASE_1, "--policy",
                 tmp_path / "p.json"], capsys), r"written for initial state 7, not 8")
    refused(run(["export", *model, "--policy", tmp_path / "q.json", "--format", "prism",
                 "--out", tmp_path / "q"], capsys), r"--format prism: the induced DTMC")
    refused(run(["export", *model, "--format", "drn"], capsys),
            r"--format and --out go together")
    refused(run(["export", *model], capsys), r"expected --format and --out, or --policy")


def test_certify_a_prism_policy_file(capsys, tmp_path):
    model = ["--prism", DELIVERY, "--constants", "N=3,p=0.7", "--spec",
             "F[0,8] G[0,0] goal > 0.5"]
    status, _, err = run(["export", *model, "--policy", tmp_path / "p.json"], capsys)
    assert status == 0, err
    status, out, err = run(["certify", *model, "--policy", tmp_path / "p.json", "--samples",
                            "20000", "--delta", "0.05", "--seed", "0", "--support", "declared",
                            "--json"], capsys)
    assert status == 0, err
    result = json.loads(out)
    pmax = storm_value(DELIVERY, "N=3,p=0.7", 'Pmax=? [F<=8 "goal"]')
    assert abs(result["policy_exact"] - pmax) <= 1e-9  # the exported policy is optimal
    assert abs(result["pmax_exact"] - pmax) <= 1e-9
    assert result["policy_lower"] <= result["policy_exact"] <= result["upper"]
    # and informative from below at 20,000 samples with the model's successor sets declared:
    # 0.9043 against 0.9169 measured (0.8787 under the default, --support all)
    assert result["policy_lower"] >= result["policy_exact"] - 0.03


def test_learn_writes_its_policy_for_evaluate_and_certify(capsys, tmp_path):
    model = ["--grid", "6x6", "--init", "1.5,1.5", "--spec",
             "F[0,6] (G[0,2] (x>3) & F[1,2] (y>3))"]
    status, out, err = run(["learn", *model, "--episodes", "3000", "--beta", "50", "--seed",
                            "1", "--policy", tmp_path / "learned.json", "--json"], capsys)
    assert status == 0, err
    learned = json.loads(out)
    status, out, err = run(["evaluate", *model, "--policy", tmp_path / "learned.json",
                            "--json"], capsys)
    assert status == 0, err
    assert json.loads(out)["probability"] == pytest.approx(learned["pr_exact"], abs=1e-12)
    assert json.loads(out)["memory"] == "flags"
    status, out, err = run(["certify", *model, "--policy", tmp_path / "learned.json",
                            "--samples", "5000", "--delta", "0.05", "--seed", "0", "--support",
                            "declared", "--json"], capsys)
    assert status == 0, err
    certified = json.loads(out)
    assert certified["policy_exact"] == pytest.approx(learned["pr_exact"], abs=1e-12)
    assert certified["policy_lower"] <= certified["policy_exact"] < certified["pmax_exact"]
    # informative from below with the successor sets declared: 0.817 against 0.876 measured
    # at 5000 samples
    assert certified["policy_lower"] >= certified["policy_exact"] - 0.1
    refused(run(["learn", *model, "--episodes", "10", "--beta", "50", "--seed", "1",
                 "--on", "tau", "--policy", tmp_path / "tau.json"], capsys),
            r"--policy: a tau-MDP policy reads whole histories")


def test_the_unrolled_export_of_a_prism_model_is_storms_own_answer(capsys, tmp_path):
    # two ways through Storm: the PRISM file's F<=8, and the exported product's F "accept"
    from stlverify.storm import check_drn

    status, out, err = run(["export", "--prism", DELIVERY, "--constants", "N=3,p=0.7",
                            "--spec", "F[0,8] goal > 0.5", "--format", "drn", "--out",
                            tmp_path / "u.drn", "--json"], capsys)
    assert status == 0, err
    for optimum in ("max", "min"):
        exported = check_drn(tmp_path / "u.drn", f'P{optimum}=? [F "accept"]').value
        direct = storm_value(DELIVERY, "N=3,p=0.7", f'P{optimum}=? [F<=8 "goal"]')
        assert abs(exported - direct) <= 1e-9
