"""The model's language on the command line: labels, quoted labels, Boolean variables and
equality in --spec, and Storm's step-bounded properties in --property, on PRISM models.

Every probability is Storm's own answer to the property as a Storm user writes it
(:func:`conftest.storm_value`: Storm's parser, builder and model checker on the PRISM file);
stlverify solves the STL on the model it reads through ``--prism``. The refusals need no
model: a property is read before the model is.
"""

import json
import re
from pathlib import Path

import pytest
from conftest import Tally, brute_force_optimum, extra, storm_value
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.cli import main
from stlverify.stl.parse import parse
from stlverify.stl.storm_property import parse_property

MODELS = Path(__file__).resolve().parent / "models"
DELIVERY = MODELS / "delivery.prism"
ELECTION = MODELS / "election.prism"
TALLY = Tally()


def run(argv, capsys):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def solved(capsys, *argv):
    """``stlverify solve ... --json`` on `argv`: the JSON result."""
    status, out, err = run(["solve", *argv, "--json"], capsys)
    assert status == 0, err
    return json.loads(out)


def refused(outcome, pattern):
    status, out, err = outcome
    assert status == 2, err
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(pattern, err), err


@pytest.fixture(scope="module")
def storm():
    """stormpy, which --prism and the reference both need."""
    return extra("stormpy")


@pytest.fixture(scope="module")
def election_with_k(storm, tmp_path_factory):
    """election.prism with its constant K left undefined, so that --constants K=... sets it."""
    text = ELECTION.read_text(encoding="utf-8")
    assert "const int K = 3;" in text
    path = tmp_path_factory.mktemp("models") / "election_k.prism"
    path.write_text(text.replace("const int K = 3;", "const int K;"), encoding="utf-8")
    return path


# -- the model's atoms in --spec: Done-when 1 --------------------------------------------------


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(2, 4), p=st.sampled_from([0.3, 0.5, 0.6, 0.85]), k=st.integers(0, 12),
       data=st.data())
def test_labels_and_equality_in_spec_equal_storm(storm, capsys, n, p, k, data):
    c = data.draw(st.integers(0, n), label="pos")
    constants = ("--constants", f"N={n},p={p}")
    model = ("--prism", DELIVERY, *constants)
    values = {"N": n, "p": p}
    label = storm_value(DELIVERY, f'Pmax=? [F<={k} "goal"]', values)
    for spec in (f"F[0,{k}] goal", f'F[0,{k}] "goal"'):
        result = solved(capsys, *model, "--spec", spec)
        assert result["probability"] == pytest.approx(label, abs=1e-9)
        assert result["spec"] == f"F[0,{k}] goal"
    equal = storm_value(DELIVERY, f"Pmax=? [F<={k} pos={c}]", values)
    for spec in (f"F[0,{k}] (pos = {c})", f"F[0,{k}] pos == {c}"):
        result = solved(capsys, *model, "--spec", spec)
        assert result["probability"] == pytest.approx(equal, abs=1e-9)
    boolean = storm_value(DELIVERY, f"Pmax=? [F<={k} delivered & !carrying]", values)
    result = solved(capsys, *model, "--spec", f"F[0,{k}] (delivered & !carrying)")
    assert result["probability"] == pytest.approx(boolean, abs=1e-9)
    TALLY.steer("atoms", 0.01 < label < 0.99 and 0.01 < equal < 0.99,
                data.draw(st.booleans(), label="keep a trivial draw"))


# -- --property: Done-when 1 --------------------------------------------------------------------

#: Path formulas over election.prism; {a} <= {k} are steps, {c} a value of votes (<= K).
PATHS = [
    'F<={k} "elected"',
    "F<={k} votes={c} & !crashed",
    "F[{a},{k}] votes={c} & !crashed",
    'F[{a},{k}] crashed & !"elected"',
    '!crashed U<={k} "elected"',
    "votes<K U<={k} crashed",
    "votes!={c} U[{a},{k}] crashed",
    '!"stalled" U[{a},{k}] "elected"',
    "F<={k} crashed=false & votes={c}",
]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(template=st.sampled_from(PATHS), direction=st.sampled_from(["max", "min"]),
       big_k=st.integers(1, 4), k=st.integers(0, 9), data=st.data())
def test_property_equals_storm(capsys, election_with_k, template, direction, big_k, k, data):
    a = data.draw(st.integers(0, k), label="a")
    c = data.draw(st.integers(0, big_k), label="c")
    text = f"P{direction}=? [{template.format(a=a, k=k, c=c)}]"
    result = solved(capsys, "--prism", election_with_k, "--constants", f"K={big_k}",
                    "--property", text)
    expected = storm_value(election_with_k, text, {"K": big_k})
    assert result["probability"] == pytest.approx(expected, abs=1e-9)
    assert result["optimum"] == direction
    # the printed spec is the STL solved: it reads back to the property's translation
    assert parse(result["spec"]) == parse_property(text, {"K": big_k})[0]
    TALLY.steer("property", 0.01 < expected < 0.99,
                data.draw(st.booleans(), label="keep a trivial draw"))


