"""Tests of plot.learning_curve_figure: the median, the band, Pmax and the paper's mark drawn
where independent numpy computations put them."""

from __future__ import annotations

import numpy as np
import pytest

from stlverify.errors import PlotError
from stlverify.mdp.gridworld import GridWorld
from stlverify.plot import learning_curve_figure
from stlverify.problem import Problem


def artist(ax, gid):
    return next(a for a in ax.get_children() if a.get_gid() == gid)


def test_the_figure_draws_the_median_band_pmax_and_paper_value():
    rng = np.random.default_rng(0)
    values = rng.uniform(0, 1, size=(11, 6))
    episodes = np.arange(1, 7) * 100
    fig = learning_curve_figure(values, episodes, pmax=0.9, paper_value=0.68, label="F-MDP")
    ax = fig.axes[0]
    median = artist(ax, "median")
    assert np.array_equal(median.get_xdata(), episodes)
    assert np.allclose(median.get_ydata(), [sorted(column)[5] for column in values.T])
    band = artist(ax, "band").get_paths()[0].vertices
    for x, column in zip(episodes, values.T, strict=True):
        ys = band[np.isclose(band[:, 0], x), 1]
        assert ys.min() == pytest.approx(np.percentile(column, 10))
        assert ys.max() == pytest.approx(np.percentile(column, 90))
    assert list(artist(ax, "pmax").get_ydata()) == [0.9, 0.9]
    paper = artist(ax, "paper")
    assert (paper.get_xdata()[0], paper.get_ydata()[0]) == (600, 0.68)


def test_the_figure_reads_learning_curves_and_their_pmax():
    world = GridWorld(6, 6)
    problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    curves = [problem.learning_curve(300, checkpoints=3, beta=50, learning_rate=0.2, seed=s)
              for s in range(3)]
    ax = learning_curve_figure(curves).axes[0]
    assert artist(ax, "pmax").get_ydata()[0] == curves[0].pmax
    stacked = np.array([curve.value for curve in curves])
    assert np.allclose(artist(ax, "median").get_ydata(), np.median(stacked, axis=0))
    # a second learner on the same axes: one Pmax line still
    learning_curve_figure(curves, ax=ax, label="again")
    assert sum(line.get_gid() == "pmax" for line in ax.lines) == 1


@pytest.mark.parametrize(("arguments", "message"), [
    ((np.ones((2, 3)), None), "episodes"),
    ((np.full((2, 3), 1.5), [1, 2, 3]), r"\[0, 1\]"),
    ((np.ones((2, 3)), [1, 2]), "shape"),
    ((np.ones((2, 3)), [3, 2, 1]), "increasing"),
    (([], None), "at least one"),
])
def test_the_figure_refuses_bad_curves(arguments, message):
    with pytest.raises(PlotError, match=message):
        learning_curve_figure(*arguments)
