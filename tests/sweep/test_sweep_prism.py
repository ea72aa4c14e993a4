"""``stlverify sweep --prism``: sweeps on PRISM programs built by Storm in each worker.

The chain of tests/sweep/test_sweep_models.py written as a PRISM program whose probability of
a step to the right is the constant ``p``: with ``p = 0.8`` its optimum is the hand-computed
one, and each run's numbers are those of the learner's own API on the model Storm builds.
"""

import hashlib
import json

import numpy as np
import pytest
from conftest import extra

from stlverify.cli import main
from stlverify.errors import SweepError
from stlverify.learn import Constant, Linear, q_learning
from stlverify.mdp.prism import load_prism
from stlverify.product import FlagMDP, TauMDP
from stlverify.solve import satisfaction_probability
from stlverify.sweep import Run, load_results, plan

extra("stormpy")

CHAIN = """
mdp
const double p;
module chain
  x : [-1..2] init 0;
  [go] x=0 -> p : (x'=1) + 1-p : (x'=0);
  [jump] x=0 -> 0.5 : (x'=2) + 0.5 : (x'=-1);
  [go] x=1 -> 0.7 : (x'=2) + 0.3 : (x'=1);
  [jump] x=1 -> true;
  [go] x=2 | x=-1 -> true;
  [jump] x=2 | x=-1 -> true;
endmodule
"""
SPEC = "F[0,3] G[0,0] (x > 1.5)"


def pmax_by_hand(p):
    # go first; from 1 with two steps left go (0.7 + 0.3 · 0.7 = 0.91); from 0 with two steps
    # left the better of go-then-jump (p · 0.7 + (1 - p) · 0.5) and jump (0.5)
    return p * 0.91 + (1 - p) * max(p * 0.7 + (1 - p) * 0.5, 0.5)


def learned_directly(path, constants, memory, seed, episodes, initial):
    """The learner's own API on the model Storm builds, none of the sweep's code."""
    mdp = load_prism(path, constants)
    product = (FlagMDP if memory == "fmdp" else TauMDP)(mdp, SPEC)
    learned = q_learning(product, episodes, 50.0, 0.9999, Constant(0.1), Linear(1.0, 0.05),
                         seed, initial=initial, progress=False)
    q = np.ascontiguousarray(learned.q, dtype=np.float64)
    return {
        "pr_exact": satisfaction_probability(mdp, SPEC, learned.policy, initial),
        "q_digest": hashlib.sha256(q.tobytes()).hexdigest()[:16],
        "updates": learned.updates,
    }


def sweep(path, tmp_path, *flags):
    argv = ["sweep", "--prism", str(path), "--spec", SPEC, "--runs", "2", "--episodes", "200",
            "--executor", "serial", "--out", str(tmp_path / "out"), "--json", "--no-progress",
            *flags]
    return main(argv)


def test_sweep_prism_learns_on_the_program_and_judges_exactly(tmp_path, capsys):
    path = tmp_path / "chain.prism"
    path.write_text(CHAIN)
    assert sweep(path, tmp_path, "--constants", "p=0.8") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 4 and out["model"] == str(path)
    results = load_results(tmp_path / "out.csv")
    assert results == load_results(tmp_path / "out.json") and len(results) == 4
    initial = load_prism(path, "p=0.8").initial
    for result in results:
        assert result.run.model_format == "prism" and result.run.constants == "p=0.8"
        assert result.pmax == pytest.approx(pmax_by_hand(0.8), abs=1e-12)
        expected = learned_directly(path, "p=0.8", result.run.memory, result.run.seed, 200,
                                    initial)
        assert {name: getattr(result, name) for name in expected} == expected
    # resumed from the journal: nothing is redone, the same results come back
    before = (tmp_path / "out.jsonl").read_text()
    assert sweep(path, tmp_path, "--constants", "p=0.8") == 0
    capsys.readouterr()
    assert (tmp_path / "out.jsonl").read_text() == before


def test_the_constants_are_part_of_the_run(tmp_path):
    path = tmp_path / "chain.prism"
    path.write_text(CHAIN)
    common = dict(spec=SPEC, model=path, model_format="prism", initial=0, seed=[0],
                  episodes=100, memory="fmdp")
    first = plan(**common, constants=" p = 0.8 ,")[0]
    again = plan(**common, constants="p=0.8")[0]
    other = plan(**common, constants="p=0.6")[0]
    assert first.constants == "p=0.8" and first.key == again.key != other.key
    assert Run.from_dict(json.loads(json.dumps(first.as_dict()))) == first
    # a JSON model's run has the record it always had
    assert "model_format" not in plan(spec="F[0,2] G[0,0] x > 4", initial=0, seed=[0],
                                      episodes=10)[0].as_dict()


@pytest.mark.parametrize("constants, message", [
    ("q=0.8", "unknown constant 'q'"),
    ("p=nan", "p: expected a number"),
    (None, "undefined constant p"),
])
def test_bad_constants_are_refused_in_one_line(tmp_path, capsys, constants, message):
    path = tmp_path / "chain.prism"
    path.write_text(CHAIN)
    flags = () if constants is None else ("--constants", constants)
    assert sweep(path, tmp_path, *flags) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1 and message in err, err


def test_constants_need_a_prism_or_jani_model(tmp_path, capsys):
    with pytest.raises(SweepError, match="constants: only a PRISM or JANI model"):
        Run(spec=SPEC, initial=0, memory="fmdp", episodes=10, seed=0, constants="p=0.8")
    status = main(["sweep", "--spec", "F[0,2] G[0,0] x > 4", "--constants", "p=0.8", "--runs", "1",
                   "--episodes", "10", "--no-progress"])
    err = capsys.readouterr().err
    assert status == 2 and "--constants needs --prism or --jani" in err
