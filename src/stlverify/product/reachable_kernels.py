"""Compiled kernels (numba) for the forward search and one backward step over reachable states.

The compiled counterparts of :func:`stlverify.product.reachable.forward_step_twin`,
:func:`~stlverify.product.reachable.layer_backup_twin` and
:func:`~stlverify.product.reachable.layer_evaluate_twin`, held equal to them to the last bit by
the tests: the sums run over the padded row in order ``d = 0 … D − 1``, ``V_{t+1}`` of a
successor is its verdict where Φ is decided on entering it (the step's ``decision`` table),
else its value in layer t + 1, and the best action is the first enabled best.

Both read the :class:`~stlverify.product.reachable.LocalModel`'s padded rows, over each
state's available actions (its slots, ascending). Instead of
sorting or searching, they mark local codes in an array of ``n_local · W`` entries: the forward
step marks the successors it has listed, the backward step writes each code's position in layer
t + 1 there (and clears it after), so a successor's value is one read away.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from stlverify.arrays import choice_type

__all__ = ["PARALLEL_FROM", "choice_rows", "forward_step", "layer_backup", "layer_evaluate"]

#: Layers of this many codes or more are backed up on all of numba's threads.
PARALLEL_FROM = 20_000


@njit(cache=True)
def _forward_step(
    successors, local_class, next_monitor, decision, codes, marks, out,
):  # pragma: no cover - compiled; checked against forward_step_twin in the tests
    """The distinct undecided successors of `codes` (unsorted) into `out`; returns how many."""
    n_monitor = next_monitor.shape[1]
    width = successors.shape[1]
    count = 0
    for i in range(len(codes)):
        ell = codes[i] // n_monitor
        m_next = next_monitor[local_class[ell], codes[i] % n_monitor]
        for d in range(width):
            target = successors[ell, d]
            if target < 0:
                break
            if decision[local_class[target], m_next] != 0:
                continue
            code = target * n_monitor + m_next
            if not marks[code]:
                marks[code] = True
                out[count] = code
                count += 1
    for i in range(count):  # leave the marks clear for the next layer
        marks[out[i]] = False
    return count


def forward_step(local, next_monitor: np.ndarray, decision: np.ndarray, codes: np.ndarray,
                 marks: np.ndarray) -> np.ndarray:
    """The sorted distinct undecided successors of layer `codes`, compiled.

    As :func:`stlverify.product.reachable.forward_step_twin`; `marks` is a zeroed bool array
    of at least ``local.n_local · W`` entries, left zeroed.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> from stlverify.product.reachable import LocalModel
    >>> chain = MDP([[[0.5, 0.5], [0.0, 1.0]]], {})
    >>> local = LocalModel(chain, np.zeros(2, np.int64), 1)
    >>> local.expand(local.add(np.array([0])))
    >>> forward_step(local, np.zeros((1, 1), np.int64), np.zeros((1, 1), np.int8), np.array([0]),
    ...              np.zeros(2, bool)).tolist()
    [0, 1]
    """
    out = np.empty(len(codes) * local.width, np.int64)
    count = _forward_step(local.successors, local.local_class, next_monitor, decision,
                          np.asarray(codes, np.int64), marks, out)
    return np.sort(out[:count])


@njit(cache=True)
def _values(successors, local_class, decision, n_monitor, ell, m_next, positions,
            next_values, value):  # pragma: no cover - compiled
    """V_{t+1} of the successors of local state ℓ entered in monitor position `m_next`."""
    for d in range(successors.shape[1]):
        target = successors[ell, d]
        if target < 0:
            value[d] = 0.0
            continue
        judged = decision[local_class[target], m_next]
        if judged != 0:
            value[d] = 1.0 if judged > 0 else 0.0
            continue
        position = positions[target * n_monitor + m_next] - 1
        # not in the layer: Φ can no longer be satisfied from there in time (value 0)
        value[d] = next_values[position] if position >= 0 else 0.0


@njit(cache=True)
def _mark_positions(positions, next_codes, sign):  # pragma: no cover - compiled
    for j in range(len(next_codes)):
        positions[next_codes[j]] = (j + 1) if sign > 0 else 0


@njit(cache=True)
def _layer_backup(
    successors, probabilities, actions, enabled, local_class, next_monitor, decision, codes,
    next_codes, next_values, maximise, positions, best, choice,
):  # pragma: no cover - compiled; checked against its twin in the tests
    _mark_positions(positions, next_codes, 1)
    _backup_range(successors, probabilities, actions, enabled, local_class, next_monitor,
                  decision, codes, next_values, maximise, positions, best, choice, 0,
                  len(codes))
    _mark_positions(positions, next_codes, -1)


@njit(cache=True, parallel=True)
def _layer_backup_parallel(
    successors, probabilities, actions, enabled, local_class, next_monitor, decision, codes,
    next_codes, next_values, maximise, positions, best, choice, n_chunks,
):  # pragma: no cover - compiled; checked against its twin in the tests
    # the codes in n_chunks contiguous ranges, one per task; each code's result is its own,
    # so the order the tasks run in changes nothing
    _mark_positions(positions, next_codes, 1)
    n = len(codes)
    for k in prange(n_chunks):
        _backup_range(successors, probabilities, actions, enabled, local_class,
                      next_monitor, decision, codes, next_values, maximise, positions, best,
                      choice, k * n // n_chunks, (k + 1) * n // n_chunks)
    _mark_positions(positions, next_codes, -1)


@njit(cache=True)
def _backup_range(
    successors, probabilities, actions, enabled, local_class, next_monitor, decision, codes,
    next_values, maximise, positions, best, choice, begin, end,
):  # pragma: no cover - compiled
    """The backup of codes ``begin … end − 1`` (positions already marked)."""
    n_monitor = next_monitor.shape[1]
    width = successors.shape[1]
    n_slots = probabilities.shape[2]
    value = np.empty(width)
    q = np.empty(n_slots)
    for i in range(begin, end):
        ell = codes[i] // n_monitor
        m_next = next_monitor[local_class[ell], codes[i] % n_monitor]
        _values(successors, local_class, decision, n_monitor, ell, m_next, positions,
                next_values, value)
        # Σ_d P[ℓ, d, e] · V_d for all slots e at once, d ascending; a zero V_d adds nothing
        q[:] = 0.0
        for d in range(width):
            v = value[d]
            if v != 0.0:
                for e in range(n_slots):
                    q[e] += probabilities[ell, d, e] * v
        # the first enabled best: slots ascend with the actions, and a later one replaces
        # the best only if strictly better
        first = True
        for e in range(n_slots):
            a = actions[ell, e]
            if a < 0:
                break
            if not enabled[ell, a]:
                continue
            if first or (q[e] > best[i] if maximise else q[e] < best[i]):
                best[i] = q[e]
                choice[i] = a
                first = False


@njit(cache=True)
def _layer_evaluate(
    successors, probabilities, actions, local_class, next_monitor, decision, codes, chosen,
    next_codes, next_values, positions, out,
):  # pragma: no cover - compiled; checked against its twin in the tests
    n_monitor = next_monitor.shape[1]
    width = successors.shape[1]
    _mark_positions(positions, next_codes, 1)
    value = np.empty(width)
    for i in range(len(codes)):
        ell = codes[i] // n_monitor
        m_next = next_monitor[local_class[ell], codes[i] % n_monitor]
        _values(successors, local_class, decision, n_monitor, ell, m_next, positions,
                next_values, value)
        slot = -1  # the chosen action's slot; none: no probability anywhere
        for e in range(actions.shape[1]):
            if actions[ell, e] == chosen[i]:
                slot = e
                break
        total = 0.0
        if slot >= 0:
            for d in range(width):
                if value[d] != 0.0:
                    total += probabilities[ell, d, slot] * value[d]
        out[i] = total
    _mark_positions(positions, next_codes, -1)


def layer_backup(local, next_monitor, decision, codes, next_codes, next_values,
                 maximise: bool, positions: np.ndarray,
                 parallel: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One backward step over the codes of a layer, compiled.

    As :func:`stlverify.product.reachable.layer_backup_twin`; `positions` is a zeroed int32
    array of at least ``local.n_local · W`` entries, left zeroed. With `parallel` (by default
    from :data:`PARALLEL_FROM` codes on) the codes are shared among numba's threads; each
    code's result is computed as in the serial kernel, so the two agree to the last bit.
    """
    best = np.empty(len(codes))
    choice = np.zeros(len(codes), np.int16)
    args = (local.successors, local.probabilities, local.actions, local.enabled,
            local.local_class,
            next_monitor, decision, np.asarray(codes, np.int64),
            np.asarray(next_codes, np.int64), next_values, maximise, positions, best, choice)
    if parallel is None:
        parallel = len(codes) >= PARALLEL_FROM
    if parallel:
        _layer_backup_parallel(*args, 4 * numba.get_num_threads())
    else:
        _layer_backup(*args)
    return best, choice.astype(choice_type(local.n_actions))


