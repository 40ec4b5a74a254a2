"""Time ``sample(256)`` of SB3's ``HerReplayBuffer`` against ``sb3_aacher.FastHerReplayBuffer`` on FetchPush-v4 data.

Both buffers get the same transitions: ``--episodes`` random-action episodes of FetchPush-v4 over ``--envs`` envs,
stored as SB3's off-policy loop stores them (terminal observations included). Each buffer size is timed without and
with a ``GoalVecNormalize`` passed to ``sample`` (its statistics fitted to the stored observations), the two buffers
alternating in blocks of ``--block`` calls for ``--rounds`` rounds; every call is timed on its own, and the table
gives the min and the median per batch. Before timing, one batch of each is drawn under the same NumPy seed and
compared. Writes ``<out>/her_sampling.md`` (``runs/her_sampling``), with ``--write-docs`` also
``docs/results/her_sampling.md``.

    OMP_NUM_THREADS=1 python benchmarks/her_sampling.py [--episodes 200] [--rounds 20] [--block 50]
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402

from sb3_aacher import FastHerReplayBuffer  # noqa: E402
from sb3_aacher.common.normalize import GoalVecNormalize  # noqa: E402

gym.register_envs(gymnasium_robotics)
ENV_ID = "FetchPush-v4"


def load_average() -> str:
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


def collect(venv, n_steps: int, seed: int = 0) -> list[tuple]:
    """``n_steps`` vector steps of random actions, as ``(obs, next_obs, action, reward, done, infos)`` for ``add``."""
    rng = np.random.default_rng(seed)
    venv.seed(seed)
    obs = venv.reset()
    transitions = []
    for _ in range(n_steps):
        action = rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)
        new_obs, reward, dones, infos = venv.step(action)
        next_obs = copy.deepcopy(new_obs)
        for i, done in enumerate(dones):
            if done:  # the VecEnv has reset; SB3 stores the terminal observation
                for key in next_obs:
                    next_obs[key][i] = infos[i]["terminal_observation"][key]
        transitions.append((obs, next_obs, action, reward, dones, infos))
        obs = new_obs
    return transitions


def same_batch(a, b) -> bool:
    fields = [(a.actions, b.actions), (a.rewards, b.rewards), (a.dones, b.dones)]
    fields += [(a.observations[k], b.observations[k]) for k in a.observations]
    fields += [(a.next_observations[k], b.next_observations[k]) for k in a.next_observations]
    return list(a.observations) == list(b.observations) and all(x.dtype == y.dtype and th.equal(x, y) for x, y in fields)


def time_block(buffer, env, batch: int, n: int, out: list[float]) -> None:
    for _ in range(n):
        start = time.perf_counter()
        buffer.sample(batch, env=env)
        out.append(time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200, help="episodes stored (over all envs)")
    parser.add_argument("--envs", type=int, default=2, help="parallel envs (n_envs of the buffers)")
    parser.add_argument("--batch", type=int, default=256, help="batch size")
    parser.add_argument("--rounds", type=int, default=20, help="alternating rounds per setting")
    parser.add_argument("--block", type=int, default=50, help="sample calls per buffer and round")
    add_page_arguments(parser, "her_sampling")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    load_before = load_average()

    venv = make_vec_env(ENV_ID, n_envs=args.envs, seed=0)
    horizon = venv.get_attr("spec")[0].max_episode_steps
    transitions = collect(venv, args.episodes * horizon // args.envs)
    stored = len(transitions) * args.envs
    normalize = GoalVecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0)
    for key in normalize.norm_obs_keys:
        normalize.obs_rms[key].update(np.concatenate([obs[key] for obs, *_ in transitions]))

    rows, identical = [], True
    for buffer_size in (10**6, stored):
        buffers = {
            cls: cls(buffer_size, venv.observation_space, venv.action_space, env=venv, n_envs=args.envs, device="cpu")
            for cls in (HerReplayBuffer, FastHerReplayBuffer)
        }
        for transition in transitions:
            for buffer in buffers.values():
                buffer.add(*transition)
        for env in (None, normalize):
            batches = []
            for buffer in buffers.values():
                np.random.seed(1)
                batches.append(buffer.sample(args.batch, env=env))
            identical &= same_batch(*batches)
            times: dict[type, list[float]] = {cls: [] for cls in buffers}
            for buffer in buffers.values():  # warm-up
                time_block(buffer, env, args.batch, args.block, [])
            for _ in range(args.rounds):
                for cls, buffer in buffers.items():
                    time_block(buffer, env, args.batch, args.block, times[cls])
            rows.append((buffer_size, env is not None, times[HerReplayBuffer], times[FastHerReplayBuffer]))
        del buffers

    lines = [
        f"# HER sampling: SB3's HerReplayBuffer against FastHerReplayBuffer, {ENV_ID}",
        "",
        f"Machine: {machine_description()}; torch {th.__version__} at {th.get_num_threads()} thread, "
        f"stable-baselines3 {stable_baselines3.__version__}, NumPy {np.__version__}; "
        f"load average (1, 5, 15 min) before the run {load_before}, after it {load_average()}.",
        f"Command: `OMP_NUM_THREADS=1 python benchmarks/her_sampling.py --episodes {args.episodes} --envs {args.envs} "
        f"--batch {args.batch} --rounds {args.rounds} --block {args.block}`.",
        "",
        f"Both buffers hold the same {stored:,} transitions ({args.episodes} random-action episodes over {args.envs} envs), "
        f"`n_sampled_goal=4`, `future` goals, `device='cpu'`. Per setting the buffers alternate for {args.rounds} rounds "
        f"of {args.block} `sample({args.batch})` calls each, each call timed; ms per batch. Buffer size "
        f"{10**6:,} is the zoo configs' FetchPush `buffer_size` (SB3 scans all of it for valid transitions at every "
        f"call); {stored:,} is exactly the stored data. Normalised: a `GoalVecNormalize` passed as `sample(env=...)`.",
        "",
        "| buffer size | normalised | SB3 min | SB3 median | ours min | ours median | SB3/ours (median) | SB3/ours (min) |",
        "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for buffer_size, normalised, sb3, ours in rows:
        sb3_min, sb3_med, our_min, our_med = (f(t) * 1e3 for t in (sb3, ours) for f in (min, statistics.median))
        lines.append(
            f"| {buffer_size:,} | {'yes' if normalised else 'no'} | {sb3_min:.3f} | {sb3_med:.3f} | {our_min:.3f} | "
            f"{our_med:.3f} | {sb3_med / our_med:.2f}x | {sb3_min / our_min:.2f}x |"
        )
    ratios = [statistics.median(sb3) / statistics.median(ours) for *_, sb3, ours in rows]
    lines += [
        "",
        f"Median SB3/ours over the four settings: from {min(ratios):.2f}x to {max(ratios):.2f}x.",
        "Batches drawn under the same `np.random.seed` were identical (every tensor, dtype and key order): "
        + ("yes, in all four settings." if identical else "**no** (a bug: FastHerReplayBuffer must match SB3)."),
    ]
    page = "\n".join(lines)
    print(page)
    write_pages(args, "her_sampling", lines[0].removeprefix("# "), "\n".join(lines[2:]))
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
