"""Any agent, exactly: the exact value of a black-box policy that maps observations to actions.

An *agent* is a callable that receives a batch of observations and returns a batch of
actions, the shape of a deep-RL library's ``predict``: ``agent(observations) -> actions``.
The observations are those of the Gymnasium environments of :mod:`stlverify.envs`:

===================  ==========================================================================
``observation``      one observation (an ``int64`` entry of the batch)
===================  ==========================================================================
``"fmdp"``           the F-MDP state ``s · M + m`` of :class:`~stlverify.envs.FlagMDPEnv`:
                     s the MDP state, m the paper's flag state (``M = FlagMDP.shape[1]``)
``"tau"``            the τ-MDP history index of :class:`~stlverify.envs.TauMDPEnv`
                     (``TauMDP.histories.history(index)`` gives the states)
``"automaton"``      ``s · M + m`` of :class:`~stlverify.envs.AutomatonEnv`: m the compiled
                     monitor's state after ``s_0 … s_{t−1}``, before reading s
===================  ==========================================================================

The batch is a one-dimensional ``int64`` array of shape ``(n,)``; with
``time_in_observation=True`` it is the dictionary ``{"state": (n,) int64, "t": (n,) int64}``,
the batch form of the environments' ``Dict(state, t)`` observation (as stable-baselines3
batches a ``Dict`` space). The agent returns integer actions of shape ``(n,)`` (``(n, 1)`` is
accepted too), each an action index ``0 … A − 1`` enabled in the observed state's MDP state
(:attr:`MDP.enabled <stlverify.mdp.model.MDP.enabled>`). A stable-baselines3 model is the
agent ``lambda batch: model.predict(batch, deterministic=True)[0]``.

**How it is evaluated.** A forward pass over the time layers ``t = 0 … T − 1`` of the product
the observations come from: layer t holds the distinct product states reached at t with Φ
still undecided before step t (every state the environment would show the agent at t); the
agent is called once on their observations (distinct ones only, so that one call cannot give
one observation two actions); the actions are recorded, and the next layer is the successors
of the states still undecided after step t under their recorded actions. The recorded actions
form a time-indexed :class:`~stlverify.policy.Policy` (each unreached entry the MDP state's
first enabled action), which the exact engine evaluates over the reached states
(:meth:`Problem.probability <stlverify.problem.Problem.probability>`). So the agent is called
at most T times — once per layer, and not for a layer that is empty — and an agent that
implements a policy gets exactly, to the bit, the value of that policy: the engine reads the
same actions in the same states. At ``t = T`` the environment asks for an action too, but no
action there changes the probability, so the agent is not asked.

Examples
--------
A stationary agent over F-MDP observations (a lookup table) is worth exactly its table:

>>> import numpy as np
>>> from stlverify import GridWorld, Policy, Problem
>>> world = GridWorld(6, 6)
>>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> table = np.full((36, 2), 7)            # NE everywhere
>>> table[world.cell_of(4.5, 4.5)] = 8     # then stay
>>> agent = lambda batch: table.ravel()[batch]
>>> exact = agent_policy(problem, agent)
>>> exact.calls, problem.probability(exact.policy) == problem.probability(Policy("flags", table))
(7, True)
"""

from __future__ import annotations

import importlib
import importlib.util
import keyword
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stlverify.errors import AgentError, PolicyError
from stlverify.policy import Memory, Policy
from stlverify.solve.objective import undecided

if TYPE_CHECKING:
    from stlverify.problem import Problem

__all__ = ["OBSERVATIONS", "AgentPolicy", "agent_policy", "load_agent"]

#: The observation encodings an agent may read (the module docstring's table).
OBSERVATIONS = ("fmdp", "tau", "automaton")

_MEMORY = {"fmdp": Memory.FLAGS, "tau": Memory.TAU, "automaton": Memory.AUTOMATON}


@dataclass(frozen=True, eq=False)
class AgentPolicy:
    """The policy an agent follows on the states it reaches, as its forward pass recorded it.

    Attributes
    ----------
    policy : Policy
        Time-indexed, ``(T, S, M)`` (``"flags"``, ``"automaton"``) or ``(T, n)`` (``"tau"``):
        the agent's action in each state reached at t, each other entry its MDP state's first
        enabled action.
    calls : int
        How many times the agent was called (at most T, one per non-empty layer).
    observations : int
        Observations it was shown, over all calls.
    layer_sizes : tuple of int
        Product states reached at each ``t = 0 … T − 1`` with Φ undecided before step t.
    observation : str
        ``"fmdp"``, ``"tau"`` or ``"automaton"``.
    seen : ndarray of int64
        The distinct observations (state parts, without t) the agent was shown, ascending.
        For a stationary policy's lookup agent these are the entries of its table the value
        depends on: another policy that agrees with it there reaches the same states and has
        the same value, to the bit.
    """

    policy: Policy
    calls: int
    observations: int
    layer_sizes: tuple[int, ...]
    observation: str
    seen: np.ndarray


