"""REDQ's target in AACHER (``target_reduction="min_subset"``): the minimum over a random subset of the target critics,
drawn at every gradient step from the model's own generator, while the actor keeps the mean of all critics."""

from __future__ import annotations

import copy
import re
import sys
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from test_aacher_maths import ARCH, BoxEnv, LoopAACHER, fixed_batches, logged, replay
from torch.nn import functional as F

import sb3_aacher.aacher.aacher as aacher_module
from sb3_aacher import AACHER
from sb3_aacher.common.ensemble import EnsembleMLP


def make(**kwargs) -> AACHER:
    options = dict(n_actors=2, n_critics=5, learning_starts=0, policy_kwargs=dict(net_arch=ARCH), seed=0)
    return AACHER("MlpPolicy", BoxEnv(), **{**options, **kwargs})


@pytest.mark.parametrize("layer_norm", [False, True])
def test_a_subset_of_members_is_evaluated_as_in_the_whole_ensemble(layer_norm):
    th.manual_seed(0)
    ensemble = EnsembleMLP(5, 6, 1, [16, 8], layer_norm=layer_norm)
    with th.no_grad():  # give every layer-norm member its own gain and bias, so a mix-up would show
        for p in ensemble.parameters():
            p.add_(0.1 * th.randn_like(p))
    x, members = th.randn(7, 6), th.tensor([3, 0])
    th.testing.assert_close(ensemble(x, members), ensemble(x)[members], rtol=1e-6, atol=1e-6)


def capture_targets(monkeypatch) -> list[th.Tensor]:
    """Record the TD target of every critic loss ``AACHER.train`` takes (its only ``mse_loss``)."""
    targets: list[th.Tensor] = []

    def mse_loss(prediction: th.Tensor, target: th.Tensor) -> th.Tensor:
        targets.append(target.clone())
        return F.mse_loss(prediction, target)

    monkeypatch.setattr(aacher_module, "F", SimpleNamespace(mse_loss=mse_loss))
    return targets


def per_critic_targets(reference: LoopAACHER, batch) -> th.Tensor:
    """``r + gamma (1 - done) Q'_j(s', mu'_avg(s'))`` for every target critic j, by the loop reference: ``(P, B, 1)``."""
    with th.no_grad():
        next_obs = batch.next_observations
        next_actions = reference.mu(reference.actor_targets, next_obs)
        q = th.stack([critic(th.cat([next_obs, next_actions], 1)) for critic in reference.critic_targets])
        return batch.rewards + (1 - batch.dones) * reference.gamma * q


def frozen_targets_model(**kwargs) -> tuple[AACHER, LoopAACHER]:
    """A model whose targets stay as built (tau 0) and differ from the online networks, and its loop reference."""
    model = make(tau=0.0, **kwargs)
    with th.no_grad():
        for p in [*model.actor_target.parameters(), *model.critic_target.parameters()]:
            p.add_(0.05 * th.randn_like(p))
    return model, LoopAACHER(model, action_l2=1.0, clip_return=False)


@pytest.mark.parametrize("n_target_critics,clip_return", [(1, False), (2, False), (2, True), (4, False)])
def test_target_is_the_minimum_over_the_target_critics_drawn_at_each_step(n_target_critics, clip_return, monkeypatch):
    """The captured target of every step is the minimum over the subset that a copy of the model's generator draws
    for that step, computed from independent target networks; the subsets differ from step to step."""
    options = dict(target_reduction="min_subset", n_target_critics=n_target_critics, clip_return=clip_return)
    model, reference = frozen_targets_model(**options)
    rng = copy.deepcopy(model._target_critics_rng)
    batches = fixed_batches(model, n=8, seed=1)
    targets = capture_targets(monkeypatch)
    replay(model, batches)

    subsets = [rng.choice(5, size=n_target_critics, replace=False) for _ in batches]
    assert len({tuple(sorted(s)) for s in subsets}) > 1
    for target, batch, subset in zip(targets, batches, subsets, strict=True):
        expected = per_critic_targets(reference, batch)[subset].min(dim=0).values
        if clip_return:
            expected = expected.clamp(-1 / (1 - model.gamma), 0.0)
        th.testing.assert_close(target, expected, rtol=1e-5, atol=1e-6)
        mean = per_critic_targets(reference, batch).mean(dim=0)
        assert not th.allclose(target, mean.clamp(-1 / (1 - model.gamma), 0.0) if clip_return else mean)


