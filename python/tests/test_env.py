"""The Python environment against PettingZoo's and Gymnasium's own checks,
and its semantics (docs/python-environment.md)."""

import os
import pathlib
import subprocess
import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import perpetua

SHORT = {"duration_s": 40.0}
REPO = pathlib.Path(__file__).resolve().parents[2]


def test_pettingzoo_parallel_api_test():
    parallel_api_test(perpetua.parallel_env(**SHORT), num_cycles=1000)


def test_pettingzoo_parallel_seed_test():
    parallel_seed_test(lambda: perpetua.parallel_env(**SHORT), num_cycles=500)


def test_pettingzoo_api_test_of_the_aec_form():
    # A whole 300 s episode: api_test plays it through its truncation.
    api_test(perpetua.env(), num_cycles=1000)


def test_pettingzoo_seed_test_of_the_aec_form():
    seed_test(lambda: perpetua.env(**SHORT), num_cycles=500)


def test_the_api_tests_raise_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(perpetua.parallel_env(duration_s=10.0), num_cycles=100)
        api_test(perpetua.env(duration_s=10.0), num_cycles=100)


def test_spaces_are_gymnasium_spaces_that_hold_every_observation():
    env = perpetua.parallel_env(**SHORT)
    observations, infos = env.reset(seed=5)
    for agent in env.possible_agents:
        space = env.observation_space(agent)
        assert isinstance(space, gymnasium.spaces.Dict)
        # the thesis's 7-field state: way-point, 3 time rewards, direction
        assert list(space["observation"].nvec) == [2, 2, 2, 3, 3, 3, 5]
        assert space["state_index"].n == 1080
        assert env.action_space(agent) == gymnasium.spaces.Discrete(6)
        gymnasium.utils.env_checker.check_space_limit(space["action_mask"], "observation")
        assert space.contains(space.sample())
    while env.agents:
        for agent in env.possible_agents:
            assert env.observation_space(agent).contains(observations[agent]), observations[agent]
            # the mask is the pruned action list: 3 moves on the 2x2x2 grid
            assert observations[agent]["action_mask"].sum() == 3
        actions = {
            a: env.action_space(a).sample(mask=observations[a]["action_mask"]) for a in env.agents if infos[a]["acts"]
        }
        observations, *_, infos = env.step(actions)


def test_a_step_runs_until_a_uav_needs_a_decision_and_says_who_and_after_how_long():
    env = perpetua.parallel_env(**SHORT)
    observations, infos = env.reset(seed=1, options={"starts": [[0, 1, 0], [1, 1, 1]]})
    # the first turn of lockstep: uav_0 alone, then uav_1 at the same time
    assert [a for a in env.agents if infos[a]["acts"]] == ["uav_0"]
    assert infos["uav_0"]["t"] == 0.0
    observations, rewards, terms, truncs, infos = env.step({"uav_0": 1, "uav_1": 0})  # uav_1's is ignored
    assert [a for a in env.agents if infos[a]["acts"]] == ["uav_1"]
    assert infos["uav_1"]["t"] == 0.0 and infos["uav_1"]["tau"] == 0.0
    last = {"uav_0": 0.0, "uav_1": 0.0}
    steps = 0
    while env.agents:
        acting = [a for a in env.agents if infos[a]["acts"]]
        assert acting, "every step but the last has an acting agent"
        for a in acting:
            assert infos[a]["tau"] == pytest.approx(infos[a]["t"] - last[a]) or steps == 0
            last[a] = infos[a]["t"]
        actions = {a: int(np.flatnonzero(observations[a]["action_mask"])[0]) for a in acting}
        observations, rewards, terms, truncs, infos = env.step(actions)
        assert not any(terms.values())
        steps += 1
    assert all(truncs.values()) and infos["uav_0"]["t"] == pytest.approx(40.0)
    with pytest.raises(RuntimeError, match="episode is over; call reset"):
        env.step({})


