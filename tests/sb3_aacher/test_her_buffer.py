"""FastHerReplayBuffer: SB3's HER sampling distribution and batches, episode boundaries, persistence, drop-in training.

Transitions are identified by their next observation (random actions make it unique), goals by the next achieved goal
they were copied from, so each sampled row can be traced back to its env, episode and step.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from sb3_contrib import TQC
from stable_baselines3 import DDPG, SAC, TD3, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_aacher import AACHER, FastHerReplayBuffer
from sb3_aacher.common.checkpoint import load_checkpoint, save_checkpoint
from sb3_aacher.common.normalize import GoalVecNormalize

ENV_ID = "FetchReach-v4"
HORIZON = 50
BATCH = 256


def collect(venv, n_steps: int, seed: int = 0) -> tuple[list[tuple], list[tuple]]:
    """Random-action transitions stored as SB3's off-policy loop stores them, and each one's ``(env, episode, step)``."""
    rng = np.random.default_rng(seed)
    venv.seed(seed)
    obs = venv.reset()
    episode, step = np.zeros(venv.num_envs, int), np.zeros(venv.num_envs, int)
    transitions, labels = [], []
    for _ in range(n_steps):
        action = rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)
        new_obs, reward, dones, infos = venv.step(action)
        next_obs = copy.deepcopy(new_obs)
        for i in np.flatnonzero(dones):
            for key in next_obs:
                next_obs[key][i] = infos[i]["terminal_observation"][key]
        transitions.append((obs, next_obs, action, reward, dones, infos))
        labels.append(tuple((i, episode[i], step[i]) for i in range(venv.num_envs)))
        step += 1
        episode[dones], step[dones] = episode[dones] + 1, 0
        obs = new_obs
    return transitions, labels


def fill(buffers, transitions) -> None:
    for transition in transitions:
        for buffer in buffers:
            buffer.add(*transition)


def tables(transitions, labels) -> tuple[dict, dict, dict]:
    """Next observation -> (env, episode, step); next achieved goal -> (env, episode, step); episode -> length."""
    by_next_obs, by_next_goal, lengths = {}, {}, {}
    for (_, next_obs, *_), label in zip(transitions, labels):
        for i, (env, episode, step) in enumerate(label):
            by_next_obs[next_obs["observation"][i].tobytes()] = (env, episode, step)
            by_next_goal[next_obs["achieved_goal"][i].tobytes()] = (env, episode, step)
            lengths[env, episode] = max(lengths.get((env, episode), 0), step + 1)
    n = len(transitions) * len(labels[0])
    assert len(by_next_obs) == n and len(by_next_goal) == n, "the keys must identify transitions uniquely"
    return by_next_obs, by_next_goal, lengths


def trace(batch, by_next_obs, by_next_goal) -> tuple[np.ndarray, np.ndarray]:
    """Each row's (env, episode, step), and the (env, episode, step) its desired goal was achieved at (-1: not one)."""
    rows = np.array([by_next_obs[row.tobytes()] for row in batch.next_observations["observation"].numpy()])
    goals = np.array([by_next_goal.get(g.tobytes(), (-1, -1, -1)) for g in batch.observations["desired_goal"].numpy()])
    return rows, goals


def make(cls, venv, size: int = 10**5, **kwargs):
    return cls(size, venv.observation_space, venv.action_space, env=venv, n_envs=venv.num_envs, device="cpu", **kwargs)


@pytest.fixture(scope="module")
def venv():
    return make_vec_env(ENV_ID, n_envs=2, seed=0)


@pytest.fixture(scope="module")
def data(venv):
    # 16 full episodes per env, then 7 steps of episodes still in progress (never sampled)
    return collect(venv, 16 * HORIZON + 7)


@pytest.fixture(scope="module")
def normalizer(venv, data):
    normalize = GoalVecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0)
    for key in normalize.norm_obs_keys:
        normalize.obs_rms[key].update(np.concatenate([obs[key] for obs, *_ in data[0]]))
    return normalize


@pytest.fixture(scope="module")
def plain_normalizer(venv, data):
    """SB3's own VecNormalize, on a subset of the keys and with reward scaling."""
    normalize = VecNormalize(
        venv, norm_obs=True, norm_reward=True, clip_obs=5.0, norm_obs_keys=["observation", "desired_goal"]
    )
    for key in normalize.norm_obs_keys:
        normalize.obs_rms[key].update(np.concatenate([obs[key] for obs, *_ in data[0]]))
    normalize.ret_rms.update(np.array([1.0, 4.0, 9.0]))
    return normalize


@pytest.fixture(scope="module")
def authors_normalizer(venv, data):
    """GoalVecNormalize with baselines' raw clip and standard-deviation floor."""
    normalize = GoalVecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0, raw_clip_obs=0.5, std_eps=0.01)
    for key in normalize.norm_obs_keys:
        normalize.obs_rms[key].update(np.concatenate([obs[key] for obs, *_ in data[0]]))
    return normalize


