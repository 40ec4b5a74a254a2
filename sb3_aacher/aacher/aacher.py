"""AACHER: Assorted Actor-Critic deep reinforcement learning with Hindsight Experience Replay."""

from __future__ import annotations

import math
import numbers
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from torch.nn import functional as F

from sb3_aacher.aacher.policies import AACHERPolicy, EnsembleActor, EnsembleCritic, MlpPolicy, MultiInputPolicy
from sb3_aacher.common.learning_rates import SeparateLearningRatesMixin
from sb3_aacher.exploration import RandomActionMixin, check_probability, resolve_action_noise

SelfAACHER = TypeVar("SelfAACHER", bound="AACHER")

#: how the target critics are combined in the TD target: the paper's average, or REDQ's minimum over a random subset
TARGET_REDUCTIONS = ("mean", "min_subset")


def _check_count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


def _check_target_critics(target_reduction: Any, n_target_critics: Any, n_critics: int) -> int | None:
    """Return ``n_target_critics`` if it fits ``target_reduction`` and ``n_critics``, else raise a ``ValueError``."""
    if target_reduction not in TARGET_REDUCTIONS:
        raise ValueError(f"{target_reduction=} must be one of {', '.join(map(repr, TARGET_REDUCTIONS))}")
    if target_reduction == "mean":
        if n_target_critics is not None:
            raise ValueError(f"{n_target_critics=} is only used with target_reduction='min_subset', got {target_reduction=}")
        return None
    if n_target_critics is None:
        raise ValueError(f"target_reduction='min_subset' needs n_target_critics, an integer in [1, {n_critics}]")
    integer = isinstance(n_target_critics, numbers.Integral) and not isinstance(n_target_critics, bool)
    if not (integer and 1 <= int(n_target_critics) <= n_critics):
        raise ValueError(f"{n_target_critics=} must be in [1, {n_critics}]")
    return int(n_target_critics)


def _check_spaces(env: Any) -> None:
    """Raise a ``ValueError`` naming the space when AACHER cannot act in it."""
    if env is None:
        return
    action_space = env.action_space
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"AACHER needs a continuous Box action space, got action_space={action_space!r}")
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise ValueError(f"AACHER needs finite action bounds, got action_space={action_space!r}")
    if not isinstance(env.observation_space, spaces.Box | spaces.Dict):
        raise ValueError(f"AACHER needs a Box or Dict observation space, got observation_space={env.observation_space!r}")