def test_all_target_critics_give_the_minimum_over_all(monkeypatch):
    model, reference = frozen_targets_model(target_reduction="min_subset", n_target_critics=5)
    batches = fixed_batches(model, n=3, seed=1)
    targets = capture_targets(monkeypatch)
    replay(model, batches)
    for target, batch in zip(targets, batches, strict=True):
        th.testing.assert_close(target, per_critic_targets(reference, batch).min(dim=0).values, rtol=1e-5, atol=1e-6)


def test_one_target_critic_is_a_single_critic_and_another_one_at_other_steps(monkeypatch):
    """The same batch at every step: each target is exactly one critic's, for the whole batch, and not always the same
    critic's (a subset drawn once, not per step, would give the same target every time)."""
    model, reference = frozen_targets_model(target_reduction="min_subset", n_target_critics=1)
    batch = fixed_batches(model, n=1, seed=1)[0]
    targets = capture_targets(monkeypatch)
    replay(model, [batch] * 12)
    per_critic = per_critic_targets(reference, batch)
    chosen = []
    for target in targets:
        matches = [j for j in range(5) if th.allclose(target, per_critic[j], rtol=1e-5, atol=1e-6)]
        assert len(matches) == 1
        chosen.append(matches[0])
    assert len(set(chosen)) > 1


@pytest.mark.parametrize("order", ["simultaneous", "critics fixed"])
def test_actor_update_is_the_same_as_with_the_mean(order):
    """The actor loss is -Q_avg over all critics either way: where the critics the actor sees do not depend on the
    target (the authors' simultaneous gradients take it before the critics' first step; or a critic learning rate of
    0), both options give the same actor to the bit."""
    options = dict(simultaneous_gradients=True) if order == "simultaneous" else dict(critic_learning_rate=0.0)
    mean, redq = make(**options), make(target_reduction="min_subset", n_target_critics=1, **options)
    batches = fixed_batches(mean, n=1 if order == "simultaneous" else 3, seed=2)
    replay(mean, batches)
    replay(redq, batches)

    assert logged(redq, "train/critic_loss") != logged(mean, "train/critic_loss")
    assert logged(redq, "train/actor_loss") == logged(mean, "train/actor_loss")
    for a, b in zip(redq.actor.parameters(), mean.actor.parameters(), strict=True):
        assert th.equal(a, b)
    if order == "simultaneous":
        assert any(not th.equal(a, b) for a, b in zip(redq.critic.parameters(), mean.critic.parameters(), strict=True))


def test_mean_is_the_loop_reference_and_draws_nothing():
    """``target_reduction="mean"`` given explicitly is the default model to the bit and the paper's loop reference."""
    explicit, default = make(target_reduction="mean"), make()
    reference = LoopAACHER(explicit, action_l2=1.0, clip_return=False)
    state = copy.deepcopy(explicit._target_critics_rng.bit_generator.state)
    batches = fixed_batches(explicit, n=4, seed=3)
    losses = [reference.train(b) for b in batches]
    replay(explicit, batches)
    replay(default, batches)

    assert explicit._target_critics_rng.bit_generator.state == state
    for a, b in zip(explicit.policy.parameters(), default.policy.parameters(), strict=True):
        assert th.equal(a, b)
    assert logged(explicit, "train/critic_loss") == pytest.approx(np.mean([c for c, _ in losses]), rel=1e-4)
    for i, critic in enumerate(reference.critics):
        linears = [m for m in critic if isinstance(m, th.nn.Linear)]
        for layer, lin in zip(explicit.critic.q_net.linear_layers, linears, strict=True):
            th.testing.assert_close(layer.weight[i], lin.weight.T, rtol=1e-4, atol=1e-6)