@pytest.mark.parametrize(("phi", "negation"), [
    ("!crashed", "crashed"),
    ('votes<2 | "elected"', 'votes>=2 & !"elected"'),
    ("votes!=1", "votes=1"),
])
@pytest.mark.parametrize("k", [2, 5])
def test_bounded_always_is_one_minus_storms_eventually(storm, capsys, phi, negation, k):
    # Storm has no G<=k; PRISM's G<=k phi is !(F<=k !phi): Pmax [G] = 1 - Pmin [F !phi]
    for direction, dual in (("max", "min"), ("min", "max")):
        result = solved(capsys, "--prism", ELECTION, "--property",
                        f"P{direction}=? [G<={k} {phi}]")
        expected = 1 - storm_value(ELECTION, f"P{dual}=? [F<={k} {negation}]")
        assert result["probability"] == pytest.approx(expected, abs=1e-9)
        assert result["spec"].startswith(f"G[0,{k}] ")
    assert 0.01 < expected < 0.99


def test_the_text_output_prints_the_stl_solved(storm, capsys):
    status, out, err = run(["solve", "--prism", ELECTION, "--property",
                            'Pmin=? [!"stalled" U<=6 "elected"]'], capsys)
    assert status == 0, err
    assert out.startswith("min Pr[!stalled U[0,6] elected] = ")
    value = float(out.split(" = ")[1].split()[0])
    assert value == pytest.approx(storm_value(ELECTION, 'Pmin=? [!"stalled" U<=6 "elected"]'),
                                  abs=1e-9)


def test_export_writes_the_propertys_direction(storm, capsys, tmp_path):
    out = tmp_path / "product.drn"
    status, text, err = run(["export", "--prism", ELECTION, "--property",
                             'Pmin=? [F<=4 "elected"]', "--format", "drn", "--out", out,
                             "--json"], capsys)
    assert status == 0, err
    result = json.loads(text)
    assert (result["spec"], result["property"]) == ("F[0,4] elected", 'Pmin=? [F "accept"]')


# -- every command -------------------------------------------------------------------------------

#: In the paper's fragment, so that certify, test and bound take it too.
FRAGMENT = "F<=4 G<=1 votes=2 & !crashed"
FRAGMENT_STL = "F[0,4] G[0,1] (votes == 2 & !crashed)"


def test_every_command_takes_a_property_on_a_prism_model(storm, capsys, tmp_path):
    # Storm has no G<=k (and no nested path formula): the reference is the expectimax over
    # every history, judged by STL semantics (conftest.brute_force_optimum)
    from stlverify.mdp.prism import load_prism

    mdp = load_prism(ELECTION)
    best = brute_force_optimum(mdp, FRAGMENT_STL)
    worst = brute_force_optimum(mdp, FRAGMENT_STL, best=min)
    assert 0 < worst < best < 1
    model = ["--prism", ELECTION]
    for direction, value in (("max", best), ("min", worst)):
        prop = ["--property", f"P{direction}=? [{FRAGMENT}]"]
        policy = tmp_path / f"{direction}.json"
        status, out, err = run(["export", *model, *prop, "--policy", policy, "--json"], capsys)
        assert status == 0, err
        exported = json.loads(out)
        assert (exported["spec"], exported["optimum"]) == (FRAGMENT_STL, direction)
        assert exported["probability"] == pytest.approx(value, abs=1e-9)
        status, out, err = run(["evaluate", *model, *prop, "--policy", policy, "--json"], capsys)
        assert status == 0, err
        assert json.loads(out)["probability"] == pytest.approx(value, abs=1e-9)
    prop = ["--property", f"Pmax=? [{FRAGMENT}]"]
    runs = {
        "learn": ["--episodes", "500", "--seed", "0", "--beta", "5"],
        "certify": ["--samples", "200", "--delta", "0.05", "--seed", "0"],
        "test": ["--threshold", "0.5", "--seed", "0"],
        "bound": ["--beta", "5"],
    }
    results = {}
    for command, flags in runs.items():
        status, out, err = run([command, *model, *prop, *flags, "--json"], capsys)
        assert status == 0, (command, err)
        results[command] = json.loads(out)
        assert results[command]["spec"] == FRAGMENT_STL
    assert results["learn"]["pmax"] == pytest.approx(best, abs=1e-9)
    assert results["certify"]["lower"] <= best + 1e-9 <= results["certify"]["upper"] + 2e-9
    assert results["certify"]["pmax_exact"] == pytest.approx(best, abs=1e-9)
    assert results["test"]["policy_exact"] == pytest.approx(best, abs=1e-9)
    assert results["bound"]["pr_optimal"] == pytest.approx(best, abs=1e-9)


