"""A tabular Q-learner written in Python (the thesis's Algorithm 1) on the
perpetua environment, beside the built-in q, over the experiment's 30
start sets, compared with the experiment's own statistics.

    python examples/q_learning.py [--duration 300]

The environment is made with seed_label="q": each episode's physics noise
is that of the built-in q's episode from the same start set, so the two
learners meet the same world (common random numbers).
"""

import argparse
import math

import numpy as np

import perpetua


class QLearner:
    """Algorithm 1: eps-greedy over the pruned action list (the action
    mask) with eps(t) = max(eps_min, eps_0 exp(-t / eps_tau_s)), and
    Q(s, a) += alpha (r + gamma max_a' Q(s', a') - Q(s, a)) when the move's
    reward (the bubbles credited since the agent last acted) comes in."""

    def __init__(self, seed, alpha=0.1, gamma=0.95, eps_0=1.0, eps_min=0.05, eps_tau_s=60.0, reward_discount=0.95):
        self.rng = np.random.default_rng(seed)
        self.alpha, self.gamma, self.d = alpha, gamma, reward_discount
        self.eps_0, self.eps_min, self.eps_tau_s = eps_0, eps_min, eps_tau_s
        self.q = {}  # the state dictionary: state index -> q per action (-inf off the pruned list)
        self.last = None
        self.cumulative_reward, self.power = 0.0, 1.0

    def act(self, observation, reward, info):
        s, legal = int(observation["state_index"]), observation["action_mask"].astype(bool)
        q = self.q.setdefault(s, np.where(legal, 0.0, -np.inf))
        if self.last is not None:
            ps, pa = self.last
            self.q[ps][pa] += self.alpha * (reward + self.gamma * q.max() - self.q[ps][pa])
            self.cumulative_reward += self.power * reward
            self.power *= self.d
        eps = max(self.eps_min, self.eps_0 * math.exp(-info["t"] / self.eps_tau_s))
        choices = np.flatnonzero(legal) if self.rng.random() < eps else np.flatnonzero(q == q.max())
        self.last = (s, int(self.rng.choice(choices)))
        return self.last[1]


def play(env, starts):
    observations, infos = env.reset(seed=env.core.seed, options={"starts": starts})
    learners = {a: QLearner(seed=env.core.agent_seed(i) ^ 0x5059) for i, a in enumerate(env.possible_agents)}
    since = dict.fromkeys(env.agents, 0.0)
    while env.agents:
        actions = {}
        for a in env.agents:
            if infos[a]["acts"]:
                actions[a] = learners[a].act(observations[a], since[a], infos[a])
                since[a] = 0.0
        observations, rewards, _, _, infos = env.step(actions)
        for a, r in rewards.items():
            since[a] += r
    pops = env.core.pops()
    return {
        "cumulative_reward_sum": sum(l.cumulative_reward for l in learners.values()),
        "pops_sum": float(sum(pops)),
        "states_visited_mean": float(np.mean([len(l.q) for l in learners.values()])),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0, help="episode length, simulated s")
    args = parser.parse_args()
    config = {"duration_s": args.duration}
    env = perpetua.parallel_env(seed_label="q", **config)
    python = [play(env, starts) for starts in env.core.start_sets]
    rust = perpetua.experiment(config=dict(config, experiment={"algorithms": ["q"]}))
    builtin = [
        {
            "cumulative_reward_sum": sum(u["cumulative_reward"] for u in e["uavs"]),
            "pops_sum": float(sum(u["pops"] for u in e["uavs"])),
            "states_visited_mean": float(np.mean([u["states_visited"] for u in e["uavs"]])),
        }
        for e in rust
    ]
    print(f"{len(python)} episodes of {args.duration:g} s each, the same start sets and physics noise\n")
    print("| metric | Python Q-learner mean (sd) | built-in q mean (sd) | Welch p | Mann-Whitney p | Brown-Forsythe p |")
    print("|---|---|---|---|---|---|")
    for metric in ("cumulative_reward_sum", "pops_sum", "states_visited_mean"):
        c = perpetua.compare([e[metric] for e in python], [e[metric] for e in builtin])
        print(
            f"| {metric} | {c['mean_a']:.2f} ({c['sd_a']:.2f}) | {c['mean_b']:.2f} ({c['sd_b']:.2f}) "
            f"| {c['welch_p']:.3f} | {c['mann_whitney_p']:.3f} | {c['brown_forsythe_p']:.3f} |"
        )


if __name__ == "__main__":
    main()
