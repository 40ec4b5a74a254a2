"""The gymnasium API of every registered Aubo id: checker, registration, determinism, pickling, rewards, rendering."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import pickle  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import aubo_envs  # noqa: E402
from aubo_envs.reach import FIXED_GOAL, AuboReachEnv  # noqa: E402

ALL_IDS = list(aubo_envs.ENV_IDS)
REACH_IDS = [env_id for env_id in ALL_IDS if env_id.startswith("AuboReach")]


def rollout(env: gym.Env, seed: int, n_steps: int) -> list[tuple]:
    """Seeded random actions; returns (obs, reward, terminated, truncated, info) per step."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return [env.step(env.action_space.sample()) for _ in range(n_steps)]


@pytest.mark.filterwarnings("ignore:.*Box observation space m.* value is .*infinity")
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_env_checker_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_registration_spaces_and_time_limit(env_id):
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == 50
    assert isinstance(env.unwrapped, aubo_envs.AuboReachEnv | aubo_envs.DoorOpeningEnv)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert env.observation_space.contains(obs)
    steps = rollout(env, seed=0, n_steps=50)
    assert [truncated for *_, truncated, _ in steps] == [False] * 49 + [True]
    assert not any(terminated for _, _, terminated, _, _ in steps)
    assert all(info["is_success"] in (0.0, 1.0) for *_, info in steps)
    assert env.unwrapped.dt == pytest.approx(0.05)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_seeded_resets_and_rollouts_are_deterministic(env_id):
    first, second = gym.make(env_id), gym.make(env_id)
    for a, b in zip(rollout(first, seed=7, n_steps=10), rollout(second, seed=7, n_steps=10)):
        for key in a[0]:
            np.testing.assert_array_equal(a[0][key], b[0][key])
        assert a[1:4] == b[1:4]
    if not env_id.startswith("AuboReachFixed"):  # the fixed variant has nothing random to draw
        other, _ = first.reset(seed=8)
        again, _ = second.reset(seed=7)
        assert not np.array_equal(other["observation"], again["observation"])


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_unpickled_env_continues_identically(env_id):
    env = gym.make(env_id)
    rollout(env, seed=3, n_steps=7)  # mid-episode, arm moving
    clone = pickle.loads(pickle.dumps(env))
    actions = np.random.default_rng(0).uniform(-1, 1, size=(15, env.action_space.shape[0])).astype(np.float32)
    for action in actions:
        a, b = env.step(action), clone.step(action)
        for key in a[0]:
            np.testing.assert_array_equal(a[0][key], b[0][key])
        assert a[1:4] == b[1:4]
    # The random generator travelled too: the next episodes draw the same goals.
    np.testing.assert_array_equal(env.reset()[0]["desired_goal"], clone.reset()[0]["desired_goal"])


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_batched_compute_reward_matches_step(env_id):
    env = gym.make(env_id)
    steps = rollout(env, seed=1, n_steps=50)
    achieved = np.stack([obs["achieved_goal"] for obs, *_ in steps])
    desired = np.stack([obs["desired_goal"] for obs, *_ in steps])
    rewards = np.array([reward for _, reward, *_ in steps])
    infos = np.array([info for *_, info in steps])  # SB3's HER passes an array of info dicts
    batched = env.unwrapped.compute_reward(achieved, desired, infos)
    assert batched.shape == (50,)
    np.testing.assert_array_equal(batched, rewards)
    # HER also asks for single pairs and for relabelled goals: the goal reached is worth the best reward.
    assert env.unwrapped.compute_reward(achieved[-1], desired[-1], steps[-1][-1]) == rewards[-1]
    assert np.all(env.unwrapped.compute_reward(achieved, achieved, infos) == 0.0)
    assert env.unwrapped.compute_terminated(achieved, desired, infos).shape == (50,)


@pytest.mark.parametrize("env_id", REACH_IDS)
def test_reach_rewards_follow_the_joint_distance(env_id):
    env = gym.make(env_id).unwrapped
    goal = np.zeros((3, 4))
    achieved = np.array([[0.05, 0.0, 0.0, 0.0], [0.06, 0.06, 0.06, 0.0], [1.0, 0.0, 0.0, 0.0]])
    distance = np.linalg.norm(achieved, axis=1)  # 0.05, 0.104, 1.0
    expected = -distance if env.reward_type == "dense" else np.array([0.0, -1.0, -1.0])
    np.testing.assert_allclose(env.compute_reward(achieved, goal, None), expected)