def test_save_and_load_continue_the_same_draws(tmp_path):
    """3 steps, save, load, 4 more steps is 7 steps straight of another model with the same seed, to the bit."""
    options = dict(target_reduction="min_subset", n_target_critics=2)
    straight, split = make(**options), make(**options)
    batches = fixed_batches(straight, n=7, seed=4)
    replay(straight, batches)
    replay(split, batches[:3])
    split.save(tmp_path / "model.zip")
    loaded = AACHER.load(tmp_path / "model.zip", env=BoxEnv())
    assert (loaded.target_reduction, loaded.n_target_critics) == ("min_subset", 2)
    replay(loaded, batches[3:])

    assert loaded._target_critics_rng.bit_generator.state == straight._target_critics_rng.bit_generator.state
    for a, b in zip(loaded.policy.parameters(), straight.policy.parameters(), strict=True):
        assert th.equal(a, b)
    other_seed = make(**{**options, "seed": 1})._target_critics_rng
    fresh = np.random.default_rng(0)
    assert [tuple(other_seed.choice(5, 2, replace=False)) for _ in range(5)] != [
        tuple(fresh.choice(5, 2, replace=False)) for _ in range(5)
    ]


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(target_reduction="max"), "target_reduction='max' must be one of 'mean', 'min_subset'"),
        (dict(target_reduction="min_subset"), "target_reduction='min_subset' needs n_target_critics, an integer in [1, 3]"),
        (dict(target_reduction="min_subset", n_target_critics=0), "n_target_critics=0 must be in [1, 3]"),
        (dict(target_reduction="min_subset", n_target_critics=4), "n_target_critics=4 must be in [1, 3]"),
        (dict(target_reduction="min_subset", n_target_critics=1.5), "n_target_critics=1.5 must be in [1, 3]"),
        (dict(target_reduction="min_subset", n_target_critics=True), "n_target_critics=True must be in [1, 3]"),
        (dict(n_target_critics=2), "n_target_critics=2 is only used with target_reduction='min_subset'"),
    ],
)
def test_bad_target_options_are_refused_with_their_values(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        make(n_critics=3, **kwargs)


def test_zoo_config_and_params_set_the_target_options(tmp_path, monkeypatch):
    """rl-zoo3 passes both keywords from a config and from -params through aacher-zoo to AACHER, and trains with them."""
    from sb3_aacher import zoo

    monkeypatch.setattr(sys, "argv", list(sys.argv))
    config = {
        "n_timesteps": 60, "policy": "MultiInputPolicy", "n_actors": 1, "n_critics": 3, "buffer_size": 200,
        "batch_size": 8, "learning_starts": 50, "gradient_steps": 2, "replay_buffer_class": "FastHerReplayBuffer",
        "policy_kwargs": "dict(net_arch=[8])", "target_reduction": "min_subset", "n_target_critics": 2,
    }  # fmt: skip
    conf = tmp_path / "redq.yml"
    conf.write_text(yaml.safe_dump({"FetchReach-v4": config}))
    logs = tmp_path / "logs"
    args = ["train", "--algo", "aacher", "--env", "FetchReach-v4", "-conf", str(conf), "-f", str(logs)]
    args += ["--eval-freq", "-1", "--seed", "0", "--verbose", "0", "-params", "n_target_critics:1"]
    threads = th.get_num_threads()
    try:
        assert zoo.main(args) == 0
    finally:
        th.set_num_threads(threads)  # aacher-zoo sets its own
    model = AACHER.load(logs / "aacher" / "FetchReach-v4_1" / "FetchReach-v4.zip", env=gym.make("FetchReach-v4"))
    assert (model.target_reduction, model.n_target_critics, model.n_critics) == ("min_subset", 1, 3)
    assert model._n_updates > 0


def test_gamma_one_trains_with_a_clipped_return_bounded_above_only():
    """gamma = 1 is the top of the GA's grid: the TD target is clipped to (-inf, 0], not a ZeroDivisionError."""
    model = AACHER("MlpPolicy", "Pendulum-v1", gamma=1.0, clip_return=True, learning_starts=0, batch_size=8, seed=0)
    model.learn(16)
    model.train(gradient_steps=2, batch_size=8)
    assert all(th.isfinite(p).all() for p in model.critic.parameters())
