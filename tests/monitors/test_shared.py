"""``CompiledMonitor.shared`` and ``compile_ahead``: a monitor built once is the one a product
takes, only where it is the monitor the product would build, and only within its budget."""

from __future__ import annotations

import numpy as np
import pytest

from stlverify.errors import SizeError
from stlverify.mdp.model import MDP
from stlverify.monitors.compiled import CompiledMonitor
from stlverify.product.automaton import AutomatonProduct, compile_ahead

SPEC = "F[0,5] G[0,2] g > 0.5 | G[0,6] g > 0.5"


def chain(g: list[float]) -> MDP:
    S = len(g)
    P = np.zeros((S, S))
    P[np.arange(S), (np.arange(S) + 1) % S] = 1.0
    return MDP([P], {"g": np.array(g)}, initial=0)


def same_tables(a: CompiledMonitor, b: CompiledMonitor) -> bool:
    return (a.n_states == b.n_states and np.array_equal(a.next_state, b.next_state)
            and np.array_equal(a.verdict, b.verdict) and a.layer_sizes == b.layer_sizes)


def test_a_product_takes_the_monitor_built_ahead_where_the_model_has_every_letter():
    compile_ahead(SPEC)
    ahead = CompiledMonitor.shared(SPEC)
    both = AutomatonProduct(chain([0, 1, 1, 0]), SPEC)
    assert both.monitor is ahead
    assert same_tables(ahead, CompiledMonitor(SPEC, [[False], [True]]))
    # g never holds: one letter, a monitor of its own, as the constructor builds it
    never = AutomatonProduct(chain([0, 0, 0]), SPEC)
    assert never.monitor is not ahead
    assert same_tables(never.monitor, CompiledMonitor(SPEC, [[False]]))
    assert never.monitor.n_states < ahead.n_states


def test_a_shared_monitor_keeps_to_the_budget_it_is_asked_under():
    spec = "G[0,40] (g > 0.5 -> F[0,6] h > 0.5)"
    built = CompiledMonitor.shared(spec)
    with pytest.raises(SizeError):
        CompiledMonitor(spec, memory_budget=20_000)
    with pytest.raises(SizeError):
        CompiledMonitor.shared(spec, memory_budget=20_000)
    with pytest.raises(SizeError):
        CompiledMonitor.shared(spec, max_states=built.n_residuals - 1)
    assert CompiledMonitor.shared(spec) is built


def test_formulas_of_the_fragment_and_of_several_atoms_are_not_built_ahead():
    from stlverify.monitors import compiled

    compiled._shared.clear()
    compile_ahead("F[0,4] G[0,2] g > 0.5")  # the paper's fragment: its counter monitor
    compile_ahead("g > 0.5 U[0,4] h > 0.5")  # two atoms: a letter is often missing
    assert not compiled._shared
    compile_ahead("F[0,4] g > 0.5")
    assert len(compiled._shared) == 1


def test_a_large_monitor_is_not_kept(monkeypatch):
    from stlverify.monitors import compiled

    spec = "G[0,30] (g > 0.5 -> F[0,5] h > 0.5)"
    monkeypatch.setattr(compiled, "SHARED_BYTES", 1)  # every monitor is "large"
    first = CompiledMonitor.shared(spec)
    assert CompiledMonitor.shared(spec) is not first
    assert same_tables(CompiledMonitor.shared(spec), first)
