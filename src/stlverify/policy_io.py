"""Schedulers out: a time-indexed policy with its monitor as a JSON file, and the DTMC it induces.

Storm cannot hand out the optimal scheduler of a step-bounded property (storm#23), nor apply
a scheduler to a model (storm#296). stlverify computes that scheduler for STL objectives;
this module writes it so that others can read, replay and check it:

- :func:`save_policy` writes a policy file (format below, docs/models.md, "Policy files"):
  the model's states and actions, the monitor the policy reads, and one entry
  ``(t, s, m) → action`` per product state the policy reaches from the initial state;
- :func:`load_policy` reads it back into a :class:`~stlverify.policy.Policy`, checked against
  a :class:`~stlverify.problem.Problem` when one is given;
- :func:`induced_dtmc` builds the DTMC the policy induces on model × monitor × time, with
  absorbing ``accept`` and ``reject``, and :func:`export_induced_drn` writes it as Storm's DRN,
  so that ``P=? [F "accept"]`` in Storm is the policy's probability of satisfying Φ.

The policies of :meth:`Problem.max_probability <stlverify.problem.Problem.max_probability>`
are supported — ``"exact"`` (the exact monitor, a formula of the paper's fragment) and
``"automaton"`` (the monitor compiled from any bounded formula) — and the learned ones of
:meth:`Problem.q_learning <stlverify.problem.Problem.q_learning>` on the F-MDP, ``"flags"``
(the paper's flags; judged, as always, on MDP × flags × exact monitor). A τ-MDP policy, which
reads whole histories, is not.

The policy file, version 1, is one JSON object::

    {"format": "stlverify-policy", "version": 1,
     "spec": "F[0,6] G[0,1] (x > 4 & y > 4)", "memory": "exact", "horizon": 7, "initial": 7,
     "model": {"n_states": 36, "actions": ["N", ...], "variables": ["x", "y"],
               "states": [{"index": 7, "name": null, "values": [1.5, 1.5]}, ...]},
     "monitor": {"kind": "exact", "n_states": 2, "initial": 0,
                 "atoms": ["x > 4 & y > 4"], "classes": [[false], [true]],
                 "next": [[0, 0], [1, 1]]},
     "entries": [[0, 7, 0, "NE"], [1, 14, 0, "NE"], ...]}

``monitor.next[l][m]`` is the monitor state after reading, in monitor state ``m``, a model
state of label class ``l``: the truth values ``classes[l]`` of the ``atoms`` (the state
formulas of the fragment's sub-formulae for the exact monitor, the predicates of Φ for the
compiled one, which also lists each state's ``verdict``: 1 accepted, -1 rejected, 0 open;
``kind`` is ``"exact"``, ``"compiled"`` or ``"flags"``).
An entry ``[t, s, m, a]`` says: at time ``t`` in model state ``s``, the monitor being in state
``m`` after reading ``s_0 … s_{t-1}``, take action ``a`` (by name). Entries list exactly the
``(t, s, m)`` the policy reaches from ``(0, initial, monitor.initial)`` while Φ is undecided,
sorted; ``model.states`` lists the states the entries name.

Examples
--------
>>> import pathlib, tempfile
>>> from stlverify import GridWorld, Problem
>>> world = GridWorld(6, 6)
>>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> best = problem.max_probability()
>>> path = pathlib.Path(tempfile.mkdtemp()) / "policy.json"
>>> written = save_policy(problem, best.policy, path)
>>> written.entries, written.monitor_states
(93, 2)
>>> again = load_policy(path, problem)
>>> problem.probability(again) == best.probability
True
>>> dtmc = induced_dtmc(problem, again)
>>> round(float(dtmc.probability()), 6), dtmc.n_states
(0.999887, 95)
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.errors import PolicyError, SizeError
from stlverify.files import write_atomically
from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, read_text
from stlverify.policy import Memory, Policy
from stlverify.solve.unrolled import ACCEPT, REJECT, UnrolledProduct

if TYPE_CHECKING:
    from stlverify.problem import Problem

__all__ = [
    "FILE_MEMORIES",
    "POLICY_FORMAT",
    "POLICY_VERSION",
    "InducedDTMC",
    "PolicyFile",
    "export_induced_drn",
    "induced_dtmc",
    "load_policy",
    "policy_document",
    "save_policy",
]

#: The ``format`` field of a policy file.
POLICY_FORMAT = "stlverify-policy"
#: The version of the policy file format this module writes and reads.
POLICY_VERSION = 1


@dataclass(frozen=True)
class PolicyFile:
    """What :func:`save_policy` wrote.

    Attributes
    ----------
    path : str
    entries : int
        ``(t, s, m)`` entries: the product states the policy reaches while Φ is undecided.
    monitor_states : int
    horizon : int
    """

    path: str
    entries: int
    monitor_states: int
    horizon: int


@dataclass(frozen=True, eq=False)
class InducedDTMC:
    """The DTMC a policy induces on model × monitor × time, reachable part.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix, shape ``(n, n)``
        Transition probabilities; ``reject`` (state 0) and ``accept`` (state 1) absorb.
    time, state, monitor_state : ndarray of int64, shape ``(n,)``
        ``(t, s, m)`` of each state, ``-1`` for reject and accept; m is the state of the
        monitor the policy reads (for a flag policy judged on MDP × flags × exact monitor,
        the flags: two states may then share ``(t, s, m)``).
    action : ndarray of int64, shape ``(n,)``
        The action the policy takes there (``-1`` for reject and accept).
    initial : int
        The state of ``(0, s_0, initial monitor state)``, or reject/accept if Φ is decided at
        once.
    labels : dict of str to ndarray of bool
        ``init``, ``accept`` and ``reject``.
    """

    matrix: sp.csr_matrix
    time: np.ndarray
    state: np.ndarray
    monitor_state: np.ndarray
    action: np.ndarray
    initial: int
    labels: dict[str, np.ndarray]

    @property
    def n_states(self) -> int:
        """Number of states, reject and accept included."""
        return self.matrix.shape[0]

    def probability(self) -> float:
        """``Pr[F accept]`` from :attr:`initial`: the policy's ``Pr[Φ]``, layer by layer.

        Every transition goes one layer forward in time, or into reject or accept, so the
        reachability probability is a finite backward sweep over the layers.
        """
        n = self.n_states
        value = np.zeros(n)
        value[ACCEPT] = 1.0
        order = np.argsort(-self.time, kind="stable")  # latest layer first, reject/accept last
        times = self.time[order]
        for t in np.unique(times[times >= 0])[::-1]:  # a loop over time layers
            rows = order[times == t]
            value[rows] = self.matrix[rows] @ value
        return float(np.clip(value[self.initial], 0.0, 1.0))


#: The memories a policy file may hold.
FILE_MEMORIES = (Memory.EXACT, Memory.AUTOMATON, Memory.FLAGS)


def _unrolled(problem: Problem, memory: Memory) -> tuple[UnrolledProduct, np.ndarray | None]:
    """The time-unrolled product a policy of `memory` is judged on, and for a flag policy the
    flag component of each of its monitor states (None when the policy reads them as they are)."""
    if memory == Memory.EXACT:
        return problem.unrolled, None
    if memory == Memory.AUTOMATON:
        from stlverify.solve.unrolled import unroll_automaton

        return unroll_automaton(problem.automaton_product, problem.initial), None
    if memory == Memory.FLAGS:
        from stlverify.monitors import JointMonitor
        from stlverify.solve.unrolled import unroll

        judged = problem.judged  # MDP x flags x exact monitor, or the F-MDP when aligned
        reader = None
        if isinstance(judged.monitor, JointMonitor):
            reader = judged.monitor.reader_state(np.arange(judged.shape[1]))
        return unroll(judged, problem.initial, problem.memory_budget), reader
    raise PolicyError(
        "policy memory: expected 'exact', 'automaton' (what Problem.max_probability returns) "
        f"or 'flags' (what Problem.q_learning returns), got {memory.value!r}"
    )


def _product(problem: Problem, memory: Memory):
    """The product whose monitor states a policy of `memory` reads."""
    name = {Memory.EXACT: "exact_product", Memory.AUTOMATON: "automaton_product",
            Memory.FLAGS: "flag_mdp"}[memory]
    return getattr(problem, name)  # built on first use: only the one asked for


def _check_fits(problem: Problem, policy: Policy) -> None:
    if not isinstance(policy, Policy):
        raise PolicyError(f"policy: expected a stlverify.policy.Policy, got {type(policy).__name__}")
    if policy.memory not in FILE_MEMORIES:
        _unrolled(problem, policy.memory)  # refuses it, naming the memories it takes
    product = _product(problem, policy.memory)
    policy.check(problem.model.n_actions, product.shape, problem.horizon)


def induced_dtmc(problem: Problem, policy: Policy) -> InducedDTMC:
    """The DTMC `policy` induces on the problem's model × monitor × time, from its initial state.

    Parameters
    ----------
    problem : Problem
    policy : Policy
        Memory ``"exact"``, ``"automaton"`` or ``"flags"``, reading the monitor of `problem`
        (a flag policy is judged on :attr:`Problem.judged`).

    Returns
    -------
    InducedDTMC
        Only the states the policy reaches; ``probability()`` equals
        ``problem.probability(policy)``.

    Raises
    ------
    PolicyError
        For another memory, a table that does not fit, or an action the model does not offer
        in a state the policy reaches.
    """
    _check_fits(problem, policy)
    unrolled, reader = _unrolled(problem, policy.memory)
    read = unrolled.monitor_state.copy()  # the monitor state the policy reads
    if reader is not None:
        read[2:] = reader[read[2:]]
    n = unrolled.n_states
    inner = np.arange(2, n)
    chosen = np.full(n, -1, np.int64)
    for t in range(unrolled.horizon):  # a loop over time layers
        rows = inner[unrolled.time[inner] == t]
        chosen[rows] = policy.actions_at(t, unrolled.state[rows], read[rows])
    pieces = []
    for a, matrix in enumerate(unrolled.mdp.transitions):  # a loop over actions
        mask = np.zeros(n)
        mask[inner[chosen[inner] == a]] = 1.0
        pieces.append(sp.diags(mask) @ matrix)
    absorbing = np.zeros(n)
    absorbing[[REJECT, ACCEPT]] = 1.0
    matrix = (sum(pieces) + sp.diags(absorbing)).tocsr()
    matrix.sort_indices()
    sums = np.asarray(matrix.sum(axis=1)).ravel()
    reached = np.sort(breadth_first_order(matrix, unrolled.initial, return_predecessors=False))
    empty = reached[np.abs(sums[reached] - 1.0) > 1e-9]
    if len(empty):
        i = int(empty[0])
        raise PolicyError(
            f"policy: at t = {unrolled.time[i]} in state {unrolled.state[i]} (monitor state "
            f"{unrolled.monitor_state[i]}) it takes action "
            f"{problem.model.actions[chosen[i]]!r}, which the model does not offer there"
        )
    keep = np.union1d([REJECT, ACCEPT], reached)
    index = np.full(n, -1, np.int64)
    index[keep] = np.arange(len(keep))
    sub = matrix[keep][:, keep].tocsr()
    sub.sort_indices()
    initial = int(index[unrolled.initial])
    ids = np.arange(len(keep))
    return InducedDTMC(
        matrix=sub,
        time=unrolled.time[keep].copy(),
        state=unrolled.state[keep].copy(),
        monitor_state=read[keep].copy(),
        action=chosen[keep],
        initial=initial,
        labels={"init": ids == initial, "accept": ids == ACCEPT, "reject": ids == REJECT},
    )


def _monitor_document(problem: Problem, memory: Memory) -> dict[str, Any]:
    product = _product(problem, memory)
    classes = product.labelling.classes
    if memory in (Memory.EXACT, Memory.FLAGS):
        monitor = product.monitor
        atoms = [str(sub.state_formula) for sub in problem.decomposition.subformulas]
        document = {"kind": memory.value, "n_states": int(monitor.n_states),
                    "initial": int(monitor.initial), "atoms": atoms,
                    "classes": classes.tolist(), "next": product.next_monitor.tolist()}
    else:
        monitor = product.monitor
        document = {"kind": "compiled", "n_states": int(monitor.n_states),
                    "initial": int(monitor.initial),
                    "atoms": [str(atom) for atom in monitor.atoms],
                    "classes": classes.tolist(), "next": monitor.next_state.T.tolist(),
                    "verdict": monitor.verdict.astype(int).tolist()}
    return document


def policy_document(problem: Problem, policy: Policy) -> dict[str, Any]:
    """The policy file's JSON object for `policy` on `problem` (see the module docstring).

    Raises
    ------
    PolicyError
        As :func:`induced_dtmc`.
    """
    dtmc = induced_dtmc(problem, policy)
    mdp = problem.model
    inner = np.flatnonzero(dtmc.time >= 0)
    order = inner[np.lexsort((dtmc.monitor_state[inner], dtmc.state[inner], dtmc.time[inner]))]
    keys = np.stack([dtmc.time[order], dtmc.state[order], dtmc.monitor_state[order]], axis=1)
    if len(order):  # a flag policy's (t, s, m) may occur under several exact-monitor states
        first = np.ones(len(order), bool)
        first[1:] = (keys[1:] != keys[:-1]).any(axis=1)
        order = order[first]
    entries = [
        [int(dtmc.time[i]), int(dtmc.state[i]), int(dtmc.monitor_state[i]),
         mdp.actions[int(dtmc.action[i])]]
        for i in order
    ]
    named = np.unique(dtmc.state[inner]).astype(int)
    names = mdp.state_names
    states = [
        {"index": int(s), "name": None if names is None else names[s],
         "values": [float(mdp.signal[v][s]) for v in mdp.variables]}
        for s in named
    ]
    return {
        "format": POLICY_FORMAT,
        "version": POLICY_VERSION,
        "spec": str(problem.formula),
        "memory": policy.memory.value,
        "horizon": int(problem.horizon),
        "initial": int(problem.initial),
        "model": {"n_states": int(mdp.n_states), "actions": list(mdp.actions),
                  "variables": list(mdp.variables), "states": states},
        "monitor": _monitor_document(problem, policy.memory),
        "entries": entries,
    }


def save_policy(problem: Problem, policy: Policy, path: str | os.PathLike[str]) -> PolicyFile:
    """Write `policy` on `problem` as a policy file (see the module docstring), atomically.

    Parameters
    ----------
    problem : Problem
        The model, Φ and the initial state the policy is for.
    policy : Policy
        ``"exact"``, ``"automaton"`` or ``"flags"``, e.g. ``problem.max_probability().policy``
        or ``problem.q_learning(...).policy``.
    path : str or path-like

    Returns
    -------
    PolicyFile

    Raises
    ------
    PolicyError
        As :func:`induced_dtmc`.
    OutputError
        If `path` names a device, a FIFO or a folder.
    """
    document = policy_document(problem, policy)
    write_atomically(path, json.dumps(document, separators=(",", ":")) + "\n")
    return PolicyFile(os.fspath(path), len(document["entries"]),
                      document["monitor"]["n_states"], document["horizon"])


def _field(document: dict, key: str, kind: type | tuple, where: str) -> Any:
    if key not in document:
        raise PolicyError(f"{where}: missing field {key!r}")
    value = document[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is int):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise PolicyError(f"{where}: {key}: expected {names}, got {json.dumps(value)[:60]}")
    return value


def _count(document: dict, key: str, where: str, low: int = 0) -> int:
    value = _field(document, key, int, where)
    if value < low:
        raise PolicyError(f"{where}: {key}: expected an integer >= {low}, got {value}")
    return value


def load_policy(
    path: str | os.PathLike[str],
    problem: Problem | None = None,
    *,
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
) -> Policy:
    """Read a policy file back into a time-indexed :class:`~stlverify.policy.Policy`.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`save_policy`.
    problem : Problem, optional
        The problem to apply it to. Then the file is checked against it — the same Φ, the same
        initial state, the model's states and action names, and the same monitor (states,
        initial state and, for every label class of the model, the same transitions) — and
        actions are matched by name; the policy is kept on the listed states only (a
        :class:`~stlverify.solve.reachable.ReachablePolicy`), and a product state the file
        does not list (one the policy never reaches) takes the first action its state offers.
        Without a problem, actions are the file's indices, in a dense ``(T, S, M)`` table
        whose unlisted entries are 0.
    max_input_size : int
        Largest file accepted, in bytes.

    Returns
    -------
    Policy
        Memory ``"exact"``, ``"automaton"`` or ``"flags"``, over ``(S, M)`` product states
        and T time layers.

    Raises
    ------
    PolicyError
        For a file that cannot be read, is not JSON, is not a policy file of this version, or
        does not fit `problem` (naming the first difference).
    SizeError
        Without a problem, if the dense ``(T, S, M)`` table would pass the default budget.
    """
    where = os.fspath(path)
    text = read_text(path, what="policy file", error=PolicyError, max_input_size=max_input_size)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise PolicyError(f"{where}:{error.lineno}:{error.colno}: invalid JSON: {error.msg}") \
            from None
    except RecursionError:
        raise PolicyError(f"{where}: JSON nested too deeply") from None
    if not isinstance(document, dict):
        raise PolicyError(f"{where}: expected a JSON object, got {type(document).__name__}")
    if document.get("format") != POLICY_FORMAT:
        raise PolicyError(
            f"{where}: not a policy file: expected format {POLICY_FORMAT!r}, got "
            f"{json.dumps(document.get('format'))[:60]}"
        )
    if document.get("version") != POLICY_VERSION:
        raise PolicyError(
            f"{where}: policy file version {json.dumps(document.get('version'))[:20]}; this "
            f"stlverify reads version {POLICY_VERSION}"
        )
    memory = Memory.parse(_field(document, "memory", str, where), f"{where}: memory")
    if memory not in FILE_MEMORIES:
        raise PolicyError(
            f"{where}: memory: expected 'exact', 'automaton' or 'flags', got {memory.value!r}"
        )
    T = _count(document, "horizon", where)
    initial = _count(document, "initial", where)
    model = _field(document, "model", dict, where)
    S = _count(model, "n_states", f"{where}: model", 1)
    actions = _field(model, "actions", list, f"{where}: model")
    if not actions or not all(isinstance(a, str) for a in actions):
        raise PolicyError(f"{where}: model: actions: expected a list of names")
    monitor = _field(document, "monitor", dict, where)
    M = _count(monitor, "n_states", f"{where}: monitor", 1)
    entries = _field(document, "entries", list, where)
    if problem is not None:
        action_index = _check_against(document, problem, memory, where)
    else:
        action_index = {name: a for a, name in enumerate(actions)}
    n = len(entries)
    times, states, memories = (np.zeros(n, np.int64) for _ in range(3))
    chosen = np.zeros(n, np.int16)
    for i, entry in enumerate(entries):
        if (
            not isinstance(entry, list) or len(entry) != 4
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in entry[:3])
            or not isinstance(entry[3], str)
        ):
            raise PolicyError(
                f"{where}: entries[{i}]: expected [t, state, monitor state, action name], got "
                f"{json.dumps(entry)[:60]}"
            )
        t, s, m, name = entry
        for value, size, what in ((t, T, "t"), (s, S, "state"), (m, M, "monitor state")):
            if not 0 <= value < size:
                raise PolicyError(
                    f"{where}: entries[{i}]: {what} {value} out of range 0..{size - 1}"
                )
        if name not in action_index:
            raise PolicyError(
                f"{where}: entries[{i}]: unknown action {name!r}, expected one of "
                f"{', '.join(action_index)}"
            )
        times[i], states[i], memories[i], chosen[i] = t, s, m, action_index[name]
    if problem is None and initial >= S:
        raise PolicyError(f"{where}: initial: state {initial} out of range 0..{S - 1}")
    if problem is not None:
        # kept on the listed states only, as the solvers keep theirs
        from stlverify.product.layers import monitor_layers
        from stlverify.solve.reachable import ReachablePolicy

        product = _product(problem, memory)
        layers = monitor_layers(product)
        for t in range(T):  # a loop over time layers
            here = times == t
            bad = layers.position(t, memories[here]) < 0
            if bad.any():
                i = int(np.flatnonzero(here)[np.argmax(bad)])
                raise PolicyError(
                    f"{where}: entries[{i}]: monitor state {int(memories[i])} does not occur "
                    f"at t = {t} with the formula undecided"
                )
        return ReachablePolicy.from_states(memory, product.shape, problem.model, layers, T,
                                           times, states, memories, chosen)
    if T * S * M * 2 > DEFAULT_MEMORY_BUDGET:
        raise SizeError(f"the policy's {T} x {S} x {M} action table", T * S * M * 2,
                        DEFAULT_MEMORY_BUDGET)
    table = np.zeros((T, S, M), np.int16)
    table[times, states, memories] = chosen
    return Policy(memory, table)


def _check_against(document: dict, problem: Problem, memory: Memory, where: str) -> dict:
    """Refuse a file written for another problem; the action indices by name."""
    from stlverify.errors import StlVerifyError
    from stlverify.stl.parse import parse

    spec = _field(document, "spec", str, where)
    try:
        same = parse(spec) == problem.formula
    except StlVerifyError:  # a spec that does not parse is no spec of this problem
        same = False
    if not same:
        raise PolicyError(
            f"{where}: the policy is for the formula {spec!r}, not {str(problem.formula)!r}"
        )
    expected = (Memory.EXACT, Memory.FLAGS) if problem.in_fragment else (Memory.AUTOMATON,)
    if memory not in expected:
        raise PolicyError(
            f"{where}: memory {memory.value!r}: a policy for {problem.formula} reads "
            f"{' or '.join(repr(m.value) for m in expected)}"
        )
    if document["horizon"] != problem.horizon:
        raise PolicyError(
            f"{where}: horizon {document['horizon']}, but the formula's is {problem.horizon}"
        )
    if document["initial"] != problem.initial:
        raise PolicyError(
            f"{where}: the policy was written for initial state {document['initial']}, not "
            f"{problem.initial}: its entries cover only what that state reaches"
        )
    model = document["model"]
    mdp = problem.model
    if model["n_states"] != mdp.n_states:
        raise PolicyError(
            f"{where}: the policy's model has {model['n_states']} states, this one "
            f"{mdp.n_states}"
        )
    missing = [name for name in model["actions"] if name not in mdp.actions]
    if missing:
        raise PolicyError(f"{where}: action {missing[0]!r} is not an action of the model")
    ours = _monitor_document(problem, memory)
    theirs = document["monitor"]
    for key in ("kind", "n_states", "initial", "atoms"):  # a loop over four fields
        if theirs.get(key) != ours[key]:
            raise PolicyError(
                f"{where}: the policy's monitor differs from the monitor of "
                f"{problem.formula} on this model ({key}: {json.dumps(theirs.get(key))[:60]}, "
                f"expected {json.dumps(ours[key])[:60]})"
            )
    classes = theirs.get("classes")
    following = theirs.get("next")
    if not isinstance(classes, list) or not isinstance(following, list) or \
            len(classes) != len(following):
        raise PolicyError(f"{where}: monitor: expected lists 'classes' and 'next' of one length")
    rows = {json.dumps(c): row for c, row in zip(classes, following)}
    for c, row in zip(ours["classes"], ours["next"]):
        if rows.get(json.dumps(c)) != row:
            raise PolicyError(
                f"{where}: the policy's monitor differs from the monitor of "
                f"{problem.formula} on this model (next, label class {json.dumps(c)})"
            )
    if "verdict" in ours and theirs.get("verdict") != ours["verdict"]:
        raise PolicyError(f"{where}: the policy's monitor differs in its verdicts")
    return {name: mdp.action_index(name) for name in model["actions"]}


def export_induced_drn(problem: Problem, policy: Policy, path: str | os.PathLike[str]) -> int:
    """Write the DTMC `policy` induces (:func:`induced_dtmc`) in Storm's DRN format.

    States carry the labels ``init``, ``accept`` and ``reject``; Storm's ``P=? [F "accept"]``
    from the initial state is the policy's ``Pr[Φ]``. Each state's ``(t, s, m)`` is written as
    a comment.

    Returns
    -------
    int
        The number of states written.

    Raises
    ------
    PolicyError
        As :func:`induced_dtmc`.
    OutputError
        If `path` names a device, a FIFO or a folder.
    """
    dtmc = induced_dtmc(problem, policy)
    matrix = dtmc.matrix
    lines = ["// Exported by stlverify: the DTMC a policy induces on model x monitor x time",
             f"// spec: {problem.formula}", "@type: DTMC", "@parameters", "", "@reward_models",
             "", "@nr_states", str(dtmc.n_states), "@nr_choices", str(dtmc.n_states), "@model"]
    for i in range(dtmc.n_states):  # a loop over states, writing text
        names = [label for label in ("init", "accept", "reject") if dtmc.labels[label][i]]
        where = ("reject" if i == REJECT else "accept") if i in (REJECT, ACCEPT) else (
            f"t={dtmc.time[i]} s={dtmc.state[i]} m={dtmc.monitor_state[i]} "
            f"a={problem.model.actions[dtmc.action[i]]}"
        )
        lines.append(f"state {i} {' '.join(names)}".rstrip())
        lines.append(f"//{where}")
        lines.append("\taction 0")
        start, end = matrix.indptr[i], matrix.indptr[i + 1]
        for j, p in zip(matrix.indices[start:end], matrix.data[start:end]):
            lines.append(f"\t\t{j} : {float(p)!r}")
    write_atomically(path, "\n".join(lines) + "\n")
    return dtmc.n_states
