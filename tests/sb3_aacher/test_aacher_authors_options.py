"""The authors' training options of AACHER: the per-cycle target schedule, simultaneous gradients, Xavier-uniform
weights, baselines' normaliser; and a user's frozen parameters staying frozen."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv
from test_aacher_maths import ARCH, BoxEnv, LoopAACHER, fixed_batches, logged, replay

from sb3_aacher import AACHER
from sb3_aacher.common.normalize import AUTHORS_NORMALIZER, GoalVecNormalize


def _target_distance(model: AACHER) -> float:
    pairs = zip(
        [*model.actor.parameters(), *model.critic.parameters()],
        [*model.actor_target.parameters(), *model.critic_target.parameters()],
    )
    return float(sum((p - t).detach().pow(2).sum() for p, t in pairs).sqrt())


def test_target_update_interval_counts_gradient_steps_across_train_calls(tmp_path):
    """lr 0 keeps the online networks fixed, so each Polyak update shrinks the target-online distance by 1 - tau."""
    model = AACHER(
        "MlpPolicy", BoxEnv(), n_actors=2, n_critics=2, learning_rate=0.0, tau=0.05, target_update_interval=15,
        learning_starts=0, policy_kwargs=dict(net_arch=ARCH), seed=0,
    )  # fmt: skip
    with th.no_grad():
        for p in [*model.actor_target.parameters(), *model.critic_target.parameters()]:
            p.add_(th.randn_like(p))
    start = _target_distance(model)
    batches = fixed_batches(model, n=31)
    replay(model, batches[:10])
    assert _target_distance(model) == start  # no update yet
    replay(model, batches[10:15])  # the 15th gradient step, in the second call
    assert _target_distance(model) == pytest.approx(0.95 * start, rel=1e-6)
    replay(model, batches[15:29])
    assert _target_distance(model) == pytest.approx(0.95 * start, rel=1e-6)  # 29 steps: still one update

    # The count survives save and load: the next update comes at step 30, not 15 steps after loading.
    model.save(tmp_path / "model.zip")
    loaded = AACHER.load(tmp_path / "model.zip", env=BoxEnv())
    assert loaded.target_update_interval == 15 and loaded._n_updates == 29
    replay(loaded, batches[29:30])
    assert _target_distance(loaded) == pytest.approx(0.95**2 * start, rel=1e-6)


def test_every_step_schedule_is_the_default():
    model = AACHER("MlpPolicy", BoxEnv(), n_actors=1, n_critics=1, learning_rate=0.0, learning_starts=0, seed=0)
    with th.no_grad():
        for p in model.critic_target.parameters():
            p.add_(1.0)
    start = _target_distance(model)
    replay(model, fixed_batches(model, n=3))
    assert _target_distance(model) == pytest.approx(0.95**3 * start, rel=1e-6)


@pytest.mark.parametrize("value", [0, -3, 1.5, True])
def test_bad_target_update_interval_is_refused(value):
    with pytest.raises(ValueError, match="target_update_interval"):
        AACHER("MlpPolicy", BoxEnv(), target_update_interval=value)


class SimultaneousLoopAACHER(LoopAACHER):
    """The reference of the authors' order: both losses and gradients before either optimizer step."""

    def train(self, batch) -> tuple[float, float]:
        with th.no_grad():
            y = batch.rewards + (1 - batch.dones) * self.gamma * self.q(
                self.critic_targets, batch.next_observations, self.mu(self.actor_targets, batch.next_observations)
            )
        critic_loss = ((self.q(self.critics, batch.observations, batch.actions) - y) ** 2).mean()
        pi = self.mu(self.actors, batch.observations)
        actor_loss = -self.q(self.critics, batch.observations, pi).mean() + self.action_l2 * (pi**2).mean()
        self.critic_opt.zero_grad()
        self.actor_opt.zero_grad()
        critic_grads = th.autograd.grad(critic_loss, [p for c in self.critics for p in c.parameters()])
        actor_grads = th.autograd.grad(actor_loss, [p for a in self.actors for p in a.parameters()])
        for p, g in zip([p for c in self.critics for p in c.parameters()], critic_grads):
            p.grad = g
        for p, g in zip([p for a in self.actors for p in a.parameters()], actor_grads):
            p.grad = g
        self.critic_opt.step()
        self.actor_opt.step()
        self.update_targets()
        return critic_loss.item(), actor_loss.item()