def test_door_rewards_follow_the_angle_error():
    sparse = gym.make("DoorOpening-v0").unwrapped
    dense = gym.make("DoorOpeningDense-v0").unwrapped
    achieved, desired = np.array([[0.5], [0.56], [0.2]]), np.full((3, 1), 0.52)
    np.testing.assert_allclose(sparse.compute_reward(achieved, desired, None), [0.0, 0.0, -1.0])
    np.testing.assert_allclose(dense.compute_reward(achieved, desired, None), [-0.02, -0.04, -0.32])


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_render_rgb_array_without_a_display(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    assert image.std() > 10  # a scene, not a blank buffer
    env.step(np.ones(env.action_space.shape, dtype=np.float32))
    for _ in range(5):
        env.step(np.ones(env.action_space.shape, dtype=np.float32))
    assert np.abs(env.render().astype(int) - image.astype(int)).max() > 50  # the arm moved in the picture
    env.close()


def test_fixed_variant_starts_upright_and_aims_for_the_dissertation_goal():
    obs, _ = gym.make("AuboReachFixed-v0").reset(seed=5)
    np.testing.assert_allclose(obs["achieved_goal"], np.zeros(4), atol=1e-9)
    np.testing.assert_array_equal(obs["desired_goal"], FIXED_GOAL)


def test_random_variant_draws_floor_clear_configurations_within_the_limits():
    env = gym.make("AuboReach-v0").unwrapped
    starts, goals = [], []
    for seed in range(30):
        obs, _ = env.reset(seed=seed)
        starts.append(obs["achieved_goal"])
        goals.append(obs["desired_goal"])
        for configuration in (obs["achieved_goal"], obs["desired_goal"]):
            assert np.all(np.abs(configuration) <= 1.7)
            assert env.kinematics.lowest_point(np.concatenate([configuration, np.zeros(2)])) >= 0.02
    assert np.std(goals, axis=0).min() > 0.5 and np.std(starts, axis=0).min() > 0.5  # spread over the range


def test_delta_and_absolute_actions_set_the_joint_targets():
    delta = gym.make("AuboReach-v0", goal="fixed").unwrapped
    delta.reset(seed=0)
    delta.step(np.array([1.0, -1.0, 0.5, 0.0], dtype=np.float32))
    np.testing.assert_allclose(delta.joint_targets, [0.1, -0.1, 0.05, 0.0])
    delta.step(np.array([5.0, 0.0, 0.0, 0.0], dtype=np.float32))  # clipped to 1
    np.testing.assert_allclose(delta.joint_targets, [0.2, -0.1, 0.05, 0.0])
    absolute = gym.make("AuboReachFixed-v0").unwrapped
    absolute.reset(seed=0)
    absolute.step(np.array([0.5, -0.5, 1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(absolute.joint_targets, [0.85, -0.85, 1.7, 0.0])


def test_wrists_are_held_during_reach():
    env = gym.make("AuboReach-v0").unwrapped
    env.reset(seed=2)
    for _ in range(20):
        env.step(np.ones(4, dtype=np.float32))
    assert np.abs(env.joint_state.positions[4:]).max() < 0.01


def test_make_passes_constructor_arguments():
    env = gym.make("AuboReach-v0", goal="fixed", action_mode="absolute", reward_type="dense", joint_step=0.05)
    assert (env.unwrapped.goal_mode, env.unwrapped.action_mode, env.unwrapped.reward_type) == ("fixed", "absolute", "dense")
    door = gym.make("DoorOpening-v0", target_range=(0.4, 0.4), angle_tolerance=0.1)
    assert door.reset(seed=0)[0]["desired_goal"][0] == pytest.approx(0.4)


def test_reset_options_set_start_and_goal():
    env = gym.make("AuboReach-v0")
    obs, _ = env.reset(seed=0, options={"start": [0.1, 0.2, 0.3, 0.4], "goal": [0.0, 0.5, 0.5, 0.0]})
    np.testing.assert_allclose(obs["achieved_goal"], [0.1, 0.2, 0.3, 0.4], atol=1e-9)
    np.testing.assert_array_equal(obs["desired_goal"], [0.0, 0.5, 0.5, 0.0])
    door, _ = gym.make("DoorOpening-v0").reset(seed=0, options={"target_angle": 0.8})
    assert door["desired_goal"][0] == 0.8 and door["achieved_goal"][0] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"goal": "moving"}, "goal='moving' must be 'random' or 'fixed'"),
        ({"action_mode": "velocity"}, "action_mode='velocity' must be 'delta' or 'absolute'"),
        ({"reward_type": "shaped"}, "reward_type='shaped' must be 'sparse' or 'dense'"),
        ({"joint_step": 0.0}, "joint_step=0.0 must be a positive"),
        ({"distance_threshold": -1.0}, "distance_threshold=-1.0 must be a positive"),
        ({"render_mode": "human"}, "render_mode='human' is not supported"),
        ({"camera": "nowhere"}, "camera='nowhere' is not a camera"),
        ({"width": 4000}, "exceed the model's offscreen buffer"),
    ],
)
def test_reach_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", "\\(").replace(")", "\\)")):
        AuboReachEnv(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"reward_type": "shaped"}, "reward_type='shaped' must be 'sparse' or 'dense'"),
        ({"angle_tolerance": 0.0}, "angle_tolerance=0.0 must be a positive"),
        ({"target_range": (0.5, 2.0)}, "target_range=(0.5, 2.0) must be (low, high)"),
        ({"max_tip_step": -0.1}, "max_tip_step=-0.1 must be a positive"),
    ],
)
def test_door_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", "\\(").replace(")", "\\)")):
        aubo_envs.DoorOpeningEnv(**kwargs)


def test_bad_reset_options_and_actions_are_rejected():
    env = gym.make("AuboReach-v0").unwrapped
    with pytest.raises(ValueError, match="'speed'"):
        env.reset(options={"speed": 1})
    with pytest.raises(ValueError, match="within \\+-1.7 rad"):
        env.reset(options={"goal": [3.0, 0.0, 0.0, 0.0]})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape \\(4,\\)"):
        env.step(np.zeros(3))
    door = gym.make("DoorOpening-v0").unwrapped
    with pytest.raises(ValueError, match="target_angle"):
        door.reset(options={"target_angle": 1.5})


def test_importing_twice_registers_once():
    import importlib

    before = {env_id: gym.spec(env_id) for env_id in ALL_IDS}
    importlib.reload(aubo_envs)
    assert all(gym.spec(env_id) is before[env_id] for env_id in ALL_IDS)