def test_rewards_are_the_bubbles_credited_and_add_up_to_the_pops():
    env = perpetua.parallel_env(**SHORT)
    observations, infos = env.reset(seed=2, options={"starts": [[0, 0, 0], [1, 1, 1]]})  # uav_0 on bubble_1
    rng = np.random.default_rng(0)
    total = dict.fromkeys(env.possible_agents, 0.0)
    first = True
    while env.agents:
        actions = {
            a: int(rng.choice(np.flatnonzero(observations[a]["action_mask"]))) for a in env.agents if infos[a]["acts"]
        }
        observations, rewards, *_, infos = env.step(actions)
        if first:
            assert rewards["uav_0"] >= 1.0, "the pop at t = 0 is credited in the first step"
            first = False
        for a, r in rewards.items():
            total[a] += r
    pops = env.core.pops()
    assert [total[a] for a in env.possible_agents] == pops
    assert sum(pops) > 0


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    def run(seed):
        env = perpetua.parallel_env(**SHORT)
        observations, infos = env.reset(seed=seed)
        trace = []
        while env.agents:
            actions = {a: int(np.flatnonzero(observations[a]["action_mask"])[-1]) for a in env.agents if infos[a]["acts"]}
            observations, rewards, _, _, infos = env.step(actions)
            trace.append((infos["uav_0"]["t"], tuple(rewards.values()), tuple(observations["uav_0"]["observation"])))
        return trace, env.core.episode_starts()

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_resets_without_a_seed_follow_on_from_the_configuration_seed():
    a, b = perpetua.parallel_env(**SHORT), perpetua.parallel_env(**SHORT)
    a.reset()
    b.reset(seed=1)  # the configuration's seed
    assert a.core.episode_seed() == b.core.episode_seed() == 1
    a.reset()
    b.reset()
    assert a.core.episode_seed() == b.core.episode_seed() != 1


def test_an_action_outside_the_space_or_the_mask_is_refused_naming_the_agent_and_its_legal_moves():
    env = perpetua.parallel_env(**SHORT)
    env.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    with pytest.raises(ValueError, match=r"uav_0: action 0 \(move_left\) leaves the grid from way-point \(0 0 0\); "
                       r"the action mask allows 1 \(move_right\), 3 \(move_forward\), 5 \(move_up\)"):
        env.step({"uav_0": 0})
    with pytest.raises(ValueError, match=r"uav_0: action 9 is outside the action space Discrete\(6\).*legal moves"):
        env.step({"uav_0": 9})
    with pytest.raises(ValueError, match=r"uav_0 acts this step and has no action; legal moves at way-point \(0 0 0\)"):
        env.step({"uav_1": 1})
    with pytest.raises(ValueError, match="unknown agent 'uav_7'; the agents are uav_0, uav_1"):
        env.step({"uav_7": 1})
    with pytest.raises(ValueError, match="uav_0: action 'up' is not an integer"):
        env.step({"uav_0": "up"})
    # nothing was applied: the episode goes on from where it was
    _, _, _, _, infos = env.step({"uav_0": 1})
    assert infos["uav_1"]["acts"]
    aec = perpetua.env(**SHORT)
    aec.reset(seed=1, options={"starts": [[0, 0, 0], [1, 1, 1]]})
    with pytest.raises(ValueError, match=r"uav_0: action 0 \(move_left\) leaves the grid"):
        aec.step(0)


def perpetua_cli():
    """The perpetua binary (the test command builds it before pytest)."""
    path = os.environ.get("PERPETUA_BIN") or str(REPO / "target" / "release" / "perpetua")
    assert os.path.exists(path), f"{path} is missing: build it with cargo build --release, or set PERPETUA_BIN"
    return path


