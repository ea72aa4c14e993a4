"""Tests of stlverify.plot: the artists each figure holds, atomic saving, and bad inputs.

Expected positions are computed here from the grid's definition (state = row·nx + col, centroid
(col + 0.5, row + 0.5)), not taken from the module.
"""

import os
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.quiver import Quiver

from stlverify.errors import StlVerifyError
from stlverify.mdp.gridworld import GridWorld
from stlverify.plot import (
    PlotError,
    grid_figure,
    learning_curve,
    robustness_profile_figure,
    satisfaction_histogram,
    save,
)

A = "x>1 & x<2 & y>3 & y<4"
B = "x>2 & x<3 & y>2 & y<3"


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


def centre(nx, state):
    row, col = divmod(state, nx)
    return col + 0.5, row + 0.5


def by_gid(artists, gid):
    return [artist for artist in artists if artist.get_gid() == gid]


# ---------------------------------------------------------------------------------------------
# grid_figure


def test_grid_figure_regions_trajectory_and_start(world):
    path = [0, 7, 14, 20, 20, 21, 27]  # (0,0) → (1,1) → (2,2) → (2,3) stay → (3,3) → (3,4)
    fig = grid_figure(world, {"A": A, "B": B, "goal": "x>4 & y>4"}, trajectory=path,
                      title="case study 2")
    assert isinstance(fig, Figure) and len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.get_title() == "case study 2"
    assert ax.get_xlim() == (0, 6) and ax.get_ylim() == (0, 6)
    # one rectangle per region cell: A = cell (1, 3), B = cell (2, 2), goal = the 2 x 2 corner
    assert len(ax.patches) == 1 + 1 + 4
    cells = {
        "A": [(1, 3)],
        "B": [(2, 2)],
        "goal": [(4, 4), (5, 4), (4, 5), (5, 5)],
    }
    for name, expected in cells.items():
        rectangles = by_gid(ax.patches, f"region:{name}")
        assert all(isinstance(r, Rectangle) for r in rectangles)
        corners = sorted((r.get_x(), r.get_y()) for r in rectangles)
        assert corners == sorted(expected)
        assert all(r.get_width() == r.get_height() == 1 for r in rectangles)
        # one shade per region
        assert len({r.get_facecolor() for r in rectangles}) == 1
        (label,) = by_gid(ax.texts, f"region:{name}")
        assert label.get_text() == name
        # the label sits inside the region's bounding box
        x, y = label.get_position()
        assert min(c for c, _ in expected) <= x <= max(c for c, _ in expected) + 1
        assert min(r for _, r in expected) <= y <= max(r for _, r in expected) + 1
    colours = {by_gid(ax.patches, f"region:{n}")[0].get_facecolor() for n in cells}
    assert len(colours) == 3
    # the trajectory through the centroids
    (line,) = by_gid(ax.lines, "trajectory")
    expected = np.array([centre(6, s) for s in path])
    assert np.array_equal(line.get_xydata(), expected)
    assert line.get_marker() == "o"
    # an arrow on every move, none for the stay: 5 moves; each points along its move
    (arrows,) = [c for c in ax.collections if isinstance(c, Quiver)]
    assert arrows.get_gid() == "moves"
    moves = np.diff(expected, axis=0)
    moves = moves[np.any(moves != 0, axis=1)]
    assert arrows.N == 5
    assert np.allclose(np.arctan2(arrows.V, arrows.U), np.arctan2(moves[:, 1], moves[:, 0]))
    (start,) = by_gid(ax.lines, "start")
    assert np.array_equal(start.get_xydata(), [[0.5, 0.5]])
    (end,) = by_gid(ax.lines, "end")
    assert np.array_equal(end.get_xydata(), [centre(6, 27)])
    # a legend naming the regions, the trajectory and the start
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts == ["A", "B", "goal", "trajectory", "start", "end"]


def test_grid_figure_from_boolean_masks_and_non_square_grid():
    world = GridWorld(5, 3)
    mask = np.zeros(15, dtype=bool)
    mask[[4, 9]] = True  # column 4, rows 0 and 1
    fig = grid_figure(world, {"right": mask}, initial=world.state_of(2, 1))
    ax = fig.axes[0]
    assert ax.get_xlim() == (0, 5) and ax.get_ylim() == (0, 3)
    assert sorted((r.get_x(), r.get_y()) for r in ax.patches) == [(4, 0), (4, 1)]
    assert by_gid(ax.lines, "trajectory") == []
    (start,) = by_gid(ax.lines, "start")
    assert np.array_equal(start.get_xydata(), [[2.5, 1.5]])


def test_grid_figure_without_anything_to_draw(world):
    ax = grid_figure(world).axes[0]
    assert len(ax.patches) == len(ax.lines) == 0 and ax.get_legend() is None


