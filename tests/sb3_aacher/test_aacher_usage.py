"""AACHER used as an SB3 algorithm: HER, vectorised envs, exploration, save/load, validation, learning."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_aacher import AACHER, FastHerReplayBuffer, RandomEpsDDPG, with_random_actions
from sb3_aacher.aacher.policies import MultiInputPolicy

HER = dict(replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"))


def small(**kwargs):
    return dict(policy_kwargs=dict(net_arch=[32, 32]), learning_starts=100, batch_size=32, seed=0, **kwargs)


def test_her_vec_env_save_load_round_trip(tmp_path):
    env = make_vec_env("FetchReach-v4", n_envs=2, seed=0)
    model = AACHER("MultiInputPolicy", env, n_actors=3, n_critics=2, **HER, **small())
    model.learn(300)
    assert model.num_timesteps == 300
    assert isinstance(model.policy, MultiInputPolicy)
    for key in ("train/actor_loss", "train/critic_loss", "train/q_mean"):
        assert np.isfinite(model.logger.name_to_value[key])
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)

    model.save(tmp_path / "aacher")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = AACHER.load(tmp_path / "aacher", env=env)
    assert (loaded.n_actors, loaded.n_critics) == (3, 2)
    assert loaded.actor.mu.n_members == 3 and loaded.critic.q_net.n_members == 2
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    loaded.load_replay_buffer(tmp_path / "buffer")
    # Everything training continues from is restored exactly: networks, targets and both Adam states.
    assert_same_training_state(loaded, model)

    # So one more gradient step on the same batch gives the same networks, with or without the save and load.
    for m in (model, loaded):
        m.set_logger(Logger(folder=None, output_formats=[]))
        np.random.seed(7)  # the HER buffer samples with numpy's global generator
        th.manual_seed(7)
        m.train(gradient_steps=1, batch_size=32)
    assert_same_training_state(loaded, model)
    assert loaded.logger.name_to_value["train/critic_loss"] == model.logger.name_to_value["train/critic_loss"]

    loaded.learn(50, reset_num_timesteps=False)  # the loaded model trains on where it stopped
    assert loaded.num_timesteps == 350


def assert_same_training_state(a: AACHER, b: AACHER) -> None:
    """Bit-equal actors, critics, their targets and their optimisers' states (Adam's step counts and moments)."""
    for name in ("actor", "actor_target", "critic", "critic_target"):
        left, right = getattr(a, name).state_dict(), getattr(b, name).state_dict()
        assert left.keys() == right.keys()
        for key in left:
            assert th.equal(left[key], right[key]), f"{name}.{key} differs"
    for name in ("actor", "critic"):
        left, right = getattr(a, name).optimizer.state_dict(), getattr(b, name).optimizer.state_dict()
        assert left["param_groups"] == right["param_groups"]
        assert left["state"].keys() == right["state"].keys() and left["state"], f"{name}'s optimiser has no state"
        for index, state in left["state"].items():
            assert state.keys() == right["state"][index].keys()
            for key, value in state.items():
                assert th.equal(value, right["state"][index][key]), f"{name} optimiser state {index}.{key} differs"


def test_predict_is_the_average_of_the_actors():
    model = AACHER("MultiInputPolicy", "FetchReach-v4", n_actors=4, n_critics=1, **HER, **small())
    obs, _ = model.env.envs[0].reset(seed=3)
    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        members = model.actor.all_actions(obs_tensor)
    assert members.shape == (4, 1, 4)
    expected = model.policy.unscale_action(members.mean(0).numpy())[0]
    np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], expected, rtol=1e-6)
    assert not th.allclose(members[0], members[1])  # independent actors


class RecordingEnv(gym.Env):
    """Records the actions it is given; the observation is always zero so the policy action is constant."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = gym.spaces.Box(-2.0, 2.0, (2,), np.float32)

    def __init__(self):
        self.actions = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {}

    def step(self, action):
        self.actions.append(np.array(action))
        return np.zeros(3, np.float32), 0.0, False, False, {}


@pytest.mark.parametrize("algo", [AACHER, RandomEpsDDPG])
def test_random_eps_takes_uniform_actions_at_that_rate(algo):
    env = RecordingEnv()
    kwargs = dict(n_actors=2, n_critics=2) if algo is AACHER else {}
    model = algo("MlpPolicy", env, random_eps=0.3, noise_eps=None, learning_starts=0, gradient_steps=0, seed=0, **kwargs)
    model.learn(2000)
    actions = np.array(env.actions)
    policy_action, _ = model.predict(np.zeros(3, np.float32), deterministic=True)
    random = ~np.all(np.isclose(actions, policy_action), axis=1)
    assert 0.25 < random.mean() < 0.35  # binomial(2000, 0.3): 5 standard deviations either side
    assert actions[random].min() < -1.8 and actions[random].max() > 1.8  # uniform over the whole [-2, 2] box
    # The buffer stores what was executed, in the scaled space.
    stored = model.replay_buffer.actions[: len(actions), 0]
    np.testing.assert_allclose(model.policy.unscale_action(stored), actions, rtol=1e-5, atol=1e-5)


