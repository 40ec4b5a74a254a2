"""A faster drop-in for SB3's ``HerReplayBuffer``: the same storage, the same random draws, the same batches.

SB3's ``sample`` scans the whole ``ep_length`` array for valid transitions at every call, gathers each key four times
(real and virtual, observation and next observation) with two-index fancy indexing, calls ``compute_reward`` through
``env_method``, normalises and converts twenty small arrays and concatenates them again. This buffer keeps SB3's
arrays and episode book-keeping (it subclasses ``HerReplayBuffer``), caches the valid indices until an episode ends or
is overwritten, gathers every key once for the whole batch (observation and next observation into one array, so the
``VecNormalize`` runs once), and calls the first env's ``compute_reward`` directly when the envs live in this process.

It draws from NumPy's global generator exactly the numbers SB3's buffer draws, in the same order, so under the same
``np.random.seed`` both return identical batches: real transitions first, then ``int(k / (k + 1) * batch_size)``
virtual ones, whose ``future`` goal is an achieved goal of the same episode at the transition's step or later.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize
from stable_baselines3.her.goal_selection_strategy import KEY_TO_GOAL_STRATEGY, GoalSelectionStrategy

from sb3_aacher.common.normalize import GoalVecNormalize

# Attributes that are caches of other state: rebuilt on demand, never pickled.
_CACHES = ("_valid", "_reward_source", "_reward_fn")
# normalize_obs methods that are "deep copy, then key by key _normalize_obs(obs[key], stats).astype(float32)", and
# _normalize_obs methods that treat each column on its own (so keys may be normalised side by side).
_DICT_LOOPS = (VecNormalize.normalize_obs, GoalVecNormalize.normalize_obs)
_COLUMNWISE = (VecNormalize._normalize_obs, GoalVecNormalize._normalize_obs)


def _goal_strategy(strategy: GoalSelectionStrategy | str) -> GoalSelectionStrategy:
    if isinstance(strategy, GoalSelectionStrategy):
        return strategy
    if isinstance(strategy, str) and strategy.lower() in KEY_TO_GOAL_STRATEGY:
        return KEY_TO_GOAL_STRATEGY[strategy.lower()]
    raise ValueError(f"unknown goal_selection_strategy {strategy!r}: use one of {sorted(KEY_TO_GOAL_STRATEGY)}")


def _normalize_in_place(env: VecNormalize, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``env.normalize_obs(obs)`` for arrays the caller owns, with the env's own ``_normalize_obs`` arithmetic.

    SB3's and our ``normalize_obs`` deep-copy the dict and normalise key by key; here the copy is skipped and, when
    ``_normalize_obs`` is one of those known to work column by column, all keys go through it side by side in one
    call, with their statistics side by side (identical floats). Any other normaliser is called as is.
    """
    method = type(env).normalize_obs
    if method not in _DICT_LOOPS or not (env.norm_obs and isinstance(env.obs_rms, dict)):
        return env.normalize_obs(obs)  # type: ignore[return-value]
    stats_key: Callable[[str], str] = env._stats_key if method is GoalVecNormalize.normalize_obs else str  # type: ignore[attr-defined]
    keys = list(env.norm_obs_keys)
    stats = [env.obs_rms[stats_key(key)] for key in keys]
    values = [obs[key] for key in keys]
    if type(env)._normalize_obs in _COLUMNWISE and all(v.ndim == 2 and v.dtype == values[0].dtype for v in values):
        side_by_side = RunningMeanStd(shape=(sum(v.shape[1] for v in values),))
        side_by_side.mean = np.concatenate([rms.mean for rms in stats])
        side_by_side.var = np.concatenate([rms.var for rms in stats])
        packed = env._normalize_obs(np.concatenate(values, axis=1), side_by_side).astype(np.float32)
        start = 0
        for key, value in zip(keys, values):
            obs[key] = np.ascontiguousarray(packed[:, start : start + value.shape[1]])
            start += value.shape[1]
        return obs
    for key, value, rms in zip(keys, values, stats):
        obs[key] = env._normalize_obs(value, rms).astype(np.float32)
    return obs


def _reward_function(env: VecEnv) -> Callable[[np.ndarray, np.ndarray, Any], np.ndarray]:
    """``env.env_method("compute_reward", ..., indices=[0])[0]``, bound once to the first env when it is in-process."""
    inner = env
    # Only wrappers that forward env_method unchanged may be looked through.
    while isinstance(inner, VecEnvWrapper) and type(inner).env_method is VecEnvWrapper.env_method:
        inner = inner.venv
    if isinstance(inner, DummyVecEnv) and type(inner).env_method is DummyVecEnv.env_method:
        return inner.envs[0].get_wrapper_attr("compute_reward")  # what DummyVecEnv.env_method calls
    return lambda achieved, desired, infos: env.env_method("compute_reward", achieved, desired, infos, indices=[0])[0]


