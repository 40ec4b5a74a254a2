"""GoalVecNormalize: the desired goal shares the achieved goal's statistics, so a fixed goal does not collapse HER."""

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import aubo_envs  # noqa: F401
from sb3_aacher.common.normalize import GoalVecNormalize


def _collect(wrapper):
    env = wrapper(DummyVecEnv([lambda: gym.make("AuboReachFixed-v0")]), norm_obs=True, norm_reward=False, clip_obs=5.0)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(300):
        env.step(rng.uniform(-1, 1, (1, 4)).astype(np.float32))
    return env


def test_relabelled_goal_keeps_its_scale_with_a_fixed_goal():
    raw = {"observation": np.zeros((1, 8)), "achieved_goal": np.array([[0.3, -0.2, 0.5, 0.1]]), "desired_goal": None}
    raw["desired_goal"] = raw["achieved_goal"].copy()  # what HER puts in: a goal that was achieved

    plain = _collect(VecNormalize).normalize_obs(raw)
    assert np.abs(plain["desired_goal"]).max() == 5.0  # SB3's per-key statistics: the relabelled goal hits the clip

    goal = _collect(GoalVecNormalize)
    normalized = goal.normalize_obs(raw)
    np.testing.assert_array_equal(normalized["desired_goal"], normalized["achieved_goal"])
    assert np.abs(normalized["desired_goal"]).max() < 5.0
    restored = goal.unnormalize_obs(normalized)
    np.testing.assert_allclose(restored["desired_goal"], raw["desired_goal"], rtol=1e-5, atol=1e-6)
