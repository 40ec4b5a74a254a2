"""
Raw environment speed: steps per second of every aubo_envs id beside FetchReach-v4 and FetchPush-v4, in one run.

Random actions, no rendering, the registered wrappers (TimeLimit resets included). Each id runs ``--repeats`` times and
the best run counts, as the least disturbed by other processes. Prints the table and writes it to
``<out>/env_speed.md`` (``runs/env_speed``), with ``--write-docs`` also to ``docs/results/env_speed.md``.

    MUJOCO_GL=osmesa python benchmarks/env_speed.py --steps 5000 --repeats 3 --write-docs
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym
import gymnasium_robotics
import mujoco
from _machine import machine_description
from _page import add_page_arguments, write_pages

import aubo_envs

gym.register_envs(gymnasium_robotics)

REFERENCE_IDS = ("FetchReach-v4", "FetchPush-v4")


def steps_per_second(env_id: str, n_steps: int, seed: int = 0) -> float:
    """
    :param env_id: a registered gymnasium id
    :param n_steps: environment steps to time (after one warm-up episode)
    :param seed: seed of the resets and actions
    :return: environment steps per second, resets included
    """
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    for _ in range(50):
        env.step(env.action_space.sample())
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return n_steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=5000, help="timed steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per id; the fastest counts")
    add_page_arguments(parser, "env_speed")
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1:
        parser.error(f"{args.steps=} and {args.repeats=} must be at least 1")

    env_ids = [*aubo_envs.ENV_IDS, *REFERENCE_IDS]
    load_before = os.getloadavg()[0]
    best = {env_id: max(steps_per_second(env_id, args.steps, seed=r) for r in range(args.repeats)) for env_id in env_ids}
    reference = best[REFERENCE_IDS[0]]
    lines = [
        "# Environment speed",
        "",
        f"Raw `env.step` throughput with random actions, no rendering, resets included; best of {args.repeats} runs of "
        f"{args.steps} steps per id, one process, all ids in the same run.",
        "",
        f"- machine: {machine_description()}; load average before the run {load_before:.2f} "
        "(other processes skew the numbers)",
        f"- python {platform.python_version()}, mujoco {mujoco.__version__}, gymnasium {gym.__version__}, "
        f"gymnasium-robotics {gymnasium_robotics.__version__}",
        f"- command: `python benchmarks/env_speed.py --steps {args.steps} --repeats {args.repeats}`",
        "",
        "| id | simulated s / step | steps / s | vs FetchReach-v4 |",
        "| --- | ---: | ---: | ---: |",
    ]
    for env_id in env_ids:
        dt = gym.make(env_id).unwrapped.dt
        lines.append(f"| {env_id} | {dt:.3f} | {best[env_id]:,.0f} | {best[env_id] / reference:.2f} |")
    print("\n".join(lines))
    write_pages(args, "env_speed", lines[0].removeprefix("# "), "\n".join(lines[2:]))


if __name__ == "__main__":
    main()