def test_grid_figure_a_trajectory_that_only_stays(world):
    ax = grid_figure(world, trajectory=[8, 8, 8]).axes[0]
    (line,) = by_gid(ax.lines, "trajectory")
    assert np.array_equal(line.get_xydata(), [[2.5, 1.5]] * 3)
    assert not [c for c in ax.collections if isinstance(c, Quiver)]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"trajectory": [0, 36]}, r"trajectory: state 36 out of range 0\.\.35"),
        ({"trajectory": [0, -1]}, "trajectory: state -1 out of range"),
        ({"trajectory": [0.5, 1.5]}, "trajectory: expected a 1-D array of state indices"),
        ({"trajectory": [[0, 1]]}, "trajectory: expected a 1-D array of state indices"),
        ({"trajectory": []}, "trajectory: expected at least one state"),
        ({"trajectory": [0, 1], "initial": 7}, "trajectory starts at state 0, but initial is 7"),
        ({"initial": 99}, "initial: state 99 out of range"),
        ({"regions": {"A": "x > 10"}}, "region 'A' covers no cell of the 6x6 grid"),
        ({"regions": {"A": "z > 1"}}, "region 'A': reads variable 'z'"),
        ({"regions": {"A": np.ones(35, dtype=bool)}}, r"boolean array of shape \(36,\)"),
        ({"regions": {"A": np.ones(36, dtype=int)}}, "dtype int64"),
        ({"regions": [("A", A)]}, "regions: expected a mapping"),
    ],
)
def test_grid_figure_bad_inputs(world, kwargs, message):
    with pytest.raises(PlotError, match=message):
        grid_figure(world, **kwargs)


def test_grid_figure_bad_world_and_formula(world):
    with pytest.raises(PlotError, match="world: expected a GridWorld, got MDP"):
        from stlverify.mdp.model import MDP

        grid_figure(MDP([[[1.0]]], {"x": [0.5]}))
    # a temporal formula is no region; the semantics says so
    with pytest.raises(StlVerifyError, match="expected a state formula"):
        grid_figure(world, {"A": "F[0,2] x > 1"})


# ---------------------------------------------------------------------------------------------
# satisfaction_histogram


def test_histogram_overlapping_with_exact_line():
    fmdp = np.array([0.80, 0.82, 0.84, 0.84, 0.83])
    tau = np.array([0.50, 0.62, 0.71, 0.79])
    fig = satisfaction_histogram({"F-MDP": fmdp, "τ-MDP": tau}, exact=0.8432, bins=8,
                                 title="Fig. 2b")
    ax = fig.axes[0]
    assert ax.get_title() == "Fig. 2b"
    assert len(ax.patches) == 2 * 8
    edges = np.linspace(0.50, 0.8432, 9)  # shared edges over all values and the exact line
    for label, sample in (("F-MDP", fmdp), ("τ-MDP", tau)):
        bars = by_gid(ax.patches, f"histogram:{label}")
        assert len(bars) == 8
        assert np.allclose([b.get_x() for b in bars], edges[:-1])
        assert [b.get_height() for b in bars] == np.histogram(sample, edges)[0].tolist()
        assert sum(b.get_height() for b in bars) == sample.size
        assert 0 < bars[0].get_alpha() < 1  # overlapping bars stay visible
    (line,) = by_gid(ax.lines, "exact")
    assert list(line.get_xdata()) == [0.8432, 0.8432]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts == ["F-MDP (5 runs)", "τ-MDP (4 runs)", "exact Pmax = 0.8432"]


def test_histogram_with_edges_and_without_exact():
    edges = [0.0, 0.25, 0.5, 0.75, 1.0]
    ax = satisfaction_histogram({"runs": [0.1, 0.3, 0.35, 1.0]}, bins=edges).axes[0]
    assert [b.get_height() for b in ax.patches] == [1, 2, 0, 1]
    assert len(ax.lines) == 0


def test_histogram_of_identical_values():
    ax = satisfaction_histogram({"all": [1.0, 1.0, 1.0]}, exact=1.0, bins=4).axes[0]
    assert sum(b.get_height() for b in ax.patches) == 3
    left = min(b.get_x() for b in ax.patches)
    right = max(b.get_x() + b.get_width() for b in ax.patches)
    assert 0 <= left < 1.0 and right == pytest.approx(1.0)


