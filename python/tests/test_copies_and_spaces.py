"""Copies of the environment, its observation types, its state and its
seeded action spaces, with PettingZoo's own tests where they apply."""

import copy
import pickle

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.test.state_test import state_test

import perpetua


def play(env, steps, seed):
    """`steps` parallel steps of masked random play from `env`'s state;
    what each returned."""
    out = []
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: env.action_space(a).sample() for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        out.append((repr(observations), rewards, truncations, env.state().tobytes()))
    return out


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_mid_episode_continues_bit_for_bit(how):
    env = perpetua.parallel_env(duration_s=30.0)
    env.reset(seed=4)
    play(env, 7, 4)
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert twin.agents == env.agents
    assert play(twin, 1000, 5) == play(env, 1000, 5)
    # Afterwards both reset to the same next episode.
    assert repr(twin.reset()[0]) == repr(env.reset()[0])


def test_a_copy_of_the_aec_form_continues_bit_for_bit():
    env = perpetua.env(duration_s=20.0)
    env.reset(seed=2)
    for _ in range(5):
        env.step(env.action_space(env.agent_selection).sample())
    twin = copy.deepcopy(env)

    def rest(e):
        seen = []
        for agent in e.agent_iter():
            observation, reward, terminated, truncated, info = e.last()
            seen.append((agent, repr(observation), reward, truncated))
            e.step(None if terminated or truncated else e.action_space(agent).sample())
        return seen

    assert rest(twin) == rest(env)


def test_a_fresh_copy_and_one_after_the_episode_work():
    env = perpetua.parallel_env(duration_s=5.0)
    twin = pickle.loads(pickle.dumps(env))
    assert twin.agents == [] and repr(twin.reset(seed=1)[0]) == repr(env.reset(seed=1)[0])
    play(env, 1000, 1)
    done = copy.deepcopy(env)
    assert done.agents == []
    with pytest.raises(perpetua.ResetNeeded):
        done.step({})


@pytest.mark.parametrize("obs_type", ["dict", "flat", "index"])
def test_every_observation_type_passes_pettingzoos_api_tests(obs_type):
    parallel_api_test(perpetua.parallel_env(duration_s=20.0, obs_type=obs_type), num_cycles=200)
    api_test(perpetua.env(duration_s=20.0, obs_type=obs_type), num_cycles=200)


@pytest.mark.parametrize("obs_type", ["flat", "index"])
def test_flat_and_index_observations_say_what_the_dict_says(obs_type):
    plain = perpetua.parallel_env(duration_s=20.0)
    other = perpetua.parallel_env(duration_s=20.0, obs_type=obs_type)
    p_obs, p_infos = plain.reset(seed=3)
    o_obs, o_infos = other.reset(seed=3)
    for agent in plain.agents:
        d = p_obs[agent]
        assert other.observation_space(agent).contains(o_obs[agent])
        assert np.array_equal(o_infos[agent]["action_mask"], d["action_mask"])
        if obs_type == "flat":
            fields = len(d["observation"])
            assert o_obs[agent].dtype == np.float32
            assert np.array_equal(o_obs[agent][:fields], d["observation"])
            assert np.array_equal(o_obs[agent][fields:], d["action_mask"])
        else:
            assert o_obs[agent] == d["state_index"]


def test_a_bad_observation_type_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="'dict', 'flat', 'index'"):
        perpetua.parallel_env(obs_type="pixels")


def test_the_state_is_the_whole_world_and_passes_pettingzoos_state_test():
    state_test(perpetua.env(duration_s=20.0), perpetua.parallel_env(duration_s=20.0), num_cycles=50)
    env = perpetua.parallel_env(duration_s=20.0)
    env.reset(seed=1)
    state = env.state()
    uavs, bubbles = len(env.possible_agents), len(env.core.bubbles)
    assert state.shape == (3 * uavs + 2 * bubbles + 1,)
    assert env.state_space.contains(state)
    assert state[-1] == 0.0 and list(state[3 * uavs : -1 : 2]) == [1.0] * bubbles


def test_the_action_spaces_follow_the_resets_seed():
    def samples(seed):
        env = perpetua.parallel_env(duration_s=20.0)
        env.reset(seed=seed)
        return [[int(env.action_space(a).sample()) for a in env.agents] for _ in range(20)]

    assert samples(7) == samples(7)
    assert samples(7) != samples(8)


def test_the_package_says_its_version():
    assert isinstance(perpetua.__version__, str) and perpetua.__version__[0].isdigit()


def test_pettingzoos_render_test_passes(capsys):
    from pettingzoo.test import render_test

    render_test(lambda render_mode=None: perpetua.env(duration_s=20.0, render_mode=render_mode))
    # Here no window opens: "human" prints the text view, at each reset and
    # step and on render().
    assert capsys.readouterr().out.count("t = ") >= 5


def test_the_top_view_shows_the_grid_the_uavs_and_the_bubbles():
    env = perpetua.parallel_env(duration_s=20.0, render_mode="rgb_array")
    env.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    colours = {tuple(c) for c in image.reshape(-1, 3)}
    assert (60, 170, 75) in colours, "an available bubble"
    # The UAVs' colours, darkened with height: blue and red.
    assert any(c[2] > 2 * c[0] and c[2] > 100 for c in colours), "uav_0, blue"
    assert any(c[0] > 3 * c[1] and c[0] > 3 * c[2] for c in colours), "uav_1, red"
    text = perpetua.parallel_env(duration_s=20.0, render_mode="ansi")
    text.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    view = text.render()
    assert view.startswith("t = 0.00 s") and "B" in view and "0" in view.splitlines()[-1]
    with pytest.raises(ValueError, match="'human', 'rgb_array', 'ansi'"):
        perpetua.parallel_env(render_mode="pixels")


@pytest.mark.parametrize("obs_type", ["flat", "index"])
def test_pettingzoos_seed_tests_pass_for_every_observation_type(obs_type):
    from pettingzoo.test import parallel_seed_test, seed_test

    parallel_seed_test(lambda: perpetua.parallel_env(duration_s=20.0, obs_type=obs_type), num_cycles=50)
    seed_test(lambda: perpetua.env(duration_s=20.0, obs_type=obs_type), num_cycles=50)


def test_the_parallel_form_converts_to_an_aec_one_and_the_aec_form_says_it_does_not_convert_back():
    from pettingzoo.utils.conversions import parallel_to_aec

    api_test(parallel_to_aec(perpetua.parallel_env(duration_s=20.0)), num_cycles=200)
    # The AEC form selects only the UAVs that act, not every agent in a
    # cycle, so aec_to_parallel does not apply: its metadata says so.
    assert perpetua.env().metadata["is_parallelizable"] is False
    assert perpetua.parallel_env().metadata["is_parallelizable"] is True