def _observation_kind(problem: Problem, observation: str | None) -> str:
    if observation is None:
        return "fmdp" if problem.in_fragment else "automaton"
    if observation not in OBSERVATIONS:
        raise AgentError(f"observation: expected one of {OBSERVATIONS}, got {observation!r}")
    if observation != "automaton" and not problem.in_fragment:
        raise AgentError(
            f"observation={observation!r}: the {'F-MDP' if observation == 'fmdp' else 'τ-MDP'}"
            f" is the paper's construction for its fragment, and {problem.formula} is outside"
            " it; use observation='automaton'"
        )
    return observation


def _ask(agent: Callable, batch: Any, n: int, t: int, n_actions: int) -> np.ndarray:
    """Call the agent on a batch of n observations; its actions as int64, shape ``(n,)``."""
    try:
        answer = agent(batch)
    except Exception as error:  # the agent is the user's code: report it in one line
        raise AgentError(
            f"agent: the call at t = {t} on {n} observations raised "
            f"{type(error).__name__}: {error}"
        ) from error
    if isinstance(answer, tuple):
        raise AgentError(
            f"agent: expected an array of {n} actions, got a tuple of {len(answer)} (for "
            "stable-baselines3 pass lambda batch: model.predict(batch, deterministic=True)[0])"
        )
    try:
        actions = np.asarray(answer)
    except Exception as error:
        raise AgentError(f"agent: expected an array of {n} actions, got "
                         f"{type(answer).__name__} ({error})") from None
    if actions.shape == (n, 1):
        actions = actions[:, 0]
    if actions.shape != (n,):
        raise AgentError(
            f"agent: at t = {t}, expected actions of shape ({n},) for {n} observations, got "
            f"shape {actions.shape}"
        )
    if actions.dtype.kind not in "iu":
        raise AgentError(
            f"agent: at t = {t}, expected integer actions, got dtype {actions.dtype}"
        )
    if n and (actions.min() < 0 or actions.max() >= n_actions):
        bad = actions[(actions < 0) | (actions >= n_actions)][0]
        raise AgentError(
            f"agent: at t = {t}, action {bad} out of range 0..{n_actions - 1}"
        )
    return actions.astype(np.int64)


def _batch(codes: np.ndarray, t: int, time_in_observation: bool) -> Any:
    if time_in_observation:
        return {"state": codes, "t": np.full(len(codes), t, np.int64)}
    return codes


def agent_policy(
    problem: Problem,
    agent: Callable[[Any], Any],
    observation: str | None = None,
    *,
    time_in_observation: bool = False,
) -> AgentPolicy:
    """Run the agent forward over the reached layers, once per layer, and record its policy.

    Parameters
    ----------
    problem : Problem
    agent : callable
        ``agent(batch) -> actions`` (see the module docstring for the encoding).
    observation : {"fmdp", "tau", "automaton"}, optional
        Which environment's observations the agent reads: the F-MDP's by default for a
        formula of the paper's fragment, the compiled monitor's otherwise.
    time_in_observation : bool
        Pass ``{"state": ..., "t": ...}`` batches (the environments' option of that name).

    Returns
    -------
    AgentPolicy

    Raises
    ------
    AgentError
        If `agent` is not callable, raises, or returns actions of the wrong shape or type,
        out of range, or not enabled in the observed state; for an unknown `observation`, or
        ``"fmdp"``/``"tau"`` outside the fragment.
    SizeError
        If the τ-MDP's ``(T, n)`` table would exceed the problem's memory budget.

    Examples
    --------
    On the compiled monitor of a formula outside the fragment, an agent that always moves E:

    >>> import numpy as np
    >>> from stlverify import GridWorld, Policy, Problem
    >>> world = GridWorld(6, 6)
    >>> problem = Problem(world, "F[0,5] x > 4", world.cell_of(0.5, 0.5))
    >>> east = agent_policy(problem, lambda batch: np.full(len(batch), 6))
    >>> shape = problem.automaton_product.shape
    >>> east.observation, east.calls, east.policy.actions.shape == (5, *shape)
    ('automaton', 5, True)
    >>> always = Policy("automaton", np.full(shape, 6))
    >>> problem.probability(east.policy) == problem.probability(always)
    True
    """
    if not callable(agent):
        raise AgentError(f"agent: expected a callable, got {type(agent).__name__}")
    if not isinstance(time_in_observation, bool):
        raise AgentError(
            f"time_in_observation: expected True or False, got {time_in_observation!r}"
        )
    kind = _observation_kind(problem, observation)
    mdp = problem.model
    T = problem.horizon
    first = mdp.first_enabled
    if kind == "automaton":
        walk = _AutomatonWalk(problem)
    elif kind == "tau":
        walk = _TauWalk(problem)
    else:
        walk = _FlagWalk(problem)
    table = walk.table(first)
    layer = walk.start()
    calls = shown = 0
    sizes, every = [], [np.zeros(0, np.int64)]
    for t in range(T):  # a loop over time layers: one agent call each
        sizes.append(len(layer))
        if len(layer) == 0:
            continue
        seen, back = np.unique(walk.observe(layer), return_inverse=True)
        answer = _ask(agent, _batch(seen, t, time_in_observation), len(seen), t, mdp.n_actions)
        calls, shown = calls + 1, shown + len(seen)
        every.append(seen)
        actions = answer[back.ravel()]
        states = walk.mdp_states(layer)
        offered = mdp.enabled[states, actions]
        if not offered.all():
            i = int(np.argmin(offered))
            s, a = int(states[i]), int(actions[i])
            raise AgentError(
                f"agent: at t = {t}, observation {int(walk.observe(layer[i:i + 1])[0])} "
                f"(state {s}) it takes action {a} ({mdp.actions[a]!r}), which is not enabled "
                f"there; expected one of "
                f"{', '.join(repr(mdp.actions[b]) for b in np.flatnonzero(mdp.enabled[s]))}"
            )
        walk.record(table, t, layer, actions)
        layer = walk.advance(t, layer, actions)
    try:
        policy = Policy(_MEMORY[kind], table)
    except PolicyError as error:  # pragma: no cover - actions were range-checked above
        raise AgentError(str(error)) from None
    return AgentPolicy(policy, calls, shown, tuple(sizes), kind,
                       np.unique(np.concatenate(every)))


