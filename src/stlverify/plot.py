"""Matplotlib figures of the paper's §5: the grid with regions and a trajectory, histograms of
Pr over independent runs, learning curves; and the robustness profile of any bounded formula.

Figures are built as :class:`matplotlib.figure.Figure` objects directly, never through
``pyplot``: no backend is chosen, no window opens, no global state changes, and a figure is
freed as soon as it is no longer referenced. Nothing is printed. :func:`save` writes PNG and SVG
atomically.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlverify.errors import PlotError
from stlverify.files import write_atomically
from stlverify.mdp.gridworld import GridWorld

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from stlverify.solve.robustness import RobustnessProfile

__all__ = [
    "PlotError",
    "abstraction_figure",
    "centroids",
    "grid_figure",
    "learning_curve",
    "learning_curve_figure",
    "robustness_profile_figure",
    "satisfaction_histogram",
    "save",
]

#: Region colours, in order (matplotlib's tab10, which reads in grey and for most colour vision).
REGION_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                  "#7f7f7f", "#bcbd22", "#17becf")
#: Shading of region cells.
REGION_ALPHA = 0.35


# ---------------------------------------------------------------------------------------------
# The grid and a trajectory (paper Fig. 2a, 2c–e)


def centroids(world: GridWorld, states: Sequence[int] | np.ndarray) -> np.ndarray:
    """Cell centroids ``(col + 0.5, row + 0.5)`` of states, shape ``(n, 2)``.

    Examples
    --------
    >>> centroids(GridWorld(6, 6), [0, 7, 35]).tolist()
    [[0.5, 0.5], [1.5, 1.5], [5.5, 5.5]]
    """
    states = _check_states(world, states, "states")
    row, col = np.divmod(states, world.nx)
    return np.column_stack([col + 0.5, row + 0.5]).astype(np.float64)


def grid_figure(
    world: GridWorld,
    regions: Mapping[str, Any] | None = None,
    trajectory: Sequence[int] | np.ndarray | None = None,
    initial: int | None = None,
    title: str | None = None,
) -> Figure:
    """The grid world with shaded regions, a trajectory through cell centroids, the start.

    Parameters
    ----------
    world : GridWorld
    regions : mapping of str to state formula, str or array of bool, optional
        Region name -> the cells it covers: a state formula (a
        :class:`~stlverify.stl.ast.Formula` or its text, e.g. ``"x>1 & x<2 & y>3 & y<4"``)
        evaluated on the cells' valuations, or a boolean array of shape ``(S,)``. Each
        region's cells are shaded in its colour (one rectangle per cell) and its name is
        written in the top-left corner of its bounding box.
    trajectory : array of int, shape ``(T + 1,)``, optional
        Visited states, drawn as a line through the cell centroids with a marker at each
        state and an arrow on each move; the last state gets a square marker.
    initial : int, optional
        The start, marked with a star; defaults to ``trajectory[0]``. With both given they
        must agree.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        One axes; its artists carry ``gid`` s: ``"region:<name>"`` on every cell rectangle
        and the region's label, ``"trajectory"`` on the line, ``"moves"`` on the arrows,
        ``"start"`` and ``"end"`` on the markers.

    Raises
    ------
    PlotError
        If `world` is not a :class:`GridWorld`, a region is neither a state formula nor a
        boolean array over the states or covers no cell, or a state is out of range.

    Examples
    --------
    Case study 2's regions A and B (paper Fig. 2a) and a short path:

    >>> world = GridWorld(6, 6)
    >>> fig = grid_figure(
    ...     world,
    ...     {"A": "x>1 & x<2 & y>3 & y<4", "B": "x>2 & x<3 & y>2 & y<3"},
    ...     trajectory=[7, 14, 20, 21],
    ...     title="case study 2",
    ... )
    >>> ax = fig.axes[0]
    >>> len(ax.patches), ax.get_xlim() == ax.get_ylim() == (0, 6)
    (2, True)
    >>> [line.get_gid() for line in ax.lines]
    ['trajectory', 'start', 'end']
    """
    if not isinstance(world, GridWorld):
        raise PlotError(f"world: expected a GridWorld, got {type(world).__name__}")
    masks = _region_masks(world, regions or {})
    path = None if trajectory is None else _check_states(world, trajectory, "trajectory")
    if path is not None and path.size == 0:
        raise PlotError("trajectory: expected at least one state, got an empty array")
    start = None
    if initial is not None:
        start = int(_check_states(world, [initial], "initial")[0])
        if path is not None and int(path[0]) != start:
            raise PlotError(f"trajectory starts at state {int(path[0])}, but initial is {start}")
    elif path is not None:
        start = int(path[0])

    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    scale = 5.5 / max(world.nx, world.ny)
    fig = Figure(figsize=(world.nx * scale + 1.6, world.ny * scale + 0.6), layout="constrained")
    ax = fig.add_subplot()
    ax.set_xlim(0, world.nx)
    ax.set_ylim(0, world.ny)
    ax.set_aspect("equal")
    ax.set_xticks(np.arange(world.nx + 1))
    ax.set_yticks(np.arange(world.ny + 1))
    ax.grid(True, color="0.8", linewidth=0.8)
    ax.set_axisbelow(True)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if title is not None:
        ax.set_title(str(title))

    for number, (name, mask) in enumerate(masks.items()):
        colour = REGION_COLOURS[number % len(REGION_COLOURS)]
        cells = np.flatnonzero(mask)
        for i, (x, y) in enumerate(centroids(world, cells)):
            ax.add_patch(Rectangle(
                (x - 0.5, y - 0.5), 1.0, 1.0, facecolor=colour, alpha=REGION_ALPHA,
                edgecolor=colour, linewidth=1.0, label=name if i == 0 else "_nolegend_",
                gid=f"region:{name}",
            ))
        # the name in the top-left corner of the region's bounding box, clear of the
        # trajectory, which runs through the centroids
        points = centroids(world, cells)
        ax.text(points[:, 0].min() - 0.42, points[:, 1].max() + 0.42, name, ha="left",
                va="top", fontsize=11, fontweight="bold", color=colour, gid=f"region:{name}")

    if path is not None:
        points = centroids(world, path)
        ax.plot(points[:, 0], points[:, 1], color="black", linewidth=1.5, marker="o",
                markersize=4, label="trajectory", gid="trajectory", zorder=3)
        step = np.diff(points, axis=0)
        moved = np.flatnonzero(np.any(step != 0, axis=1))
        if moved.size:
            middle = points[moved] + step[moved] / 2
            direction = step[moved] / np.linalg.norm(step[moved], axis=1, keepdims=True)
            arrows = ax.quiver(
                middle[:, 0], middle[:, 1], direction[:, 0], direction[:, 1], pivot="middle",
                angles="xy", scale_units="xy", scale=4.0, width=0.006, headwidth=5,
                headlength=5, headaxislength=4.5, color="black", zorder=4,
            )
            arrows.set_gid("moves")
    if start is not None:
        (x, y), = centroids(world, [start])
        ax.plot([x], [y], linestyle="none", marker="*", markersize=16, color="gold",
                markeredgecolor="black", label="start", gid="start", zorder=5)
    if path is not None:
        (x, y), = centroids(world, path[-1:])
        ax.plot([x], [y], linestyle="none", marker="s", markersize=8, color="white",
                markeredgecolor="black", label="end", gid="end", zorder=5)
    if masks or path is not None or start is not None:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return fig


def _region_masks(world: GridWorld, regions: Mapping[str, Any]) -> dict[str, np.ndarray]:
    if not isinstance(regions, Mapping):
        raise PlotError(
            f"regions: expected a mapping name -> state formula or boolean array, got "
            f"{type(regions).__name__}"
        )
    from stlverify.stl.ast import Formula
    from stlverify.stl.parse import parse
    from stlverify.stl.semantics import evaluate_state_formula

    masks = {}
    for name, region in regions.items():
        if not isinstance(name, str) or not name:
            raise PlotError(f"regions: expected non-empty names, got {name!r}")
        if isinstance(region, str):
            region = parse(region)
        if isinstance(region, Formula):
            missing = sorted(set(region.variables()) - set(world.variables))
            if missing:
                raise PlotError(
                    f"region {name!r}: reads variable {missing[0]!r}; the grid's cells have "
                    f"{', '.join(world.variables)}"
                )
            mask = evaluate_state_formula(region, world.signal)
        else:
            mask = np.asarray(region)
            if mask.dtype != np.bool_ or mask.shape != (world.n_states,):
                raise PlotError(
                    f"region {name!r}: expected a state formula or a boolean array of shape "
                    f"({world.n_states},), got {_describe_array(mask)}"
                )
        if not mask.any():
            raise PlotError(f"region {name!r} covers no cell of the {world.nx}x{world.ny} grid")
        masks[name] = mask
    return masks


def _check_states(world: GridWorld, states: Any, what: str) -> np.ndarray:
    array = np.asarray(states)
    if array.ndim != 1 or (array.size and array.dtype.kind not in "iu"):
        raise PlotError(
            f"{what}: expected a 1-D array of state indices, got {_describe_array(array)}"
        )
    array = array.astype(np.int64)
    bad = (array < 0) | (array >= world.n_states)
    if bad.any():
        raise PlotError(
            f"{what}: state {int(array[bad][0])} out of range 0..{world.n_states - 1}"
        )
    return array


# ---------------------------------------------------------------------------------------------
# Histograms over runs (paper Fig. 2b)


def satisfaction_histogram(
    samples: Mapping[str, Any],
    exact: float | None = None,
    bins: int | Sequence[float] = 20,
    title: str | None = None,
) -> Figure:
    """Overlapping histograms of satisfaction probabilities, one per method, with the exact Pmax.

    Parameters
    ----------
    samples : mapping of str to array of float
        Label -> probabilities in [0, 1] (e.g. ``{"F-MDP": ..., "τ-MDP": ...}``, the Pr of
        the policy learned in each of 75 independent runs).
    exact : float, optional
        The exact maximal probability, drawn as a vertical dashed line.
    bins : int or sequence of float, default 20
        The number of bins, shared by all histograms over the range of all values (and
        `exact`), or the bin edges.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        One axes; each histogram is a bar container of ``len(edges) − 1`` rectangles with
        ``gid`` ``"histogram:<label>"``; the exact line has ``gid`` ``"exact"``.

    Raises
    ------
    PlotError
        If `samples` is empty, a sample is empty, not 1-D, or holds values outside [0, 1],
        `exact` is not a probability, or `bins` is neither a positive integer nor increasing
        edges.

    Examples
    --------
    >>> fig = satisfaction_histogram(
    ...     {"F-MDP": [0.83, 0.84, 0.84], "tau-MDP": [0.60, 0.71, 0.80]}, exact=0.8432, bins=10
    ... )
    >>> ax = fig.axes[0]
    >>> len(ax.patches), [line.get_gid() for line in ax.lines]
    (20, ['exact'])
    >>> ax.lines[0].get_xdata()
    [0.8432, 0.8432]
    """
    if not isinstance(samples, Mapping) or not samples:
        raise PlotError(
            "samples: expected a non-empty mapping label -> array of probabilities, got "
            f"{samples!r}"
        )
    values = {}
    for label, sample in samples.items():
        array = _as_finite_vector(sample, f"samples[{label!r}]")
        if array.size == 0:
            raise PlotError(f"samples[{label!r}]: expected at least one value, got none")
        outside = (array < 0) | (array > 1)
        if outside.any():
            raise PlotError(
                f"samples[{label!r}]: value {float(array[outside][0])!r} is not a probability "
                "in [0, 1]"
            )
        values[str(label)] = array
    if exact is not None:
        exact = _check_number(exact, "exact")
        if not 0 <= exact <= 1:
            raise PlotError(f"exact: expected a probability in [0, 1], got {exact!r}")
    edges = _bin_edges(values, exact, bins)

    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for number, (label, array) in enumerate(values.items()):
        colour = REGION_COLOURS[number % len(REGION_COLOURS)]
        _, _, bars = ax.hist(array, bins=edges, alpha=0.5, color=colour, edgecolor=colour,
                             label=f"{label} ({array.size} runs)")
        for bar in bars:
            bar.set_gid(f"histogram:{label}")
    if exact is not None:
        ax.axvline(exact, color="black", linestyle="--", linewidth=1.5,
                   label=f"exact Pmax = {exact:.4f}", gid="exact")
    ax.set_xlabel("Pr[Φ] of the learned policy")
    ax.set_ylabel("runs")
    if title is not None:
        ax.set_title(str(title))
    ax.legend()
    return fig


def _bin_edges(
    values: Mapping[str, np.ndarray], exact: float | None, bins: int | Sequence[float]
) -> np.ndarray:
    if isinstance(bins, numbers.Integral) and not isinstance(bins, bool):
        if bins < 1:
            raise PlotError(f"bins: expected a positive number of bins, got {bins}")
        everything = np.concatenate([*values.values(), [] if exact is None else [exact]])
        low, high = float(everything.min()), float(everything.max())
        if high - low < 1e-9:  # one value only: a narrow range around it, inside [0, 1]
            low, high = max(low - 0.01, 0.0), min(high + 0.01, 1.0)
        return np.linspace(low, high, int(bins) + 1)
    if isinstance(bins, str | bool):
        raise PlotError(f"bins: expected a number of bins or bin edges, got {bins!r}")
    edges = _as_finite_vector(bins, "bins")
    if edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise PlotError(f"bins: expected at least two increasing edges, got {edges.tolist()}")
    return edges


# ---------------------------------------------------------------------------------------------
# Learning curves


def learning_curve(
    episodes: Sequence[float] | np.ndarray,
    values: Sequence[float] | np.ndarray,
    exact: float | None = None,
    label: str | None = None,
    ax: Axes | None = None,
    *,
    ylabel: str = "Pr[Φ] of the greedy policy",
    title: str | None = None,
) -> Figure:
    """A value per training episode (return, or the greedy policy's exact Pr), with Pmax.

    Parameters
    ----------
    episodes : array of float, shape ``(k,)``
        Episode numbers, increasing.
    values : array of float, shape ``(k,)``
        The value at each of them.
    exact : float, optional
        The exact optimum, drawn as a horizontal dashed line.
    label : str, optional
        Legend entry of the curve.
    ax : matplotlib.axes.Axes, optional
        Draw on these axes (several curves on one plot); a new figure otherwise.
    ylabel : str
        The y axis' label (kept as it is when `ax` is given and already has one).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        The figure of `ax`, or a new one. The curve has ``gid`` ``"curve"``, the exact line
        ``"exact"``.

    Raises
    ------
    PlotError
        If the arrays are not 1-D, finite, of one length, or the episodes do not increase.

    Examples
    --------
    >>> fig = learning_curve([0, 500, 1000, 2000], [0.1, 0.6, 0.9, 0.99], exact=0.9999,
    ...                      label="F-MDP")
    >>> ax = fig.axes[0]
    >>> [line.get_gid() for line in ax.lines], ax.lines[1].get_ydata()
    (['curve', 'exact'], [0.9999, 0.9999])
    >>> fig = learning_curve([0, 1000], [0.2, 0.5], label="tau-MDP", ax=ax)   # same axes
    >>> len(ax.lines)
    3
    """
    x = _as_finite_vector(episodes, "episodes")
    y = _as_finite_vector(values, "values")
    if x.shape != y.shape:
        raise PlotError(
            f"episodes and values: expected equal lengths, got {x.size} and {y.size}"
        )
    if x.size == 0:
        raise PlotError("episodes: expected at least one point, got none")
    if np.any(np.diff(x) <= 0):
        raise PlotError("episodes: expected increasing episode numbers")
    if exact is not None:
        exact = _check_number(exact, "exact")
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        if not hasattr(ax, "plot") or not hasattr(ax, "axhline"):
            raise PlotError(f"ax: expected matplotlib Axes, got {type(ax).__name__}")
        fig = ax.figure
    ax.plot(x, y, marker="o" if x.size <= 30 else None, markersize=3,
            label=label if label is not None else "_nolegend_", gid="curve")
    if exact is not None:
        ax.axhline(exact, color="black", linestyle="--", linewidth=1.2,
                   label=f"exact Pmax = {exact:.4f}", gid="exact")
    ax.set_xlabel("episode")
    if not ax.get_ylabel():
        ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(str(title))
    if label is not None or exact is not None:
        ax.legend()
    return fig


def learning_curve_figure(
    curves: Sequence[Any] | np.ndarray,
    episodes: Sequence[float] | np.ndarray | None = None,
    pmax: float | None = None,
    paper_value: float | None = None,
    label: str | None = None,
    ax: Axes | None = None,
    *,
    band: tuple[float, float] = (10.0, 90.0),
    log_x: bool = False,
    title: str | None = None,
) -> Figure:
    """Exact learning curves over seeds: the median, the 10–90 % band, Pmax, the paper's mark.

    Parameters
    ----------
    curves : sequence of LearningCurve, or array of float, shape ``(runs, k)``
        One curve per seed (:func:`stlverify.learn.curves.learning_curve`), all on the same
        checkpoints; or their values as rows, with `episodes`.
    episodes : array of float, shape ``(k,)``, optional
        The checkpoints (taken from the curves when they are LearningCurves).
    pmax : float, optional
        The exact optimum, a horizontal dashed line; the curves' own by default.
    paper_value : float, optional
        The value the paper reports for its learned policy, a star at the last checkpoint.
    label : str, optional
        Legend entry of the median (e.g. ``"F-MDP, α = 0.1"``).
    ax : matplotlib.axes.Axes, optional
        Draw on these axes (several learners on one plot); a new figure otherwise.
    band : (float, float)
        The percentiles of the shaded band, 10 and 90 by default.
    log_x : bool
        A logarithmic episode axis (for log-spaced checkpoints).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        The median has ``gid`` ``"median"``, the band ``"band"``, Pmax ``"pmax"``, the
        paper's value ``"paper"``.

    Raises
    ------
    PlotError
        For curves on different checkpoints, values outside [0, 1], an empty set of curves,
        or a band that is not two percentiles in increasing order.

    Examples
    --------
    >>> import numpy as np
    >>> values = np.array([[0.1, 0.5, 0.8], [0.0, 0.7, 0.8], [0.2, 0.6, 0.7]])
    >>> fig = learning_curve_figure(values, [100, 200, 300], pmax=0.8, paper_value=0.68,
    ...                             label="F-MDP")
    >>> ax = fig.axes[0]
    >>> median = next(line for line in ax.lines if line.get_gid() == "median")
    >>> median.get_ydata().tolist()
    [0.1, 0.6, 0.8]
    >>> sorted(artist.get_gid() for artist in ax.get_children() if artist.get_gid())
    ['band', 'median', 'paper', 'pmax']
    """
    if isinstance(curves, np.ndarray) or (
        isinstance(curves, Sequence) and curves and not hasattr(curves[0], "episodes")
    ):
        values = np.asarray(curves, dtype=np.float64)
        if episodes is None:
            raise PlotError("episodes: expected the checkpoints with an array of values")
        x = _as_finite_vector(episodes, "episodes")
    else:
        curves = list(curves)
        if not curves:
            raise PlotError("curves: expected at least one curve, got none")
        x = _as_finite_vector(curves[0].episodes if episodes is None else episodes, "episodes")
        for i, curve in enumerate(curves):
            if not np.array_equal(np.asarray(curve.episodes, np.float64), x):
                raise PlotError(f"curves: curve {i} has other checkpoints than curve 0")
        values = np.array([curve.value for curve in curves], np.float64)
        if pmax is None:
            pmax = float(curves[0].pmax)
    if values.ndim != 2 or values.shape[0] == 0 or values.shape[1] != x.size or x.size == 0:
        raise PlotError(f"curves: expected values of shape (runs, {x.size}), got "
                        f"{_describe_array(values)}")
    if not np.all(np.isfinite(values)) or values.min() < -1e-9 or values.max() > 1 + 1e-9:
        raise PlotError("curves: expected probabilities in [0, 1]")
    if np.any(np.diff(x) <= 0):
        raise PlotError("episodes: expected increasing episode numbers")
    low, high = band
    if not 0 <= low < high <= 100:
        raise PlotError(f"band: expected two percentiles 0 <= low < high <= 100, got {band!r}")
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        if not hasattr(ax, "fill_between"):
            raise PlotError(f"ax: expected matplotlib Axes, got {type(ax).__name__}")
        fig = ax.figure
    runs = values.shape[0]
    (median,) = ax.plot(x, np.median(values, axis=0), gid="median",
                        label=(f"{label}, median of {runs}" if label is not None
                               else f"median of {runs}"))
    banded = any(artist.get_gid() == "band" for artist in ax.collections)
    ax.fill_between(x, np.percentile(values, low, axis=0), np.percentile(values, high, axis=0),
                    color=median.get_color(), alpha=0.2, linewidth=0, gid="band",
                    # one legend entry for the bands of several learners on these axes
                    label="_nolegend_" if banded else f"{low:g}–{high:g} % of seeds")
    if pmax is not None:
        pmax = _check_number(pmax, "pmax")
        if not any(line.get_gid() == "pmax" for line in ax.lines):
            ax.axhline(pmax, color="black", linestyle="--", linewidth=1.2, gid="pmax",
                       label=f"exact Pmax = {pmax:.4f}")
    if paper_value is not None:
        paper_value = _check_number(paper_value, "paper_value")
        if not any(line.get_gid() == "paper" for line in ax.lines):
            ax.plot([x[-1]], [paper_value], marker="*", markersize=11, linestyle="none",
                    color="black", gid="paper", label=f"paper's learned value {paper_value:g}")
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel("exact Pr[Φ] of the greedy policy")
    ax.set_ylim(-0.02, 1.02)
    if title is not None:
        ax.set_title(str(title))
    ax.legend(fontsize="small")
    return fig


# ---------------------------------------------------------------------------------------------
# Robustness profiles


def robustness_profile_figure(
    profile: RobustnessProfile,
    margin: float | None = None,
    title: str | None = None,
) -> Figure:
    """The step functions ``r ↦ Pr[ρ(Φ) ≥ r]`` (solid) and ``r ↦ Pr[ρ(Φ) > r]`` (dashed).

    docs/semantics.md, "Beyond the fragment". Both steps change only at the breakpoints
    ``v_1 < … < v_K``: ``Pr[ρ ≥ r]`` is left-continuous (``values[k]`` on ``(v_{k−1}, v_k]``, 1
    up to ``v_1``, 0 above ``v_K``), ``Pr[ρ > r]`` right-continuous (``greater_values[k]`` on
    ``[v_k, v_{k+1})``, 1 below ``v_1``). The value each attains at a breakpoint is marked.

    Parameters
    ----------
    profile : RobustnessProfile
        From :func:`~stlverify.solve.robustness.robustness_profile` or
        :meth:`stlverify.Problem.robustness_profile`.
    margin : float, optional
        How far the plot reaches left of ``v_1`` and right of ``v_K``; by default a tenth of
        ``v_K − v_1`` (1 with a single breakpoint).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        One axes. Its lines carry ``gid`` s: ``"at_least"`` (the solid step; x data
        ``[v_1 − margin, v_1, …, v_K, v_K + margin]``, y data ``[1, values…, 0]``, drawn
        ``steps-pre``), ``"greater_than"`` (dashed; y data ``[1, greater_values…,
        greater_values[-1]]``, drawn ``steps-post``), ``"breakpoints"`` (markers at
        ``(v_k, values[k])``), ``"zero"`` (the vertical line at r = 0).

    Raises
    ------
    PlotError
        If `profile` is not a robustness profile, or `margin` is not a positive number.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> from stlverify.solve.robustness import robustness_profile
    >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=0)
    >>> fig = robustness_profile_figure(robustness_profile(coin, "F[0,2] x > 1"))
    >>> ax = fig.axes[0]
    >>> [line.get_gid() for line in ax.lines]
    ['at_least', 'greater_than', 'breakpoints', 'zero']
    >>> ax.lines[0].get_xdata().tolist(), ax.lines[0].get_ydata().tolist()
    ([-1.2, -1.0, 1.0, 1.2], [1.0, 1.0, 0.75, 0.0])
    """
    try:
        breakpoints = _as_finite_vector(profile.breakpoints, "profile.breakpoints")
        values = _as_finite_vector(profile.values, "profile.values")
        greater = _as_finite_vector(profile.greater_values, "profile.greater_values")
        maximise = bool(profile.maximise)
    except AttributeError:
        raise PlotError(
            f"profile: expected a RobustnessProfile, got {type(profile).__name__}"
        ) from None
    if breakpoints.size == 0 or not breakpoints.shape == values.shape == greater.shape:
        raise PlotError("profile: expected breakpoints, values and greater_values of one "
                        f"positive length, got {breakpoints.size}, {values.size}, {greater.size}")
    if margin is None:
        spread = float(breakpoints[-1] - breakpoints[0])
        margin = spread / 10 if spread > 0 else 1.0
    else:
        margin = _check_number(margin, "margin")
        if margin <= 0:
            raise PlotError(f"margin: expected a positive number, got {margin!r}")
    x = np.concatenate([[breakpoints[0] - margin], breakpoints, [breakpoints[-1] + margin]])

    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    best = "max" if maximise else "min"
    ax.plot(x, np.concatenate([[1.0], values, [0.0]]), drawstyle="steps-pre",
            color=REGION_COLOURS[0], label=f"{best}_π Pr[ρ ≥ r]", gid="at_least")
    ax.plot(x, np.concatenate([[1.0], greater, greater[-1:]]), drawstyle="steps-post",
            color=REGION_COLOURS[1], linestyle="--", label=f"{best}_π Pr[ρ > r]",
            gid="greater_than")
    ax.plot(breakpoints, values, linestyle="none", marker="o", markersize=4,
            color=REGION_COLOURS[0], label="breakpoints", gid="breakpoints")
    ax.axvline(0.0, color="0.4", linewidth=1.0, linestyle=":", label="r = 0", gid="zero")
    ax.set_xlabel("r")
    ax.set_ylabel("probability")
    ax.set_ylim(-0.03, 1.03)
    if title is not None:
        ax.set_title(str(title))
    ax.legend()
    return fig


# ---------------------------------------------------------------------------------------------
# Saving


def abstraction_figure(result: Any, trajectories: np.ndarray | None = None,
                       title: str | None = None) -> Figure:
    """A 2-D system's partition coloured by the certified lower bound, the inputs at t = 0, runs.

    Left: each cell coloured by its lower bound on ``Pr[Φ]`` from the monitor's initial state
    (docs/semantics.md, "Continuous systems"); right: the controller's input index per cell
    at t = 0. Trajectories, if given, are drawn on both.

    Parameters
    ----------
    result : stlverify.systems.SystemCertificate
        Of a system with two states.
    trajectories : ndarray of float, shape ``(runs, T + 1, 2)``, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PlotError
        For a system that is not 2-D or trajectories of the wrong shape.

    Examples
    --------
    >>> from stlverify.systems import abstract, certify_system, system_from_dict
    >>> from stlverify.systems import uniform_partition
    >>> system = system_from_dict({"states": ["x", "y"], "domain": [[0, 4], [0, 4]],
    ...     "dynamics": {"A": [[1, 0], [0, 1]], "B": [[1, 0], [0, 1]]},
    ...     "inputs": [[0, 0], [0.5, 0], [0, 0.5]], "noise": {"std": [0.2, 0.2]}})
    >>> result = certify_system(abstract(system, uniform_partition(system.domain, 8)),
    ...                         "F[0,4] (x > 3 & y > 3)")
    >>> len(abstraction_figure(result).axes)
    3
    """
    from matplotlib.figure import Figure

    model = getattr(result, "model", None)
    if model is None or model.system.n_states != 2:
        raise PlotError("abstraction_figure: expected the certificate of a 2-D system")
    edges_x, edges_y = model.partition.edges
    shape = model.partition.shape
    lower = np.asarray(result.lower).reshape(shape)  # (nx, ny): x slow, y fast
    inputs = np.asarray(result.table[0][int(np.searchsorted(result.monitor.layers[0],
                                                             result.monitor.initial))]
                        if result.horizon > 0 else np.zeros(model.partition.n_cells))
    inputs = inputs.reshape(shape).astype(float)
    inputs[inputs < 0] = np.nan
    if trajectories is not None:
        trajectories = np.asarray(trajectories, dtype=np.float64)
        if trajectories.ndim != 3 or trajectories.shape[2] != 2:
            raise PlotError(f"trajectories: expected shape (runs, T + 1, 2), got "
                            f"{trajectories.shape}")
    figure = Figure(figsize=(10, 4.2), layout="constrained")
    left, right = figure.subplots(1, 2)
    mesh = left.pcolormesh(edges_x, edges_y, lower.T, vmin=0, vmax=1, cmap="viridis")
    figure.colorbar(mesh, ax=left, label="certified lower bound")
    n_inputs = model.system.n_inputs
    right.pcolormesh(edges_x, edges_y, inputs.T, cmap="tab10", vmin=-0.5, vmax=9.5)
    for axes, name in ((left, "lower bound per initial cell"),
                       (right, f"input index at t = 0 (of {n_inputs})")):
        axes.set_xlabel(model.system.states[0])
        axes.set_ylabel(model.system.states[1])
        axes.set_title(name)
        axes.set_xlim(edges_x[0], edges_x[-1])
        axes.set_ylim(edges_y[0], edges_y[-1])
        if trajectories is not None:
            for run in trajectories:
                axes.plot(run[:, 0], run[:, 1], color="white" if axes is left else "black",
                          linewidth=1, marker=".", markersize=3)
    figure.suptitle(title or str(result.formula))
    return figure


def save(fig: Figure, path: str | os.PathLike[str], dpi: int = 150) -> tuple[Path, Path]:
    """Write `fig` as PNG and SVG, each atomically (a temporary file, then ``os.replace``).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or path-like
        Where to write, without suffix or ending in ``.png`` or ``.svg`` (either gives both
        files). Missing folders are created.
    dpi : int, default 150
        Resolution of the PNG.

    Returns
    -------
    (Path, Path)
        The PNG and the SVG written.

    Raises
    ------
    PlotError
        If `fig` is not a matplotlib Figure.

    Notes
    -----
    A reader never sees a half-written file: each is written next to its target under a
    hidden temporary name and renamed over it only when complete; if writing fails, the old
    file (if any) is left as it was and the temporary one removed. Neither file carries a date
    or a version, and SVG element ids are salted with a constant, so the same figure built
    twice gives the same bytes.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> png, svg = save(learning_curve([0, 1], [0.5, 0.9]), folder / "figures" / "curve")
    >>> png.name, svg.name, png.stat().st_size > 0
    ('curve.png', 'curve.svg', True)
    >>> import shutil; shutil.rmtree(folder)
    """
    from matplotlib import rc_context
    from matplotlib.figure import Figure

    if not isinstance(fig, Figure):
        raise PlotError(f"fig: expected a matplotlib Figure, got {type(fig).__name__}")
    if isinstance(dpi, bool) or not isinstance(dpi, numbers.Real) or not dpi > 0:
        raise PlotError(f"dpi: expected a positive resolution, got {dpi!r}")
    target = Path(path)
    if target.suffix.lower() in (".png", ".svg"):
        target = target.with_suffix("")
    if not target.name:
        raise PlotError(f"path: expected a file name, got {str(path)!r}")
    target.parent.mkdir(parents=True, exist_ok=True)
    written = []
    with rc_context({"svg.hashsalt": "stlverify"}):
        for suffix, options in (
            (".png", {"dpi": dpi, "metadata": {"Software": None}}),
            (".svg", {"metadata": {"Date": None}}),
        ):
            final = target.with_name(target.name + suffix)
            write_atomically(
                final, lambda stream: fig.savefig(stream, format=suffix[1:], **options)
            )
            written.append(final)
    return written[0], written[1]


# ---------------------------------------------------------------------------------------------
# Input checking


def _as_finite_vector(values: Any, what: str) -> np.ndarray:
    if isinstance(values, str | bytes | Mapping):
        raise PlotError(f"{what}: expected a 1-D array of numbers, got {type(values).__name__}")
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise PlotError(f"{what}: expected a 1-D array of numbers, got {values!r}") from None
    if array.ndim != 1:
        raise PlotError(f"{what}: expected a 1-D array, got shape {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        index = int(np.argmax(bad))
        raise PlotError(f"{what}: value {index} is {array[index]}, expected a finite number")
    return array


def _check_number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise PlotError(f"{what}: expected a finite number, got {value!r}")
    return float(value)


def _describe_array(array: np.ndarray) -> str:
    return f"an array of dtype {array.dtype} and shape {array.shape}"
