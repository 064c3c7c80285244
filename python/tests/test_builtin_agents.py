"""The built-in agents driven through the Python environment fly the Rust
experiment's episodes bit for bit: one stepping loop, the engine's, with
the decisions taken from Python (issue 13, item 3)."""

import pytest

import perpetua
from perpetua import agents


@pytest.fixture(scope="module")
def experiment():
    """The thesis's experiment as `cargo run --release` runs it: every
    algorithm over every start set, 300 s, the configuration's seed."""
    return perpetua.experiment()


@pytest.mark.parametrize("algorithm", agents.ALGORITHMS)
def test_every_episode_of_the_experiment_bit_for_bit(experiment, algorithm):
    env = perpetua.parallel_env(seed_label=algorithm)
    episodes = [e for e in experiment if e["algorithm"] == algorithm]
    assert len(episodes) == 30
    for rust in episodes:
        python = agents.play(env, algorithm, seed=env.core.seed, starts=rust["starts"])
        assert python["starts"] == rust["starts"]
        assert python["collisions"] == rust["collisions"], rust["starts"]
        for p, r in zip(python["uavs"], rust["uavs"], strict=True):
            # floats compared exactly: the same operations in the same order
            for key in ("cumulative_reward", "pops", "states_visited", "decisions", "sources"):
                assert p[key] == r[key], (algorithm, rust["starts"], key, p[key], r[key])
        assert sum(u["pops"] for u in python["uavs"]) > 0


def test_another_seed_label_gives_other_episodes(experiment):
    rust = next(e for e in experiment if e["algorithm"] == "q")
    env = perpetua.parallel_env(seed_label="not q")
    python = agents.play(env, "q", seed=env.core.seed, starts=rust["starts"])
    assert [u["cumulative_reward"] for u in python["uavs"]] != [u["cumulative_reward"] for u in rust["uavs"]]


def test_the_aec_form_gives_the_same_episode():
    parallel = perpetua.parallel_env(seed_label="q_htn", duration_s=60.0)
    expected = agents.play(parallel, "q_htn", seed=3, starts=[[0, 1, 0], [1, 1, 1]])
    aec = perpetua.env(seed_label="q_htn", duration_s=60.0)
    aec.reset(seed=3, options={"starts": [[0, 1, 0], [1, 1, 1]]})
    players = agents.builtin(aec, "q_htn")
    for agent in aec.agent_iter():
        observation, reward, terminated, truncated, info = aec.last()
        aec.step(None if terminated or truncated else players[agent].act(observation, reward, info))
    got = [players[a].telemetry() for a in aec.possible_agents]
    assert got == [{k: v for k, v in u.items() if k != "pops"} for u in expected["uavs"]]
