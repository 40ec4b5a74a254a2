"""Observation normalisation for goal-conditioned envs, as baselines' HER does it.

SB3's ``VecNormalize`` keeps one running mean/std per ``Dict`` key. With a fixed goal the ``desired_goal`` statistics
collapse (variance ~0), so every goal that HER relabels in is pushed to the clip bound and learning stalls. Baselines
normalises goals with one goal normaliser fed by the relabelled goals, which are achieved goals; here the desired goal
is normalised with the ``achieved_goal`` statistics. Both goals then share one scale, as the reward compares them.
"""

from __future__ import annotations

from copy import deepcopy

import numpy as np
from stable_baselines3.common.vec_env import VecNormalize


class GoalVecNormalize(VecNormalize):
    """``VecNormalize`` whose ``desired_goal`` uses the ``achieved_goal`` running statistics (takes its arguments)."""

    def _stats_key(self, key: str) -> str:
        return "achieved_goal" if key == "desired_goal" and "achieved_goal" in self.obs_rms else key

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
