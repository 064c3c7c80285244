"""What training pipelines need: illegal actions that do not stop a run,
the episode's statistics in the final infos, SuperSuit's vector
environments and wrappers."""

import numpy as np
import pytest
import supersuit as ss

import perpetua
from perpetua.agents import play


def test_a_no_op_illegal_action_is_dropped_and_the_agent_acts_again():
    env = perpetua.parallel_env(duration_s=20.0, illegal_action="no-op")
    env.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    observations, rewards, _, _, infos = env.step({"uav_0": 0})  # move_left, off the grid
    assert infos["uav_0"]["illegal"] and infos["uav_0"]["acts"] and infos["uav_0"]["t"] == 0.0
    assert rewards["uav_0"] == 0.0
    observations, rewards, _, _, infos = env.step({"uav_0": 99})  # outside the space
    assert infos["uav_0"]["illegal"]


def test_a_penalty_is_taken_from_the_reward():
    env = perpetua.parallel_env(duration_s=20.0, illegal_action="penalty", illegal_penalty=0.5)
    env.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    _, rewards, _, _, infos = env.step({"uav_0": 0})
    assert rewards["uav_0"] == -0.5 and infos["uav_0"]["illegal"]
    with pytest.raises(ValueError, match="'raise', 'no-op', 'penalty'"):
        perpetua.parallel_env(illegal_action="ignore")
    with pytest.raises(ValueError, match="AEC form raises"):
        perpetua.env(illegal_action="no-op")


def test_the_final_infos_carry_the_episode_as_the_built_in_agents_count_it():
    env = perpetua.parallel_env(duration_s=60.0, seed_label="q_htn")
    got = play(env, "q_htn", seed=3)
    # play() ran the episode to its end: the last infos are the env's.
    stats = env.core.stats()
    for u, uav in enumerate(got["uavs"]):
        assert stats[u]["pops"] == uav["pops"]
        assert stats[u]["cumulative_reward"] == pytest.approx(uav["cumulative_reward"], abs=1e-12)
        assert stats[u]["decisions"] == uav["decisions"]
        assert stats[u]["states_visited"] == uav["states_visited"]
    env.reset(seed=3)
    over = False
    while not over:
        _, _, _, truncations, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        over = all(truncations.values())
    assert set(infos["uav_0"]["episode_stats"]) == {"pops", "cumulative_reward", "states_visited", "decisions", "illegal_actions"}


@pytest.mark.parametrize(
    "num_cpus",
    [
        0,
        pytest.param(
            2,
            marks=pytest.mark.xfail(
                strict=True,
                reason="SuperSuit 3.10.0's concat_vec_envs_v1 with num_cpus > 1 passes no spaces to its "
                "constructor (Farama-Foundation/SuperSuit#259, fix in #258): a TypeError before any env runs",
            ),
        ),
    ],
)
def test_supersuits_vector_envs_run_the_flat_environment(num_cpus):
    env = perpetua.parallel_env(duration_s=10.0, obs_type="flat", illegal_action="no-op")
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, 2, num_cpus=num_cpus, base_class="gymnasium")
    try:
        observations, infos = vec.reset(seed=1)
        assert observations.shape == (4, env.observation_space("uav_0").shape[0])
        rng = np.random.default_rng(1)
        steps_to_the_end = 0
        for _ in range(400):
            observations, rewards, terminations, truncations, infos = vec.step(rng.integers(0, 6, size=4))
            assert observations.shape[0] == 4 and rewards.shape == (4,)
            steps_to_the_end += 1
            if truncations.all():
                break
        assert truncations.all(), "10 s episodes end"
    finally:
        vec.close()


def test_supersuits_wrappers_take_the_flat_environment():
    env = perpetua.parallel_env(duration_s=10.0, obs_type="flat", illegal_action="no-op")
    env = ss.frame_stack_v1(env, 3)
    env = ss.agent_indicator_v0(env)
    env = ss.pad_observations_v0(env)
    env = ss.black_death_v3(env)
    observations, infos = env.reset(seed=2)
    for agent, observation in observations.items():
        assert env.observation_space(agent).contains(observation)
    for _ in range(400):
        observations, _, _, truncations, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
        for agent, observation in observations.items():
            assert env.observation_space(agent).contains(observation)
        if all(truncations.values()):
            break
    assert all(truncations.values())
    aec = ss.flatten_v0(perpetua.env(duration_s=10.0, obs_type="flat"))
    aec.reset(seed=1)
    observation, *_ = aec.last()
    assert observation.ndim == 1
