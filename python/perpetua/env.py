"""The perpetual sparse reward problem as PettingZoo environments.

Both forms drive one Rust environment (``perpetua._core.Core``, the crate
perpetua-env in nodes/env, where the semantics and their tests live) over
the engine the experiment runs, with the decisions taken from Python. The
semantics are those of docs/python-environment.md; in short:

* agents ``uav_0`` .. ``uav_{n-1}``; actions ``Discrete(6)``: move_left,
  move_right, move_backward, move_forward, move_down, move_up;
* a step runs the world until at least one UAV needs a decision (a
  semi-Markov step): ``infos[agent]["acts"]`` says whether the agent acts
  in the next step, ``infos[agent]["tau"]`` the simulated time since its
  last decision (discount by ``gamma ** tau``);
* observations: ``{"observation": the thesis's state (way-point ix iy iz,
  one time reward per bubble: 0 recently popped, 1 popped a while ago,
  2 available; the direction of the adjacent other UAV 0-4),
  "state_index": its dense index, "action_mask": the legal moves}``;
* rewards: the bubbles credited to each agent in the step;
* truncation at the episode's duration; never termination.
"""

from __future__ import annotations

import operator
import weakref
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv

from . import _core
from .render import TopView

__all__ = ["PerpetuaParallelEnv", "PerpetuaAECEnv", "ResetNeeded", "parallel_env", "env"]

_DIRECTIONS = 5
_TIME_REWARDS = 3
_OBS_TYPES = ("dict", "flat", "index")
_ILLEGAL_ACTIONS = ("raise", "no-op", "penalty")
RENDER_MODES = ("human", "rgb_array", "ansi")
_said_no_window = False


def _render(env, view: TopView):
    global _said_no_window
    mode = env.render_mode
    if mode is None:
        gymnasium.logger.warn("render() without a render_mode; make the environment with render_mode='rgb_array', 'ansi' or 'human'")
        return None
    if env._masks is None:
        raise ResetNeeded("call reset() before render()")
    if mode == "rgb_array":
        return view.rgb()
    if mode == "ansi":
        return view.text()
    try:
        import matplotlib
        import matplotlib.pyplot as plt

        # matplotlib picks a non-interactive backend where no window can open.
        if matplotlib.get_backend().lower() in ("agg", "pdf", "ps", "svg", "cairo", "template"):
            raise ImportError(f"matplotlib's backend is {matplotlib.get_backend()}, which opens no window")
    except ImportError as why:
        if not _said_no_window:
            print(f"perpetua: render_mode 'human' shows the text view here ({why}; a window needs matplotlib and a display)")
            _said_no_window = True
        print(view.text(), end="")
        return None
    if getattr(env, "_figure", None) is None:
        env._figure = plt.figure("perpetua")
    plt.figure(env._figure.number)
    plt.clf()
    plt.imshow(view.rgb())
    plt.axis("off")
    plt.pause(0.001)
    return None


class ResetNeeded(gymnasium.error.ResetNeeded, RuntimeError):
    """step() without an episode: before the first reset(), or after the
    last step of one. Gymnasium's ResetNeeded, and a RuntimeError."""


