"""One UAV as a Gymnasium environment: ``gymnasium.make("perpetua/Perpetua-v0")``.

The learner is ``uav_0``; every other UAV is a built-in agent of the
thesis (``partner``, default ``"q_htn"``: Algorithm 2), which learns as it
flies, seeded as the experiment seeds it. A step takes the learner's
action and runs the world, with the partners' decisions, until the learner
needs its next one (semi-Markov, as the PettingZoo forms; ``info["tau"]``
is the simulated time it took). The reward is the bubbles credited to the
learner in the step; the episode is truncated at ``duration_s``, never
terminated; ``info["action_mask"]`` holds the learner's legal moves.
Keyword arguments are those of :func:`perpetua.parallel_env`.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .agents import ALGORITHMS, BuiltIn
from .env import PerpetuaParallelEnv, ResetNeeded

__all__ = ["PerpetuaGymEnv"]


class PerpetuaGymEnv(gymnasium.Env):
    """``uav_0`` learning beside built-in partners (module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array", "ansi"]}

    def __init__(self, render_mode: str | None = None, partner: str = "q_htn", **config: Any):
        if partner not in ALGORITHMS:
            raise ValueError(f"partner {partner!r} is not one of {', '.join(ALGORITHMS)}")
        self._env = PerpetuaParallelEnv(render_mode=render_mode, **config)
        self.render_mode = render_mode
        self.partner = partner
        self.agent = self._env.possible_agents[0]
        self.observation_space = self._env.observation_space(self.agent)
        self.action_space = self._env.action_space(self.agent)
        self._partners: dict[str, BuiltIn] = {}
        self._started = False

    def __getstate__(self):
        raise TypeError(
            "a PerpetuaGymEnv cannot be copied (its partners are Rust learners mid-episode); "
            "copy perpetua.parallel_env() instead, or make a new one with gymnasium.make"
        )

    @property
    def core(self):
        """The Rust environment underneath."""
        return self._env.core

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._observations, self._infos = self._env.reset(seed=seed, options=options)
        self._partners = {a: BuiltIn(self._env, a, self.partner) for a in self._env.possible_agents[1:]}
        self._since = dict.fromkeys(self._partners, 0.0)
        self._started = True
        # uav_0 takes the first turn of every episode (docs/world.md, "The
        # tick"), so the learner acts at once.
        return self._observations[self.agent], self._infos[self.agent]

    def step(self, action):
        if not self._started:
            raise ResetNeeded("call reset() before step()")
        if not self._env.agents:
            raise ResetNeeded("the episode is over; call reset()")
        # Checked before any partner decides: a refused action changes nothing.
        index = self._env._action_index(self.agent, action)
        if self._env.illegal_action == "raise":
            self.core.check_action(0, index)
        # With "no-op" or "penalty" the core drops an illegal action and the
        # learner acts again at once: _run returns after that one step.
        reward, over = self._run({self.agent: index})
        return self._observations[self.agent], reward, False, over, self._infos[self.agent]

    def _run(self, actions: dict[str, int]) -> tuple[float, bool]:
        """Steps the world with `actions` and the partners' decisions until
        the learner acts next or the episode ends: its reward meanwhile,
        and whether the episode ended."""
        reward = 0.0
        while True:
            for a, partner in self._partners.items():
                if self._infos[a]["acts"]:
                    actions[a] = partner.act(self._observations[a], self._since[a], self._infos[a])
                    self._since[a] = 0.0
            self._observations, rewards, _, truncations, self._infos = self._env.step(actions)
            actions = {}
            reward += rewards[self.agent]
            for a in self._partners:
                self._since[a] += rewards[a]
            if truncations[self.agent]:
                return reward, True
            if self._infos[self.agent]["acts"]:
                return reward, False

    def render(self):
        """The world from above (:meth:`perpetua.PerpetuaParallelEnv.render`)."""
        return self._env.render()

    def partner_telemetry(self) -> dict[str, dict[str, Any]]:
        """Each partner's learning telemetry (cumulative reward, states
        visited, decisions, action sources)."""
        return {a: p.telemetry() for a, p in self._partners.items()}


def register() -> None:
    """Registers ``perpetua/Perpetua-v0`` with Gymnasium (done on import)."""
    if "perpetua/Perpetua-v0" not in gymnasium.registry:
        gymnasium.register(id="perpetua/Perpetua-v0", entry_point="perpetua.gym:PerpetuaGymEnv")
