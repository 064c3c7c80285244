"""How fast the Python environment steps under a random policy, beside the
in-process engine's decisions per second measured in the same run.

    python examples/env_speed.py [--duration 300]

Prints environment steps and decisions per second for the parallel form
(observations as numpy arrays, the random policy drawn from the action
spaces), for the engine stepped from Python without building observations,
and for the Rust experiment on one thread (the built-in random agent), and
the ratios. BENCHMARKS.md quotes a run.
"""

import argparse
import random
import time

import perpetua


def parallel_env_run(duration):
    env = perpetua.parallel_env(duration_s=duration, seed_label="random")
    steps = decisions = 0
    start = time.perf_counter()
    for e, starts in enumerate(env.core.start_sets):
        observations, infos = env.reset(seed=env.core.seed, options={"starts": starts})
        for i, a in enumerate(env.possible_agents):
            env.action_space(a).seed(e * 16 + i)
        while env.agents:
            # sample() draws among the agent's legal moves
            actions = {a: env.action_space(a).sample() for a in env.agents if infos[a]["acts"]}
            decisions += len(actions)
            observations, _, _, _, infos = env.step(actions)
            steps += 1
    return steps, decisions, time.perf_counter() - start


def core_run(duration):
    """The engine under the environment stepped from Python with a random
    legal move per acting UAV, no observations built: what the
    environment's Python layer costs on top of it."""
    core = perpetua.parallel_env(duration_s=duration, seed_label="random").core
    draw = random.Random(1)
    steps = decisions = 0
    start = time.perf_counter()
    for starts in core.start_sets:
        core.reset(core.seed, [list(s) for s in starts])
        while not core.finished():
            actions = []
            for u in core.acting():
                mask = core.observe(u)[2]
                actions.append((u, draw.choice([i for i, m in enumerate(mask) if m])))
            decisions += len(actions)
            core.step(actions)
            steps += 1
    return steps, decisions, time.perf_counter() - start


def rust_run(duration):
    """The Rust experiment's random baseline over the same start sets and
    seed, on one thread."""
    start = time.perf_counter()
    results = perpetua.experiment(config={"duration_s": duration, "experiment": {"algorithms": ["random"]}}, threads=1)
    elapsed = time.perf_counter() - start
    return sum(u["decisions"] for r in results for u in r["uavs"]), elapsed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0, help="episode length, simulated s")
    args = parser.parse_args()
    env_steps, env_decisions, env_s = parallel_env_run(args.duration)
    core_steps, core_decisions, core_s = core_run(args.duration)
    rust_decisions, rust_s = rust_run(args.duration)
    episodes = len(perpetua.parallel_env().core.start_sets)
    print(f"{episodes} episodes (the experiment's start sets) of {args.duration:g} s, random policy, 2 UAVs, one thread\n")
    print("| loop | steps/s | decisions/s | decisions/s vs the Rust experiment |")
    print("|---|---|---|---|")
    rust_rate = rust_decisions / rust_s
    for name, steps, decisions, seconds in [
        ("perpetua.parallel_env (numpy observations, action_space.sample)", env_steps, env_decisions, env_s),
        ("perpetua._core.Core from Python (no observations built)", core_steps, core_decisions, core_s),
    ]:
        print(f"| {name} | {steps / seconds:,.0f} | {decisions / seconds:,.0f} | {decisions / seconds / rust_rate:.2f}x |")
    print(f"| the Rust experiment (built-in random agent) | - | {rust_rate:,.0f} | 1.00x |")


if __name__ == "__main__":
    main()
