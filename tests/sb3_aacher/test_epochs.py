"""Baselines-style epochs on real SB3 models, the "first epoch reaching the target" rule, and BaselinesDDPG."""

import tempfile
from dataclasses import asdict

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_aacher import AACHER
from sb3_aacher.common.checkpoint import load_checkpoint
from sb3_aacher.epochs import EpochSchedule, default_n_cycles, first_epoch_reaching, train_epochs
from sb3_aacher.presets import BASELINES_DDPG_HER, BASELINES_NORMALIZE, BaselinesDDPG


@pytest.mark.parametrize(
    ("rates", "threshold", "consecutive", "expected"),
    [
        ([0.1, 0.9, 0.5], 0.85, 1, 2),
        ([0.1, 0.85], 0.85, 1, 2),  # >= threshold
        ([0.1, 0.9, 0.5, 0.9, 0.95], 0.85, 2, 5),
        ([0.9, 0.95, 0.99], 0.9, 3, 3),
        ([0.9, 0.95, 0.8], 0.9, 3, None),
        ([], 0.85, 1, None),
    ],
)
def test_first_epoch_reaching(rates, threshold, consecutive, expected):
    assert first_epoch_reaching(rates, threshold, consecutive) == expected


def test_schedule_validation_and_defaults():
    assert (EpochSchedule().n_cycles, EpochSchedule().n_batches, EpochSchedule().n_test_episodes) == (50, 40, 10)
    assert default_n_cycles("FetchReach-v4") == 10 and default_n_cycles("AuboReach-v0") == 10
    assert default_n_cycles("FetchPush-v4") == 50
    with pytest.raises(ValueError, match="n_cycles=0 must be >= 1"):
        EpochSchedule(n_cycles=0)
    with pytest.raises(ValueError, match="consecutive=0"):
        first_epoch_reaching([1.0], 0.5, 0)


