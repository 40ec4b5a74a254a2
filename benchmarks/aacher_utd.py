"""Gradient steps at high update-to-data ratios: is one HER draw per ``train()`` call faster than one per step?

AACHER's ``train(gradient_steps, batch_size)`` samples ``FastHerReplayBuffer.sample(batch_size)`` at every gradient
step. The alternative measured here draws ``gradient_steps * batch_size`` transitions once per call and slices them
into the step batches (a prototype in this script, passed to ``train`` through the buffer's ``sample``). Both are
timed alternately in the same run, on FetchPush-v4 data (``--transitions`` random-action steps of one env in a buffer
of 10^6, ``n_sampled_goal=4``, ``future``, a fitted ``GoalVecNormalize`` passed to ``sample``, as in training):

- the sampling alone, ms per batch;
- whole ``train()`` calls of AACHER, ms per gradient step (3x256 MLPs, the zoo configs' size);
- and, as the cost of REDQ's target, A10C10 with ``target_reduction="mean"`` against ``"min_subset"`` with 2 of 10
  target critics.

Every figure is the median over ``--rounds`` interleaved rounds, in wall-clock and in process CPU time (one torch
thread, so CPU time is less disturbed by other jobs on the machine). Writes ``<out>/aacher_utd.md``
(``runs/aacher_utd``), with ``--write-docs`` also ``docs/results/aacher_utd.md``.

    OMP_NUM_THREADS=1 python benchmarks/aacher_utd.py [--transitions 10000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import DictReplayBufferSamples

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402
from her_sampling import ENV_ID, collect, load_average  # noqa: E402

from sb3_aacher import AACHER, FastHerReplayBuffer  # noqa: E402
from sb3_aacher.common.normalize import GoalVecNormalize  # noqa: E402

ARCH = [256, 256, 256]


def split(data: DictReplayBufferSamples, n_batches: int, batch_size: int) -> list[DictReplayBufferSamples]:
    """Consecutive slices of one large draw (views, no copy)."""
    batches = []
    for k in range(n_batches):
        rows = slice(k * batch_size, (k + 1) * batch_size)
        batches.append(
            DictReplayBufferSamples(
                observations={key: value[rows] for key, value in data.observations.items()},
                actions=data.actions[rows],
                next_observations={key: value[rows] for key, value in data.next_observations.items()},
                dones=data.dones[rows],
                rewards=data.rewards[rows],
            )
        )
    return batches


def sample_per_step(buffer: FastHerReplayBuffer, env: GoalVecNormalize, n_batches: int, batch_size: int) -> None:
    for _ in range(n_batches):
        buffer.sample(batch_size, env=env)


def sample_once(buffer: FastHerReplayBuffer, env: GoalVecNormalize, n_batches: int, batch_size: int) -> None:
    split(buffer.sample(n_batches * batch_size, env=env), n_batches, batch_size)


def train_per_step(model: AACHER, n_batches: int, batch_size: int) -> None:
    model.train(gradient_steps=n_batches, batch_size=batch_size)


def train_one_draw(model: AACHER, n_batches: int, batch_size: int) -> None:
    """What the option would do: one draw for the whole call, the step batches sliced from it."""
    buffer = model.replay_buffer
    queue = split(buffer.sample(n_batches * batch_size, env=model._vec_normalize_env), n_batches, batch_size)
    buffer.sample = lambda *args, **kwargs: queue.pop(0)
    try:
        model.train(gradient_steps=n_batches, batch_size=batch_size)
    finally:
        del buffer.sample  # the class's method again


def timed(fn: Callable[[], None]) -> tuple[float, float]:
    """:return: wall-clock and process CPU seconds of one call"""
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def alternate(variants: dict[str, Callable[[], None]], rounds: int) -> dict[str, tuple[float, float]]:
    """Median wall and CPU seconds per call of each variant, the variants alternating round by round."""
    for fn in variants.values():  # warm-up
        fn()
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, fn in variants.items():
            times[name].append(timed(fn))
    return {
        name: (statistics.median(w for w, _ in values), statistics.median(c for _, c in values))
        for name, values in times.items()
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transitions", type=int, default=10_000, help="random-action env steps stored")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the median is reported")
    add_page_arguments(parser, "aacher_utd")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    load_before = load_average()

    venv = make_vec_env(ENV_ID, n_envs=1, seed=0)
    transitions = collect(venv, args.transitions)
    normalize = GoalVecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0)
    for key in normalize.norm_obs_keys:
        normalize.obs_rms[key].update(np.concatenate([obs[key] for obs, *_ in transitions]))

    def model(n_actors: int, n_critics: int, **kwargs) -> AACHER:
        made = AACHER(
            "MultiInputPolicy", normalize, n_actors=n_actors, n_critics=n_critics, learning_starts=0, seed=0,
            replay_buffer_class=FastHerReplayBuffer, policy_kwargs=dict(net_arch=ARCH), **kwargs,
        )  # fmt: skip
        for transition in transitions:
            made.replay_buffer.add(*transition)
        made.set_logger(Logger(folder=None, output_formats=[]))
        return made

    sampling_rows = []
    buffer = model(1, 1).replay_buffer
    for batch_size, n_batches in ((256, 40), (2048, 40)):
        medians = alternate(
            {
                "per step": lambda b=batch_size, n=n_batches: sample_per_step(buffer, normalize, n, b),
                "one draw": lambda b=batch_size, n=n_batches: sample_once(buffer, normalize, n, b),
            },
            args.rounds,
        )
        sampling_rows.append((batch_size, n_batches, medians))

    train_rows = []
    for (n_actors, n_critics), batch_size, n_batches in (((1, 1), 256, 40), ((1, 1), 2048, 10), ((10, 10), 256, 5)):
        learner = model(n_actors, n_critics)
        medians = alternate(
            {
                "per step": lambda m=learner, b=batch_size, n=n_batches: train_per_step(m, n, b),
                "one draw": lambda m=learner, b=batch_size, n=n_batches: train_one_draw(m, n, b),
            },
            args.rounds,
        )
        train_rows.append((f"A{n_actors}C{n_critics}", batch_size, n_batches, medians))

    mean, redq = model(10, 10), model(10, 10, target_reduction="min_subset", n_target_critics=2)
    redq_steps = 5
    redq_medians = alternate(
        {
            "mean": lambda: train_per_step(mean, redq_steps, 256),
            "min_subset": lambda: train_per_step(redq, redq_steps, 256),
        },
        args.rounds,
    )

    def ms(seconds: float, per: int) -> str:
        return f"{seconds / per * 1e3:.2f}"

    lines = [
        "# AACHER at high update-to-data ratios: HER draws per step or per call, and the cost of REDQ's target",
        "",
        f"Machine: {machine_description()}; torch {th.__version__} at {th.get_num_threads()} thread, "
        f"stable-baselines3 {stable_baselines3.__version__}, NumPy {np.__version__}; "
        f"load average (1, 5, 15 min) before the run {load_before}, after it {load_average()}.",
        f"Command: `OMP_NUM_THREADS=1 python benchmarks/aacher_utd.py --transitions {args.transitions} "
        f"--rounds {args.rounds}`.",
        "",
        f"{ENV_ID}: {args.transitions:,} random-action transitions of one env in a `FastHerReplayBuffer` of 10^6, "
        "`n_sampled_goal=4`, `future`, a fitted `GoalVecNormalize` passed to `sample`. *Per step*: "
        "`sample(batch)` at every gradient step (AACHER's `train`); *one draw*: `sample(steps x batch)` once per "
        f"call, sliced into the step batches. Medians of {args.rounds} interleaved rounds; wall-clock and process CPU "
        "time.",
        "",
        "Sampling alone, ms per batch:",
        "",
        "| batch | batches per call | per step (wall) | one draw (wall) | per step / one draw (wall) "
        "| per step (CPU) | one draw (CPU) | per step / one draw (CPU) |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for batch_size, n_batches, medians in sampling_rows:
        (step_wall, step_cpu), (once_wall, once_cpu) = medians["per step"], medians["one draw"]
        lines.append(
            f"| {batch_size} | {n_batches} | {ms(step_wall, n_batches)} | {ms(once_wall, n_batches)} | "
            f"{step_wall / once_wall:.2f}x | {ms(step_cpu, n_batches)} | {ms(once_cpu, n_batches)} | "
            f"{step_cpu / once_cpu:.2f}x |"
        )
    lines += [
        "",
        "Whole `train()` calls, ms per gradient step (sampling included):",
        "",
        "| setting | batch | steps per call | per step (wall) | one draw (wall) | per step / one draw (wall) "
        "| per step (CPU) | one draw (CPU) | per step / one draw (CPU) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for setting, batch_size, n_batches, medians in train_rows:
        (step_wall, step_cpu), (once_wall, once_cpu) = medians["per step"], medians["one draw"]
        lines.append(
            f"| {setting} | {batch_size} | {n_batches} | {ms(step_wall, n_batches)} | {ms(once_wall, n_batches)} | "
            f"{step_wall / once_wall:.3f}x | {ms(step_cpu, n_batches)} | {ms(once_cpu, n_batches)} | "
            f"{step_cpu / once_cpu:.3f}x |"
        )
    (mean_wall, mean_cpu), (redq_wall, redq_cpu) = redq_medians["mean"], redq_medians["min_subset"]
    lines += [
        "",
        f"REDQ's target, A10C10, batch 256, {redq_steps} steps per call (per-step sampling), ms per gradient step:",
        "",
        "| target | wall | CPU |",
        "| --- | ---: | ---: |",
        f"| `mean` (the paper) | {ms(mean_wall, redq_steps)} | {ms(mean_cpu, redq_steps)} |",
        f"| `min_subset`, 2 of 10 target critics | {ms(redq_wall, redq_steps)} | {ms(redq_cpu, redq_steps)} |",
        f"| mean / min_subset | {mean_wall / redq_wall:.3f}x | {mean_cpu / redq_cpu:.3f}x |",
    ]
    print("\n".join(lines))
    write_pages(args, "aacher_utd", lines[0].removeprefix("# "), "\n".join(lines[2:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
