"""Gymnasium environments over the F-MDP, the τ-MDP and MDP × compiled monitor of any formula.

This module needs the ``gym`` extra (``pip install 'stlverify[gym]'``, which brings
``gymnasium>=1.0``); it imports :mod:`gymnasium` at its top, and nothing else in stlverify
imports it. Importing it registers ``stlverify/PaperGrid-v0`` and
``stlverify/PaperGridAutomaton-v0`` (:func:`register_envs`).

For any bounded formula, fragment or not, :class:`AutomatonEnv` runs MDP × the compiled
monitor with the reward of Problem 1 itself — 1 at the step where Φ is accepted, the episode
over at the decision — so a policy's expected return is its satisfaction probability (see its
docstring). The rest of this docstring is about the paper's two products.

An episode is one trajectory ``s_0 … s_T`` (T = hrz(Φ)) of a product: the paper's F-MDP
(:class:`FlagMDPEnv`, observation ``s · M + m``) or the τ-MDP (:class:`TauMDPEnv`,
observation the history index). Step t is taken in the observed state x_t and follows the
Q-learning kernel (:mod:`stlverify.learn.kernels`) step for step:

- **reward** ``r_t = R(x_t, t)``: ``e^{β·sat(x_t)}`` (outer F) or ``−e^{−β·sat(x_t)}``
  (outer G) when t is a window time ``a+H … b+H``, 0 otherwise; ``reward="count"`` gives
  ``sat(x_t)`` (docs/semantics.md, "Rewards and the count form"). ``sat`` is the product's
  own, the one the kernel rewards;
- **verdict**: window t decides Φ as in docs/semantics.md, "Problems 1 and 3"
  (:func:`stlverify.solve.objective.verdict`) — outer F accepts at the first satisfied window,
  outer G rejects at the first unsatisfied one, and the window at ``t = T`` decides whatever is
  left. The verdict is always the true Φ: a misaligned formula's flags are backed by the exact
  monitor (:class:`~stlverify.monitors.ExactMonitor`), run alongside;
- **termination**: ``terminated`` is True once Φ is decided (``terminate_on_decision=True``,
  the default) and always at ``t = T``; ``truncated`` is always False. A step that ends the
  episode does not move: its observation is the state x_t whose window ended it. Otherwise
  the product moves to ``x_{t+1}``, drawing on ``self.np_random`` only.

An episode therefore makes at most ``T + 1`` steps, one per kernel update. With
``terminate_on_decision=False`` it always makes exactly ``T + 1``, and its return is, in
distribution, the kernel's per-episode return under the same policy. With the default the
return stops at the decision, and for large β the verdict dominates it — closer to Problem
1's objective than to Problem 3's, whose rewards go on after Φ is decided.

The observation is the product state alone, as the paper's agent sees it; a stationary
agent cannot tell the time. ``time_in_observation=True`` makes it the dictionary
``{"state": x_t, "t": t}`` (space ``Dict(state=Discrete(n_states), t=Discrete(T + 1))``),
for agents that learn time-dependent policies. ``info`` holds ``t``, ``mdp_state``, ``sat``
(the product's verdict on the window ending at the observed state), ``window`` (whether t is
a window time), ``decided``, ``satisfied`` once decided, and ``action_mask``: Gymnasium's
convention, an ``np.int8`` array of shape ``(n_actions,)``, 1 where the observed state's MDP
state offers the action (:attr:`MDP.enabled`; docs/semantics.md, "Enabled actions"), ready for
``env.action_space.sample(mask=info["action_mask"])``. Stepping with a disabled action is an
:class:`~stlverify.errors.EnvError`.

Examples
--------
A three-state chain walked to the right; ``F[0,2] G[0,0] x > 1.5`` accepts at t = 2:

>>> from stlverify.mdp.model import MDP
>>> chain = MDP.from_dense([[[0, 1, 0], [0, 0, 1], [0, 0, 1]]], {"x": [0.0, 1.0, 2.0]},
...                        initial=0)
>>> env = FlagMDPEnv(chain, "F[0,2] G[0,0] x > 1.5", reward="count")
>>> env.reset(seed=0)      # doctest: +NORMALIZE_WHITESPACE
(0, {'t': 0, 'mdp_state': 0, 'sat': False, 'window': True, 'decided': False,
     'action_mask': array([1], dtype=int8)})
>>> [env.step(0)[1:3] for _ in range(3)]      # (reward, terminated) at t = 0, 1, 2
[(0.0, False), (0.0, False), (1.0, True)]
"""