def ddpg(n_envs, algo=BaselinesDDPG, **kwargs):
    env = VecNormalize(make_vec_env("FetchReach-v4", n_envs=n_envs, seed=0), **BASELINES_NORMALIZE)
    hyperparams = {**BASELINES_DDPG_HER, "buffer_size": 20_000, **kwargs}
    return algo("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, seed=0, **hyperparams)


def test_off_policy_epochs_count_steps_over_all_envs_and_test_with_normalised_obs():
    model = ddpg(n_envs=2, batch_size=32)
    eval_env = make_vec_env("FetchReach-v4", n_envs=1, seed=1)
    schedule = EpochSchedule(n_epochs=2, n_cycles=3, episodes_per_cycle=2, n_batches=4, n_test_episodes=3)
    history = train_epochs(model, eval_env, schedule)
    per_epoch = 3 * 2 * 50 * 2  # cycles x episodes x T x envs
    assert [r.env_steps for r in history] == [per_epoch, 2 * per_epoch]
    assert [r.episodes for r in history] == [per_epoch // 50, 2 * per_epoch // 50]
    assert model._n_updates == 2 * 3 * 4  # n_batches gradient steps per cycle
    assert model.train_freq.frequency == 100 and model.gradient_steps == 4
    for record in history:
        assert record.success_rate in {0.0, 1 / 3, 2 / 3, 1.0}  # 3 test episodes
        assert -50.0 <= record.test_reward <= 0.0 and record.test_q_mean is not None
    assert history[1].wall_time > history[0].wall_time > 0
    assert model.get_vec_normalize_env().obs_rms["observation"].count > per_epoch  # stats from training only


def test_epochs_leave_no_logger_folders_and_still_report_the_train_q(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3's default logger makes one folder per learn()
    model = ddpg(n_envs=1, batch_size=32)
    schedule = EpochSchedule(n_epochs=3, n_cycles=1, n_batches=2, n_test_episodes=1)
    history = train_epochs(model, make_vec_env("FetchReach-v4", n_envs=1, seed=1), schedule)
    assert list(tmp_path.glob("SB3-*")) == []
    assert all(record.train_q_mean is not None for record in history)
    model.learn(100)  # the silent logger stays on for the model's own learn()
    assert list(tmp_path.glob("SB3-*")) == []


def test_stop_ends_training_early():
    model = ddpg(n_envs=1, batch_size=32)
    history = train_epochs(
        model,
        make_vec_env("FetchReach-v4", n_envs=1, seed=1),
        EpochSchedule(n_epochs=5, n_cycles=1, n_batches=1, n_test_episodes=1),
        stop=lambda h: len(h) == 2,
    )
    assert len(history) == 2 and history[-1].env_steps == 2 * 100


def test_separate_learning_rates_survive_training():
    model = ddpg(n_envs=1, batch_size=32, actor_learning_rate=0.003, critic_learning_rate=0.0004)
    train_epochs(
        model,
        make_vec_env("FetchReach-v4", n_envs=1, seed=1),
        EpochSchedule(n_epochs=1, n_cycles=1, n_batches=2, n_test_episodes=1),
    )
    assert [g["lr"] for g in model.actor.optimizer.param_groups] == [0.003]
    assert [g["lr"] for g in model.critic.optimizer.param_groups] == [0.0004]
    assert model.random_eps == 0.3 and model.action_noise._sigma.tolist() == [0.2] * 4 and model.tau == 0.05


def test_baselines_ddpg_is_aacher_with_one_actor_one_critic_and_the_baselines_terms():
    # Without baselines' action penalty and clipped target (SB3's DDPG has neither) DDPG+HER never learned FetchPush.
    schedule = EpochSchedule(n_epochs=1, n_cycles=1, n_batches=3, n_test_episodes=1)
    baselines = ddpg(n_envs=1, batch_size=32)  # each model is built and trained in turn: both reseed the global RNGs
    train_epochs(baselines, make_vec_env("FetchReach-v4", n_envs=1, seed=1), schedule)
    aacher = ddpg(n_envs=1, algo=AACHER, batch_size=32, n_actors=1, n_critics=1, action_l2=1.0, clip_return=True)
    train_epochs(aacher, make_vec_env("FetchReach-v4", n_envs=1, seed=1), schedule)
    assert (baselines.n_actors, baselines.n_critics, baselines.action_l2, baselines.clip_return) == (1, 1, 1.0, True)
    for a, b in zip(baselines.policy.state_dict().values(), aacher.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)
    with pytest.raises(ValueError, match="BaselinesDDPG has one actor and one critic, got n_critics=2; use AACHER"):
        ddpg(n_envs=1, n_critics=2)


def test_on_policy_epochs_are_a_number_of_env_steps():
    model = PPO(
        "MultiInputPolicy", make_vec_env("FetchReach-v4", n_envs=2, seed=0), n_steps=64, batch_size=64, n_epochs=1, seed=0
    )
    history = train_epochs(
        model,
        make_vec_env("FetchReach-v4", n_envs=1, seed=1),
        EpochSchedule(n_epochs=2, steps_per_epoch=256, n_test_episodes=2),
    )
    assert [r.env_steps for r in history] == [256, 512]  # 2 rollouts of 64 x 2 envs each
    assert all(r.test_q_mean is None for r in history)


def same(a, b) -> bool:
    """Exact equality of nested dicts and lists of tensors and numbers."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, th.Tensor):
        return isinstance(b, th.Tensor) and th.equal(a, b)
    return a == b


def test_a_checkpointed_run_resumes_after_its_last_saved_epoch(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")  # a save deletes only its own earlier files
    schedule = EpochSchedule(n_epochs=3, n_cycles=1, n_batches=2, n_test_episodes=1)
    first, first_test_env = ddpg(n_envs=1, batch_size=32), make_vec_env("FetchReach-v4", n_envs=1, seed=1)
    # The run is "killed" after its second epoch: stop there.
    saved = train_epochs(
        first,
        first_test_env,
        schedule,
        stop=lambda h: len(h) == 2,
        checkpoint=folder,
        checkpoint_interval=0,
    )
    assert sorted(p.name for p in folder.iterdir()) == [
        "normalize-2.pkl",
        "notes.txt",
        "parameters-2.pt",
        "replay_buffer-2.pkl",
        "state.json",
    ]  # epoch 1's files were replaced

    restored = ddpg(n_envs=1, batch_size=32)  # a new process builds the same model and test env afresh...
    restored_test_env, unrestored_test_env = (make_vec_env("FetchReach-v4", n_envs=1, seed=1) for _ in range(2))
    assert load_checkpoint(folder, restored, asdict(schedule), restored_test_env) == [r.to_dict() for r in saved]
    # ...whose next test episode is the one the killed run would have drawn (a fresh env's is another)
    next_goal = first_test_env.reset()["desired_goal"]
    assert np.array_equal(restored_test_env.reset()["desired_goal"], next_goal)
    assert not np.array_equal(unrestored_test_env.reset()["desired_goal"], next_goal)
    assert same(first.get_parameters(), restored.get_parameters())  # weights and optimiser states, moments included
    assert (restored.num_timesteps, restored._n_updates) == (first.num_timesteps, first._n_updates) == (200, 4)
    assert restored.replay_buffer.pos == first.replay_buffer.pos == 200
    for name in ("actions", "ep_start", "ep_length"):
        assert np.array_equal(getattr(restored.replay_buffer, name), getattr(first.replay_buffer, name))
    for key, rows in first.replay_buffer.next_observations.items():
        assert np.array_equal(restored.replay_buffer.next_observations[key], rows)  # all 20,000 rows, zeros after 200
    full_bytes = sum(rows.nbytes for rows in first.replay_buffer.observations.values())
    assert (folder / "replay_buffer-2.pkl").stat().st_size < 0.05 * full_bytes  # only the 200 filled rows are saved
    stats, restored_stats = first.get_vec_normalize_env().obs_rms, restored.get_vec_normalize_env().obs_rms
    assert np.array_equal(stats["observation"].mean, restored_stats["observation"].mean)

    resumed = ddpg(n_envs=1, batch_size=32)  # ...and trains it on from epoch 3
    history = train_epochs(resumed, make_vec_env("FetchReach-v4", n_envs=1, seed=1), schedule, checkpoint=folder)
    assert [r.to_dict() for r in history[:2]] == [r.to_dict() for r in saved]
    assert [r.env_steps for r in history] == [100, 200, 300] and resumed._n_updates == 3 * 2
    assert history[2].wall_time > history[1].wall_time
    with pytest.raises(ValueError, match="saved under the schedule .*n_epochs': 3.*Delete that folder"):
        train_epochs(
            ddpg(n_envs=1, batch_size=32),
            make_vec_env("FetchReach-v4", n_envs=1, seed=1),
            EpochSchedule(n_epochs=3, n_cycles=2, n_batches=2, n_test_episodes=1),
            checkpoint=folder,
        )


def test_sb3s_whole_buffer_pickle_loads_and_a_corrupt_checkpoint_is_refused_naming_its_folder(tmp_path):
    folder = tmp_path / "run"
    schedule = EpochSchedule(n_epochs=1, n_cycles=1, n_batches=1, n_test_episodes=1)
    model = ddpg(n_envs=1, batch_size=32)
    train_epochs(model, make_vec_env("FetchReach-v4", n_envs=1, seed=1), schedule, checkpoint=folder, checkpoint_interval=0)
    model.save_replay_buffer(folder / "replay_buffer-1.pkl")  # SB3's own pickle of the whole buffer loads too
    restored = ddpg(n_envs=1, batch_size=32)
    load_checkpoint(folder, restored, asdict(schedule))
    assert np.array_equal(restored.replay_buffer.actions, model.replay_buffer.actions) and restored.replay_buffer.pos == 100
    (folder / "replay_buffer-1.pkl").write_bytes(b"torn")
    with pytest.raises(ValueError, match=f"cannot resume from the checkpoint {folder}: .*Delete that folder"):
        load_checkpoint(folder, ddpg(n_envs=1, batch_size=32), asdict(schedule))
    assert load_checkpoint(tmp_path / "none", ddpg(n_envs=1, batch_size=32), asdict(schedule)) == []


def test_a_checkpoint_restores_sacs_entropy_coefficient_which_sb3_keeps_outside_the_state_dicts(tmp_path):
    folder = tmp_path / "run"
    schedule = EpochSchedule(n_epochs=1, n_cycles=1, n_batches=5, n_test_episodes=1)

    def sac() -> SAC:
        return SAC(
            "MultiInputPolicy",
            make_vec_env("FetchReach-v4", n_envs=1, seed=0),
            replay_buffer_class=HerReplayBuffer,
            buffer_size=1_000,
            batch_size=32,
            learning_starts=0,
            seed=0,
        )

    first = sac()
    train_epochs(first, make_vec_env("FetchReach-v4", n_envs=1, seed=1), schedule, checkpoint=folder, checkpoint_interval=0)
    assert first.log_ent_coef.item() != 0.0  # trained away from SAC's initial ent_coef of 1
    restored = sac()
    load_checkpoint(folder, restored, asdict(schedule))
    assert th.equal(restored.log_ent_coef, first.log_ent_coef)
    assert restored.ent_coef_optimizer.param_groups[0]["params"][0] is restored.log_ent_coef  # still the one it trains
