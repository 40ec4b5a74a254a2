"""EnergyHerReplayBuffer: the trajectory energy of Zhao and Tresp (2018), episodes drawn in proportion to it, its
fallback, overwriting, persistence, bad arguments and its use by name in a RunSpec."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DDPG
from stable_baselines3.common.env_util import make_vec_env

from sb3_aacher import EnergyHerReplayBuffer, FastHerReplayBuffer
from sb3_aacher.common.checkpoint import load_checkpoint, save_checkpoint
from sb3_aacher.experiment import RunSpec

ENV_ID = "FetchReach-v4"  # its compute_reward for the relabelled rewards; the goals below are made by hand
STEPS = 5  # per episode


@pytest.fixture(scope="module")
def venv():
    return make_vec_env(ENV_ID, n_envs=1, seed=0)


def make(venv, size: int = 1000, **kwargs) -> EnergyHerReplayBuffer:
    return EnergyHerReplayBuffer(size, venv.observation_space, venv.action_space, env=venv, device="cpu", **kwargs)


def add_episode(buffer, goals: np.ndarray, label: float) -> None:
    """One episode whose achieved goals are ``goals`` (``STEPS + 1`` rows); ``label`` marks its observations."""
    space = buffer.observation_space
    for t in range(len(goals) - 1):

        def obs(step: int) -> dict[str, np.ndarray]:
            observation = np.full((1, *space["observation"].shape), label, dtype=np.float32)
            observation[0, 1] = step
            desired = np.zeros((1, 3), dtype=np.float32)
            return {"observation": observation, "achieved_goal": goals[None, step].astype(np.float32), "desired_goal": desired}

        done = np.array([t == len(goals) - 2])
        buffer.add(obs(t), obs(t + 1), np.zeros((1, 4), dtype=np.float32), np.zeros(1), done, [{}])


def still(at: float = 0.0) -> np.ndarray:
    return np.full((STEPS + 1, 3), at)


def moving(speed_per_step: float) -> np.ndarray:
    goals = still()
    goals[:, 0] = speed_per_step * np.arange(STEPS + 1)
    return goals


def drawn_labels(buffer, n: int = 40_000, seed: int = 0) -> np.ndarray:
    np.random.seed(seed)
    batch = buffer.sample(n)
    return batch.observations["observation"][:, 0].numpy()


def test_trajectory_energy_by_hand(venv):
    buffer = make(venv, clip_energy=100.0)
    assert buffer.trajectory_energy(still(0.42)) == 0.0
    # constant speed: the first step adds the kinetic energy 0.5 v^2, the others nothing
    v = 0.01 / 0.04
    assert buffer.trajectory_energy(moving(0.01)) == pytest.approx(0.5 * v**2)
    # lifted 1 cm per step at constant speed: g * 0.01 per step, plus the first step's kinetic energy
    lifted = still()
    lifted[:, 2] = 0.01 * np.arange(STEPS + 1)
    assert buffer.trajectory_energy(lifted) == pytest.approx(STEPS * 9.81 * 0.01 + 0.5 * v**2)
    # falling back releases energy: those steps add nothing (clipped at 0), so up-and-down counts the rise only
    up_down = still()
    up_down[:, 2] = [0.0, 0.02, 0.04, 0.02, 0.0, 0.0]
    rise = 2 * 9.81 * 0.02 + 0.5 * (0.02 / 0.04) ** 2
    assert buffer.trajectory_energy(up_down) == pytest.approx(rise)
    # each step adds at most clip_energy
    assert make(venv, clip_energy=0.1).trajectory_energy(lifted) == pytest.approx(0.1 + 4 * 9.81 * 0.01)
    # weights
    assert make(venv, clip_energy=100.0, w_potential=0.0).trajectory_energy(lifted) == pytest.approx(0.5 * v**2)
    assert make(venv, clip_energy=100.0, w_linear=0.0).trajectory_energy(lifted) == pytest.approx(STEPS * 9.81 * 0.01)


def test_episodes_are_drawn_in_proportion_to_their_energy(venv):
    buffer = make(venv)
    for label, goals in [(1.0, moving(0.01)), (2.0, moving(0.02)), (3.0, still())]:
        add_episode(buffer, goals, label)
    energies = [buffer.trajectory_energy(g) for g in (moving(0.01), moving(0.02))]
    labels = drawn_labels(buffer)
    assert not np.any(labels == 3.0)  # the block that never moved is never replayed
    share = np.mean(labels == 1.0)
    assert share == pytest.approx(energies[0] / sum(energies), abs=0.01)
    # temperature 0.5 squares the weights
    squared = make(venv, temperature=0.5)
    for label, goals in [(1.0, moving(0.01)), (2.0, moving(0.02))]:
        add_episode(squared, goals, label)
    expected = energies[0] ** 2 / (energies[0] ** 2 + energies[1] ** 2)
    assert np.mean(drawn_labels(squared) == 1.0) == pytest.approx(expected, abs=0.01)
    # steps within an episode stay uniform
    steps = buffer.sample(40_000).observations["observation"][:, 1].numpy()
    np.testing.assert_allclose(np.bincount(steps.astype(int), minlength=STEPS) / len(steps), 1 / STEPS, atol=0.01)


def test_uniform_without_any_energy_and_the_same_draws_as_the_fast_buffer(venv):
    energy, fast = make(venv), FastHerReplayBuffer(1000, venv.observation_space, venv.action_space, env=venv, device="cpu")
    for label in (1.0, 2.0):
        for buffer in (energy, fast):
            add_episode(buffer, still(label), label)
    np.testing.assert_array_equal(drawn_labels(energy, 500), drawn_labels(fast, 500))
    assert set(drawn_labels(energy, 500)) == {1.0, 2.0}


def test_an_overwritten_episode_is_never_drawn(venv):
    buffer = make(venv, size=2 * STEPS + 2)  # room for two episodes and a bit
    add_episode(buffer, moving(0.05), 1.0)  # much energy, but it will be partly overwritten
    add_episode(buffer, moving(0.01), 2.0)
    add_episode(buffer, still(), 3.0)  # wraps round into episode 1
    add_episode(buffer, moving(0.02), 4.0)  # ... and into episode 2
    labels = set(drawn_labels(buffer, 2000))
    assert labels == {4.0}, labels  # episode 3 has no energy, episodes 1 and 2 are gone


def test_bad_arguments_are_refused(venv):
    for kwargs in (dict(clip_energy=0.0), dict(temperature=-1.0), dict(delta_t=0.0), dict(w_linear=-1.0)):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            make(venv, **kwargs)
    box = spaces.Box(-1.0, 1.0, (2,))
    planar = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
    with pytest.raises(ValueError, match="needs a height"):
        EnergyHerReplayBuffer(100, planar, venv.action_space, env=venv, device="cpu")
    EnergyHerReplayBuffer(100, planar, venv.action_space, env=venv, device="cpu", w_potential=0.0)  # no height needed


def test_checkpoint_round_trip_keeps_the_energies(venv, tmp_path):
    kwargs = dict(
        replay_buffer_class=EnergyHerReplayBuffer,
        learning_starts=100,
        batch_size=32,
        buffer_size=1000,
        seed=0,
        device="cpu",
        policy_kwargs=dict(net_arch=[16]),
    )
    model = DDPG("MultiInputPolicy", venv, **kwargs)
    model.learn(210)  # four episodes and a part of one
    buffer = model.replay_buffer
    assert isinstance(buffer, EnergyHerReplayBuffer) and buffer.energy[: buffer.pos].any()
    save_checkpoint(tmp_path, model, records=[{"epoch": 0}], schedule={"epochs": 1})
    other = DDPG("MultiInputPolicy", venv, **kwargs)
    load_checkpoint(tmp_path, other, schedule={"epochs": 1})
    np.testing.assert_array_equal(other.replay_buffer.energy, buffer.energy)
    np.random.seed(1)
    a = buffer.sample(64)
    np.random.seed(1)
    b = other.replay_buffer.sample(64)
    for key in a.observations:
        th.testing.assert_close(a.observations[key], b.observations[key], rtol=0, atol=0)


def test_a_run_spec_names_its_her_buffer(venv):
    spec = RunSpec(setting="x", algo="aacher", env_id=ENV_ID, hyperparams={"replay_buffer_class": "EnergyHerReplayBuffer"})
    assert isinstance(spec.model(venv, seed=0).replay_buffer, EnergyHerReplayBuffer)
    assert type(RunSpec(setting="x", algo="aacher", env_id=ENV_ID).model(venv, seed=0).replay_buffer) is FastHerReplayBuffer
    with pytest.raises(ValueError, match="choose one of FastHerReplayBuffer, EnergyHerReplayBuffer"):
        RunSpec(setting="x", algo="aacher", env_id=ENV_ID, hyperparams={"replay_buffer_class": "Nope"}).model(venv, seed=0)