def _sequence(value: Any, what: str) -> list:
    """`value` as a list, or the TypeError naming `what`."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise TypeError(f"{what} must be a list of [ix, iy, iz] way-points, got {value!r}")
    return list(value)


def _int64(value: Any, what: str) -> int:
    """`value` as an integer the engine takes, or the error naming `what`."""
    try:
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{what}: {value!r} is not an integer") from None
    if not -(2**63) <= v < 2**63:
        raise ValueError(f"{what}: {v} is out of range; a way-point index is a small non-negative integer")
    return v


def _config_kwargs(config: dict[str, Any]) -> tuple[str | None, dict[str, Any], list[str], str]:
    config = dict(config)
    world_file = config.pop("world_file", None)
    overrides = config.pop("set", None) or []
    if isinstance(overrides, str):
        overrides = [overrides]
    seed_label = config.pop("seed_label", "external")
    return (None if world_file is None else str(world_file)), config, list(overrides), seed_label


class LegalMoves(spaces.Discrete):
    """``Discrete(6)``, whose ``sample()`` without a mask draws among the
    agent's legal moves now (its observation's action mask): a random
    policy that never leaves the grid, as the environment requires."""

    def __init__(self, n: int, env: "PerpetuaParallelEnv", uav: int):
        super().__init__(n)
        self._env = weakref.ref(env)
        self._uav = uav

    def __getstate__(self) -> dict:
        # A copy of the space alone (sent to a vector env's worker, say) is
        # a plain Discrete(6): the environment it samples legal moves of
        # stays behind.
        state = dict(self.__dict__)
        state["_env"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self._env is None:
            self._env = lambda: None

    def sample(self, mask=None, probability=None):
        env = self._env()
        if mask is None and probability is None and env is not None and env._masks is not None:
            mask = env._masks[env.possible_agents[self._uav]]
        return super().sample(mask=mask, probability=probability)


class PerpetuaParallelEnv(ParallelEnv):
    """The environment, every acting agent deciding at once.

    Keyword arguments are the world file's keys (``duration_s=60.0``,
    ``world={"acceptance_radius": 0.9}``, ``experiment={"uavs": 3}`` ...),
    checked as the command line checks them; also ``world_file`` (a path),
    ``set`` (``["world.acceptance_radius=0.9"]``, as ``--set``) and
    ``seed_label`` (the name hashed into the seeds in place of an
    algorithm's; ``"q"`` gives the physics of the experiment's q episodes).

    ``obs_type`` chooses the observation: ``"dict"`` (the default: the
    state's fields, its index and the action mask), ``"flat"`` (one float32
    Box: the fields, then the six mask entries) or ``"index"`` (the state's
    dense index, ``Discrete(state_count)``, for tabular learners). Every
    agent's info carries its ``"action_mask"`` whatever the type.

    ``illegal_action`` says what a move off the grid or outside the action
    space does: ``"raise"`` (the default: ValueError naming the agent),
    ``"no-op"`` (the action is dropped: the agent acts again in the next
    step, at the same simulated time, and ``infos[agent]["illegal"]`` says
    so) or ``"penalty"`` (dropped, and ``illegal_penalty``, default 1.0,
    taken from the agent's reward). The final step's infos carry each
    agent's ``"episode"``: pops, cumulative_reward, states_visited,
    decisions and illegal_actions.
    """

    metadata = {"name": "perpetua_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True}

    def __init__(
        self,
        render_mode: str | None = None,
        obs_type: str = "dict",
        illegal_action: str = "raise",
        illegal_penalty: float = 1.0,
        **config: Any,
    ):
        world_file, table, overrides, seed_label = _config_kwargs(config)
        self._setup(_core.Core(world_file, table, overrides, seed_label), obs_type, render_mode)
        self._set_illegal(illegal_action, illegal_penalty)

    def _set_illegal(self, mode: str, penalty: float) -> None:
        if mode not in _ILLEGAL_ACTIONS:
            raise ValueError(f"illegal_action {mode!r} is not one of {', '.join(map(repr, _ILLEGAL_ACTIONS))}")
        penalty = float(penalty)
        if not np.isfinite(penalty):
            raise ValueError(f"illegal_penalty {penalty} must be a finite number")
        self.illegal_action, self.illegal_penalty = mode, penalty
        self._core.set_illegal_action("raise" if mode == "raise" else "drop")

    def _setup(self, core: "_core.Core", obs_type: str, render_mode: str | None) -> None:
        if obs_type not in _OBS_TYPES:
            raise ValueError(f"obs_type {obs_type!r} is not one of {', '.join(map(repr, _OBS_TYPES))}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode {render_mode!r} is not one of {', '.join(map(repr, RENDER_MODES))} (or None); "
                "for a 3-D view, record a bag with the perpetua CLI and open it in Foxglove"
            )
        self.render_mode = render_mode
        self.obs_type = obs_type
        self._core = core
        self._view_of_world = TopView(core)
        self.possible_agents = [f"uav_{i}" for i in range(core.uavs)]
        self.agents: list[str] = []
        self._ids = {a: i for i, a in enumerate(self.possible_agents)}
        self._masks: dict[str, np.ndarray] | None = None
        nvec = np.array(list(core.grid_size) + [_TIME_REWARDS] * len(core.bubbles) + [_DIRECTIONS], dtype=np.int64)
        moves = len(core.moves)

        def space() -> gymnasium.Space:
            if obs_type == "flat":
                # One bound for every entry (the largest field's): SuperSuit's
                # agent_indicator marks agents with a Box's largest bound.
                size = len(nvec) + moves
                return spaces.Box(0.0, float(max(nvec.max() - 1, 1)), (size,), dtype=np.float32)
            if obs_type == "index":
                return spaces.Discrete(core.state_count)
            return spaces.Dict(
                {
                    "observation": spaces.MultiDiscrete(nvec),
                    "state_index": spaces.Discrete(core.state_count),
                    "action_mask": spaces.Box(0, 1, (moves,), dtype=np.int8),
                }
            )

        self._observation_spaces = {a: space() for a in self.possible_agents}
        self._action_spaces = {a: LegalMoves(moves, self, i) for a, i in self._ids.items()}
        low, high = core.state_bounds()
        self.state_space = spaces.Box(np.asarray(low), np.asarray(high), dtype=np.float64)

    # -- copies --------------------------------------------------------------

    def __getstate__(self) -> dict:
        """A copy (pickle, copy.deepcopy) continues as this environment
        would, bit for bit: the configuration, the episode's recipe (seed,
        starts, actions; perpetua_env::Snapshot) and the action spaces'
        generators."""
        return {
            "config_toml": self._core.config_toml(),
            "seed_label": self._core.seed_label,
            "obs_type": self.obs_type,
            "render_mode": self.render_mode,
            "illegal": (self.illegal_action, self.illegal_penalty),
            "snapshot": self._core.snapshot(),
            "agents": list(self.agents),
            "action_space_rngs": {a: sp.np_random.bit_generator.state for a, sp in self._action_spaces.items()},
        }

    def __setstate__(self, state: dict) -> None:
        self._setup(
            _core.Core.from_toml(state["config_toml"], state["seed_label"]), state["obs_type"], state["render_mode"]
        )
        self._set_illegal(*state["illegal"])
        self._core.restore(state["snapshot"])
        for a, rng in state["action_space_rngs"].items():
            self._action_spaces[a].np_random.bit_generator.state = rng
        self.agents = state["agents"]
        if state["snapshot"][2] is not None:
            self._view()

    # -- spaces ------------------------------------------------------------

    def observation_space(self, agent: str) -> gymnasium.Space:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.Space:
        return self._action_spaces[agent]

    @property
    def moves(self) -> list[str]:
        """The move of each action index."""
        return list(self._core.moves)

    @property
    def core(self) -> _core.Core:
        """The Rust engine underneath (for ``perpetua.agents``)."""
        return self._core

    # -- the episode -------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Starts an episode: ``seed`` seeds the world's randomness (the
        physics' noise, and the start set when ``options`` gives no
        ``"starts"``: a list of ``[ix, iy, iz]`` way-points, one per UAV).
        Without a seed, the seeds follow on from the last one given (the
        configuration's ``seed`` at first)."""
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict (e.g. {{'starts': [[0, 0, 0], ...]}}), got {options!r}")
        starts = (options or {}).get("starts")
        if starts is not None:
            starts = [
                [_int64(v, "options['starts']") for v in _sequence(s, "options['starts']")]
                for s in _sequence(starts, "options['starts']")
            ]
        if seed is not None:
            try:
                seed = operator.index(seed)
            except TypeError:
                raise TypeError(f"seed {seed!r} is not an integer; give an integer from 0 to 2**64 - 1") from None
            if seed < 0:
                raise ValueError(f"seed {seed} is negative; give an integer from 0 to 2**64 - 1")
            if seed >= 2**64:
                raise ValueError(f"seed {seed} is too large; give an integer from 0 to 2**64 - 1")
        self._core.reset(seed, starts)
        if seed is not None:
            # The action spaces' sample() follows the reset's seed, one
            # stream per agent.
            for i, space in enumerate(self._action_spaces.values()):
                space.seed(int(np.random.SeedSequence([seed, i]).generate_state(1, np.uint64)[0]))
        self.agents = self.possible_agents[:]
        observations, _, _, infos = self._view()
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            if self._masks is None:
                raise ResetNeeded("call reset() before step()")
            raise ResetNeeded("the episode is over; call reset()")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict of agent to action, got {actions!r}")
        unknown = [a for a in actions if a not in self._ids]
        if unknown:
            raise ValueError(f"unknown agent {unknown[0]!r}; the agents are {', '.join(self.possible_agents)}")
        chosen = []
        for agent, action in actions.items():
            if action is None:
                continue
            chosen.append((self._ids[agent], self._action_index(agent, action)))
        self._core.step(chosen)
        return self._stepped()

    def _stepped(self):
        """What a step returns, once the core has run it."""
        observations, rewards, over, infos = self._view()
        if self.illegal_action != "raise":
            for agent, dropped in zip(self.possible_agents, self._core.dropped()):
                infos[agent]["illegal"] = dropped
                if dropped and self.illegal_action == "penalty":
                    rewards[agent] -= self.illegal_penalty
        if over:
            # Not "episode": Gymnasium's RecordEpisodeStatistics and SB3's
            # Monitor write that key themselves.
            for agent, stats in zip(self.possible_agents, self._core.stats()):
                infos[agent]["episode_stats"] = stats
        if self.render_mode == "human":
            self.render()
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, over)
        if over:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _action_index(self, agent: str, action: Any) -> int:
        """`action` as an index into the moves, or the ValueError naming
        `agent` and the action space."""
        moves = self._core.moves
        space = f"Discrete({len(moves)}): " + ", ".join(f"{i} ({m})" for i, m in enumerate(moves))
        try:
            index = operator.index(action)
        except TypeError:
            raise ValueError(f"{agent}: action {action!r} is not an integer; the action space is {space}") from None
        if not -(2**63) <= index < 2**63:
            if getattr(self, "illegal_action", "raise") != "raise":
                return -1  # outside the space: the engine drops it
            # The engine checks the rest, naming the legal moves.
            raise ValueError(f"{agent}: action {index} is outside the action space {space}")
        return index

    def close(self):
        pass

    def render(self):
        """The world from above in the render mode: ``"rgb_array"`` an
        image (height, width, 3) uint8; ``"ansi"`` text; ``"human"`` a
        matplotlib window where there is a display, else the text on
        standard output (saying why, once)."""
        return _render(self, self._view_of_world)

    def state(self) -> np.ndarray:
        """The whole world (``state_space``): per UAV its position x, y, z
        (m); per bubble 1 in the world or 0 popped, and its relapse timer
        (s until it may come back); the simulated time (s)."""
        return np.asarray(self._core.state(), dtype=np.float64)

    # -- what the agents see -----------------------------------------------

    def _view(self):
        """Observations, rewards, whether the episode is over and infos,
        from one call into the core; the masks kept for the action spaces."""
        t, over, acting, rewards, uavs = self._core.view()
        observations, infos, masks = {}, {}, {}
        for (agent, i), (fields, index, mask, tau, others) in zip(self._ids.items(), uavs):
            mask = np.asarray(mask, dtype=np.int8)
            masks[agent] = mask
            if self.obs_type == "flat":
                observations[agent] = np.concatenate([np.asarray(fields, dtype=np.float32), mask.astype(np.float32)])
            elif self.obs_type == "index":
                observations[agent] = np.int64(index)
            else:
                observations[agent] = {
                    "observation": np.asarray(fields, dtype=np.int64),
                    "state_index": np.int64(index),
                    "action_mask": mask,
                }
            infos[agent] = {"acts": i in acting, "t": t, "tau": tau, "others": others, "action_mask": mask}
        self._masks = masks
        return observations, dict(zip(self.possible_agents, map(float, rewards))), over, infos


