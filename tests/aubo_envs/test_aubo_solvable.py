"""The tasks are solvable (scripted controllers succeed) and not trivial (random actions rarely do); the robot seam."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import aubo_envs  # noqa: E402, F401  (registers the ids)
from aubo_envs.kinematics import JOINT_NAMES  # noqa: E402
from aubo_envs.robot import JointState  # noqa: E402
from aubo_envs.scripted import door_action, reach_action  # noqa: E402

N_EPISODES = 30


def final_success_rate(env: gym.Env, policy, n_episodes: int = N_EPISODES) -> float:
    """Share of episodes that end in success (the last step's ``is_success``, as HER papers report)."""
    successes = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=episode)
        env.action_space.seed(episode)
        truncated = False
        while not truncated:
            obs, _, _, truncated, info = env.step(policy(obs))
        successes.append(info["is_success"])
    return float(np.mean(successes))


@pytest.mark.parametrize(
    ("env_id", "action_mode"), [("AuboReach-v0", "delta"), ("AuboReachFixed-v0", "absolute"), ("AuboReachDense-v0", "delta")]
)
def test_oracle_reaches_the_goal(env_id, action_mode):
    env = gym.make(env_id)
    assert final_success_rate(env, lambda obs: reach_action(obs, action_mode=action_mode)) >= 0.9


def test_oracle_reaches_fixed_goal_with_delta_actions_and_random_goals_with_absolute_ones():
    delta = gym.make("AuboReach-v0", goal="fixed")
    assert final_success_rate(delta, lambda obs: reach_action(obs, action_mode="delta"), n_episodes=1) == 1.0
    absolute = gym.make("AuboReach-v0", action_mode="absolute")
    assert final_success_rate(absolute, lambda obs: reach_action(obs, action_mode="absolute")) >= 0.9


def test_scripted_controller_opens_the_door_to_the_goal():
    env = gym.make("DoorOpening-v0")
    assert final_success_rate(env, door_action) >= 0.9


def test_door_opens_by_contact_only():
    env = gym.make("DoorOpening-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(50):  # pull back, away from the door: nothing touches it
        obs, *_ = env.step(np.array([-1.0, 0.0, 0.0], dtype=np.float32))
    assert obs["achieved_goal"][0] == pytest.approx(0.0, abs=1e-6)
    obs, _ = env.reset(seed=0)
    data = env.unwrapped.backend.data
    door_geoms = {env.unwrapped.model.geom(name).id for name in ("door_panel", "handle_standoff", "handle_lever")}
    touched = False
    for _ in range(50):
        obs, *_ = env.step(door_action(obs))
        touched |= any({c.geom1, c.geom2} & door_geoms for c in data.contact[: data.ncon])
    assert touched and obs["achieved_goal"][0] > 0.2


def test_door_stays_where_it_was_pushed():
    # The hinge's damping and friction stop the door once the push ends: success is a state that can be held.
    env = gym.make("DoorOpening-v0")
    obs, _ = env.reset(seed=4)
    for _ in range(30):
        obs, *_ = env.step(door_action(obs))
    reached = obs["achieved_goal"][0]
    for _ in range(20):
        obs, *_ = env.step(np.array([-1.0, 0.0, 0.0], dtype=np.float32))
    assert obs["achieved_goal"][0] == pytest.approx(reached, abs=0.02)


@pytest.mark.parametrize("env_id", ["AuboReach-v0", "AuboReachFixed-v0", "DoorOpening-v0"])
def test_random_actions_rarely_succeed(env_id):
    env = gym.make(env_id)
    assert final_success_rate(env, lambda obs: env.action_space.sample()) <= 0.1


class TeleportBackend:
    """A stand-in for MoveIt with the motors off (the authors' simulated AuboReach): every target is reached at once."""

    joint_names = JOINT_NAMES
    control_period = 0.05

    def __init__(self) -> None:
        self.commands: list[np.ndarray] = []

    def reset(self, positions: np.ndarray) -> JointState:
        return JointState(np.array(positions, dtype=np.float64), np.zeros(6))

    def command(self, targets: np.ndarray) -> JointState:
        self.commands.append(np.array(targets))
        return JointState(np.array(targets, dtype=np.float64), np.zeros(6))

    def close(self) -> None:
        self.closed = True


def test_task_runs_unchanged_on_another_backend():
    backend = TeleportBackend()
    env = gym.make("AuboReachFixed-v0", backend=backend, render_mode="rgb_array", width=64, height=64)
    obs, _ = env.reset(seed=0)
    obs, reward, _, _, info = env.step(reach_action(obs, action_mode="absolute"))
    # One absolute command puts a teleporting arm on the goal, wrists held at zero.
    np.testing.assert_allclose(backend.commands[-1], np.concatenate([obs["desired_goal"], np.zeros(2)]), atol=1e-6)
    assert info["is_success"] == 1.0 and reward == 0.0
    assert env.render().std() > 10  # drawn from the model posed at the reported joints
    env.close()
    assert backend.closed  # env.close() closes the backend
