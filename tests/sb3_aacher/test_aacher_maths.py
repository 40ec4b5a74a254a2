"""AACHER's update is the maths of the dissertation's section 4.7: checked against SB3 DDPG and against a plain loop
implementation."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.logger import Logger
from torch import nn
from torch.nn import functional as F

from sb3_aacher import AACHER
from sb3_aacher.common.ensemble import EnsembleMLP

ARCH = [32, 32]


class BoxEnv(gym.Env):
    """A continuous-control env that is only used for its spaces and to fill the replay buffer."""

    observation_space = gym.spaces.Box(-10.0, 10.0, (5,), np.float32)
    action_space = gym.spaces.Box(-2.0, 2.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), -1.0, False, False, {}


def fixed_batches(model, n: int, seed: int = 0, reward: float | None = None):
    """Fill the buffer with random transitions and draw ``n`` batches once, so two models can train on the same data."""
    rng = np.random.default_rng(seed)
    for _ in range(300):
        obs, nxt = rng.normal(size=(2, 1, 5)).astype(np.float32)
        r = rng.choice([-1.0, 0.0], size=1) if reward is None else np.array([reward])
        model.replay_buffer.add(obs, nxt, rng.uniform(-2, 2, (1, 3)), r, rng.random(1) < 0.1, [{}])
    return [model.replay_buffer.sample(64) for _ in range(n)]


def replay(model, batches) -> None:
    queue = list(batches)
    model.replay_buffer.sample = lambda *args, **kwargs: queue.pop(0)
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.train(gradient_steps=len(batches), batch_size=64)


def logged(model, key: str) -> float:
    return model.logger.name_to_value[key]


@pytest.mark.parametrize("n_members", [1, 3, 7])
@pytest.mark.parametrize("layer_norm", [False, True])
def test_ensemble_forward_matches_loop_of_independent_mlps(n_members, layer_norm):
    th.manual_seed(n_members)
    ens = EnsembleMLP(n_members, 6, 2, [16, 8], nn.ReLU, layer_norm=layer_norm, squash_output=True)
    with th.no_grad():  # give every layer-norm member its own gain and bias, so a mix-up would show
        for p in ens.parameters():
            p.add_(0.1 * th.randn_like(p))
    x = th.randn(11, 6)
    linears = ens.linear_layers
    norms = [m for m in ens.net if not isinstance(m, nn.ReLU | nn.Tanh) and m not in linears]
    expected = []
    for i in range(n_members):
        h = x
        for k, lin in enumerate(linears):
            h = h @ lin.weight[i] + lin.bias[i, 0]
            if k < len(linears) - 1:
                if layer_norm:
                    h = F.layer_norm(h, h.shape[-1:]) * norms[k].weight[i, 0] + norms[k].bias[i, 0]
                h = th.relu(h)
        expected.append(th.tanh(h))
    th.testing.assert_close(ens(x), th.stack(expected), rtol=1e-5, atol=1e-6)


def test_load_member_copies_a_plain_mlp_exactly():
    ens = EnsembleMLP(4, 6, 2, [16, 8], nn.ReLU)
    mlp = nn.Sequential(nn.Linear(6, 16), nn.ReLU(), nn.Linear(16, 8), nn.ReLU(), nn.Linear(8, 2))
    ens.load_member(2, mlp)
    x = th.randn(9, 6)
    th.testing.assert_close(ens(x)[2], mlp(x), rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="linear layers"):
        ens.load_member(0, nn.Sequential(nn.Linear(6, 2)))


@pytest.mark.parametrize("weight_init", ["default", "xavier_uniform"])
def test_members_are_initialised_independently(weight_init):
    """Every member of every layer is its own draw from nn.Linear's (or baselines' Xavier) distribution: members that
    shared an initialisation, a seed or a fan-in would be equal, correlated or scaled wrongly."""
    n = 4
    th.manual_seed(0)
    ens = EnsembleMLP(n, 64, 8, [128, 64], nn.ReLU, weight_init=weight_init)
    off_diagonal = ~th.eye(n, dtype=th.bool)
    for layer in ens.linear_layers:
        fan_in, fan_out = layer.in_features, layer.out_features
        # nn.Linear: weights and biases uniform in +-1/sqrt(fan_in); Xavier: weights in +-sqrt(6/(in+out)), biases 0
        bound = 1 / np.sqrt(fan_in) if weight_init == "default" else np.sqrt(6 / (fan_in + fan_out))
        weights = layer.weight.detach().reshape(n, -1)
        assert weights.abs().max() <= bound
        # a uniform draw on [-b, b] has std b/sqrt(3); >= 512 values per member put the sample std within 10 %
        np.testing.assert_allclose(weights.std(dim=1).numpy(), bound / np.sqrt(3), rtol=0.1)
        assert th.corrcoef(weights)[off_diagonal].abs().max() < 0.2  # no member is a copy or a function of another
        biases = layer.bias.detach().reshape(n, -1)
        if weight_init == "default":
            assert biases.abs().max() <= 1 / np.sqrt(fan_in)
            assert all(not th.equal(biases[i], biases[j]) for i in range(n) for j in range(n) if i != j)
        else:
            assert th.count_nonzero(biases) == 0


def test_aacher_members_differ_targets_start_as_copies_and_the_seed_decides():
    def weights(model: AACHER) -> dict[str, th.Tensor]:
        return {k: v.clone() for k, v in model.policy.state_dict().items()}

    model = AACHER("MlpPolicy", BoxEnv(), n_actors=3, n_critics=4, policy_kwargs=dict(net_arch=ARCH), seed=0)
    for ens in (model.actor.mu, model.critic.q_net):
        for layer in ens.linear_layers:
            w = layer.weight.detach()
            assert all(not th.equal(w[i], w[j]) for i in range(ens.n_members) for j in range(i))
    for net, target in ((model.actor, model.actor_target), (model.critic, model.critic_target)):
        assert all(th.equal(a, b) for a, b in zip(net.parameters(), target.parameters(), strict=True))
    again = AACHER("MlpPolicy", BoxEnv(), n_actors=3, n_critics=4, policy_kwargs=dict(net_arch=ARCH), seed=0)
    other = AACHER("MlpPolicy", BoxEnv(), n_actors=3, n_critics=4, policy_kwargs=dict(net_arch=ARCH), seed=1)
    assert all(th.equal(weights(model)[k], v) for k, v in weights(again).items())
    assert not any(th.equal(weights(model)[k], v) for k, v in weights(other).items() if "weight" in k)


def test_a1c1_equals_sb3_ddpg():
    """Same initial weights and batches: AACHER A1C1 (no action penalty) and SB3 DDPG give the same losses and weights."""
    env = BoxEnv()
    common = dict(learning_rate=1e-3, tau=0.05, gamma=0.98, learning_starts=0, policy_kwargs=dict(net_arch=ARCH), seed=0)
    ddpg = DDPG("MlpPolicy", env, **common)
    aacher = AACHER(
        "MlpPolicy", env, n_actors=1, n_critics=1, action_l2=0.0, clip_return=False, noise_eps=None, random_eps=0.0, **common
    )
    for ens, mlp in (
        (aacher.actor.mu, ddpg.actor.mu),
        (aacher.actor_target.mu, ddpg.actor_target.mu),
        (aacher.critic.q_net, ddpg.critic.qf0),
        (aacher.critic_target.q_net, ddpg.critic_target.qf0),
    ):
        ens.load_member(0, mlp)

    batches = fixed_batches(ddpg, n=5)
    replay(ddpg, batches)
    replay(aacher, batches)

    for key in ("train/critic_loss", "train/actor_loss"):
        assert logged(aacher, key) == pytest.approx(logged(ddpg, key), rel=1e-5)
    for ens, mlp in (
        (aacher.actor.mu, ddpg.actor.mu),
        (aacher.actor_target.mu, ddpg.actor_target.mu),
        (aacher.critic.q_net, ddpg.critic.qf0),
        (aacher.critic_target.q_net, ddpg.critic_target.qf0),
    ):
        linears = [m for m in mlp if isinstance(m, nn.Linear)]
        for layer, lin in zip(ens.linear_layers, linears):
            th.testing.assert_close(layer.weight[0], lin.weight.T, rtol=1e-5, atol=1e-6)
            th.testing.assert_close(layer.bias[0, 0], lin.bias, rtol=1e-5, atol=1e-6)
    obs = th.randn(8, 5)
    th.testing.assert_close(aacher.actor(obs), ddpg.actor(obs), rtol=1e-5, atol=1e-6)


class LoopAACHER:
    """Section 4.7 written out with Python lists of independent nn.Linear MLPs: the reference for the ensemble."""

    def __init__(self, model: AACHER, action_l2: float, clip_return: bool):
        def unpack(ens: EnsembleMLP) -> list[nn.Sequential]:
            nets = []
            for i in range(ens.n_members):
                layers = []
                for k, e in enumerate(ens.linear_layers):
                    lin = nn.Linear(e.in_features, e.out_features)
                    with th.no_grad():
                        lin.weight.copy_(e.weight[i].T)
                        lin.bias.copy_(e.bias[i, 0])
                    layers += [lin] if k == len(ens.linear_layers) - 1 else [lin, nn.ReLU()]
                nets.append(nn.Sequential(*layers))
            return nets

        self.actors, self.critics = unpack(model.actor.mu), unpack(model.critic.q_net)
        self.actor_targets, self.critic_targets = unpack(model.actor_target.mu), unpack(model.critic_target.q_net)
        self.actor_opt = th.optim.Adam([p for a in self.actors for p in a.parameters()], lr=1e-3, foreach=False)
        self.critic_opt = th.optim.Adam([p for c in self.critics for p in c.parameters()], lr=1e-3, foreach=False)
        self.gamma, self.tau, self.action_l2, self.clip_return = model.gamma, model.tau, action_l2, clip_return

    @staticmethod
    def mu(actors, obs):
        return sum(th.tanh(a(obs)) for a in actors) / len(actors)

    @staticmethod
    def q(critics, obs, act):
        return sum(c(th.cat([obs, act], 1)) for c in critics) / len(critics)

    def train(self, batch) -> tuple[float, float]:
        with th.no_grad():
            y = batch.rewards + (1 - batch.dones) * self.gamma * self.q(
                self.critic_targets, batch.next_observations, self.mu(self.actor_targets, batch.next_observations)
            )
            if self.clip_return:
                y = y.clamp(-1 / (1 - self.gamma), 0.0)
        critic_loss = ((self.q(self.critics, batch.observations, batch.actions) - y) ** 2).mean()
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        pi = self.mu(self.actors, batch.observations)
        actor_loss = -self.q(self.critics, batch.observations, pi).mean() + self.action_l2 * (pi**2).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        self.update_targets()
        return critic_loss.item(), actor_loss.item()

    @th.no_grad()
    def update_targets(self) -> None:
        for nets, targets in ((self.actors, self.actor_targets), (self.critics, self.critic_targets)):
            for net, target in zip(nets, targets):
                for p, tp in zip(net.parameters(), target.parameters()):
                    tp.mul_(1 - self.tau).add_(self.tau * p)


@pytest.mark.parametrize("n_actors,n_critics", [(3, 2), (2, 5)])
@pytest.mark.parametrize("clip_return,reward", [(False, None), (True, None), (True, 5.0)])
def test_update_equals_loop_reference(n_actors, n_critics, clip_return, reward):
    """Averaged outputs, one TD loss on Q_avg, the action penalty, clipped targets and per-network Polyak targets."""
    model = AACHER(
        "MlpPolicy",
        BoxEnv(),
        n_actors=n_actors,
        n_critics=n_critics,
        action_l2=1.0,
        clip_return=clip_return,
        learning_starts=0,
        policy_kwargs=dict(net_arch=ARCH),
        seed=1,
    )
    # Mis-initialise the targets, so the test sees whether each target tracks its own network.
    with th.no_grad():
        for p in [*model.actor_target.parameters(), *model.critic_target.parameters()]:
            p.add_(0.05 * th.randn_like(p))
    reference = LoopAACHER(model, action_l2=1.0, clip_return=clip_return)
    batches = fixed_batches(model, n=4, seed=2, reward=reward)
    losses = [reference.train(b) for b in batches]
    replay(model, batches)

    assert logged(model, "train/critic_loss") == pytest.approx(np.mean([c for c, _ in losses]), rel=1e-4)
    assert logged(model, "train/actor_loss") == pytest.approx(np.mean([a for _, a in losses]), rel=1e-4)
    pairs = (
        (model.actor.mu, reference.actors),
        (model.critic.q_net, reference.critics),
        (model.actor_target.mu, reference.actor_targets),
        (model.critic_target.q_net, reference.critic_targets),
    )
    for ens, nets in pairs:
        for i, net in enumerate(nets):
            linears = [m for m in net if isinstance(m, nn.Linear)]
            for layer, lin in zip(ens.linear_layers, linears):
                th.testing.assert_close(layer.weight[i], lin.weight.T, rtol=1e-4, atol=1e-6)
                th.testing.assert_close(layer.bias[i, 0], lin.bias, rtol=1e-4, atol=1e-6)


def test_clip_return_bounds_the_target():
    """With a reward of +5 every target exceeds 0; clipped, the critic regresses onto exactly 0."""
    model = AACHER("MlpPolicy", BoxEnv(), n_actors=2, n_critics=2, clip_return=True, learning_starts=0, seed=0)
    frozen = copy.deepcopy(model.critic)
    batch = fixed_batches(model, n=1, reward=5.0)
    replay(model, batch)
    with th.no_grad():
        expected = frozen(batch[0].observations, batch[0].actions).pow(2).mean().item()
    assert logged(model, "train/critic_loss") == pytest.approx(expected, rel=1e-5)


def test_q_mean_is_the_average_critic_at_the_policy_action():
    model = AACHER("MlpPolicy", BoxEnv(), n_actors=2, n_critics=3, learning_starts=0, seed=0)
    batch = fixed_batches(model, n=1)
    critic_after = None

    original_step = model.critic.optimizer.step

    def step_and_snapshot(*args, **kwargs):
        nonlocal critic_after
        out = original_step(*args, **kwargs)
        critic_after = (copy.deepcopy(model.critic), copy.deepcopy(model.actor))
        return out

    model.critic.optimizer.step = step_and_snapshot
    replay(model, batch)
    critic, actor = critic_after
    with th.no_grad():
        obs = batch[0].observations
        expected = critic(obs, actor(obs)).mean().item()
    assert logged(model, "train/q_mean") == pytest.approx(expected, rel=1e-5)