from __future__ import annotations

import math
import numbers
import sys
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from stlverify.errors import EnvError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor
from stlverify.policy import Memory
from stlverify.monitors.compiled import Verdict
from stlverify.product import FlagMDP, TauMDP
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.objective import check_reward_beta, verdict
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition

__all__ = [
    "PAPER_GRID_ID",
    "PAPER_GRID_AUTOMATON_ID",
    "REWARDS",
    "EnvError",
    "FlagMDPEnv",
    "TauMDPEnv",
    "AutomatonEnv",
    "paper_grid",
    "paper_grid_automaton",
    "register_envs",
]

#: The reward forms the environments accept (as :func:`stlverify.learn.q_learning`).
REWARDS = ("paper", "count")

#: The registered id of the paper's grid world.
PAPER_GRID_ID = "stlverify/PaperGrid-v0"

#: The registered id of the paper's grid world with any bounded formula (:class:`AutomatonEnv`).
PAPER_GRID_AUTOMATON_ID = "stlverify/PaperGridAutomaton-v0"

#: Plain bounded reachability, outside the paper's fragment: the automaton environment's default.
REACH = "F[0,6] (x>4 & y>4)"

#: Case study 1 and its initial point, the registered environment's defaults.
CASE_STUDY_1 = "F[0,6] G[0,1] (x>4 & y>4)"
CASE_STUDY_1_INITIAL = "1.5,1.5"

_MEMORIES = (Memory.FLAGS.product_name, Memory.TAU.product_name)


