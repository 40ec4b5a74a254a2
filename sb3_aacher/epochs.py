"""Baselines-style epoch training for any SB3 model, and the "first epoch reaching the target" rule.

An epoch of OpenAI baselines' HER (``her/experiment/train.py``) is ``n_cycles`` cycles, each collecting
``episodes_per_cycle`` episodes per env and then running ``n_batches`` gradient steps, followed by
``n_test_episodes`` deterministic test episodes on a separate env. The success rate of an epoch is the mean of
``info["is_success"]`` at the last step of each test episode. :func:`train_epochs` runs that schedule on an SB3
off-policy model (DDPG, TD3, SAC, TQC, AACHER...) and returns one :class:`EpochRecord` per epoch.

SB3 counts episodes over all envs together and refuses ``train_freq=(n, "episode")`` with more than one env, so a
cycle is expressed in steps: ``episodes_per_cycle * T`` steps per env, ``T`` the episode length (fixed by the
``TimeLimit`` of the goal-conditioned tasks). ``env_steps`` counts over *all* envs (the dissertation's tables count
one worker's). On-policy models (PPO, A2C) have no cycles: one epoch is ``steps_per_epoch`` env steps (all envs), by
default the same number of steps as an off-policy epoch, rounded up to whole rollouts by SB3.

Observation normalisation: if the model's env is wrapped in ``VecNormalize``, test observations are normalised
with its running statistics (without updating them).

Given a ``checkpoint`` folder, :func:`train_epochs` saves the run there between epochs and, when the folder already
holds one, resumes after its last saved epoch (:mod:`sb3_aacher.common.checkpoint`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import VecEnv

from sb3_aacher.common.checkpoint import load_checkpoint, save_checkpoint


def default_n_cycles(env_id: str) -> int:
    """Cycles per epoch in baselines: 10 for the reach tasks (FetchReach, AuboReach), 50 otherwise."""
    return 10 if "Reach" in env_id else 50


@dataclass(frozen=True)
class EpochSchedule:
    """The shape of an epoch (defaults: baselines' ``her/experiment/config.py``).

    :param n_epochs: maximum number of epochs
    :param n_cycles: cycles per epoch
    :param episodes_per_cycle: episodes collected per env in each cycle
    :param n_batches: gradient steps per cycle
    :param n_test_episodes: deterministic test episodes after each epoch
    :param steps_per_epoch: env steps (all envs) per epoch of an on-policy model; ``None``: as many as an
        off-policy epoch collects
    """

    n_epochs: int = 50
    n_cycles: int = 50
    episodes_per_cycle: int = 2
    n_batches: int = 40
    n_test_episodes: int = 10
    steps_per_epoch: int | None = None

    def __post_init__(self) -> None:
        for name in ("n_epochs", "n_cycles", "episodes_per_cycle", "n_test_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1")
        if self.n_batches < 0:
            raise ValueError(f"n_batches={self.n_batches} must be >= 0")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ValueError(f"steps_per_epoch={self.steps_per_epoch} must be >= 1")


@dataclass(frozen=True)
class EpochRecord:
    """What one epoch measured. ``env_steps``, ``episodes`` and ``wall_time`` are totals since the start (all envs;
    ``episodes`` is ``env_steps // T``, exact for the fixed-length episodes of goal-conditioned tasks).

    ``train_q_mean`` is the model's own ``train/q_mean`` log (AACHER logs it), ``test_q_mean`` the critic's mean
    Q(s, a) over the test steps (baselines' ``test/mean_Q``); ``None`` where the model has no such thing.
    """

    epoch: int
    success_rate: float
    test_reward: float
    env_steps: int
    episodes: int
    wall_time: float
    train_q_mean: float | None
    test_q_mean: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def first_epoch_reaching(success_rates: Sequence[float], threshold: float = 0.85, consecutive: int = 1) -> int | None:
    """The 1-based epoch at which the success rate has been ``>= threshold`` for ``consecutive`` epochs in a row.

    ``first_epoch_reaching([0.1, 0.9, 0.5, 0.9, 0.95], 0.85, 2) == 5``; ``None`` if it never happens.
    """
    if consecutive < 1:
        raise ValueError(f"{consecutive=} must be >= 1")
    streak = 0
    for epoch, rate in enumerate(success_rates, start=1):
        streak = streak + 1 if rate >= threshold else 0
        if streak >= consecutive:
            return epoch
    return None


def history_curves(history: Sequence[EpochRecord]) -> dict[str, list]:
    """The per-epoch curves of a run (each :class:`EpochRecord` field but ``epoch``), as JSON-ready lists."""
    return {
        "success": [r.success_rate for r in history],
        "reward": [r.test_reward for r in history],
        "env_steps": [r.env_steps for r in history],
        "episodes": [r.episodes for r in history],
        "wall_time": [r.wall_time for r in history],
        "train_q_mean": [r.train_q_mean for r in history],
        "test_q_mean": [r.test_q_mean for r in history],
    }


def episode_length(env: VecEnv) -> int:
    """The ``TimeLimit`` of the env's episodes, or a ``ValueError`` saying how to fix its absence."""
    spec = env.get_attr("spec")[0]
    steps = getattr(spec, "max_episode_steps", None)
    if not steps:
        raise ValueError("the env has no max_episode_steps (TimeLimit); epochs of cycles need a fixed episode length")
    return int(steps)


def _mean_q(model: BaseAlgorithm, obs: np.ndarray | dict, actions: np.ndarray) -> float | None:
    critic = getattr(model, "critic", None)
    if critic is None:
        return None
    with th.no_grad():
        obs_tensor, _ = model.policy.obs_to_tensor(obs)
        action_tensor = th.as_tensor(model.policy.scale_action(actions), device=model.device, dtype=th.float32)
        q = critic(obs_tensor, action_tensor)
        q = th.stack(list(q)) if isinstance(q, tuple | list) else q
        return float(q.mean())


def evaluate(model: BaseAlgorithm, eval_env: VecEnv, n_episodes: int) -> tuple[float, float, float | None]:
    """Run ``n_episodes`` deterministic episodes; return (success rate, mean episode reward, mean test Q).

    The episodes are spread over the eval env's copies as SB3's ``evaluate_policy`` does, so none is biased towards
    short episodes. The success of an episode is ``info["is_success"]`` at its last step (0 when absent).
    """
    n_envs = eval_env.num_envs
    targets = np.array([(n_episodes + i) // n_envs for i in range(n_envs)])
    counts = np.zeros(n_envs, dtype=int)
    returns = np.zeros(n_envs)
    successes, rewards, q_values = [], [], []
    vec_normalize = model.get_vec_normalize_env()
    obs: Any = eval_env.reset()  # a dict or an array: goal envs and plain ones
    while (counts < targets).any():
        model_obs = vec_normalize.normalize_obs(obs) if vec_normalize is not None else obs
        actions, _ = model.predict(model_obs, deterministic=True)
        q = _mean_q(model, model_obs, actions)
        if q is not None:
            q_values.append(q)
        obs, step_rewards, dones, infos = eval_env.step(actions)
        returns += step_rewards
        for i in np.flatnonzero(dones):
            if counts[i] < targets[i]:
                successes.append(float(infos[i].get("is_success", 0.0)))
                rewards.append(float(returns[i]))
                counts[i] += 1
            returns[i] = 0.0
    return float(np.mean(successes)), float(np.mean(rewards)), (float(np.mean(q_values)) if q_values else None)


def train_epochs(
    model: BaseAlgorithm,
    eval_env: VecEnv,
    schedule: EpochSchedule,
    *,
    stop: Callable[[list[EpochRecord]], bool] | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_interval: float = 300.0,
) -> list[EpochRecord]:
    """Train ``model`` epoch by epoch; test after each epoch; stop after ``schedule.n_epochs`` or when ``stop`` says.

    For an off-policy model this sets ``train_freq`` to one cycle (``episodes_per_cycle * T`` steps per env) and
    ``gradient_steps`` to ``n_batches``: the schedule, not the constructor, defines the collection.

    :param model: an SB3 model with its training env set
    :param eval_env: a separate env for the test episodes
    :param schedule: the epoch shape
    :param stop: called with the history after each epoch; ``True`` ends training (e.g. the target was reached)
    :param checkpoint: a folder to save the run in between epochs and to resume it from; ``None``: no checkpoints.
        A resumed run returns the saved epochs' records too, its ``wall_time`` counts on from theirs, and ``eval_env``
        goes on with the test episodes the saved run would have drawn next
    :param checkpoint_interval: seconds of training between two saves (0: after every epoch). A save writes the
        filled part of the replay buffer, so saving after every short epoch would slow training
    """
    env = model.get_env()
    if env is None:
        raise ValueError("the model has no env; create it with one or call model.set_env(env)")
    horizon = episode_length(env)
    steps_per_cycle = schedule.episodes_per_cycle * horizon  # per env
    if isinstance(model, OffPolicyAlgorithm):
        # SB3 annotates the constructor's argument type, but keeps the TrainFreq it converts it to
        model.train_freq = TrainFreq(steps_per_cycle, TrainFrequencyUnit.STEP)  # type: ignore[assignment]
        model.gradient_steps = schedule.n_batches
        steps_per_epoch = schedule.n_cycles * steps_per_cycle * env.num_envs
    else:
        steps_per_epoch = schedule.steps_per_epoch or schedule.n_cycles * steps_per_cycle * env.num_envs

    if not model._custom_logger and model.verbose == 0 and model.tensorboard_log is None:
        # SB3 would make a new empty folder in the temp dir at every learn(), i.e. every epoch: the same silent logger
        model.set_logger(Logger(folder=None, output_formats=[]))
    history: list[EpochRecord] = []
    if checkpoint is not None:
        history = [EpochRecord(**record) for record in load_checkpoint(checkpoint, model, asdict(schedule), eval_env)]
        if history and stop is not None and stop(history):
            return history
    start = time.perf_counter() - (history[-1].wall_time if history else 0.0)
    saved = time.perf_counter()
    for epoch in range(len(history) + 1, schedule.n_epochs + 1):
        model.learn(total_timesteps=steps_per_epoch, reset_num_timesteps=epoch == 1, log_interval=None)  # type: ignore[arg-type]
        success, reward, test_q = evaluate(model, eval_env, schedule.n_test_episodes)
        train_q = model.logger.name_to_value.get("train/q_mean")
        history.append(
            EpochRecord(
                epoch=epoch,
                success_rate=success,
                test_reward=reward,
                env_steps=int(model.num_timesteps),
                episodes=int(model.num_timesteps) // horizon,
                wall_time=time.perf_counter() - start,
                train_q_mean=None if train_q is None or not math.isfinite(train_q) else float(train_q),
                test_q_mean=test_q,
            )
        )
        if checkpoint is not None and time.perf_counter() - saved >= checkpoint_interval:
            save_checkpoint(checkpoint, model, [r.to_dict() for r in history], asdict(schedule), eval_env)
            saved = time.perf_counter()
        if stop is not None and stop(history):
            break
    return history
