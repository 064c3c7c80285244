"""A training loop over SuperSuit's vector environment: a tabular Q-learner
shared by every UAV of N copies of the environment (obs_type="flat",
illegal actions dropped as no-ops), stepped together.

    pip install supersuit   # beside ./python
    python examples/supersuit_training.py [--envs 4] [--steps 4000] [--duration 60]

It prints the bubbles per decision in the first and the last quarter of
the steps: the learner pops more as it learns.
"""

import argparse

import numpy as np
import supersuit as ss

import perpetua


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()

    env = perpetua.parallel_env(duration_s=args.duration, obs_type="flat", illegal_action="no-op")
    fields = len(env.core.grid_size) + len(env.core.bubbles) + 1
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), args.envs, num_cpus=0, base_class="gymnasium")
    n = vec.num_envs
    rng = np.random.default_rng(1)
    q: dict[bytes, np.ndarray] = {}
    alpha, gamma = 0.1, 0.95
    observations, infos = vec.reset(seed=1)
    # Per slot (an agent of a copy): its move in flight, as (state, action,
    # the bubbles credited since); the Q update comes at its next decision.
    pending = [None] * n
    bubbles = decisions = 0.0
    rates = []
    for step in range(args.steps):
        eps = max(0.05, 1.0 - step / (0.5 * args.steps))
        actions = np.zeros(n, dtype=np.int64)
        for i, o in enumerate(observations):
            if not infos[i].get("acts", True):
                continue  # this slot's action is ignored: its move goes on
            key, legal = o[:fields].tobytes(), o[fields:] > 0.5
            row = q.setdefault(key, np.where(legal, 0.0, -np.inf))
            if pending[i] is not None:
                pk, pa, r = pending[i]
                q[pk][pa] += alpha * (r + gamma * row.max() - q[pk][pa])
            choices = np.flatnonzero(legal)
            actions[i] = rng.choice(choices) if rng.random() < eps else choices[np.argmax(row[choices])]
            pending[i] = (key, actions[i], 0.0)
            decisions += 1
        observations, rewards, terminations, truncations, infos = vec.step(actions)
        for i in range(n):
            if pending[i] is not None:
                pending[i] = (pending[i][0], pending[i][1], pending[i][2] + float(rewards[i]))
            if terminations[i] or truncations[i]:
                pending[i] = None
        bubbles += float(np.sum(rewards))
        rates.append((bubbles, decisions))
    vec.close()
    quarter = max(1, args.steps // 4)

    def rate(a, b):
        (b0, d0), (b1, d1) = (rates[a] if a >= 0 else (0.0, 0.0)), rates[b]
        return (b1 - b0) / max(1.0, d1 - d0)

    print("| steps | bubbles per decision |")
    print("| --- | --- |")
    print(f"| first {quarter} | {rate(-1, quarter - 1):.4f} |")
    print(f"| last {quarter} | {rate(len(rates) - quarter - 1, len(rates) - 1):.4f} |")
    print(f"| states in the table | {len(q)} |")


if __name__ == "__main__":
    main()