class PerpetuaAECEnv(AECEnv):
    """The environment one decision at a time: ``agent_selection`` is a UAV
    that needs a decision; when every acting UAV has acted the world runs
    to the next decision. At the end each agent is selected once more for
    its final ``step(None)``. Takes the same keyword arguments as
    :class:`PerpetuaParallelEnv`."""

    # Not parallelizable in PettingZoo's sense: only the UAVs that act are
    # selected, not every agent in a cycle (aec_to_parallel needs that).
    metadata = {"name": "perpetua_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": False}

    def __init__(self, render_mode: str | None = None, **config: Any):
        super().__init__()
        if config.get("illegal_action", "raise") != "raise":
            raise ValueError("the AEC form raises on an illegal action; illegal_action='no-op' or 'penalty' is the parallel form's (and Gymnasium's)")
        self._parallel = PerpetuaParallelEnv(render_mode=render_mode, **config)
        self.render_mode = render_mode
        self.possible_agents = self._parallel.possible_agents[:]
        self.agents = []

    def observation_space(self, agent: str) -> gymnasium.Space:
        return self._parallel.observation_space(agent)

    def action_space(self, agent: str) -> gymnasium.Space:
        return self._parallel.action_space(agent)

    @property
    def state_space(self) -> gymnasium.Space:
        return self._parallel.state_space

    def render(self):
        """The world from above (:meth:`PerpetuaParallelEnv.render`)."""
        return self._parallel.render()

    def state(self) -> np.ndarray:
        """The whole world (:meth:`PerpetuaParallelEnv.state`)."""
        return self._parallel.state()

    @property
    def core(self) -> _core.Core:
        """The Rust engine underneath."""
        return self._parallel.core

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self._parallel.reset(seed=seed, options=options)
        self.agents = self._parallel.agents[:]
        self._observations = observations
        self.infos = infos
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.agent_selection = self._selected()

    def observe(self, agent: str):
        return self._observations[agent]

    def step(self, action):
        if not hasattr(self, "agent_selection"):
            raise ResetNeeded("call reset() before step()")
        if not self.agents:
            raise ResetNeeded("the episode is over; call reset()")
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        if action is None:
            raise ValueError(f"{agent} acts now; give it an action (None is only for an agent whose episode is over)")
        # Whose turn it is and when the world runs: perpetua_env::Env::act.
        ran = self._parallel.core.act(self._parallel._action_index(agent, action))
        self._cumulative_rewards[agent] = 0.0
        if not ran:
            self.agent_selection = self._selected()
            self._clear_rewards()
            return
        observations, rewards, terminations, truncations, infos = self._parallel._stepped()
        self._observations = observations
        self.rewards = {a: rewards[a] for a in self.agents}
        self.terminations = {a: terminations[a] for a in self.agents}
        self.truncations = {a: truncations[a] for a in self.agents}
        self.infos = {a: infos[a] for a in self.agents}
        if any(self.truncations.values()):
            self.agent_selection = self.agents[0]
        else:
            self.agent_selection = self._selected()
        self._accumulate_rewards()

    def _selected(self) -> str:
        """The agent whose action is awaited (perpetua_env::Env::select);
        once the episode is over, the first agent, for its final step."""
        uav = self._parallel.core.select()
        return self.agents[0] if uav is None else self.possible_agents[uav]

    def close(self):
        pass



def parallel_env(**config: Any) -> PerpetuaParallelEnv:
    """The parallel form: ``perpetua.parallel_env(duration_s=60.0)``."""
    return PerpetuaParallelEnv(**config)


def env(**config: Any) -> PerpetuaAECEnv:
    """The AEC form: ``perpetua.env(duration_s=60.0)``."""
    return PerpetuaAECEnv(**config)