def _actor_weights(model: AACHER) -> list[th.Tensor]:
    return [layer.weight.detach().clone() for layer in model.actor.mu.linear_layers]


@pytest.mark.parametrize("simultaneous", [False, True])
def test_gradient_order_equals_its_loop_reference(simultaneous):
    """Each order equals its written-out reference, and the two orders give different actors."""
    common = dict(n_actors=2, n_critics=3, action_l2=1.0, learning_starts=0, policy_kwargs=dict(net_arch=ARCH), seed=3)
    model = AACHER("MlpPolicy", BoxEnv(), simultaneous_gradients=simultaneous, **common)
    other = AACHER("MlpPolicy", BoxEnv(), simultaneous_gradients=not simultaneous, **common)
    reference = (SimultaneousLoopAACHER if simultaneous else LoopAACHER)(model, action_l2=1.0, clip_return=False)
    batches = fixed_batches(model, n=4, seed=4)
    losses = [reference.train(b) for b in batches]
    replay(model, batches)
    replay(other, batches)

    assert logged(model, "train/actor_loss") == pytest.approx(np.mean([a for _, a in losses]), rel=1e-4)
    for i, actor in enumerate(reference.actors):
        linears = [m for m in actor if isinstance(m, th.nn.Linear)]
        for layer, lin in zip(model.actor.mu.linear_layers, linears):
            th.testing.assert_close(layer.weight[i], lin.weight.T, rtol=1e-4, atol=1e-6)
    assert any(not th.allclose(a, b) for a, b in zip(_actor_weights(model), _actor_weights(other)))


@pytest.mark.parametrize("simultaneous", [False, True])
def test_frozen_critic_layer_stays_frozen(simultaneous):
    """A user's frozen first critic layer keeps requires_grad=False and its weights, while the rest trains."""
    model = AACHER(
        "MlpPolicy", BoxEnv(), n_actors=2, n_critics=2, learning_starts=0, policy_kwargs=dict(net_arch=ARCH), seed=0,
        simultaneous_gradients=simultaneous,
    )  # fmt: skip
    first = model.critic.q_net.linear_layers[0]
    first.requires_grad_(False)
    frozen = copy.deepcopy(first.state_dict())
    last_before = model.critic.q_net.linear_layers[-1].weight.detach().clone()
    actor_before = _actor_weights(model)
    replay(model, fixed_batches(model, n=3))
    assert not first.weight.requires_grad and not first.bias.requires_grad
    th.testing.assert_close(first.state_dict(), frozen, rtol=0, atol=0)
    assert not th.equal(model.critic.q_net.linear_layers[-1].weight, last_before)
    assert all(not th.equal(a, b) for a, b in zip(_actor_weights(model), actor_before))
    assert all(p.requires_grad for layer in model.critic.q_net.linear_layers[1:] for p in layer.parameters())


def test_xavier_uniform_weights_and_zero_biases():
    model = AACHER(
        "MlpPolicy", BoxEnv(), n_actors=4, n_critics=4, seed=0,
        policy_kwargs=dict(net_arch=[256, 256], weight_init="xavier_uniform"),
    )  # fmt: skip
    default = AACHER("MlpPolicy", BoxEnv(), n_actors=4, n_critics=4, seed=0, policy_kwargs=dict(net_arch=[256, 256]))
    for ensemble in (model.actor.mu, model.critic.q_net, model.actor_target.mu, model.critic_target.q_net):
        for layer in ensemble.linear_layers:
            bound = np.sqrt(6.0 / (layer.in_features + layer.out_features))
            assert float(layer.weight.detach().abs().max()) <= bound
            # uniform in +-bound: std bound / sqrt(3), within 5 % on these sizes
            assert float(layer.weight.detach().std()) == pytest.approx(bound / np.sqrt(3), rel=0.05)
            assert th.count_nonzero(layer.bias) == 0
    hidden = default.critic.q_net.linear_layers[1]
    assert th.count_nonzero(hidden.bias) > 0  # nn.Linear's init: uniform biases
    assert float(hidden.weight.detach().std()) == pytest.approx(1 / np.sqrt(256) / np.sqrt(3), rel=0.05)