class AACHER(SeparateLearningRatesMixin, RandomActionMixin, TD3):
    """
    AACHER: Assorted Actor-Critic deep reinforcement learning with Hindsight Experience Replay.

    DDPG with D actors and P critics, every network an independent MLP with its own Polyak-averaged target. Only the
    outputs are averaged: the action is ``mu_avg(s) = (1/D) sum_i mu_i(s)``, the value ``Q_avg(s, a) = (1/P) sum_j Q_j``.
    One TD loss is taken on ``Q_avg`` against ``r + gamma * Q'_avg(s', mu'_avg(s'))``; the actors minimise
    ``-Q_avg(s, mu_avg(s)) + action_l2 * mean(mu_avg(s)^2)``. With ``n_actors=n_critics=1`` and ``action_l2=0`` it is
    SB3's DDPG. Combine it with ``HerReplayBuffer`` for goal-conditioned tasks.

    Paper: A. Sehgal, "Deep Reinforcement Learning for Robotic Tasks: Manipulation and Sensor Odometry", PhD
    dissertation, University of Nevada, Reno, 2022, chapter 4, "AACHER: Assorted Actor-Critic Deep Reinforcement
    Learning with Hindsight Experience Replay" (the A{D}C{P} settings A10C10 and A20C20). Builds on SB3's TD3 (used
    DDPG-style: no policy delay, no target smoothing) and on OpenAI baselines' DDPG+HER (the authors' code) for the
    exploration, the action penalty, the clipped target and, as options, its training schedule. Both ensembles are
    vectorised (:mod:`sb3_aacher.common.ensemble`): the cost of D and P members is a few batched matrix products, not a
    Python loop.

    Two target schedules: SB3's (``target_update_interval=1``: ``target <- (1 - tau) target + tau online`` after every
    gradient step) and the authors' (baselines runs ``n_batches`` gradient steps per cycle, then one Polyak update with
    its ``polyak = 1 - tau``: ``target_update_interval=n_batches``). ``simultaneous_gradients=True`` is the authors'
    order of the two losses: both gradients from the parameters before either step.

    ``target_reduction="min_subset"`` replaces ``Q'_avg`` in the TD target by REDQ's in-target minimum: the minimum over
    ``n_target_critics`` target critics drawn at random at each gradient step (Chen et al., "Randomized Ensembled Double
    Q-Learning: Learning Fast Without a Model", ICLR 2021, arXiv 2101.05982; with HER and a bounded target Q, i.e.
    ``clip_return``: Hiraoka, "Efficient Sparse-Reward Goal-Conditioned Reinforcement Learning with a High Replay Ratio
    and Regularization", 2023, arXiv 2312.05787). The subsets come from the model's own generator, seeded with
    ``seed`` and saved with the model. The actor loss keeps the mean of all critics, as in REDQ.

    :param policy: the policy model (``MlpPolicy`` or ``MultiInputPolicy``)
    :param env: the environment to learn from (if registered in Gym, can be str)
    :param learning_rate: Adam learning rate of actors and critics, constant or a schedule of the remaining progress
    :param actor_learning_rate: actor learning rate; ``None`` uses ``learning_rate``
    :param critic_learning_rate: critic learning rate; ``None`` uses ``learning_rate``
    :param buffer_size: replay buffer size
    :param learning_starts: steps of uniformly random actions before learning starts
    :param batch_size: minibatch size of each gradient step
    :param tau: soft update coefficient of the targets (baselines' ``polyak`` p is ``1 - tau``)
    :param target_update_interval: update the targets every this many gradient steps, counted across ``train`` calls
        (as SB3's DQN): 1 is SB3's schedule, and the gradient steps per cycle give the authors' schedule
    :param gamma: discount factor
    :param train_freq: update the model every ``train_freq`` steps, or a tuple like ``(2, "episode")``
    :param gradient_steps: gradient steps after each rollout (``-1``: as many as env steps collected)
    :param n_actors: number of actors D
    :param n_critics: number of critics P
    :param target_reduction: how the target critics enter the TD target: ``"mean"`` (the paper: their average) or
        ``"min_subset"`` (REDQ: the minimum over ``n_target_critics`` of them, drawn at random at each gradient step)
    :param n_target_critics: M, the number of target critics in the minimum of ``"min_subset"`` (REDQ: 2 of 10), in
        ``[1, n_critics]``: M = 1 is one random critic, M = ``n_critics`` the minimum over all; only with ``"min_subset"``
    :param action_l2: weight of the penalty on the squared (scaled) average action in the actor loss
    :param clip_return: clip the TD target to ``[-1/(1-gamma), 0]``, valid for rewards in [-1, 0] as in HER tasks
    :param simultaneous_gradients: take the actor's gradient from the critics before their step, as the authors' code
        does; ``False`` (SB3's TD3 order) steps the critics first and the actor loss sees the updated critics
    :param noise_eps: std of the Gaussian exploration noise in the scaled action space; ``None`` for none (then
        ``action_noise`` may be given instead)
    :param random_eps: probability of a uniformly random exploration action, per env and step
    :param action_noise: SB3 action noise, used only when ``noise_eps`` is ``None``
    :param replay_buffer_class: replay buffer class (e.g. ``HerReplayBuffer``)
    :param replay_buffer_kwargs: keyword arguments of the replay buffer
    :param optimize_memory_usage: memory-efficient replay buffer variant
    :param n_steps: n-step returns (only without a custom replay buffer class)
    :param stats_window_size: episodes averaged for the rollout logs
    :param tensorboard_log: tensorboard log folder
    :param policy_kwargs: policy keywords (``net_arch``, ``activation_fn``, ``layer_norm``, ...)
    :param verbose: verbosity level
    :param seed: seed of the random generators
    :param device: device of the networks (``"cpu"``, ``"cuda"``, ``"auto"``)
    :param _init_setup_model: whether to build the networks at creation
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    # The ensembles stand in for TD3's single actor and twin critics.
    policy: AACHERPolicy  # type: ignore[assignment]
    actor: EnsembleActor  # type: ignore[assignment]
    actor_target: EnsembleActor  # type: ignore[assignment]
    critic: EnsembleCritic  # type: ignore[assignment]
    critic_target: EnsembleCritic  # type: ignore[assignment]
    target_update_interval: int
    target_reduction: str
    n_target_critics: int | None
    action_l2: float
    clip_return: bool
    simultaneous_gradients: bool
    _target_critics_rng: np.random.Generator

    def __init__(
        self,
        policy: str | type[AACHERPolicy],
        env: GymEnv | str,
        *,
        learning_rate: float | Schedule = 1e-3,
        actor_learning_rate: float | Schedule | None = None,
        critic_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.05,
        target_update_interval: int = 1,
        gamma: float = 0.98,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        n_actors: int = 10,
        n_critics: int = 10,
        target_reduction: str = "mean",
        n_target_critics: int | None = None,
        action_l2: float = 1.0,
        clip_return: bool = False,
        simultaneous_gradients: bool = False,
        noise_eps: float | None = 0.2,
        random_eps: float = 0.3,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        self.n_actors = _check_count("n_actors", n_actors)
        self.n_critics = _check_count("n_critics", n_critics)
        if isinstance(action_l2, bool) or not isinstance(action_l2, numbers.Real) or action_l2 < 0:
            raise ValueError(f"{action_l2=} must be a number >= 0")
        for name, flag in (("clip_return", clip_return), ("simultaneous_gradients", simultaneous_gradients)):
            if not isinstance(flag, bool):
                raise ValueError(f"{name}={flag!r} must be True or False")
        self.target_update_interval = _check_count("target_update_interval", target_update_interval)
        self.target_reduction = target_reduction
        self.n_target_critics = _check_target_critics(target_reduction, n_target_critics, self.n_critics)
        # REDQ's subsets come from a generator of the model's own, so they neither shift nor depend on the global draws
        # (the HER buffer's, SB3's); it is pickled with the model, so a loaded model continues the same draws.
        self._target_critics_rng = np.random.default_rng(seed)
        self.action_l2 = float(action_l2)
        self.clip_return = clip_return
        self.simultaneous_gradients = simultaneous_gradients
        self.random_eps = check_probability("random_eps", random_eps)
        self.noise_eps = noise_eps

        policy_kwargs = dict(policy_kwargs or {})
        for key in ("n_actors", "n_critics"):
            if key in policy_kwargs and policy_kwargs[key] != getattr(self, key):
                raise ValueError(
                    f"{key} is an AACHER argument: got {key}={getattr(self, key)} and policy_kwargs {key}={policy_kwargs[key]}"
                )
        policy_kwargs.update(n_actors=self.n_actors, n_critics=self.n_critics)
        env = maybe_make_env(env, verbose)  # an env id is made here, so its spaces are checked before SB3's asserts
        _check_spaces(env)

        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            actor_learning_rate=actor_learning_rate,
            critic_learning_rate=critic_learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            policy_delay=1,
            target_policy_noise=0.0,
            target_noise_clip=0.0,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if env is not None:  # without an env (SB3's load) the saved noise is restored instead
            self.action_noise = resolve_action_noise(noise_eps, self.action_noise, self.action_space)
        if _init_setup_model:
            self._setup_model()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        # Without a positive reward the return lies in [-1/(1-gamma), 0] (baselines' clip_return with clip_pos_returns);
        # gamma = 1 (on the GA's grid) leaves it unbounded below.
        clip_low = -1.0 / (1.0 - self.gamma) if self.gamma < 1.0 else -math.inf
        # The actor loss is differentiated for the actor's trainable parameters only, so the critics' requires_grad
        # flags (a user's frozen layers included) are never touched and the critics' weights get no gradient from it.
        actor_params = [p for group in self.actor.optimizer.param_groups for p in group["params"] if p.requires_grad]

        actor_losses, critic_losses, q_means = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma

            # TD target from the averaged target actors and the averaged target critics (or REDQ's minimum).
            with th.no_grad():
                next_actions = self.actor_target(data.next_observations)
                if self.target_reduction == "mean":
                    next_q = self.critic_target(data.next_observations, next_actions)
                else:  # REDQ: the minimum over M target critics drawn afresh at every gradient step; only they are run
                    drawn = self._target_critics_rng.choice(self.n_critics, size=self.n_target_critics, replace=False)
                    members = th.as_tensor(drawn, device=self.device)
                    next_q = self.critic_target.all_q_values(data.next_observations, next_actions, members).min(dim=0).values
                target_q = data.rewards + (1 - data.dones) * discounts * next_q
                if self.clip_return:
                    target_q = target_q.clamp(clip_low, 0.0)

            # One loss on the averaged critic, not one per critic.
            critic_loss = F.mse_loss(self.critic(data.observations, data.actions), target_q)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            if not self.simultaneous_gradients:  # SB3's order: the actor loss below sees the stepped critics
                self.critic.optimizer.step()

            actions = self.actor(data.observations)
            q_pi = self.critic(data.observations, actions)
            actor_loss = -q_pi.mean() + self.action_l2 * actions.pow(2).mean()
            if actor_params:
                for param, grad in zip(actor_params, th.autograd.grad(actor_loss, actor_params)):
                    param.grad = grad
                self.actor.optimizer.step()
            if self.simultaneous_gradients:  # the authors' order: both gradients came from the unstepped networks
                self.critic.optimizer.step()

            if self._n_updates % self.target_update_interval == 0:
                self._polyak_update()

            critic_losses.append(critic_loss.detach())
            actor_losses.append(actor_loss.detach())
            q_means.append(q_pi.detach().mean())

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if gradient_steps > 0:
            self.logger.record("train/critic_loss", th.stack(critic_losses).mean().item())
            self.logger.record("train/actor_loss", th.stack(actor_losses).mean().item())
            self.logger.record("train/q_mean", th.stack(q_means).mean().item())

    @th.no_grad()
    def _polyak_update(self) -> None:
        """``target <- (1 - tau) * target + tau * online`` for every actor and critic, in one fused pass."""
        online: list[th.Tensor] = [*self.critic.parameters(), *self.actor.parameters()]
        targets: list[th.Tensor] = [*self.critic_target.parameters(), *self.actor_target.parameters()]
        th._foreach_lerp_(targets, online, self.tau)

    def learn(
        self: SelfAACHER,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "AACHER",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfAACHER:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