class FastHerReplayBuffer(HerReplayBuffer):
    """
    Hindsight Experience Replay buffer, a faster drop-in for SB3's ``HerReplayBuffer`` (``replay_buffer_class=``).

    Batches are identical to SB3's under the same ``np.random.seed``; see the module docstring for what is faster.
    As in SB3, the ``future`` strategy is inclusive (the transition's own achieved goal can be drawn), episodes still
    in progress or partly overwritten are never sampled, and timeouts do not count as terminal when
    ``handle_timeout_termination`` is set. The valid transitions are cached: code that edits ``ep_length`` other than
    through ``add``, ``truncate_last_trajectory`` or ``reset`` must set ``_valid = []``.

    :param buffer_size: Max number of element in the buffer
    :param observation_space: Observation space (a ``Dict`` with ``observation``, ``achieved_goal`` and ``desired_goal``)
    :param action_space: Action space
    :param env: The training environment, whose first env's ``compute_reward`` gives the virtual transitions' rewards
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: Not supported, as in SB3's buffer
    :param handle_timeout_termination: Handle timeout termination (due to timelimit) separately and treat the task
        as infinite horizon task
    :param n_sampled_goal: Number of virtual transitions to create per real transition, by sampling new goals
        (``k``: a share ``k / (k + 1)`` of every batch is relabelled)
    :param goal_selection_strategy: Strategy for sampling goals for replay: ``"future"``, ``"final"`` or ``"episode"``
    :param copy_info_dict: Whether to store the info dicts and pass copies of them to ``compute_reward()`` (slower)
    :raises ValueError: for an unknown ``goal_selection_strategy`` or a negative ``n_sampled_goal``
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        env: VecEnv,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_sampled_goal: int = 4,
        goal_selection_strategy: GoalSelectionStrategy | str = "future",
        copy_info_dict: bool = False,
    ):
        # Checked before the (large) arrays are allocated; SB3 raises a bare KeyError or nothing.
        strategy = _goal_strategy(goal_selection_strategy)
        if not n_sampled_goal >= 0:
            raise ValueError(f"n_sampled_goal must be at least 0, got {n_sampled_goal!r}")
        # HerReplayBuffer.__init__'s attributes, but the info dicts only when they are stored: SB3 builds one empty dict
        # per slot either way (a million dicts: seconds to build, and to pickle with every save_replay_buffer).
        DictReplayBuffer.__init__(
            self,
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.env = env
        self.copy_info_dict = copy_info_dict
        self.goal_selection_strategy = strategy
        self.n_sampled_goal = n_sampled_goal
        self.her_ratio = 1 - (1.0 / (self.n_sampled_goal + 1))
        slots = self.buffer_size if copy_info_dict else 0
        self.infos = np.array([[{} for _ in range(self.n_envs)] for _ in range(slots)], dtype=object)
        self.infos = self.infos.reshape(slots, self.n_envs)
        self.ep_start = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        self.ep_length = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        self._current_ep_start = np.zeros(self.n_envs, dtype=np.int64)
        self._reset_caches()

    def _reset_caches(self) -> None:
        # A list rather than a bare array, so that code scanning the buffer for per-transition arrays skips it.
        self._valid: list[np.ndarray] = []  # [flat indices of the sampleable transitions], or [] when stale
        self._reward_source: VecEnv | None = None
        self._reward_fn: Callable[[np.ndarray, np.ndarray, Any], np.ndarray] | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        for name in _CACHES:
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self._reset_caches()

    def reset(self) -> None:
        super().reset()
        self._valid = []

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # The valid set changes only when an episode ends (below) or an old one starts being overwritten (here).
        if self._valid and self.ep_length[self.pos].any():
            self._valid = []
        super().add(obs, next_obs, action, reward, done, infos)

    def _compute_episode_length(self, env_idx: int) -> None:
        super()._compute_episode_length(env_idx)
        self._valid = []

    def _valid_indices(self) -> np.ndarray:
        if not self._valid:
            valid = np.flatnonzero(self.ep_length > 0)
            if len(valid) == 0:
                raise RuntimeError(
                    "Unable to sample before the end of the first episode. We recommend choosing a value "
                    "for learning_starts that is greater than the maximum number of timesteps in the environment."
                )
            self._valid = [valid]
        return self._valid[0]

    def _compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, infos: Any) -> np.ndarray:
        assert self.env is not None, (
            "You must initialize HerReplayBuffer with a VecEnv so it can compute rewards for virtual transitions"
        )
        if self._reward_fn is None or self._reward_source is not self.env:
            self._reward_source, self._reward_fn = self.env, _reward_function(self.env)
        return self._reward_fn(achieved_goal, desired_goal, infos)

    def _sample_goal_indices(self, flat_indices: np.ndarray) -> np.ndarray:
        """:return: the flat indices of the transitions whose next achieved goals relabel ``flat_indices``
        (SB3's ``_sample_goals``, with the same random draws)"""
        batch_indices, env_indices = np.divmod(flat_indices, self.n_envs)
        ep_start = self.ep_start.reshape(-1).take(flat_indices)
        ep_length = self.ep_length.reshape(-1).take(flat_indices)
        if self.goal_selection_strategy == GoalSelectionStrategy.FINAL:
            in_episode = ep_length - 1
        elif self.goal_selection_strategy == GoalSelectionStrategy.FUTURE:
            in_episode = np.random.randint((batch_indices - ep_start) % self.buffer_size, ep_length)
        elif self.goal_selection_strategy == GoalSelectionStrategy.EPISODE:
            in_episode = np.random.randint(0, ep_length)
        else:
            raise ValueError(f"Strategy {self.goal_selection_strategy} for sampling goals not supported!")
        return ((in_episode + ep_start) % self.buffer_size) * self.n_envs + env_indices

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        """
        Sample elements from the replay buffer: SB3's ``HerReplayBuffer.sample``, faster.

        :param batch_size: Number of element to sample
        :param env: Associated VecEnv to normalize the observations/rewards when sampling
        :return: Samples: the real transitions first, then the ``int(her_ratio * batch_size)`` relabelled ones
        """
        valid = self._valid_indices()
        # What np.random.choice(valid, batch_size) draws (SB3's call), without its argument checks.
        sampled = valid.take(np.random.randint(0, len(valid), size=batch_size))
        n_virtual = int(self.her_ratio * batch_size)
        n_real = batch_size - n_virtual
        virtual = sampled[:n_virtual]
        order = np.concatenate((sampled[n_virtual:], virtual))  # SB3 returns the real ones first

        # Observation and next observation of a key in one array: one gather each, one normalisation for both.
        stacked: dict[str, np.ndarray] = {}
        for key, obs in self.observations.items():
            shape = obs.shape[2:]
            dtype = obs.dtype
            if key == "desired_goal":  # the relabelled rows hold achieved goals; SB3's torch.cat promotes the same way
                dtype = np.promote_types(dtype, self.next_observations["achieved_goal"].dtype)
            both = np.empty((2 * batch_size, *shape), dtype=dtype)
            obs.reshape(-1, *shape).take(order, axis=0, out=both[:batch_size], mode="clip")
            self.next_observations[key].reshape(-1, *shape).take(order, axis=0, out=both[batch_size:], mode="clip")
            stacked[key] = both

        rewards = self.rewards.reshape(-1).take(order)
        if n_virtual > 0:
            achieved = self.next_observations["achieved_goal"]
            new_goals = achieved.reshape(-1, *achieved.shape[2:]).take(self._sample_goal_indices(virtual), axis=0)
            # The next observation keeps the new goal too; r_t compares the *next* achieved goal with it.
            stacked["desired_goal"][n_real:batch_size] = new_goals
            stacked["desired_goal"][batch_size + n_real :] = new_goals
            if self.copy_info_dict:
                infos = copy.deepcopy(self.infos.reshape(-1)[virtual])
            else:
                infos = [{} for _ in range(n_virtual)]
            next_achieved = stacked["achieved_goal"][batch_size + n_real :]  # SB3 too passes the returned array
            rewards[n_real:] = np.asarray(self._compute_reward(next_achieved, new_goals, infos)).reshape(-1)
        if env is not None:
            stacked = _normalize_in_place(env, stacked)

        to_torch = th.from_numpy if self.device.type == "cpu" else partial(th.as_tensor, device=self.device)
        tensors = {key: to_torch(value) for key, value in stacked.items()}
        dones = self.dones.reshape(-1).take(order) * (1 - self.timeouts.reshape(-1).take(order))
        return DictReplayBufferSamples(
            observations={key: value[:batch_size] for key, value in tensors.items()},
            actions=to_torch(self.actions.reshape(-1, *self.actions.shape[2:]).take(order, axis=0)),
            next_observations={key: value[batch_size:] for key, value in tensors.items()},
            dones=to_torch(dones).reshape(-1, 1),
            rewards=to_torch(self._normalize_reward(rewards.reshape(-1, 1), env)),
        )