def test_weight_init_survives_save_and_load(tmp_path):
    model = AACHER("MlpPolicy", BoxEnv(), n_actors=2, n_critics=2, policy_kwargs=dict(weight_init="xavier_uniform"))
    model.save(tmp_path / "m.zip")
    assert AACHER.load(tmp_path / "m.zip").policy.weight_init == "xavier_uniform"


def test_unknown_weight_init_is_refused():
    with pytest.raises(ValueError, match="weight_init='he'"):
        AACHER("MlpPolicy", BoxEnv(), policy_kwargs=dict(weight_init="he"))


class BigObsEnv(gym.Env):
    """Observations in [300, 1000] in the first coordinate, and a constant second coordinate (variance 0)."""

    observation_space = gym.spaces.Box(-1e4, 1e4, (2,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def _obs(self):
        return np.array([self.np_random.uniform(300.0, 1000.0), 0.3])

    def step(self, action):
        return self._obs(), 0.0, False, False, {}


def _filled(**kwargs) -> GoalVecNormalize:
    env = GoalVecNormalize(DummyVecEnv([BigObsEnv]), norm_obs=True, norm_reward=False, clip_obs=5.0, **kwargs)
    env.seed(0)
    env.reset()
    for _ in range(200):
        env.step(np.zeros((1, 1), dtype=np.float32))
    return env


def test_authors_normalizer_clips_raw_observations_before_counting_and_normalising():
    env = _filled(**AUTHORS_NORMALIZER)
    assert env.obs_rms.mean[0] == pytest.approx(200.0, rel=1e-6)  # every raw value (all above 200) counted as 200
    assert env.get_original_obs()[0, 0] == 200.0  # and is what the replay buffer stores
    plain = _filled()
    assert 550 < plain.obs_rms.mean[0] < 750


def test_authors_normalizer_floors_the_std_at_eps():
    env = _filled(**AUTHORS_NORMALIZER)
    obs = np.array([[150.0, 0.31]])
    expected = np.clip((np.clip(obs, -200, 200) - env.obs_rms.mean) / np.maximum(np.sqrt(env.obs_rms.var), 0.01), -5, 5)
    np.testing.assert_array_equal(env.normalize_obs(obs), expected.astype(np.float32))
    assert env.normalize_obs(obs)[0, 1] == pytest.approx(1.0, rel=1e-4)  # (0.31 - 0.3) / 0.01, not clipped to 5
    assert _filled().normalize_obs(obs)[0, 1] == 5.0  # SB3's 1e-8 epsilon: a collapsed variance hits the clip
    assert env.unnormalize_obs(env.normalize_obs(obs))[0, 1] == pytest.approx(0.31, rel=1e-5)


def test_authors_normalizer_keeps_its_clip_after_pickling():
    env = pickle.loads(pickle.dumps(_filled(**AUTHORS_NORMALIZER)))
    env.set_venv(DummyVecEnv([BigObsEnv]))
    env.reset()
    assert env.get_original_obs()[0, 0] == 200.0 and env.std_eps == 0.01


@pytest.mark.parametrize("key,value", [("raw_clip_obs", 0), ("std_eps", -0.1), ("std_eps", "small")])
def test_bad_normalizer_numbers_are_refused(key, value):
    with pytest.raises(ValueError, match=key):
        GoalVecNormalize(DummyVecEnv([BigObsEnv]), **{key: value})