class _FlagWalk:
    """Layers of MDP × flags × exact monitor (the F-MDP itself when Φ is aligned)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.flags = problem.flag_mdp
        self.judged = problem.judged
        self.decomposition = problem.decomposition
        monitor = self.judged.monitor
        self.M = self.judged.shape[1]
        self.reader = (monitor.reader_state(np.arange(self.M)) if self.judged is not self.flags
                       else np.arange(self.M))

    def table(self, first: np.ndarray) -> np.ndarray:
        S, M = self.flags.shape
        table = np.empty((self.problem.horizon, S, M), np.int16)
        table[...] = first[None, :, None]
        return table

    def start(self) -> np.ndarray:
        return np.array([self.judged.initial_state(self.problem.initial)], np.int64)

    def observe(self, layer: np.ndarray) -> np.ndarray:
        s, m = np.divmod(layer, self.M)
        return s * self.flags.shape[1] + self.reader[m]

    def mdp_states(self, layer: np.ndarray) -> np.ndarray:
        return layer // self.M

    def record(self, table, t, layer, actions) -> None:
        s, m = np.divmod(layer, self.M)
        table[t, s, self.reader[m]] = actions

    def advance(self, t, layer, actions) -> np.ndarray:
        s, m = np.divmod(layer, self.M)
        keep = undecided(self.decomposition, t, self.judged.sat[s, m])
        return _successors(self.judged, layer[keep], actions[keep])


class _AutomatonWalk:
    """Layers of MDP × compiled monitor; a state is undecided before step t if m is open."""

    def __init__(self, problem: Problem) -> None:
        from stlverify.monitors.compiled import Verdict

        self.problem = problem
        self.product = problem.automaton_product
        self.M = self.product.shape[1]
        self.open = self.product.monitor.verdict == Verdict.OPEN

    def table(self, first: np.ndarray) -> np.ndarray:
        S, M = self.product.shape
        table = np.empty((self.problem.horizon, S, M), np.int16)
        table[...] = first[None, :, None]
        return table

    def start(self) -> np.ndarray:
        start = np.array([self.product.initial_state(self.problem.initial)], np.int64)
        return start[self.open[start % self.M]]

    def observe(self, layer: np.ndarray) -> np.ndarray:
        return layer

    def mdp_states(self, layer: np.ndarray) -> np.ndarray:
        return layer // self.M

    def record(self, table, t, layer, actions) -> None:
        s, m = np.divmod(layer, self.M)
        table[t, s, m] = actions

    def advance(self, t, layer, actions) -> np.ndarray:
        s, m = np.divmod(layer, self.M)
        keep = self.open[self.product.after_reading(s, m)]  # reading s_t leaves Φ open
        following = _successors(self.product, layer[keep], actions[keep])
        return following[self.open[following % self.M]]


class _TauWalk:
    """Layers of the τ-MDP's histories."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.tau = problem.tau_mdp
        self.decomposition = problem.decomposition
        self.last = np.asarray(self.tau.last, np.int64)
        self.sat = np.asarray(self.tau.sat, bool)

    def table(self, first: np.ndarray) -> np.ndarray:
        from stlverify.budget import MemoryBudget

        n, T = self.tau.n_states, self.problem.horizon
        budget = MemoryBudget(self.problem.memory_budget, used=self.tau.memory_bytes)
        budget.reserve(T * n * 2, f"an agent's ({T}, {n}) action table over τ-MDP histories")
        table = np.empty((T, n), np.int16)
        table[...] = first[self.last][None, :]
        return table

    def start(self) -> np.ndarray:
        return np.array([self.tau.initial_state(self.problem.initial)], np.int64)

    def observe(self, layer: np.ndarray) -> np.ndarray:
        return layer

    def mdp_states(self, layer: np.ndarray) -> np.ndarray:
        return self.last[layer]

    def record(self, table, t, layer, actions) -> None:
        table[t, layer] = actions

    def advance(self, t, layer, actions) -> np.ndarray:
        keep = undecided(self.decomposition, t, self.sat[layer])
        layer, actions = layer[keep], actions[keep]
        indptr, targets = self.tau.successors(layer)
        source = np.repeat(np.arange(len(layer)), np.diff(indptr))
        s, s_next, chosen = self.last[layer][source], self.last[targets], actions[source]
        probability = np.zeros(len(targets))
        transitions = self.problem.model.transitions
        for action in np.unique(chosen):  # a loop over actions
            rows = chosen == action
            probability[rows] = np.asarray(
                transitions[int(action)][s[rows], s_next[rows]]
            ).ravel()
        return np.unique(targets[probability > 0])