def batches(buffer, n: int, env=None, seed: int = 0) -> list:
    np.random.seed(seed)
    return [buffer.sample(BATCH, env=env) for _ in range(n)]


def test_unknown_strategy_and_negative_n_sampled_goal_are_refused(venv):
    with pytest.raises(ValueError, match="'futur'"):
        make(FastHerReplayBuffer, venv, 100, goal_selection_strategy="futur")
    with pytest.raises(ValueError, match="-1"):
        make(FastHerReplayBuffer, venv, 100, n_sampled_goal=-1)


@pytest.mark.parametrize("copy_info_dict", [False, True])
def test_built_as_sb3s_buffer_but_without_a_dict_per_slot_unless_infos_are_stored(venv, copy_info_dict):
    ours = make(FastHerReplayBuffer, venv, copy_info_dict=copy_info_dict)
    sb3 = make(HerReplayBuffer, venv, copy_info_dict=copy_info_dict)
    assert set(vars(ours)) == set(vars(sb3)) | {"_valid", "_reward_source", "_reward_fn"}
    for name, theirs in vars(sb3).items():
        mine = getattr(ours, name)
        if name == "infos":
            assert mine.shape == ((sb3.buffer_size if copy_info_dict else 0), venv.num_envs) and mine.dtype == object
        elif isinstance(theirs, dict) and all(isinstance(v, np.ndarray) for v in theirs.values()):
            assert mine.keys() == theirs.keys() and all(np.array_equal(mine[k], theirs[k]) for k in theirs)
        elif isinstance(theirs, np.ndarray):
            assert mine.dtype == theirs.dtype and np.array_equal(mine, theirs), name
        else:
            assert mine == theirs, name


@pytest.mark.parametrize(
    "strategy, kwargs", [("future", {}), ("final", {}), ("episode", {}), ("future", dict(copy_info_dict=True))]
)
def test_batches_equal_sb3s_under_the_same_seed(
    venv, data, normalizer, plain_normalizer, authors_normalizer, strategy, kwargs
):
    ours, sb3 = (
        make(FastHerReplayBuffer, venv, goal_selection_strategy=strategy, **kwargs),
        make(HerReplayBuffer, venv, goal_selection_strategy=strategy, **kwargs),
    )
    fill([ours, sb3], data[0])
    for env in (None, normalizer, plain_normalizer, authors_normalizer):
        for a, b in zip(batches(ours, 3, env), batches(sb3, 3, env)):
            assert list(a.observations) == list(b.observations)
            pairs = [(a.actions, b.actions), (a.rewards, b.rewards), (a.dones, b.dones)]
            pairs += [(a.observations[k], b.observations[k]) for k in b.observations]
            pairs += [(a.next_observations[k], b.next_observations[k]) for k in b.next_observations]
            for x, y in pairs:
                assert x.dtype == y.dtype and x.shape == y.shape
                th.testing.assert_close(x, y, rtol=0, atol=0)


@pytest.mark.parametrize("k", [0, 1, 4])
def test_relabelled_share_is_k_over_k_plus_1(venv, data, k):
    buffer = make(FastHerReplayBuffer, venv, n_sampled_goal=k)
    fill([buffer], data[0])
    by_next_obs, _, _ = tables(*data)
    goal_of = {
        by_next_obs[next_obs["observation"][i].tobytes()]: obs["desired_goal"][i]
        for obs, next_obs, *_ in data[0]
        for i in range(2)
    }
    relabelled = []
    for batch in batches(buffer, 40):
        rows, _ = trace(batch, by_next_obs, {})
        stored = np.array([goal_of[tuple(row)] for row in rows])
        relabelled.append((batch.observations["desired_goal"].numpy() != stored).any(axis=1))
    relabelled = np.concatenate(relabelled)
    p, n = k / (k + 1), len(relabelled)
    assert abs(relabelled.mean() - p) <= 4 * np.sqrt(p * (1 - p) / n) + 1 / BATCH  # + SB3's int() rounding per batch
    # SB3's order: the real transitions first, then the relabelled ones
    assert not relabelled.reshape(-1, BATCH)[:, : BATCH - int(p * BATCH)].any()