def test_monitor_reads_csv_columns_as_boolean_signals(capsys, tmp_path):
    trace = tmp_path / "trace.csv"
    trace.write_text("time,elected,votes\n0,0,0\n1,0,2\n2,1,2\n3,1,3\n", encoding="utf-8")
    status, out, err = run(["monitor", "--signal", trace, "--spec",
                            'F[0,2] "elected" & G[0,1] !elected & F[0,1] (votes = 2)', "--json"],
                           capsys)
    assert status == 0, err
    result = json.loads(out)
    # by hand: t = 0: F[0,2] elected 0.5, G[0,1] !elected 0.5, F[0,1] votes = 2: max(-2, 0) = 0
    # t = 1: 0.5, min(0.5, -0.5) = -0.5, max(0, 0) = 0
    assert result["robustness_trace"] == [0.0, -0.5]
    assert result["satisfied_trace"] == [True, False]
    trace.write_text("elected\n0\n2\n", encoding="utf-8")
    refused(run(["monitor", "--signal", trace, "--spec", "F[0,1] elected"], capsys),
            r"'elected' is read as a Boolean atom.*at sample \(or model state\) 1 it is 2; "
            r"compare it explicitly instead, e\.g\. elected > 0\.5 or elected = 2")


# -- refusals: Done-when 3 ----------------------------------------------------------------------

REFUSED = [
    ('Pmax=? [F "goal"]', r"unbounded 'F'.*give a step bound, e\.g\. F<=10"),
    ('Pmax=? [G "goal"]', r"unbounded 'G'"),
    ('Pmax=? ["a" U "goal"]', r"unbounded 'U'"),
    ('Pmax=? [F>=3 "goal"]', r"a lower bound alone leaves 'F' unbounded"),
    ('Pmax=? [F<=3 G "a"]', r"unbounded 'G'"),
    ('R=? [F "goal"]', r"reward properties \(R\)"),
    ('Rmin=? [F<=3 "goal"]', r"reward properties \(R\)"),
    ('R{"steps"}max=? [F "goal"]', r"reward properties \(R\)"),
    ('Pmax=? [F<=3 P>0.5 [F<=2 "goal"]]', r"nested P operator"),
    ('Pmax=? [F<=3 Pmax=? [F<=2 "goal"]]', r"nested Pmax operator"),
    ('multi(Pmax=? [F<=2 "a"], Pmax=? [F<=2 "b"])', r"multi-objective queries"),
    ('S=? ["goal"]', r"steady-state properties \(S\)"),
    ('LRA=? ["goal"]', r"long-run average properties \(LRA\)"),
    ('LRAmax=? ["goal"]', r"long-run average properties \(LRA\)"),
    ('filter(max, Pmax=? [F<=2 "goal"])', r"filter\(\.\.\.\) is not supported"),
    ('T=? [F "goal"]', r"expected-time properties"),
    ('P>=0.5 [F<=2 "goal"]', r"threshold query"),
    ('P=? [F<=2 "goal"]', r"write Pmax=\? or Pmin=\?"),
    ('Pmax=? [F{"steps"}<=2 "goal"]', r"reward-bounded"),
    ('Pmax=? [F<=2.5 "goal"]', r"whole number of steps"),
]


@pytest.mark.parametrize(("text", "reason"), REFUSED)
def test_refused_properties_exit_2_with_one_line_naming_the_reason(capsys, text, reason):
    refused(run(["solve", "--grid", "4x4", "--init", "0", "--property", text], capsys), reason)


COMMANDS = {
    "solve": [],
    "export": ["--format", "drn", "--out", "unused.drn"],
    "evaluate": ["--agent", "unused:agent"],
    "certify": ["--samples", "10", "--delta", "0.1", "--seed", "1"],
    "test": ["--threshold", "0.5", "--seed", "1"],
    "learn": ["--episodes", "10", "--seed", "1"],
    "bound": ["--beta", "1"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize(("text", "reason"), [REFUSED[0], REFUSED[5], REFUSED[8]])
def test_every_command_refuses_them_alike(capsys, tmp_path, monkeypatch, command, text, reason):
    monkeypatch.chdir(tmp_path)
    refused(run([command, "--grid", "4x4", "--init", "0", "--property", text,
                 *COMMANDS[command]], capsys), reason)
    assert not (tmp_path / "unused.drn").exists()


def test_the_direction_a_command_cannot_compute_is_refused(capsys):
    grid = ["--grid", "4x4", "--init", "0"]
    refused(run(["learn", *grid, "--property", "Pmin=? [F<=3 x>1]", "--episodes", "5",
                 "--seed", "1"], capsys), r"--property: this command computes Pmax=\?, got Pmin")
    refused(run(["solve", *grid, "--property", "Pmax=? [F<=3 x>1]", "--min"], capsys),
            r"--min contradicts the Pmax=\? of --property")
    refused(run(["solve", *grid, "--property", "Pmax=? [F<=3 x>1]", "--spec", "F[0,3] x>1"],
                capsys), r"--spec: not allowed with argument --property")


def test_a_property_given_as_spec_names_property(capsys):
    refused(run(["solve", "--grid", "4x4", "--init", "0", "--spec", 'Pmax=? [F<=3 "goal"]'],
                capsys), r"a Storm/PRISM property, not an STL formula: pass it as a property "
                         r"\(--property")


def test_property_draws_were_mostly_non_trivial(request):
    TALLY.assert_ran(request, {"atoms": test_labels_and_equality_in_spec_equal_storm,
                               "property": test_property_equals_storm}, least=10)