@pytest.mark.parametrize(
    "kwargs, cli_args",
    [
        ({"world": {"acceptance_radius": -1.0}}, ["--set", "world.acceptance_radius=-1.0"]),
        ({"set": ["world.acceptance_radius=nan"]}, ["--set", "world.acceptance_radius=nan"]),
        ({"set": ["world.acceptance_radiu=0.9"]}, ["--set", "world.acceptance_radiu=0.9"]),
        ({"agent": {"q_htn_kappa": 0.01}}, ["--set", "agent.q_htn_kappa=0.01"]),
        ({"experiment": {"uavs": 0}}, ["--set", "experiment.uavs=0"]),
        ({"physics": {"dt": 1.0}}, ["--set", "physics.dt=1.0"]),
        ({"world": {"radius": 1.0}}, "world-file"),
        ({"world_file": "/nonexistent.toml"}, ["--world", "/nonexistent.toml"]),
    ],
)
def test_bad_configurations_get_the_command_lines_errors(kwargs, cli_args, tmp_path):
    with pytest.raises(ValueError) as python:
        perpetua.parallel_env(**kwargs)
    if cli_args == "world-file":
        world = tmp_path / "world.toml"
        world.write_text("[world]\nradius = 1.0\n")
        cli_args = ["--world", str(world)]
    cli = subprocess.run([perpetua_cli(), *cli_args, "--duration", "1", "--out", str(tmp_path)], capture_output=True, text=True)
    assert cli.returncode != 0
    assert str(python.value) in cli.stderr, (str(python.value), cli.stderr)


def test_bad_starts_and_seeds_are_refused_saying_what_is_allowed():
    with pytest.raises(ValueError, match=r"starts'\]\[1\] = \[5, 0, 0\] is not a way-point; give \[ix, iy, iz\] with 0 <= ix < 2"):
        perpetua.parallel_env().reset(seed=1, options={"starts": [[0, 0, 0], [5, 0, 0]]})
    with pytest.raises(ValueError, match=r"starts must be distinct"):
        perpetua.parallel_env().reset(seed=1, options={"starts": [[0, 0, 0], [0, 0, 0]]})
    with pytest.raises(ValueError, match=r"needs one per UAV \(2\)"):
        perpetua.parallel_env().reset(seed=1, options={"starts": [[0, 0, 0]]})
    with pytest.raises(ValueError, match=r"seed -1 is negative"):
        perpetua.parallel_env().reset(seed=-1)
    with pytest.raises(ValueError, match=r"world.grid.size: a dict is not a configuration value|unknown field|invalid type"):
        perpetua.parallel_env(world={"grid": {"size": {"x": 2}}})


def test_a_world_file_and_three_uavs():
    env = perpetua.parallel_env(
        world_file=REPO / "launch_scripts" / "worlds" / "thesis.toml",
        duration_s=30.0,
        experiment={"uavs": 3},
        set=["world.acceptance_radius=0.9"],
    )
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2"]
    parallel_api_test(env, num_cycles=200)


def test_hostile_inputs_raise_value_or_type_errors_naming_the_argument():
    env = perpetua.parallel_env(**SHORT)
    with pytest.raises(perpetua.ResetNeeded, match=r"call reset\(\) before step\(\)"):
        env.step({"uav_0": 0})
    aec = perpetua.env(**SHORT)
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"call reset\(\) before step\(\)"):
        aec.step(0)
    with pytest.raises(ValueError, match=r"seed 18446744073709551616 is too large"):
        env.reset(seed=2**64)
    with pytest.raises(TypeError, match=r"seed 'one' is not an integer"):
        env.reset(seed="one")
    with pytest.raises(TypeError, match=r"options must be a dict"):
        env.reset(options="starts")
    with pytest.raises(TypeError, match=r"options\['starts'\] must be a list"):
        env.reset(options={"starts": 7})
    with pytest.raises(ValueError, match=r"options\['starts'\]: 18446744073709551616 is out of range"):
        env.reset(options={"starts": [[2**64, 0, 0], [1, 1, 1]]})
    observations, infos = env.reset(seed=1)
    for action in (2**63, 10**100, -(2**63) - 1):
        with pytest.raises(ValueError, match=rf"uav_0: action {action} is outside the action space Discrete\(6\)"):
            env.step({"uav_0": action, "uav_1": 0})
    with pytest.raises(TypeError, match=r"actions must be a dict"):
        env.step([0, 0])
    aec.reset(seed=1)
    with pytest.raises(ValueError, match=rf"{aec.agent_selection}: action {2**63} is outside"):
        aec.step(2**63)


@pytest.mark.parametrize("values", [[float("nan")] * 3, [1.0, float("inf"), 2.0]])
def test_compare_refuses_values_that_are_not_finite(values):
    with pytest.raises(ValueError, match=r"sample a: value \d is (NaN|inf); every value must be a finite number"):
        perpetua.compare(values, [1.0, 2.0, 3.0])
