"""Time one gradient step of SB3 DDPG, AACHER A1C1/A10C10/A20C20 and a loop-of-modules A20C20.

Batch 256, 3x256 MLPs, FetchPush-sized inputs (31-d observation, 4-d action). Every figure is the median over
interleaved rounds, reported as a ratio to SB3 DDPG measured in the same run, on one torch
thread unless ``--threads`` says more. Writes ``<out>/ensemble_step.md`` (``runs/ensemble_step``), with
``--write-docs`` also ``docs/results/ensemble_step.md``.

    python benchmarks/ensemble_step.py [--device cuda] [--steps 50] [--rounds 5] [--threads 1] [--write-docs]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DDPG
from torch import nn
from torch.nn import functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402

from sb3_aacher import AACHER  # noqa: E402

OBS_DIM, ACT_DIM, BATCH, ARCH = 31, 4, 256, [256, 256, 256]


class FetchPushSized(gym.Env):
    """Spaces of FetchPush flattened (25 + 3 + 3 observation, 4 actions); never stepped."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)


def fill_buffer(model, n: int = 5000, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(n // 100):
        obs = rng.normal(size=(1, OBS_DIM)).astype(np.float32)
        for _ in range(100):
            nxt = rng.normal(size=(1, OBS_DIM)).astype(np.float32)
            model.replay_buffer.add(obs, nxt, rng.uniform(-1, 1, (1, ACT_DIM)), -rng.integers(0, 2, 1), np.zeros(1), [{}])
            obs = nxt


def mlp(in_dim: int, out_dim: int, squash: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip([in_dim, *ARCH[:-1]], ARCH):
        layers += [nn.Linear(a, b), nn.ReLU()]
    layers.append(nn.Linear(ARCH[-1], out_dim))
    if squash:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class LoopEnsemble:
    """The reference: AACHER's update written as Python loops over D actor and P critic modules."""

    def __init__(self, n_actors: int, n_critics: int, device: th.device, buffer, gamma: float = 0.98, tau: float = 0.05):
        self.actors = [mlp(OBS_DIM, ACT_DIM, True).to(device) for _ in range(n_actors)]
        self.critics = [mlp(OBS_DIM + ACT_DIM, 1, False).to(device) for _ in range(n_critics)]
        self.actor_targets = copy.deepcopy(self.actors)
        self.critic_targets = copy.deepcopy(self.critics)
        self.actor_opt = th.optim.Adam([p for a in self.actors for p in a.parameters()], lr=1e-3)
        self.critic_opt = th.optim.Adam([p for c in self.critics for p in c.parameters()], lr=1e-3)
        self.buffer, self.gamma, self.tau = buffer, gamma, tau

    def act(self, nets, obs):
        return th.stack([a(obs) for a in nets]).mean(0)

    def q(self, nets, obs, act):
        x = th.cat([obs, act], 1)
        return th.stack([c(x) for c in nets]).mean(0)

    def train(self, gradient_steps: int, batch_size: int) -> None:
        for _ in range(gradient_steps):
            d = self.buffer.sample(batch_size)
            with th.no_grad():
                y = d.rewards + (1 - d.dones) * self.gamma * self.q(
                    self.critic_targets, d.next_observations, self.act(self.actor_targets, d.next_observations)
                )
            loss = F.mse_loss(self.q(self.critics, d.observations, d.actions), y)
            self.critic_opt.zero_grad()
            loss.backward()
            self.critic_opt.step()
            pi = self.act(self.actors, d.observations)
            actor_loss = -self.q(self.critics, d.observations, pi).mean() + (pi**2).mean()
            self.actor_opt.zero_grad()
            actor_loss.backward()
            self.actor_opt.step()
            with th.no_grad():
                for nets, targets in ((self.actors, self.actor_targets), (self.critics, self.critic_targets)):
                    for net, target in zip(nets, targets):
                        for p, tp in zip(net.parameters(), target.parameters()):
                            tp.lerp_(p, self.tau)


def build(device: str) -> dict:
    env = FetchPushSized()
    common = dict(learning_starts=0, batch_size=BATCH, device=device, seed=0)
    ddpg = DDPG("MlpPolicy", env, policy_kwargs=dict(net_arch=ARCH), **common)
    fill_buffer(ddpg)
    variants = {"SB3 DDPG": ddpg}
    for d, p in ((1, 1), (10, 10), (20, 20)):
        model = AACHER("MlpPolicy", env, n_actors=d, n_critics=p, policy_kwargs=dict(net_arch=ARCH), **common)
        model.replay_buffer = ddpg.replay_buffer
        variants[f"AACHER A{d}C{p}"] = model
    variants["loop-of-modules A20C20 (reference)"] = LoopEnsemble(20, 20, th.device(device), ddpg.replay_buffer)
    return variants


def time_steps(model, steps: int, device: str) -> float:
    model.train(gradient_steps=steps, batch_size=BATCH)  # warm-up
    if device.startswith("cuda"):
        th.cuda.synchronize()
    start = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=BATCH)
    if device.startswith("cuda"):
        th.cuda.synchronize()
    return (time.perf_counter() - start) / steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu", help="torch device (cpu or cuda)")
    parser.add_argument("--steps", type=int, default=30, help="gradient steps per timing")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the median is reported")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    add_page_arguments(parser, "ensemble_step")
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"{args.threads=} must be >= 1")
    th.set_num_threads(args.threads)

    variants = build(args.device)
    for model in variants.values():
        if hasattr(model, "set_logger"):
            from stable_baselines3.common.logger import Logger

            model.set_logger(Logger(folder=None, output_formats=[]))
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.rounds):
        for name, model in variants.items():
            times[name].append(time_steps(model, args.steps, args.device))

    base = statistics.median(times["SB3 DDPG"])
    device_name = th.cuda.get_device_name() if args.device.startswith("cuda") else machine_description()
    lines = [
        f"# One gradient step, batch {BATCH}, 3x256 MLPs, {OBS_DIM}-d observations, {ACT_DIM}-d actions",
        "",
        f"Machine: {device_name}; device `{args.device}`; torch {th.__version__}, {th.get_num_threads()} thread(s).",
        f"Median of {args.rounds} interleaved rounds of {args.steps} steps each.",
        "",
        "| variant | ms per step | ratio to SB3 DDPG |",
        "| --- | ---: | ---: |",
    ]
    for name, values in times.items():
        ms = statistics.median(values) * 1e3
        lines.append(f"| {name} | {ms:.2f} | {ms / (base * 1e3):.2f}x |")
    print("\n".join(lines))
    write_pages(args, "ensemble_step", lines[0].removeprefix("# "), "\n".join(lines[2:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