@pytest.mark.parametrize(
    "samples, kwargs, message",
    [
        ({}, {}, "samples: expected a non-empty mapping"),
        ([0.5], {}, "samples: expected a non-empty mapping"),
        ({"a": []}, {}, r"samples\['a'\]: expected at least one value"),
        ({"a": [0.5, 1.2]}, {}, r"samples\['a'\]: value 1.2 is not a probability"),
        ({"a": [0.5, float("nan")]}, {}, r"samples\['a'\]: value 1 is nan"),
        ({"a": [[0.5]]}, {}, r"expected a 1-D array, got shape \(1, 1\)"),
        ({"a": "0.5"}, {}, "expected a 1-D array of numbers, got str"),
        ({"a": [0.5]}, {"exact": 1.5}, "exact: expected a probability in"),
        ({"a": [0.5]}, {"exact": "high"}, "exact: expected a finite number"),
        ({"a": [0.5]}, {"bins": 0}, "bins: expected a positive number of bins"),
        ({"a": [0.5]}, {"bins": [0.5, 0.2]}, "bins: expected at least two increasing edges"),
        ({"a": [0.5]}, {"bins": "auto"}, "bins: expected a number of bins or bin edges"),
    ],
)
def test_histogram_bad_inputs(samples, kwargs, message):
    with pytest.raises(PlotError, match=message):
        satisfaction_histogram(samples, **kwargs)


# ---------------------------------------------------------------------------------------------
# learning_curve


def test_learning_curve_with_exact_line():
    episodes = np.arange(0, 2001, 500)
    values = [0.1, 0.5, 0.8, 0.95, 0.99]
    fig = learning_curve(episodes, values, exact=0.999887, label="F-MDP", title="case 1")
    ax = fig.axes[0]
    (curve,) = by_gid(ax.lines, "curve")
    assert np.array_equal(curve.get_xdata(), episodes)
    assert np.array_equal(curve.get_ydata(), values)
    (line,) = by_gid(ax.lines, "exact")
    assert list(line.get_ydata()) == [0.999887, 0.999887]
    assert ax.get_xlabel() == "episode" and ax.get_title() == "case 1"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["F-MDP", "exact Pmax = 0.9999"]


def test_learning_curve_on_given_axes():
    fig = Figure()
    ax = fig.add_subplot()
    ax.set_ylabel("return")
    assert learning_curve([1, 2, 3], [10.0, 40.0, 45.0], label="F-MDP", ax=ax) is fig
    assert learning_curve([1, 2, 3], [5.0, 20.0, 30.0], label="τ-MDP", ax=ax) is fig
    assert len(by_gid(ax.lines, "curve")) == 2 and by_gid(ax.lines, "exact") == []
    assert ax.get_ylabel() == "return"  # returns may exceed 1: nothing restricts the values


def test_learning_curve_without_label_has_no_legend():
    ax = learning_curve([0, 1], [0.2, 0.3]).axes[0]
    assert ax.get_legend() is None and len(ax.lines) == 1


@pytest.mark.parametrize(
    "episodes, values, kwargs, message",
    [
        ([0, 1, 2], [0.1, 0.2], {}, "expected equal lengths, got 3 and 2"),
        ([], [], {}, "episodes: expected at least one point"),
        ([0, 2, 1], [0.1, 0.2, 0.3], {}, "episodes: expected increasing"),
        ([0, 1], [0.1, float("inf")], {}, "values: value 1 is inf"),
        ([0, 1], [0.1, 0.2], {"exact": float("nan")}, "exact: expected a finite number"),
        ([0, 1], [0.1, 0.2], {"ax": "axes"}, "ax: expected matplotlib Axes, got str"),
    ],
)
def test_learning_curve_bad_inputs(episodes, values, kwargs, message):
    with pytest.raises(PlotError, match=message):
        learning_curve(episodes, values, **kwargs)


# ---------------------------------------------------------------------------------------------
# save


def test_save_writes_png_and_svg_into_a_new_folder(tmp_path, world):
    fig = grid_figure(world, {"A": A}, trajectory=[0, 7])
    target = tmp_path / "new" / "nested" / "fig2a"
    png, svg = save(fig, target)
    assert (png, svg) == (target.with_name("fig2a.png"), target.with_name("fig2a.svg"))
    assert png.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert b"<svg" in svg.read_bytes()[:1000]
    # nothing else left in the folder: the temporary files were renamed
    assert sorted(p.name for p in target.parent.iterdir()) == ["fig2a.png", "fig2a.svg"]
    # a suffix names the same pair
    assert save(fig, tmp_path / "new" / "nested" / "fig2a.svg") == (png, svg)
    # reproducible: the same figure built twice gives the same bytes (no date, fixed ids)
    once = save(grid_figure(world, {"A": A}, trajectory=[0, 7]), tmp_path / "once")
    twice = save(grid_figure(world, {"A": A}, trajectory=[0, 7]), tmp_path / "twice")
    assert [p.read_bytes() for p in once] == [p.read_bytes() for p in twice]