class _ProductEnv(gymnasium.Env):
    """What both environments share; subclasses build the product and read its states."""

    # render_fps is declared so that Gymnasium's checkers have a rate for the ansi frames
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        product: FlagMDP | TauMDP,
        mdp_state: np.ndarray,
        beta: float,
        initial: int | None,
        reward: str,
        render_mode: str | None,
        time_in_observation: bool,
        terminate_on_decision: bool,
    ) -> None:
        super().__init__()
        if reward not in REWARDS:
            raise EnvError(f"reward: expected one of {REWARDS}, got {reward!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvError(
                f"render_mode: expected None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        for flag, what in (
            (time_in_observation, "time_in_observation"),
            (terminate_on_decision, "terminate_on_decision"),
        ):
            if not isinstance(flag, bool):
                raise EnvError(f"{what}: expected True or False, got {flag!r}")
        self.product = product
        self.mdp = product.mdp
        self.decomposition = product.decomposition
        self.reward_form = reward
        self.beta = check_reward_beta(beta, self.decomposition, reward, EnvError)
        self.render_mode = render_mode
        self.time_in_observation = time_in_observation
        self.terminate_on_decision = terminate_on_decision
        #: the MDP state episodes start in (checked here, so that reset cannot fail)
        self.initial = int(mdp_state[product.initial_state(initial)])
        self.horizon = self.decomposition.T

        self._mdp_state = np.asarray(mdp_state, np.int64)
        self._sat = np.asarray(product.sat, bool).ravel()
        self._reward = _reward_table(self._sat, self.decomposition.outer, reward, self.beta)
        self._window = np.zeros(self.horizon + 1, bool)
        self._window[list(self.decomposition.window_times)] = True
        self._class_of = product.labelling.class_of
        self._action_mask = self.mdp.enabled.astype(np.int8)  # (S, A), Gymnasium's dtype
        if product.is_exact:
            self._judge = None
        else:  # the flags test shifted windows: decide Φ with the exact monitor
            classes = product.labelling.classes
            exact = ExactMonitor(self.decomposition, product.memory_budget)
            self._judge = (exact.initial, exact.update(classes), exact.sat(classes))

        self.action_space = spaces.Discrete(product.n_actions)
        states = spaces.Discrete(product.n_states)
        if time_in_observation:
            self.observation_space = spaces.Dict(
                {"state": states, "t": spaces.Discrete(self.horizon + 1)}
            )
        else:
            self.observation_space = states

        self._x: int | None = None
        self._t = 0
        self._judge_state = 0
        self._decided = False
        self._satisfied = False
        self._ended = False

    # -- the Gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode at ``(s_0, initial memory)``, t = 0.

        Parameters
        ----------
        seed : int, optional
            Reseeds ``self.np_random``, the only source of randomness.
        options : dict, optional
            ``{"initial": state}`` starts this episode (only) in another MDP state.

        Returns
        -------
        observation, info
        """
        super().reset(seed=seed)
        initial = initial_of(options, self.initial)
        self._x = self.product.initial_state(initial)
        self._t = 0
        self._judge_state = 0 if self._judge is None else self._judge[0]
        self._decided = self._satisfied = self._ended = False
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Take `action` at time t: reward ``r_t``, the verdict of window t, then move.

        Returns
        -------
        observation, reward, terminated, truncated, info
            ``truncated`` is always False: the environment ends its episodes itself.

        Raises
        ------
        EnvError
            For an action outside the action space or not enabled in the current state
            (``info["action_mask"]``), before :meth:`reset`, or after the episode has ended.
        """
        if self._x is None:
            raise EnvError("step: the episode has not started; call reset() first")
        if self._ended:
            raise EnvError("step: the episode has ended; call reset() to start another")
        action = self._check_action(action)
        x, t = self._x, self._t
        s = int(self._mdp_state[x])
        if not self._action_mask[s, action]:
            raise EnvError(f"step at t = {t}: {self.mdp.disabled_message(s, action)} "
                           "(info['action_mask'])")
        reward = 0.0
        if self._window[t]:
            reward = float(self._reward[x])
            if not self._decided:
                self._judge_window(x, t)
        terminated = t == self.horizon or (self._decided and self.terminate_on_decision)
        if terminated:
            self._ended = True
        else:
            if self._judge is not None:
                label = self._class_of[self._mdp_state[x]]
                self._judge_state = int(self._judge[1][label, self._judge_state])
            self._x = int(self.product.step(x, action, self.np_random))
            self._t = t + 1
        return self._observation(), reward, terminated, False, self._info()

    def render(self) -> str | None:
        """The current state as text (``render_mode="ansi"``): a grid for a GridWorld."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render: no render_mode was given; construct the environment with "
                "render_mode='ansi'"
            )
            return None
        if self._x is None:
            return "(not started: call reset())\n"
        s = int(self._mdp_state[self._x])
        if self._decided:
            verdict = "Phi satisfied" if self._satisfied else "Phi violated"
        else:
            verdict = "Phi undecided"
        place = f"state {s}"
        if isinstance(self.mdp, GridWorld):
            place = f"cell {self.mdp.coordinates(s)}"
        elif self.mdp.state_names is not None:
            place = f"state {s} {self.mdp.state_names[s]!r}"
        header = (
            f"t {self._t}/{self.horizon}  {place}  {self._memory_text(self._x)}  "
            f"sat {bool(self._sat[self._x])}  {verdict}"
        )
        if not isinstance(self.mdp, GridWorld):
            return header + "\n"
        return "\n".join([header, *self._grid_lines(s)]) + "\n"

    # -- helpers -----------------------------------------------------------------------------

    def _judge_window(self, x: int, t: int) -> None:
        """Decide Φ on window t if it can be (docs/semantics.md, "Problems 1 and 3")."""
        if self._judge is None:
            satisfied = bool(self._sat[x])
        else:
            label = self._class_of[self._mdp_state[x]]
            satisfied = bool(self._judge[2][label, self._judge_state])
        if verdict(self.decomposition, t, np.array(satisfied)) != 0:
            self._decided, self._satisfied = True, satisfied

    def _check_action(self, action: Any) -> int:
        return checked_action(action, self.product.n_actions)

    def _observation(self) -> Any:
        if self.time_in_observation:
            return {"state": int(self._x), "t": int(self._t)}
        return int(self._x)

    def _info(self) -> dict[str, Any]:
        x = self._x
        info = {
            "t": self._t,
            "mdp_state": int(self._mdp_state[x]),
            "sat": bool(self._sat[x]),
            "window": bool(self._window[self._t]),
            "decided": self._decided,
        }
        if self._decided:
            info["satisfied"] = self._satisfied
        info["action_mask"] = self._action_mask[info["mdp_state"]].copy()  # a new array each time
        return info

    def _grid_lines(self, s: int) -> list[str]:
        world = self.mdp
        truth = self.product.labelling.truth
        marks = np.full(world.n_states, ".", dtype="<U1")
        for i in range(truth.shape[1]):
            letter = chr(ord("A") + i) if i < 26 else "#"
            marks[truth[:, i] & (marks == ".")] = letter
            marks[truth[:, i] & (marks != letter)] = "*"
        marks[s] = "@"
        rows = marks.reshape(world.ny, world.nx)[::-1]  # row 0 at the bottom
        legend = [
            f"{chr(ord('A') + i) if i < 26 else '#'}: {sub.state_formula}"
            for i, sub in enumerate(self.decomposition.subformulas)
        ]
        return [" ".join(row) for row in rows] + ["@: agent  *: several  " + "  ".join(legend)]

    def _memory_text(self, x: int) -> str:
        raise NotImplementedError


class FlagMDPEnv(_ProductEnv):
    """The paper's F-MDP (Def. 1) of an MDP and a formula as a Gymnasium environment.

    Parameters
    ----------
    mdp : MDP or FlagMDP
        The model, or an F-MDP built already (then `formula` must be None).
    formula : Formula, Decomposition or str, optional
        A formula of the paper's fragment; required with an MDP.
    beta : float
        β > 0 of the paper's reward (default 50).
    initial : int, optional
        The MDP state episodes start in; defaults to the model's.
    reward : {"paper", "count"}
        ``e^{β·sat}`` / ``−e^{−β·sat}`` at window times (the paper's), or ``sat``.
    render_mode : {None, "ansi"}
    time_in_observation : bool
        Observe ``{"state": x_t, "t": t}`` instead of ``x_t`` (default False).
    terminate_on_decision : bool
        End the episode as soon as Φ is decided (default True), or always at t = T.

    Attributes
    ----------
    product : FlagMDP
    observation_space : Discrete(S · M), or Dict(state, t)
        Product state ``s · M + m``.
    action_space : Discrete(A)

    Raises
    ------
    EnvError
        For a bad β, reward form, render mode or flag, or an F-MDP given with a formula.
    ModelError, FragmentError, ParseError
        For a bad initial state, or a formula outside the fragment.

    Examples
    --------
    >>> world = GridWorld(6, 6)
    >>> env = FlagMDPEnv(world, "F[0,6] G[0,1] (x>4 & y>4)", initial=world.cell_of(1.5, 1.5))
    >>> env.observation_space, env.action_space
    (Discrete(72), Discrete(9))
    >>> observation, info = env.reset(seed=1)
    >>> observation, info["mdp_state"], divmod(observation, 2)    # (s, flag) = (7, 0)
    (14, 7, (7, 0))
    """

    def __init__(
        self,
        mdp: MDP | FlagMDP,
        formula: Formula | Decomposition | str | None = None,
        beta: float = 50.0,
        initial: int | None = None,
        reward: str = "paper",
        render_mode: str | None = None,
        *,
        time_in_observation: bool = False,
        terminate_on_decision: bool = True,
    ) -> None:
        product = _product_of(mdp, formula, FlagMDP)
        S, M = product.shape
        super().__init__(
            product, np.repeat(np.arange(S), M), beta, initial, reward, render_mode,
            time_in_observation, terminate_on_decision,
        )

    def _memory_text(self, x: int) -> str:
        flags = self.product.monitor.components[x % self.product.shape[1]]
        return f"flags {tuple(int(k) for k in flags)}"


class TauMDPEnv(_ProductEnv):
    """The τ-MDP (last τ = H + 1 states) of an MDP and a formula as a Gymnasium environment.

    Parameters are those of :class:`FlagMDPEnv`, with a :class:`~stlverify.product.TauMDP`
    in place of the F-MDP. The observation is the history index (``Discrete(n_states)``,
    the partial histories of the first τ − 1 steps included).

    Examples
    --------
    >>> world = GridWorld(6, 6)
    >>> env = TauMDPEnv(world, "F[0,6] G[0,1] (x>4 & y>4)", initial=world.cell_of(1.5, 1.5))
    >>> env.observation_space                  # 36 one-state and 256 two-state histories
    Discrete(292)
    >>> observation, _ = env.reset(seed=1)
    >>> env.product.histories.history(observation)
    (7,)
    >>> observation, *_ = env.step(7)          # NE, from cell (1, 1) to (2, 2)
    >>> env.product.histories.history(observation)
    (7, 14)
    """

    def __init__(
        self,
        mdp: MDP | TauMDP,
        formula: Formula | Decomposition | str | None = None,
        beta: float = 50.0,
        initial: int | None = None,
        reward: str = "paper",
        render_mode: str | None = None,
        *,
        time_in_observation: bool = False,
        terminate_on_decision: bool = True,
    ) -> None:
        product = _product_of(mdp, formula, TauMDP)
        super().__init__(
            product, product.last, beta, initial, reward, render_mode, time_in_observation,
            terminate_on_decision,
        )

    def _memory_text(self, x: int) -> str:
        return f"history {self.product.histories.history(x)}"


class AutomatonEnv(gymnasium.Env):
    """Any bounded formula on an MDP as a Gymnasium environment: reward 1 when Φ is accepted.

    The environment of MDP × the monitor compiled from Φ
    (:class:`~stlverify.product.automaton.AutomatonProduct`; docs/semantics.md, "Beyond the
    fragment"), with the reward of Problem 1 itself, as
    :func:`~stlverify.learn.qlearning.q_learning_automaton` learns it. The observation is the
    product state ``x_t = s_t · M + m_t``, ``m_t`` the monitor state after ``s_0 … s_{t−1}``
    (``info`` gives both parts). Step t is taken in ``x_t``:

    - **verdict**: the monitor reads ``s_t``, ``m = next[m_t, class_of[s_t]]``;
    - **reward** 1 if that accepts Φ (``ACCEPTED``), else 0 — so an episode's return is 1
      exactly when its trajectory satisfies Φ, and the expected return of a policy is its
      ``Pr^π[s_{0:T} ⊨ Φ]``;
    - **termination**: ``terminated`` is True once Φ is decided (accepted or rejected); the
      step does not move. Otherwise the MDP moves to ``s_{t+1}`` under the action (drawn on
      ``self.np_random`` only) and ``m_{t+1} = m``. The verdict after ``T + 1`` states is
      total, so every episode ends by a decision at ``t = T`` at the latest: at most
      ``T + 1`` steps, and ``truncated`` is always False.

    The monitor states carry the relative time (a residual formula), so the product needs no
    clock: a stationary policy over ``x`` attains Pmax. ``time_in_observation=True`` adds t
    all the same (``Dict(state=Discrete(S · M), t=Discrete(T + 1))``). ``info`` holds ``t``,
    ``mdp_state``, ``monitor_state``, ``decided``, ``satisfied`` once decided, and
    ``action_mask`` (Gymnasium's convention: int8, 1 where ``s_t`` offers the action).

    Parameters
    ----------
    mdp : MDP or AutomatonProduct
        The model, or a product built already (then `formula` must be None).
    formula : Formula or str, optional
        Any bounded formula; required with an MDP.
    initial : int, optional
        The MDP state episodes start in; defaults to the model's.
    render_mode : {None, "ansi"}
    time_in_observation : bool
        Observe ``{"state": x_t, "t": t}`` instead of ``x_t`` (default False).

    Attributes
    ----------
    product : AutomatonProduct
    observation_space : Discrete(S · M), or Dict(state, t)
    action_space : Discrete(A)
    horizon : int
        T = hrz(Φ).

    Raises
    ------
    EnvError
        For a bad render mode or flag, a product given with a formula, or no formula.
    ModelError, ParseError, SizeError
        For a bad initial state, a formula reading variables the model lacks, or a monitor
        past the memory budget.

    Examples
    --------
    The bounded until on a three-state chain walked to the right: ``x > 0.5`` must hold
    until ``x > 1.5``, within two steps; the step that reads state 2 accepts.

    >>> chain = MDP.from_dense([[[0, 1, 0], [0, 0, 1], [0, 0, 1]]], {"x": [1.0, 1.0, 2.0]},
    ...                        initial=0)
    >>> env = AutomatonEnv(chain, "x > 0.5 U[0,2] x > 1.5")
    >>> observation, info = env.reset(seed=0)
    >>> info["mdp_state"], info["decided"]
    (0, False)
    >>> [env.step(0)[1:3] for _ in range(3)]      # (reward, terminated) at t = 0, 1, 2
    [(0.0, False), (0.0, False), (1.0, True)]
    """

    # render_fps is declared so that Gymnasium's checkers have a rate for the ansi frames
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        mdp: MDP | AutomatonProduct,
        formula: Formula | str | None = None,
        initial: int | None = None,
        render_mode: str | None = None,
        *,
        time_in_observation: bool = False,
    ) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvError(
                f"render_mode: expected None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        if not isinstance(time_in_observation, bool):
            raise EnvError(
                f"time_in_observation: expected True or False, got {time_in_observation!r}"
            )
        if isinstance(mdp, AutomatonProduct):
            if formula is not None:
                raise EnvError(
                    "formula: expected None with a prebuilt AutomatonProduct (it has its "
                    f"formula), got {formula!r}"
                )
            product = mdp
        elif isinstance(mdp, MDP):
            if formula is None:
                raise EnvError("formula: expected a bounded formula with an MDP, got None")
            product = AutomatonProduct(mdp, formula)
        else:
            raise EnvError(
                f"mdp: expected an MDP or an AutomatonProduct, got {type(mdp).__name__}"
            )
        self.product = product
        self.mdp = product.mdp
        self.formula = product.formula
        self.horizon = product.horizon
        self.render_mode = render_mode
        self.time_in_observation = time_in_observation
        #: the MDP state episodes start in (checked here, so that reset cannot fail)
        self.initial = int(product.decode(product.initial_state(initial))[0])

        self.action_space = spaces.Discrete(product.n_actions)
        states = spaces.Discrete(product.n_states)
        if time_in_observation:
            self.observation_space = spaces.Dict(
                {"state": states, "t": spaces.Discrete(self.horizon + 1)}
            )
        else:
            self.observation_space = states

        self._x: int | None = None
        self._t = 0
        self._decided = False
        self._satisfied = False

    # -- the Gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode at ``(s_0, initial monitor state)``, t = 0.

        Parameters
        ----------
        seed : int, optional
            Reseeds ``self.np_random``, the only source of randomness.
        options : dict, optional
            ``{"initial": state}`` starts this episode (only) in another MDP state.

        Returns
        -------
        observation, info
        """
        super().reset(seed=seed)
        initial = initial_of(options, self.initial)
        self._x = self.product.initial_state(initial)
        self._t = 0
        self._decided = self._satisfied = False
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Take `action` at time t: the monitor reads ``s_t``; reward 1 on acceptance; move.

        Returns
        -------
        observation, reward, terminated, truncated
            ``truncated`` is always False: every episode ends by a decision by t = T.
        info

        Raises
        ------
        EnvError
            For an action outside the action space or not enabled in the current MDP state
            (``info["action_mask"]``), before :meth:`reset`, or after the episode has ended.
        """
        if self._x is None:
            raise EnvError("step: the episode has not started; call reset() first")
        if self._decided:
            raise EnvError("step: the episode has ended; call reset() to start another")
        action = checked_action(action, self.product.n_actions)
        s, m = (int(part) for part in self.product.decode(self._x))
        if not self.mdp.enabled[s, action]:
            raise EnvError(f"step at t = {self._t}: {self.mdp.disabled_message(s, action)} "
                           "(info['action_mask'])")
        after = int(self.product.after_reading(s, m))
        verdict = Verdict(int(self.product.monitor.verdict[after]))
        reward = 0.0
        if verdict != Verdict.OPEN:
            self._decided, self._satisfied = True, verdict == Verdict.ACCEPTED
            reward = float(self._satisfied)
        else:
            assert self._t < self.horizon, "the compiled monitor is open after T + 1 states"
            s_next = int(self.mdp.step(s, int(action), self.np_random))
            self._x = int(self.product.encode(s_next, after))
            self._t += 1
        return self._observation(), reward, self._decided, False, self._info()

    def render(self) -> str | None:
        """The current state as text (``render_mode="ansi"``): a grid for a GridWorld."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render: no render_mode was given; construct the environment with "
                "render_mode='ansi'"
            )
            return None
        if self._x is None:
            return "(not started: call reset())\n"
        s, m = (int(part) for part in self.product.decode(self._x))
        if self._decided:
            verdict = "Phi satisfied" if self._satisfied else "Phi violated"
        else:
            verdict = "Phi undecided"
        place = f"state {s}"
        if isinstance(self.mdp, GridWorld):
            place = f"cell {self.mdp.coordinates(s)}"
        elif self.mdp.state_names is not None:
            place = f"state {s} {self.mdp.state_names[s]!r}"
        header = (
            f"t {self._t}/{self.horizon}  {place}  monitor {m}: "
            f"{self.product.monitor.residual(m)}  {verdict}"
        )
        if not isinstance(self.mdp, GridWorld):
            return header + "\n"
        world = self.mdp
        truth = self.product.labelling.truth
        marks = np.full(world.n_states, ".", dtype="<U1")
        for i in range(truth.shape[1]):
            letter = chr(ord("A") + i) if i < 26 else "#"
            marks[truth[:, i] & (marks == ".")] = letter
            marks[truth[:, i] & (marks != letter)] = "*"
        marks[s] = "@"
        rows = marks.reshape(world.ny, world.nx)[::-1]  # row 0 at the bottom
        legend = [
            f"{chr(ord('A') + i) if i < 26 else '#'}: {atom}"
            for i, atom in enumerate(self.product.monitor.atoms)
        ]
        lines = [" ".join(row) for row in rows]
        return "\n".join([header, *lines, "@: agent  *: several  " + "  ".join(legend)]) + "\n"

    # -- helpers -----------------------------------------------------------------------------

    def _observation(self) -> Any:
        if self.time_in_observation:
            return {"state": int(self._x), "t": int(self._t)}
        return int(self._x)

    def _info(self) -> dict[str, Any]:
        s, m = (int(part) for part in self.product.decode(self._x))
        info = {"t": self._t, "mdp_state": s, "monitor_state": m, "decided": self._decided}
        if self._decided:
            info["satisfied"] = self._satisfied
        # Gymnasium's convention: 1 where the action is enabled, a new array each time
        info["action_mask"] = self.mdp.enabled[s].astype(np.int8)
        return info


def initial_of(options: dict[str, Any] | None, default: Any) -> Any:
    """The initial state `reset`'s `options` ask for (``{"initial": state}``), else `default`."""
    if not options:
        return default
    unknown = sorted(set(options) - {"initial"})
    if unknown:
        raise EnvError(f"reset options: expected only 'initial', got {unknown[0]!r}")
    return default if options.get("initial") is None else options["initial"]


def checked_action(action: Any, n_actions: int) -> int:
    """`action` as an int in ``0 … n_actions − 1`` (a 0-d array too), else :class:`EnvError`."""
    if isinstance(action, np.ndarray) and action.ndim == 0:
        action = action[()]
    if (
        isinstance(action, bool | np.bool_)
        or not isinstance(action, numbers.Integral)
        or not 0 <= action < n_actions
    ):
        raise EnvError(f"action: expected an integer in 0..{n_actions - 1}, got {action!r}")
    return int(action)


def paper_grid(
    spec: str = CASE_STUDY_1,
    nx: int = 6,
    ny: int = 6,
    init: int | str | tuple[float, float] | None = CASE_STUDY_1_INITIAL,
    beta: float = 50.0,
    memory: str = "fmdp",
    reward: str = "paper",
    render_mode: str | None = None,
    *,
    time_in_observation: bool = False,
    terminate_on_decision: bool = True,
) -> FlagMDPEnv | TauMDPEnv:
    """The paper's grid world (§5) with a formula, as an environment (``stlverify/PaperGrid-v0``).

    Parameters
    ----------
    spec : str
        The formula; case study 1, ``F[0,6] G[0,1] (x>4 & y>4)``, by default.
    nx, ny : int
        The grid (default 6 × 6, the paper's slip model).
    init : int, str or (x, y)
        The initial cell: a state index, ``"x,y"`` (the cell containing that point) or a
        pair; ``"1.5,1.5"`` (case study 1's) by default.
    beta : float
    memory : {"fmdp", "tau"}
        The F-MDP (:class:`FlagMDPEnv`) or the τ-MDP (:class:`TauMDPEnv`).
    reward, render_mode, time_in_observation, terminate_on_decision
        As for :class:`FlagMDPEnv`.

    Returns
    -------
    FlagMDPEnv or TauMDPEnv

    Examples
    --------
    >>> import gymnasium
    >>> env = gymnasium.make(PAPER_GRID_ID, init="0.5,0.5", memory="tau")
    >>> type(env.unwrapped).__name__, env.unwrapped.initial
    ('TauMDPEnv', 0)
    """
    if memory not in _MEMORIES:
        raise EnvError(f"memory: expected one of {_MEMORIES}, got {memory!r}")
    world = GridWorld(nx, ny)
    initial = _grid_initial(world, init)
    make = FlagMDPEnv if Memory.parse(memory) is Memory.FLAGS else TauMDPEnv
    return make(
        world, spec, beta, initial, reward, render_mode,
        time_in_observation=time_in_observation, terminate_on_decision=terminate_on_decision,
    )


def paper_grid_automaton(
    spec: str = REACH,
    nx: int = 6,
    ny: int = 6,
    init: int | str | tuple[float, float] | None = CASE_STUDY_1_INITIAL,
    render_mode: str | None = None,
    *,
    time_in_observation: bool = False,
) -> AutomatonEnv:
    """The paper's grid world with any bounded formula (``stlverify/PaperGridAutomaton-v0``).

    Parameters
    ----------
    spec : str
        Any bounded formula; plain reachability ``F[0,6] (x>4 & y>4)`` by default.
    nx, ny, init, render_mode, time_in_observation
        As for :func:`paper_grid`.

    Returns
    -------
    AutomatonEnv

    Examples
    --------
    >>> import gymnasium
    >>> env = gymnasium.make(PAPER_GRID_AUTOMATON_ID, spec="G[0,10] (x > 1 -> F[0,3] y > 2)")
    >>> type(env.unwrapped).__name__, env.unwrapped.product.shape
    ('AutomatonEnv', (36, 40))
    """
    world = GridWorld(nx, ny)
    initial = _grid_initial(world, init)
    return AutomatonEnv(
        world, spec, initial, render_mode, time_in_observation=time_in_observation
    )


def register_envs() -> None:
    """Register ``stlverify/PaperGrid-v0`` and ``stlverify/PaperGridAutomaton-v0`` (once each).

    No ``max_episode_steps``: the environment ends its episodes itself, at t = T at the
    latest.

    Examples
    --------
    >>> register_envs()
    >>> import gymnasium
    >>> spec = gymnasium.spec(PAPER_GRID_ID)
    >>> spec.max_episode_steps is None, spec.kwargs["memory"]
    (True, 'fmdp')
    """
    if PAPER_GRID_ID not in gymnasium.registry:
        gymnasium.register(
            id=PAPER_GRID_ID,
            entry_point="stlverify.envs:paper_grid",
            kwargs={
                "spec": CASE_STUDY_1,
                "nx": 6,
                "ny": 6,
                "init": CASE_STUDY_1_INITIAL,
                "beta": 50.0,
                "memory": "fmdp",
            },
        )
    if PAPER_GRID_AUTOMATON_ID not in gymnasium.registry:
        gymnasium.register(
            id=PAPER_GRID_AUTOMATON_ID,
            entry_point="stlverify.envs:paper_grid_automaton",
            kwargs={"spec": REACH, "nx": 6, "ny": 6, "init": CASE_STUDY_1_INITIAL},
        )


def _product_of(mdp: Any, formula: Any, kind: type) -> Any:
    if isinstance(mdp, kind):
        if formula is not None:
            raise EnvError(
                f"formula: expected None with a prebuilt {kind.__name__} (it has its formula), "
                f"got {formula!r}"
            )
        return mdp
    if not isinstance(mdp, MDP):
        raise EnvError(f"mdp: expected an MDP or a {kind.__name__}, got {type(mdp).__name__}")
    if formula is None:
        raise EnvError("formula: expected a formula of the fragment with an MDP, got None")
    return kind(mdp, formula)


def _reward_table(sat: np.ndarray, outer: str, reward: str, beta: float) -> np.ndarray:
    """``R(x)`` at a window time for every product state (the paper's reward or the count form)."""
    if reward == "count":
        return sat.astype(np.float64)
    if outer == "F":
        return np.where(sat, math.exp(beta), 1.0)
    return np.where(sat, -math.exp(-beta), -1.0)


def _grid_initial(world: GridWorld, init: Any) -> int | None:
    if init is None or isinstance(init, numbers.Integral) and not isinstance(init, bool):
        return None if init is None else int(init)
    if isinstance(init, str):
        parts = init.split(",")
        try:
            values = [int(parts[0])] if len(parts) == 1 else [float(part) for part in parts]
        except ValueError:
            values = []
        if len(values) == 1:
            return values[0]
        if len(values) == 2:
            return world.cell_of(*values)  # a ModelError names a point on no single cell
        raise EnvError(f"init: expected a state index or 'x,y', got {init!r}")
    if isinstance(init, tuple | list) and len(init) == 2:
        return world.cell_of(*init)
    raise EnvError(f"init: expected a state index, 'x,y' or a pair (x, y), got {init!r}")


register_envs()