def test_future_goals_come_from_the_same_episode_at_the_same_or_a_later_step(venv, data):
    buffer = make(FastHerReplayBuffer, venv)
    fill([buffer], data[0])
    by_next_obs, by_next_goal, lengths = tables(*data)
    rows, goals = map(np.concatenate, zip(*(trace(b, by_next_obs, by_next_goal) for b in batches(buffer, 40))))
    virtual = np.tile(np.arange(BATCH) >= BATCH - int(0.8 * BATCH), len(rows) // BATCH)
    rows, goals = rows[virtual], goals[virtual]
    np.testing.assert_array_equal(goals[:, :2], rows[:, :2])  # same env, same episode
    assert (goals[:, 2] >= rows[:, 2]).all()
    assert (goals[:, 2] == rows[:, 2]).any()  # inclusive, as SB3
    # Uniform over steps t..T-1: the midpoint-scaled offset has mean 1/2 (variance <= 1/12).
    remaining = np.array([lengths[env, episode] for env, episode in rows[:, :2]]) - rows[:, 2]
    u = (goals[:, 2] - rows[:, 2] + 0.5) / remaining
    assert abs(u.mean() - 0.5) <= 4 * np.sqrt(1 / 12 / len(u))


@pytest.mark.parametrize("strategy", ["final", "episode"])
def test_final_and_episode_goals(venv, data, strategy):
    buffer = make(FastHerReplayBuffer, venv, goal_selection_strategy=strategy)
    fill([buffer], data[0])
    by_next_obs, by_next_goal, lengths = tables(*data)
    rows, goals = map(np.concatenate, zip(*(trace(b, by_next_obs, by_next_goal) for b in batches(buffer, 20))))
    virtual = np.tile(np.arange(BATCH) >= BATCH - int(0.8 * BATCH), len(rows) // BATCH)
    rows, goals = rows[virtual], goals[virtual]
    np.testing.assert_array_equal(goals[:, :2], rows[:, :2])
    length = np.array([lengths[env, episode] for env, episode in rows[:, :2]])
    if strategy == "final":
        np.testing.assert_array_equal(goals[:, 2], length - 1)
    else:
        assert (goals[:, 2] < rows[:, 2]).any()  # earlier steps too
        u = (goals[:, 2] + 0.5) / length
        assert abs(u.mean() - 0.5) <= 4 * np.sqrt(1 / 12 / len(u))


def test_rewards_are_compute_reward_of_the_sampled_goals(venv, data):
    buffer = make(FastHerReplayBuffer, venv)
    fill([buffer], data[0])
    compute_reward = venv.envs[0].unwrapped.compute_reward
    for batch in batches(buffer, 5):
        expected = compute_reward(
            batch.next_observations["achieved_goal"].numpy(), batch.observations["desired_goal"].numpy(), {}
        )
        assert batch.rewards.shape == (BATCH, 1) and batch.rewards.dtype == th.float32
        np.testing.assert_array_equal(batch.rewards.numpy()[:, 0], expected)
        assert 0 < (batch.rewards == 0).sum() < BATCH  # both outcomes occur, so the check is not vacuous
        th.testing.assert_close(batch.observations["desired_goal"], batch.next_observations["desired_goal"])


def test_episode_boundaries_with_two_envs_timeouts_and_overwriting():
    # Episodes of 13 and 20 steps (TimeLimit truncations), in a buffer of 2 x 60 rows that is overwritten 3 times.
    venv = DummyVecEnv([lambda: gym.make(ENV_ID, max_episode_steps=13), lambda: gym.make(ENV_ID, max_episode_steps=20)])
    transitions, labels = collect(venv, 200, seed=1)
    buffer, sb3 = make(FastHerReplayBuffer, venv, size=120), make(HerReplayBuffer, venv, size=120)
    stored = np.full((60, 2, 3), -1)  # what each row holds now: (env, episode, step)
    for step, (transition, label) in enumerate(zip(transitions, labels)):
        fill([buffer, sb3], [transition])
        stored[step % 60] = label
        if sb3.ep_length.any():  # after every step, SB3's batch (it finds the valid transitions afresh at each call)
            th.testing.assert_close(batches(buffer, 1, seed=step)[0].rewards, batches(sb3, 1, seed=step)[0].rewards)
            a, b = batches(buffer, 1, seed=step)[0].observations, batches(sb3, 1, seed=step)[0].observations
            assert all(th.equal(a[key], b[key]) for key in a)
    assert buffer.full and buffer.timeouts.any() and not buffer.dones[buffer.timeouts == 0].any()
    by_next_obs, by_next_goal, lengths = tables(transitions, labels)
    held = {}
    for env, episode, _ in stored.reshape(-1, 3):
        held[env, episode] = held.get((env, episode), 0) + 1
    running = [labels[-1][env][1] + int(transitions[-1][4][env]) for env in range(2)]  # the episodes in progress
    whole = {key for key, count in held.items() if count == lengths[key] and key[1] < running[key[0]]}
    rows, goals = map(np.concatenate, zip(*(trace(b, by_next_obs, by_next_goal) for b in batches(buffer, 20))))
    sampled = {(env, episode) for env, episode, _ in rows}
    assert sampled == whole  # complete episodes only, from both envs, none partly overwritten or still running
    assert {env for env, _ in sampled} == {0, 1}
    virtual = np.tile(np.arange(BATCH) >= BATCH - int(0.8 * BATCH), len(rows) // BATCH)
    np.testing.assert_array_equal(goals[virtual, :2], rows[virtual, :2])
    assert (goals[virtual, 2] >= rows[virtual, 2]).all()
    # handle_timeout_termination: a truncation is not terminal
    assert all(float(b.dones.max()) == 0.0 for b in batches(buffer, 3))


def test_goal_vec_normalize_is_applied_as_sb3s_buffer_applies_it(venv, data, normalizer):
    buffer = make(FastHerReplayBuffer, venv)
    fill([buffer], data[0])
    raw, normalized = batches(buffer, 1)[0], batches(buffer, 1, env=normalizer)[0]
    rms = normalizer.obs_rms["achieved_goal"]  # GoalVecNormalize: the desired goal uses the achieved goal's statistics
    for part in ("observations", "next_observations"):
        goal = getattr(raw, part)["desired_goal"].numpy()
        expected = np.clip((goal - rms.mean) / np.sqrt(rms.var + normalizer.epsilon), -5.0, 5.0).astype(np.float32)
        assert getattr(normalized, part)["desired_goal"].dtype == th.float32
        np.testing.assert_array_equal(getattr(normalized, part)["desired_goal"].numpy(), expected)
    np.testing.assert_array_equal(raw.rewards, normalized.rewards)


def config() -> dict:
    return dict(
        replay_buffer_class=FastHerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        learning_starts=2 * HORIZON,  # 2 envs: the first episodes end at 100 timesteps
        batch_size=64,
        buffer_size=10_000,
        seed=0,
        device="cpu",
    )


def train(cls, venv, steps: int = 3 * HORIZON, **kwargs):
    model = cls("MultiInputPolicy", venv, **config(), policy_kwargs=dict(net_arch=[32, 32]), **kwargs)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(steps)
    assert isinstance(model.replay_buffer, FastHerReplayBuffer) and model._n_updates > 0
    assert any(not th.equal(a, b) for a, b in zip(before, model.policy.parameters()))
    return model


@pytest.mark.parametrize(
    "cls, kwargs",
    [(AACHER, dict(n_actors=2, n_critics=2)), (DDPG, {}), (TD3, {}), (SAC, {}), (TQC, dict(top_quantiles_to_drop_per_net=1))],
    ids=["AACHER", "DDPG", "TD3", "SAC", "TQC"],
)
def test_drop_in_training(cls, kwargs):
    venv = GoalVecNormalize(make_vec_env(ENV_ID, n_envs=2, seed=0), norm_obs=True, norm_reward=False, clip_obs=5.0)
    train(cls, venv, **kwargs)


def test_save_and_load_replay_buffer_give_identical_samples(venv, tmp_path):
    model = train(DDPG, venv, steps=4 * HORIZON)  # whole episodes: load_replay_buffer truncates nothing
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = DDPG("MultiInputPolicy", venv, **config(), policy_kwargs=dict(net_arch=[32, 32]))
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert isinstance(other.replay_buffer, FastHerReplayBuffer) and other.replay_buffer.env is other.env
    for a, b in zip(batches(model.replay_buffer, 2), batches(other.replay_buffer, 2)):
        for x, y in [(a.rewards, b.rewards), *((a.observations[k], b.observations[k]) for k in a.observations)]:
            th.testing.assert_close(x, y, rtol=0, atol=0)


def test_checkpoint_round_trip_keeps_the_buffer(venv, tmp_path):
    model = train(DDPG, venv, steps=4 * HORIZON + 10)  # an episode in progress, and not full: the trimmed path
    save_checkpoint(tmp_path, model, records=[{"epoch": 0}], schedule={"epochs": 1})
    other = DDPG("MultiInputPolicy", venv, **config(), policy_kwargs=dict(net_arch=[32, 32]))
    assert load_checkpoint(tmp_path, other, schedule={"epochs": 1}) == [{"epoch": 0}]
    loaded = other.replay_buffer
    assert isinstance(loaded, FastHerReplayBuffer) and loaded.env is other.get_env()
    np.testing.assert_array_equal(loaded.ep_length, model.replay_buffer.ep_length)
    for a, b in zip(batches(model.replay_buffer, 2), batches(loaded, 2)):
        for x, y in [(a.rewards, b.rewards), *((a.observations[k], b.observations[k]) for k in a.observations)]:
            th.testing.assert_close(x, y, rtol=0, atol=0)
    assert loaded.pos == model.replay_buffer.pos and not loaded.ep_length[loaded.pos - 5 : loaded.pos].any()
    updates = other._n_updates
    other.learn(20, reset_num_timesteps=False)  # trains on the loaded buffer, its env set again
    assert other._n_updates > updates
