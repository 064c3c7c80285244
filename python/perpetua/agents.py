"""The thesis's four algorithms as agents that play the Python environment.

Each agent is the Rust controller the experiment runs (``q``: Algorithm 1,
``q_htn``: Algorithm 2, ``random``, ``htn_only``), seeded as the
experiment seeds it, but it sees only what the environment gives every
Python agent: the observation, the rewards and the infos. In an
environment made with ``seed_label`` equal to the algorithm's name, and
reset with the experiment's seed and a start set of it, they fly the
experiment's episode bit for bit (python/tests/test_builtin_agents.py).

    env = perpetua.parallel_env(seed_label="q")
    result = perpetua.agents.play(env, "q", seed=1, starts=[[0, 1, 0], [1, 1, 1]])
"""

from __future__ import annotations

from typing import Any

from . import _core

__all__ = ["ALGORITHMS", "BuiltIn", "builtin", "play"]

#: The thesis's algorithms by name, in the experiment's order.
ALGORITHMS = tuple(_core.ALGORITHMS)


class BuiltIn:
    """One UAV's built-in agent for the episode the environment is in.

    ``act(observation, reward, info)`` learns from ``reward`` (the bubbles
    credited to the agent since it last acted) and the observed state, then
    returns the next action.
    """

    def __init__(self, env, agent: str, algorithm: str):
        core = env.unwrapped.core
        self.agent = agent
        self.algorithm = algorithm
        self._core = core
        self._uav = int(agent.rsplit("_", 1)[1])
        self._rust = _core.BuiltInAgent(core, self._uav, algorithm)

    def act(self, observation: Any, reward: float, info: dict[str, Any]) -> int:
        # A dict observation carries the state's fields; the flat and index
        # types are read back as fields from the core.
        fields = observation["observation"] if isinstance(observation, dict) else self._core.observe(self._uav)[0]
        state = [int(v) for v in fields]
        if self._rust.awaiting_result:
            self._rust.learn(int(reward), state)
        return self._rust.decide(state, float(info["t"]), info["others"])

    def telemetry(self) -> dict[str, Any]:
        """Cumulative reward, states visited, decisions, action sources."""
        return self._rust.telemetry()

    def q_table(self) -> dict[int, list[float | None]]:
        """The state dictionary: state index -> q of each action (None off
        the pruned action list)."""
        return dict(self._rust.q_table())


def builtin(env, algorithm: str) -> dict[str, BuiltIn]:
    """An agent of ``algorithm`` for each of ``env``'s agents, for the
    episode it was last reset to (an unknown algorithm is refused, naming
    the four)."""
    return {a: BuiltIn(env, a, algorithm) for a in env.possible_agents}


def play(env, algorithm: str, seed: int | None = None, starts=None) -> dict[str, Any]:
    """One episode of ``env`` (a parallel environment) with the built-in
    ``algorithm`` on every UAV; returns each agent's telemetry and pops,
    and the collision events, as the experiment's episodes give them."""
    observations, infos = env.reset(seed=seed, options=None if starts is None else {"starts": starts})
    agents = builtin(env, algorithm)
    since_acted = dict.fromkeys(env.agents, 0.0)
    while env.agents:
        actions = {}
        for a in env.agents:
            if infos[a]["acts"]:
                actions[a] = agents[a].act(observations[a], since_acted[a], infos[a])
                since_acted[a] = 0.0
        observations, rewards, _, _, infos = env.step(actions)
        for a, r in rewards.items():
            since_acted[a] += r
    core = env.unwrapped.core
    pops = core.pops()
    return {
        "algorithm": algorithm,
        "starts": core.episode_starts(),
        "collisions": core.collisions(),
        "uavs": [dict(agents[a].telemetry(), pops=pops[i]) for i, a in enumerate(env.possible_agents)],
    }