def _successors(product: Any, layer: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The distinct product states one step after `layer` under `actions` (positive moves)."""
    found = [np.zeros(0, np.int64)]
    for action in np.unique(actions):  # a loop over actions
        rows = np.flatnonzero(actions == action)
        _, targets, probabilities = product.transitions_from(layer[rows], int(action))
        found.append(np.asarray(targets, np.int64)[probabilities > 0])
    return np.unique(np.concatenate(found))


def load_agent(spec: str) -> Callable[[Any], Any]:
    """The callable named by ``module:callable`` (``stlverify evaluate --agent``).

    Parameters
    ----------
    spec : str
        ``package.module:name`` (``name`` may be dotted, ``module:Class.method``), imported
        with :func:`importlib.import_module` — the current folder first on the search path
        during the import, as ``python -m`` has it — or ``path/to/file.py:name``, loaded from
        that file. Nothing is evaluated but the module's own import.

    Returns
    -------
    callable

    Raises
    ------
    AgentError
        For a spec of the wrong form, a module that cannot be found or raises while
        imported, a missing attribute, or one that is not callable.

    Examples
    --------
    >>> load_agent("numpy:argmax").__name__
    'argmax'
    >>> load_agent("numpy")
    Traceback (most recent call last):
        ...
    stlverify.errors.AgentError: --agent: expected module:callable, got 'numpy'
    """
    if not isinstance(spec, str) or spec.count(":") < 1:
        raise AgentError(f"--agent: expected module:callable, got {spec!r}")
    module_part, _, attribute = spec.rpartition(":")
    names = attribute.split(".")
    if not module_part or not all(name.isidentifier() and not keyword.iskeyword(name)
                                  for name in names):
        raise AgentError(f"--agent: expected module:callable, got {spec!r}")
    from_file = module_part.endswith(".py") or os.sep in module_part
    if not from_file and not all(part.isidentifier() for part in module_part.split(".")):
        raise AgentError(f"--agent: {module_part!r} is neither a module name nor a .py file")
    try:
        module = _import_file(module_part) if from_file else _import_module(module_part)
    except AgentError:
        raise
    except (Exception, SystemExit) as error:
        raise AgentError(
            f"--agent: importing {module_part} failed: {type(error).__name__}: {error}"
        ) from None
    found: Any = module
    for depth, name in enumerate(names):
        if not hasattr(found, name):
            where = ".".join([module_part, *names[:depth]]) if not from_file else module_part
            raise AgentError(f"--agent: {where} has no attribute {name!r}")
        found = getattr(found, name)
    if not callable(found):
        raise AgentError(f"--agent: {spec} is {type(found).__name__}, not a callable")
    return found


def _import_module(name: str) -> Any:
    here = os.getcwd()
    added = here not in sys.path
    if added:
        sys.path.insert(0, here)
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as error:
        if error.name is not None and name.startswith(error.name):
            raise AgentError(f"--agent: no module named {error.name!r}") from None
        raise
    finally:
        if added and here in sys.path:
            sys.path.remove(here)


def _import_file(path: str) -> Any:
    if not os.path.isfile(path):
        raise AgentError(f"--agent: {path} is not a file")
    name = "_stlverify_agent_" + os.path.splitext(os.path.basename(path))[0].replace("-", "_")
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise AgentError(f"--agent: cannot load {path} as a Python module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