def layer_evaluate(local, next_monitor, decision, codes, chosen, next_codes, next_values,
                   positions: np.ndarray) -> np.ndarray:
    """Expected V_{t+1} under the action `chosen[i]` in each code, compiled.

    As :func:`stlverify.product.reachable.layer_evaluate_twin`.
    """
    out = np.empty(len(codes))
    _layer_evaluate(local.successors, local.probabilities, local.actions, local.local_class,
                    next_monitor,
                    decision, np.asarray(codes, np.int64), np.asarray(chosen, np.int64),
                    np.asarray(next_codes, np.int64), next_values, positions, out)
    return out


@njit(cache=True)
def _choice_widths(choice_of, branches, targets, states, scratch):  # pragma: no cover
    """The size of each state's union of successors over its actions."""
    n_actions = choice_of.shape[0]
    widths = np.zeros(len(states), np.int64)
    for i in range(len(states)):
        s = states[i]
        count = 0
        for a in range(n_actions):
            c = choice_of[a, s]
            if c < 0:
                continue
            for e in range(branches[c], branches[c + 1]):
                target = targets[e]
                # insert into the sorted distinct scratch[:count]
                k = count
                while k > 0 and scratch[k - 1] > target:
                    k -= 1
                if k > 0 and scratch[k - 1] == target:
                    continue
                for j in range(count, k, -1):
                    scratch[j] = scratch[j - 1]
                scratch[k] = target
                count += 1
        widths[i] = count
    return widths


