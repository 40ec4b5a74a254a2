"""SB3's DDPG with HER and AACHER learn AuboReach within a small budget (all marked slow: 40 s to minutes each)."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import DDPG  # noqa: E402
from stable_baselines3.common.base_class import BaseAlgorithm  # noqa: E402
from stable_baselines3.common.noise import NormalActionNoise  # noqa: E402

import aubo_envs  # noqa: E402, F401  (registers the ids)
from sb3_aacher import FastHerReplayBuffer  # noqa: E402  (SB3's HerReplayBuffer's batches, faster)

#: The fixed-goal task with joint-delta actions and the sparse reward: the one HER learns in a few thousand steps.
FIXED_DELTA = {"goal": "fixed", "action_mode": "delta"}
HER_KWARGS = {
    "replay_buffer_class": FastHerReplayBuffer,
    "replay_buffer_kwargs": {"n_sampled_goal": 4, "goal_selection_strategy": "future"},
}


@pytest.fixture(autouse=True)
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def success_rate(model: BaseAlgorithm, env_id: str, env_kwargs: dict, n_episodes: int) -> float:
    env = gym.make(env_id, **env_kwargs)
    successes = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        for _ in range(50):
            obs, _, _, _, info = env.step(model.predict(obs, deterministic=True)[0])
        successes.append(info["is_success"])
    return float(np.mean(successes))


def make_ddpg(env_id: str, env_kwargs: dict, seed: int) -> DDPG:
    return DDPG(
        "MultiInputPolicy",
        gym.make(env_id, **env_kwargs),
        learning_starts=200,
        batch_size=128,
        learning_rate=1e-3,
        gamma=0.95,
        tau=0.05,
        action_noise=NormalActionNoise(np.zeros(4), 0.2 * np.ones(4)),
        policy_kwargs={"net_arch": [64, 64]},
        seed=seed,
        **HER_KWARGS,
    )


@pytest.mark.slow  # 40-110 s on 2 cores; the scripted controllers of test_aubo_solvable.py show the task is solvable
def test_ddpg_her_learns_the_fixed_goal_reach():
    model = make_ddpg("AuboReach-v0", FIXED_DELTA, seed=1)
    assert success_rate(model, "AuboReach-v0", FIXED_DELTA, n_episodes=1) == 0.0  # untrained, it does not reach
    model.learn(5_000)
    assert success_rate(model, "AuboReach-v0", FIXED_DELTA, n_episodes=1) == 1.0  # every fixed episode is the same


@pytest.mark.slow
def test_aacher_learns_the_fixed_goal_reach():
    # Two actors and two critics need about 7,500 steps here (measured: 0.11 rad short of the goal after 5,000).
    from sb3_aacher import AACHER

    model = AACHER(
        "MultiInputPolicy",
        gym.make("AuboReach-v0", **FIXED_DELTA),
        n_actors=2,
        n_critics=2,
        # Exploration and penalty as in the DDPG test, so the two learn the same problem the same way.
        noise_eps=0.2,
        random_eps=0.0,
        action_l2=0.0,
        learning_starts=200,
        batch_size=128,
        gamma=0.95,
        policy_kwargs={"net_arch": [64, 64]},
        seed=1,
        **HER_KWARGS,
    )
    assert success_rate(model, "AuboReach-v0", FIXED_DELTA, n_episodes=1) == 0.0
    model.learn(10_000)
    assert success_rate(model, "AuboReach-v0", FIXED_DELTA, n_episodes=1) == 1.0  # every fixed episode is the same


@pytest.mark.slow
def test_ddpg_her_learns_random_goal_reach():
    model = make_ddpg("AuboReach-v0", {}, seed=0)
    model.learn(40_000)
    assert success_rate(model, "AuboReach-v0", {}, n_episodes=50) >= 0.6
