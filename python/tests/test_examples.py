"""The examples of docs/python-environment.md run and print their tables."""

import pathlib
import subprocess
import sys

EXAMPLES = pathlib.Path(__file__).resolve().parents[2] / "examples"


def run(script, *args):
    out = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, check=True)
    return [line for line in out.stdout.splitlines() if line.startswith("| ") and not line.startswith("| ---")]


def test_the_python_q_learner_sits_beside_the_built_in_q():
    rows = run("q_learning.py", "--duration", "30")
    assert rows[0].startswith("| metric | Python Q-learner")
    assert [r.split(" | ")[0] for r in rows[1:]] == ["| cumulative_reward_sum", "| pops_sum", "| states_visited_mean"]


def test_the_speed_benchmark_prints_its_three_loops():
    rows = run("env_speed.py", "--duration", "20")
    assert len(rows) == 4 and "Rust experiment" in rows[3]


def test_the_supersuit_training_loop_runs_and_prints_its_table():
    rows = run("supersuit_training.py", "--envs", "2", "--steps", "1500", "--duration", "30")
    assert rows[0].startswith("| steps |") and len(rows) == 4


def test_the_gymnasium_training_loop_plays_its_episodes():
    rows = run("gymnasium_training.py", "--episodes", "2", "--duration", "30")
    assert rows[0].startswith("| episode |") and len(rows) == 3
