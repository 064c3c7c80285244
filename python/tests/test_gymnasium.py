"""One UAV as a Gymnasium environment beside built-in partners."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import perpetua


def test_it_is_registered_and_passes_gymnasiums_checker():
    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=20.0)
    check_env(env.unwrapped, skip_render_check=True)
    observation, info = env.reset(seed=1)
    assert env.observation_space.contains(observation)
    assert info["action_mask"].shape == (6,)


def test_an_episode_runs_to_truncation_and_its_rewards_are_the_learners_pops():
    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=30.0, partner="q")
    observation, info = env.reset(seed=2)
    total, steps, truncated = 0.0, 0, False
    while not truncated:
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated and info["tau"] >= 0.0
        total += reward
        steps += 1
    assert steps >= 5
    assert total == env.unwrapped.core.pops()[0]
    with pytest.raises(perpetua.ResetNeeded):
        env.unwrapped.step(0)


def test_the_same_seed_gives_the_same_episode():
    def run(seed):
        env = gymnasium.make("perpetua/Perpetua-v0", duration_s=20.0, obs_type="flat")
        observation, _ = env.reset(seed=seed)
        seen = [observation.tobytes()]
        truncated = False
        while not truncated:
            observation, reward, _, truncated, _ = env.step(env.action_space.sample())
            seen.append((observation.tobytes(), reward))
        return seen

    assert run(5) == run(5)


def test_a_refused_action_names_the_learner_and_changes_nothing():
    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=20.0).unwrapped
    env.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    before = env.core.snapshot()
    with pytest.raises(ValueError, match="uav_0"):
        env.step(0)  # move_left leaves the grid at (0 0 0)
    assert env.core.snapshot() == before
    with pytest.raises(ValueError, match="partner"):
        gymnasium.make("perpetua/Perpetua-v0", partner="ppo")


def test_a_no_op_illegal_action_is_counted_and_the_learner_acts_again():
    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=10.0, illegal_action="penalty").unwrapped
    env.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    observation, reward, _, truncated, info = env.step(0)  # move_left leaves the grid
    assert reward == -1.0 and info["illegal"] and info["t"] == 0.0 and not truncated
    while not truncated:
        observation, reward, _, truncated, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
    assert info["episode_stats"]["illegal_actions"] == 1


def test_one_uav_alone_steps():
    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=10.0, experiment={"uavs": 1}, world={"bubbles": [{"name": "bubble_1", "position": [-2.0, 0.0, 2.0]}]}).unwrapped
    env.reset(seed=1)
    env.step(env.action_space.sample())


def test_the_gymnasium_env_says_it_cannot_be_copied():
    import copy

    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=10.0).unwrapped
    with pytest.raises(TypeError, match="cannot be copied"):
        copy.deepcopy(env)


def test_it_runs_in_an_async_vector_env():
    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make("perpetua/Perpetua-v0", duration_s=10.0, obs_type="flat")] * 2
    )
    try:
        observations, infos = envs.reset(seed=3)
        assert observations.shape[0] == 2
        for _ in range(10):
            masks = infos["action_mask"]
            actions = np.array([int(np.flatnonzero(m)[0]) for m in masks])
            observations, rewards, terminations, truncations, infos = envs.step(actions)
        assert rewards.shape == (2,)
    finally:
        envs.close()
