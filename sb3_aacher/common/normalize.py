"""Observation normalisation for goal-conditioned envs, as baselines' HER does it.

SB3's ``VecNormalize`` keeps one running mean/std per ``Dict`` key. With a fixed goal the ``desired_goal`` statistics
collapse (variance ~0), so every goal that HER relabels in is pushed to the clip bound and learning stalls. Baselines
normalises goals with one goal normaliser fed by the relabelled goals, which are achieved goals; here the desired goal
is normalised with the ``achieved_goal`` statistics. Both goals then share one scale, as the reward compares them.

Baselines' normaliser (``her/normalizer.py`` and ``DDPG._preprocess_og``) also differs from ``VecNormalize`` in two
numbers, offered as options: raw observations are clipped to ``clip_obs = 200`` before they are normalised or counted
(``raw_clip_obs``), and the standard deviation is floored at ``eps = 0.01`` instead of adding ``1e-8`` to the variance
(``std_eps``). Baselines updates its statistics from the HER-relabelled transitions of each stored episode; here, as in
SB3, from every observation the env returns.
"""

from __future__ import annotations

import numbers
from copy import deepcopy
from typing import Any

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

#: the two numbers of baselines' normaliser, as :class:`GoalVecNormalize` keywords
AUTHORS_NORMALIZER: dict[str, float] = {"raw_clip_obs": 200.0, "std_eps": 0.01}


def _check_positive(name: str, value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value > 0:
        raise ValueError(f"{name}={value!r} must be a number > 0 or None")
    return float(value)


class _ClipRawObs(VecEnvWrapper):
    """Clip every raw observation (and terminal observation) to ``[-clip, clip]``, below the normaliser, so that the
    statistics, the normalised observations and what the replay buffer stores all see the clipped values."""

    def __init__(self, venv: VecEnv, clip: float):
        super().__init__(venv)
        self.clip = clip

    def _clip(self, obs: Any) -> Any:
        if isinstance(obs, dict):
            return {key: np.clip(value, -self.clip, self.clip) for key, value in obs.items()}
        return np.clip(obs, -self.clip, self.clip)

    def reset(self) -> VecEnvObs:
        return self._clip(self.venv.reset())

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self._clip(info["terminal_observation"])
        return self._clip(obs), rewards, dones, infos


class GoalVecNormalize(VecNormalize):
    """``VecNormalize`` whose ``desired_goal`` uses the ``achieved_goal`` running statistics (takes its arguments).

    :param venv: the env to wrap
    :param raw_clip_obs: clip raw observations to ``+-raw_clip_obs`` before counting and normalising them (baselines:
        200); ``None``: no clip
    :param std_eps: normalise by ``max(std, std_eps)`` (baselines: 0.01); ``None``: SB3's ``sqrt(var + epsilon)``
    :param kwargs: the keywords of SB3's ``VecNormalize``
    """

    raw_clip_obs: float | None = None
    std_eps: float | None = None

    def __init__(self, venv: VecEnv, *, raw_clip_obs: float | None = None, std_eps: float | None = None, **kwargs: Any):
        self.raw_clip_obs = _check_positive("raw_clip_obs", raw_clip_obs)
        self.std_eps = _check_positive("std_eps", std_eps)
        super().__init__(self._clipped(venv), **kwargs)

    def _clipped(self, venv: VecEnv) -> VecEnv:
        if self.raw_clip_obs is None or isinstance(venv, _ClipRawObs):
            return venv
        return _ClipRawObs(venv, self.raw_clip_obs)

    def set_venv(self, venv: VecEnv) -> None:
        # VecNormalize.load pickles without the env and sets the user's env here: put the clip back under it.
        super().set_venv(self._clipped(venv))

    def _stats_key(self, key: str) -> str:
        return "achieved_goal" if key == "desired_goal" and "achieved_goal" in self.obs_rms else key

    def _std(self, obs_rms: RunningMeanStd) -> np.ndarray:
        if self.std_eps is None:
            return np.sqrt(obs_rms.var + self.epsilon)
        return np.maximum(np.sqrt(obs_rms.var), self.std_eps)

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        if self.raw_clip_obs is not None:
            obs = np.clip(obs, -self.raw_clip_obs, self.raw_clip_obs)
        return np.clip((obs - obs_rms.mean) / self._std(obs_rms), -self.clip_obs, self.clip_obs)

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        return obs * self._std(obs_rms) + obs_rms.mean

    def normalize_obs(self, obs: np.ndarray | dict[str, np.ndarray]) -> np.ndarray | dict[str, np.ndarray]:
        if not (self.norm_obs and isinstance(obs, dict) and isinstance(self.obs_rms, dict)):
            return super().normalize_obs(obs)
        normalized = deepcopy(obs)
        for key in self.norm_obs_keys:
            normalized[key] = self._normalize_obs(obs[key], self.obs_rms[self._stats_key(key)]).astype(np.float32)
        return normalized

    def unnormalize_obs(self, obs: np.ndarray | dict[str, np.ndarray]) -> np.ndarray | dict[str, np.ndarray]:
        if not (self.norm_obs and isinstance(obs, dict) and isinstance(self.obs_rms, dict)):
            return super().unnormalize_obs(obs)
        raw = deepcopy(obs)
        for key in self.norm_obs_keys:
            raw[key] = self._unnormalize_obs(obs[key], self.obs_rms[self._stats_key(key)])
        return raw
