"""A training loop in Gymnasium: a tabular Q-learner as uav_0 beside the
built-in q_htn partner (gymnasium.make("perpetua/Perpetua-v0"),
obs_type="index": the thesis's state index), discounting each step by
gamma ** tau (the step's simulated seconds).

    python examples/gymnasium_training.py [--episodes 10] [--duration 300]

It prints each episode's pops, the learner's and its partner's.
"""

import argparse

import gymnasium
import numpy as np

import perpetua  # noqa: F401  (registers perpetua/Perpetua-v0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--duration", type=float, default=300.0)
    args = parser.parse_args()

    env = gymnasium.make("perpetua/Perpetua-v0", duration_s=args.duration, obs_type="index")
    rng = np.random.default_rng(1)
    q: dict[int, np.ndarray] = {}
    alpha, gamma = 0.1, 0.95
    print("| episode | eps | learner pops | partner pops |")
    print("| --- | --- | --- | --- |")
    for episode in range(args.episodes):
        eps = max(0.05, 1.0 - episode / max(1, args.episodes - 1))
        state, info = env.reset(seed=episode)
        truncated = False
        while not truncated:
            legal = info["action_mask"].astype(bool)
            row = q.setdefault(int(state), np.where(legal, 0.0, -np.inf))
            choices = np.flatnonzero(legal)
            action = int(rng.choice(choices) if rng.random() < eps else choices[np.argmax(row[choices])])
            state, reward, _, truncated, info = env.step(action)
            nxt = q.setdefault(int(state), np.where(info["action_mask"].astype(bool), 0.0, -np.inf))
            # Truncation is not an end of the world's rewards: bootstrap.
            target = reward + gamma ** info["tau"] * nxt.max()
            row[action] += alpha * (target - row[action])
        pops = env.unwrapped.core.pops()
        print(f"| {episode} | {eps:.2f} | {pops[0]} | {pops[1]} |")
    env.close()


if __name__ == "__main__":
    main()
