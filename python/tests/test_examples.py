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


def test_the_ten_lines_of_the_docs_give_the_same_pops_run_after_run():
    docs = pathlib.Path(__file__).resolve().parents[2] / "docs" / "python-environment.md"
    text = docs.read_text()
    code = text.split("### Ten lines", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    code = code.replace("duration_s=300.0", "duration_s=60.0")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout for _ in range(2)]
    assert runs[0] == runs[1] and runs[0].startswith("[")