@njit(cache=True)
def _choice_fill(choice_of, branches, targets, probabilities, states, successors, weights,
                 enabled):  # pragma: no cover - compiled; checked against ChoiceMDP.rows
    n_actions = choice_of.shape[0]
    width = successors.shape[1]
    for i in range(len(states)):
        s = states[i]
        count = 0
        for a in range(n_actions):
            c = choice_of[a, s]
            if c < 0:
                continue
            for e in range(branches[c], branches[c + 1]):
                target = targets[e]
                k = count
                while k > 0 and successors[i, k - 1] > target:
                    k -= 1
                if k > 0 and successors[i, k - 1] == target:
                    continue
                for j in range(count, k, -1):
                    successors[i, j] = successors[i, j - 1]
                successors[i, k] = target
                count += 1
        for d in range(count, width):
            successors[i, d] = -1
        for a in range(n_actions):
            c = choice_of[a, s]
            if c < 0:
                continue
            enabled[i, a] = branches[c + 1] > branches[c]
            for e in range(branches[c], branches[c + 1]):
                target = targets[e]
                lo, hi = 0, count  # binary search of the target's slot in the union
                while lo < hi:
                    mid = (lo + hi) // 2
                    if successors[i, mid] < target:
                        lo = mid + 1
                    else:
                        hi = mid
                weights[i, a, lo] += probabilities[e]


def choice_rows(choice_of, branches, targets, probabilities, states, widest: int):
    """The padded rows of `states` from a model kept by choices, compiled.

    As :func:`stlverify.product.reachable.choice_rows_twin` and
    :meth:`stlverify.mdp.choices.ChoiceMDP.rows` (the tests hold the three equal): per state
    the union of its actions' successors ascending, padded with -1, ``(n, A, D)``
    probabilities and ``(n, A)`` enabled actions. `widest` is the most entries of any choice.

    Returns
    -------
    tuple of ndarray
        ``successors (n, D)``, ``probabilities (n, A, D)``, ``enabled (n, A)``.
    """
    states = np.asarray(states, np.int64)
    A = choice_of.shape[0]
    scratch = np.empty(max(1, widest * A), np.int64)
    widths = _choice_widths(choice_of, branches, targets, states, scratch)
    width = max(1, int(widths.max(initial=0)))
    successors = np.full((len(states), width), -1, np.int64)
    weights = np.zeros((len(states), A, width))
    enabled = np.zeros((len(states), A), bool)
    _choice_fill(choice_of, branches, targets, probabilities, states, successors, weights,
                 enabled)
    return successors, weights, enabled
