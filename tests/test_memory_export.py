"""Exports stream their text: the same files whatever the chunk, and memory bounded by a chunk.

The exporters write a chunk of states at a time (:data:`stlverify.mdp.io.EXPORT_CHUNK_ENTRIES`
transitions); the first tests check that the files do not depend on where the chunks fall (one
chunk per state versus one chunk for the whole model) and read back as the model. The last
ones measure the export's peak with tracemalloc against :func:`stlverify.mdp.io.export_bytes`,
run under a budget a few per cent above the estimate, and check that a budget just below it is
refused before anything is written.
"""

import tracemalloc

import numpy as np
import pytest

from stlverify.budget import model_bytes
from stlverify.errors import SizeError
from stlverify.mdp import io
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.io import export_bytes, export_drn, export_prism, read_drn
from stlverify.mdp.model import MDP
from stlverify.solve.unrolled import unrolled_product


@pytest.fixture(scope="module")
def unrolled():
    world = GridWorld(8, 8)
    return unrolled_product(world, "F[0,6] G[0,2] (x>5 & y>5)", world.cell_of(1.5, 1.5))


def files(tmp_path, mdp, labels, name):
    drn = tmp_path / f"{name}.drn"
    export_drn(mdp, drn, labels)
    bare = tmp_path / f"{name}-bare.drn"
    export_drn(mdp, bare, labels, valuations=False)
    prefix = tmp_path / name
    counts = export_prism(mdp, prefix, labels, variables=["time", "state", "monitor"])
    return [path.read_bytes() for path in (drn, bare, *counts.paths)]


@pytest.mark.parametrize("chunk", [1, 7, 300])
def test_the_files_do_not_depend_on_the_chunks(tmp_path, monkeypatch, unrolled, chunk):
    labels = dict(unrolled.labels)
    # a label on many states, so that chunks cut through the labelled ones
    labels["even"] = np.arange(unrolled.n_states) % 2 == 0
    whole = files(tmp_path, unrolled.mdp, labels, "whole")  # one chunk: the model is smaller
    assert unrolled.n_transitions < io.EXPORT_CHUNK_ENTRIES
    monkeypatch.setattr(io, "EXPORT_CHUNK_ENTRIES", chunk)
    assert files(tmp_path, unrolled.mdp, labels, "chunked") == whole


def test_a_chunked_export_reads_back_as_the_model(tmp_path, monkeypatch, unrolled):
    monkeypatch.setattr(io, "EXPORT_CHUNK_ENTRIES", 5)
    path = tmp_path / "u.drn"
    export_drn(unrolled.mdp, path, unrolled.labels)
    matrices, labels = read_drn(path)
    for read, written in zip(matrices, unrolled.mdp.transitions, strict=True):
        assert (read != written).nnz == 0
    for name, marked in unrolled.labels.items():
        assert np.array_equal(labels[name], marked)
    # the text lines, counted from the model: a state line and a valuation per state, an
    # action line per choice and a line per transition, after 12 header lines
    lines = path.read_text().splitlines()
    assert len(lines) == 12 + 2 * unrolled.n_states + unrolled.n_choices + unrolled.n_transitions


def test_a_state_wider_than_a_chunk_is_one_chunk(tmp_path, monkeypatch):
    # state 0 moves anywhere: 6 entries per action, more than a chunk of 4
    rows = [[1 / 6] * 6] + [[1.0 if j == i else 0.0 for j in range(6)] for i in range(1, 6)]
    mdp = MDP([rows, rows], {"x": np.arange(6.0)}, initial=0)
    drn = tmp_path / "whole.drn"
    export_drn(mdp, drn)
    monkeypatch.setattr(io, "EXPORT_CHUNK_ENTRIES", 4)
    chunked = tmp_path / "chunked.drn"
    export_drn(mdp, chunked)
    assert chunked.read_bytes() == drn.read_bytes()
    assert read_drn(chunked)[0][1][0].nnz == 6


@pytest.fixture
def tracing():
    tracemalloc.start()
    yield
    tracemalloc.stop()


@pytest.mark.parametrize("export", ["drn", "prism"])
def test_the_export_estimate_bounds_its_peak(tracing, tmp_path, export):
    world = GridWorld(30, 30)
    unrolled = unrolled_product(world, "F[0,12] G[0,3] (x>25 & y>25)", world.cell_of(15.5, 15.5))
    mdp = unrolled.mdp
    assert mdp.n_transitions > 3 * io.EXPORT_CHUNK_ENTRIES  # several chunks
    estimate = model_bytes(mdp) + export_bytes(mdp, len(unrolled.labels))

    def run(budget, name):
        if export == "drn":
            return export_drn(mdp, tmp_path / f"{name}.drn", unrolled.labels,
                              memory_budget=budget)
        return export_prism(mdp, tmp_path / name, unrolled.labels, memory_budget=budget)

    run(2**32, "warm")  # formatting caches filled
    base = tracemalloc.get_traced_memory()[0] - model_bytes(mdp)  # all but the model
    tracemalloc.reset_peak()
    counts = run(int(estimate * 1.05), "near")
    peak = tracemalloc.get_traced_memory()[1] - base
    assert counts.transitions == mdp.n_transitions
    assert peak <= estimate
    # just below: refused before a file is written, having allocated next to nothing
    start = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    with pytest.raises(SizeError, match="the export.s text .* would need"):
        run(estimate - 1, "below")
    assert tracemalloc.get_traced_memory()[1] - start < estimate / 10
    assert sorted(path.name for path in tmp_path.iterdir() if "below" in path.name) == []