def test_noise_eps_is_gaussian_in_the_scaled_space():
    env = RecordingEnv()
    model = RandomEpsDDPG("MlpPolicy", env, random_eps=0.0, noise_eps=0.2, learning_starts=0, gradient_steps=0, seed=0)
    assert isinstance(model.action_noise, NormalActionNoise)
    model.learn(3000)
    policy_action, _ = model.predict(np.zeros(3, np.float32), deterministic=True)
    scaled_deviation = (np.array(env.actions) - policy_action) / 2.0  # max_u = 2
    assert np.std(scaled_deviation) == pytest.approx(0.2, rel=0.15)  # clipping at the bounds shrinks it a little


@pytest.mark.parametrize("random_eps", [1.0, 0.0])
def test_with_random_actions_works_for_other_algorithms(random_eps):
    """TD3 with random_eps 1 executes exactly the action space's uniform draws, with random_eps 0 only its policy."""
    from stable_baselines3 import TD3

    cls = with_random_actions(TD3)
    assert with_random_actions(TD3) is cls
    env = RecordingEnv()
    model = cls("MlpPolicy", env, random_eps=random_eps, learning_starts=0, gradient_steps=0, seed=0)
    draws = copy.deepcopy(model.action_space)  # the seeded space the random actions are drawn from, before any draw
    model.learn(200)
    actions = np.array(env.actions)
    policy_action, _ = model.predict(np.zeros(3, np.float32), deterministic=True)  # no training: the same every step
    if random_eps == 1.0:
        np.testing.assert_array_equal(actions, np.array([draws.sample() for _ in range(200)]))
        assert not np.isclose(actions, policy_action).all(axis=1).any()
    else:
        np.testing.assert_allclose(actions, np.tile(policy_action, (200, 1)), rtol=1e-6)
    with pytest.raises(ValueError, match="OffPolicyAlgorithm"):
        with_random_actions(int)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n_actors=0), "n_actors=0"),
        (dict(n_critics=-2), "n_critics=-2"),
        (dict(n_actors=2.5), "n_actors=2.5"),
        (dict(n_critics=True), "n_critics=True"),
        (dict(n_actors="3"), "n_actors='3'"),
        (dict(action_l2=-1.0), "action_l2=-1.0"),
        (dict(random_eps=1.5), "random_eps=1.5"),
        (dict(noise_eps=-0.1), "noise_eps=-0.1"),
        (dict(clip_return="yes"), "clip_return='yes'"),
        (dict(action_noise=NormalActionNoise(np.zeros(4), np.ones(4))), "not both"),
        (dict(policy_kwargs=dict(n_actors=5)), "n_actors is an AACHER argument"),
        (dict(policy_kwargs=dict(net_arch=dict(pi=[64], qf=[64]))), "net_arch="),
    ],
)
def test_invalid_arguments_raise_value_error_naming_the_value(kwargs, match):
    with pytest.raises(ValueError, match=match.replace("(", r"\(").replace("[", r"\[")):
        AACHER("MultiInputPolicy", "FetchReach-v4", **{**dict(n_actors=2, n_critics=2), **kwargs}, **HER)


def test_incompatible_spaces_raise_value_error():
    with pytest.raises(ValueError, match=r"action_space=Discrete\(2\)"):
        AACHER("MlpPolicy", "CartPole-v1", n_actors=2, n_critics=2)
    unbounded = RecordingEnv()
    unbounded.action_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    with pytest.raises(ValueError, match="finite action bounds"):
        AACHER("MlpPolicy", unbounded)


@pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA device")
def test_runs_on_cuda():
    model = AACHER("MultiInputPolicy", "FetchReach-v4", n_actors=3, n_critics=3, device="cuda", **HER, **small())
    model.learn(200)
    assert next(model.actor.parameters()).is_cuda and next(model.critic_target.parameters()).is_cuda


def test_a3c3_her_learns_fetch_reach():
    """Fixed seed, 800 steps, observations normalised as in the paper: test success goes from ~0.1 to at least 0.9.

    (Seeds 0-2 reach 1.0 at 800 steps; seed 2 reaches 0.8 at 600.)"""
    env = VecNormalize(DummyVecEnv([lambda: gym.make("FetchReach-v4")]), norm_obs=True, norm_reward=False, clip_obs=5.0)
    model = AACHER(
        "MultiInputPolicy",
        env,
        n_actors=3,
        n_critics=3,
        gamma=0.95,
        learning_starts=200,
        clip_return=True,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=2,
        **{**HER, "replay_buffer_class": FastHerReplayBuffer},  # SB3's batches, sampled faster
    )
    model.learn(800)
    env.training = False
    eval_env = DummyVecEnv([lambda: gym.make("FetchReach-v4")])
    eval_env.seed(123)
    successes = []
    for _ in range(20):
        obs = eval_env.reset()
        for _ in range(50):
            obs, _, _, infos = eval_env.step(model.predict(env.normalize_obs(obs), deterministic=True)[0])
        successes.append(infos[0]["is_success"])
    assert np.mean(successes) >= 0.9


def test_separate_actor_and_critic_learning_rates_hold_through_training():
    model = AACHER(
        "MlpPolicy", RecordingEnv(), n_actors=2, n_critics=2, actor_learning_rate=3e-3, critic_learning_rate=4e-4, **small()
    )
    model.learn(150)
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(3e-3)
    assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(4e-4)
    assert model.logger.name_to_value["train/critic_learning_rate"] == pytest.approx(4e-4)