def test_save_is_atomic(tmp_path, world, monkeypatch):
    fig = learning_curve([0, 1], [0.1, 0.2])
    png, svg = save(fig, tmp_path / "curve")
    old_png, old_svg = png.read_bytes(), svg.read_bytes()
    # each file is renamed into place from a temporary file in the same folder
    calls = []
    real_replace = os.replace

    def recording_replace(source, destination):
        calls.append((os.fspath(source), os.fspath(destination)))
        assert os.path.getsize(source) > 0  # complete before the rename
        real_replace(source, destination)

    monkeypatch.setattr(os, "replace", recording_replace)
    save(fig, tmp_path / "curve")
    assert [destination for _, destination in calls] == [str(png), str(svg)]
    for source, destination in calls:
        assert os.path.dirname(source) == os.path.dirname(destination)
        assert os.path.basename(source).startswith(".")
    monkeypatch.setattr(os, "replace", real_replace)

    # a failure half-way through writing leaves the old file and no temporary behind
    def failing_savefig(stream, **kwargs):
        stream.write(b"half a picture")
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", failing_savefig)
    with pytest.raises(RuntimeError, match="disk full"):
        save(fig, tmp_path / "curve")
    assert png.read_bytes() == old_png and svg.read_bytes() == old_svg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.png", "curve.svg"]


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX permissions")
def test_saved_files_follow_the_umask(tmp_path):
    previous = os.umask(0o022)
    try:
        png, svg = save(learning_curve([0, 1], [0.1, 0.2]), tmp_path / "curve")
    finally:
        os.umask(previous)
    assert png.stat().st_mode & 0o777 == 0o644
    assert svg.stat().st_mode & 0o777 == 0o644


def test_save_bad_inputs(tmp_path):
    with pytest.raises(PlotError, match="fig: expected a matplotlib Figure, got str"):
        save("figure", tmp_path / "x")
    with pytest.raises(PlotError, match="dpi: expected a positive resolution"):
        save(learning_curve([0], [0.1]), tmp_path / "x", dpi=0)


def test_no_pyplot_state(world):
    # figures are built without pyplot: no figure is registered, no backend forced
    grid_figure(world, {"A": A}, trajectory=[0, 7])
    satisfaction_histogram({"a": [0.5]}, exact=0.5)
    learning_curve([0, 1], [0.1, 0.2])
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


def test_plot_error_is_a_value_error():
    assert issubclass(PlotError, StlVerifyError) and issubclass(PlotError, ValueError)


def test_robustness_profile_figure_draws_the_profile_of_a_hand_made_mdp():
    # One action from state 0: stay w.p. 0.5, to x = 2 w.p. 0.3, to x = 4 w.p. 0.2; both
    # absorbing. For F[0,1] x > 1, rho = max(x_0, x_1) - 1 = x_1 - 1 is -1, 1 or 3 with
    # probabilities 0.5, 0.3, 0.2, so by hand Pr[rho >= r] is 1, 0.5, 0.2 at r = -1, 1, 3
    # and Pr[rho > r] is 0.5, 0.2, 0 there.
    from stlverify.mdp.model import MDP
    from stlverify.solve.robustness import robustness_profile

    step = [[0.5, 0.3, 0.2], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    mdp = MDP([step], {"x": [0.0, 2.0, 4.0]}, initial=0)
    fig = robustness_profile_figure(robustness_profile(mdp, "F[0,1] x > 1"), margin=0.5,
                                    title="F[0,1] x > 1")
    ax = fig.axes[0]
    at_least = by_gid(ax.lines, "at_least")[0]
    greater = by_gid(ax.lines, "greater_than")[0]
    marks = by_gid(ax.lines, "breakpoints")[0]
    zero = by_gid(ax.lines, "zero")[0]
    x = [-1.5, -1.0, 1.0, 3.0, 3.5]
    assert at_least.get_xdata().tolist() == x == greater.get_xdata().tolist()
    assert at_least.get_drawstyle() == "steps-pre" and greater.get_drawstyle() == "steps-post"
    assert np.allclose(at_least.get_ydata(), [1.0, 1.0, 0.5, 0.2, 0.0], atol=1e-12)
    assert np.allclose(greater.get_ydata(), [1.0, 0.5, 0.2, 0.0, 0.0], atol=1e-12)
    assert greater.get_linestyle() == "--"
    assert marks.get_xdata().tolist() == [-1.0, 1.0, 3.0]
    assert np.allclose(marks.get_ydata(), [1.0, 0.5, 0.2], atol=1e-12)
    assert list(zero.get_xdata()) == [0, 0]
    assert ax.get_title() == "F[0,1] x > 1"


def test_robustness_profile_figure_bad_inputs():
    from stlverify.mdp.model import MDP
    from stlverify.solve.robustness import robustness_profile

    with pytest.raises(PlotError, match="profile: expected a RobustnessProfile, got list"):
        robustness_profile_figure([0.5])
    coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=0)
    with pytest.raises(PlotError, match="margin: expected a positive number, got -1.0"):
        robustness_profile_figure(robustness_profile(coin, "F[0,2] x > 1"), margin=-1.0)
