"""aubo-run-policy: a saved SB3/AACHER policy on AuboReach, in simulation and over ROS 1 against aubo-sim-node.

The default run uses an analytic policy saved as a real SB3 DDPG model (its actor outputs the fixed goal, which is
the optimal absolute action); ``-m slow`` trains DDPG+HER and runs the trained model over ROS.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import itertools  # noqa: E402
import pickle  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3 import DDPG, HerReplayBuffer  # noqa: E402
from stable_baselines3.common.noise import NormalActionNoise  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import aubo_envs  # noqa: E402, F401  (registers the ids)
from aubo_envs.reach import FIXED_GOAL, JOINT_LIMIT  # noqa: E402
from aubo_envs.ros import RosUnavailableError, _rospy, load_ros  # noqa: E402
from aubo_envs.ros import testing as ros_testing  # noqa: E402
from sb3_aacher import AACHER, FastHerReplayBuffer  # noqa: E402
from sb3_aacher.run_policy import main  # noqa: E402

#: gymnasium-robotics 1.4.2 prints this notice on stderr whenever it is imported; it is not ours.
THIRD_PARTY_NOTICE = "AdroitHand"
#: rospy 1.15 calls the deprecated Condition.notifyAll.
pytestmark = pytest.mark.filterwarnings("ignore:notifyAll.. is deprecated:DeprecationWarning")
_NAMESPACES = (f"/runner{k}" for k in itertools.count())

try:
    load_ros()
    ros_testing.RosMaster.check_installed()
    ROS_MISSING = ""
except RosUnavailableError as missing:
    ROS_MISSING = f"ROS 1 tests skipped: {missing}"
needs_ros = pytest.mark.skipif(bool(ROS_MISSING), reason=ROS_MISSING)


def own_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip() and not line.startswith(THIRD_PARTY_NOTICE)]


def run(argv: list[str]) -> int:
    """main(), with argparse's exit turned into its status."""
    try:
        return main(argv)
    except SystemExit as exit_info:
        return int(exit_info.code or 0)


@pytest.fixture(scope="module")
def goal_policy(tmp_path_factory) -> Path:
    """A DDPG model for AuboReachFixed-v0 whose actor always outputs the fixed goal (tanh(bias) = goal / 1.7)."""
    model = DDPG("MultiInputPolicy", gym.make("AuboReachFixed-v0"), buffer_size=1_000, policy_kwargs={"net_arch": [16]})
    last = model.policy.actor.mu[-2]
    with th.no_grad():
        last.weight.zero_()
        last.bias.copy_(th.as_tensor(np.arctanh(FIXED_GOAL / JOINT_LIMIT)))
    path = tmp_path_factory.mktemp("policy") / "goal_policy.zip"
    model.save(path)
    return path


@pytest.fixture(scope="session")
def master():
    if ROS_MISSING:
        pytest.skip(ROS_MISSING)
    master = ros_testing.process_master()
    yield master
    ros_testing.stop_process_master()


@pytest.fixture(scope="module")
def sim_node(master):
    with ros_testing.SimNodeProcess(master=master, namespace=next(_NAMESPACES)) as node:
        yield node


def ros_args(node) -> list[str]:
    return ["--backend", "ros", "--command-topic", node.command_topic, "--state-topic", node.state_topic]


class Listener:
    """Every trajectory sent on a topic."""

    def __init__(self, topic: str) -> None:
        ros_testing.ensure_node()
        ros = load_ros()
        self.messages: list = []
        # It connects when the runner's backend starts publishing, and only the first messages could go unheard.
        self._subscriber = ros.rospy.Subscriber(topic, ros.JointTrajectoryMsg, self.messages.append, tcp_nodelay=True)

    def close(self) -> None:
        self._subscriber.unregister()


def test_a_goal_policy_reaches_the_fixed_goal_in_simulation(goal_policy, capsys):
    assert run(["--model", str(goal_policy), "--env", "AuboReachFixed-v0", "--backend", "sim", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "running TD3 from" in out  # DDPG's saved policy is a TD3 policy
    assert "episode 2/2: success 1, final joint error 0.0" in out and out.rstrip().endswith("success 2/2 (100 %)")


@needs_ros
def test_a_goal_policy_reaches_the_fixed_goal_over_ros(goal_policy, sim_node, capsys):
    argv = ["--model", str(goal_policy), *ros_args(sim_node), "--yes", "--speed-scale", "1", "--episodes", "1"]
    assert run(argv) == 0
    out = capsys.readouterr().out
    assert "episode 1/1: success 1, final joint error 0.0" in out and "success 1/1 (100 %)" in out


@needs_ros
def test_the_runner_asks_before_moving_and_a_no_moves_nothing(goal_policy, sim_node, monkeypatch, capsys):
    listener = Listener(sim_node.command_topic)
    monkeypatch.setattr("builtins.input", lambda prompt: "no")
    assert run(["--model", str(goal_policy), *ros_args(sim_node)]) == 1
    captured = capsys.readouterr()
    assert "About to move the robot on" in captured.out and "at 0.1 x the Aubo i5's velocity limits" in captured.out
    assert own_lines(captured.err) == ["aborted: nothing was moved"]
    time.sleep(0.3)
    assert listener.messages == []
    listener.close()


@needs_ros
def test_ctrl_c_sends_a_stop_and_closes_the_connection(goal_policy, sim_node, capsys, monkeypatch):
    from aubo_envs.ros.backend import RosJointBackend

    sent: list[int] = []  # the runner's step commands so far
    command = RosJointBackend.command

    def counted_command(self, targets):
        sent.append(1)
        return command(self, targets)

    monkeypatch.setattr(RosJointBackend, "command", counted_command)
    # Ctrl-C at a terminal: a shell without job control starts background jobs with SIGINT ignored, which Python keeps
    previous_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    heard: dict = {}

    def interrupt_mid_episode() -> None:
        # Listen once the runner publishes, and interrupt once this listener hears it (so that it hears the stop
        # too), or at the latest after 20 commands, early in the first of 3 episodes of 50 steps.
        deadline = time.monotonic() + 60.0
        while not sent and time.monotonic() < deadline:
            time.sleep(0.01)
        listener = heard["listener"] = Listener(sim_node.command_topic)
        while len(listener.messages) < 3 and len(sent) < 20 and time.monotonic() < deadline:
            time.sleep(0.01)
        heard["at interrupt"] = {"commands sent": len(sent), "messages heard": len(listener.messages)}
        os.kill(os.getpid(), signal.SIGINT)

    interrupter = threading.Thread(target=interrupt_mid_episode, daemon=True)
    interrupter.start()
    argv = ["--model", str(goal_policy), *ros_args(sim_node), "--yes", "--speed-scale", "0.5", "--episodes", "3"]
    try:
        status = run(argv)
    finally:
        signal.signal(signal.SIGINT, previous_handler)
    assert status == 130, (status, heard.get("at interrupt"), len(sent))
    assert own_lines(capsys.readouterr().err)[-1] == "interrupted: stop command sent, connection closed"
    interrupter.join(5.0)
    listener = heard["listener"]
    deadline = time.monotonic() + 5.0
    while listener.messages[-1].points != [] and time.monotonic() < deadline:
        time.sleep(0.01)
    assert listener.messages[-1].points == []  # the stop: an empty trajectory
    publishers = dict(load_ros().rosgraph.Master("/test").getSystemState()[0])
    assert publishers.get(sim_node.command_topic, []) == []  # the runner left the command topic
    listener.close()


def test_bad_input_gets_one_line_and_a_nonzero_exit(goal_policy, tmp_path, capsys):
    not_a_model = tmp_path / "notes.zip"
    not_a_model.write_text("not a zip")
    door_policy = tmp_path / "door.zip"
    DDPG("MultiInputPolicy", gym.make("DoorOpening-v0"), buffer_size=1_000, policy_kwargs={"net_arch": [8]}).save(door_policy)
    cases = [
        (["--model", str(tmp_path / "missing.zip")], 2, "--model .*missing.zip is not a file"),
        (["--model", str(not_a_model)], 2, "is not a Stable-Baselines3 model"),
        (["--model", str(door_policy)], 2, "the model was trained with Dict.*but AuboReachFixed-v0 has Dict"),
        (["--model", str(goal_policy), "--env", "DoorOpening-v0", "--backend", "ros"], 2, "runs only in simulation"),
        (["--model", str(goal_policy), "--env", "FetchReach-v4"], 2, "--env FetchReach-v4 is not an Aubo env"),
        (["--model", str(goal_policy), "--speed-scale", "0"], 2, r"--speed-scale=0.0 must be in \(0, 1\]"),
        (["--model", str(goal_policy), "--episodes", "0"], 2, "--episodes=0 must be >= 1"),
        (["--model", str(goal_policy), "--env-kwargs", "goal"], 2, "--env-kwargs goal must be KEY=VALUE"),
        (["--model", str(goal_policy), "--env-kwargs", "goal=moving"], 2, "goal='moving' must be 'random' or 'fixed'"),
    ]
    import re

    for argv, status, message in cases:
        assert run(argv) == status, argv
        lines = own_lines(capsys.readouterr().err)
        assert re.search(message, lines[-1]), (argv, lines)
        assert not any("Traceback" in line for line in lines)


def test_without_ros_the_ros_backend_is_one_line(goal_policy, monkeypatch, capsys):
    # rospy and rosgraph cannot be imported, as on a machine without ROS (the loader also tries the system paths).
    monkeypatch.setitem(sys.modules, "rospy", None)
    monkeypatch.setitem(sys.modules, "rosgraph", None)
    monkeypatch.setattr(_rospy, "_ROS", None)
    assert run(["--model", str(goal_policy), "--backend", "ros", "--yes"]) == 1
    (line,) = own_lines(capsys.readouterr().err)
    assert line.startswith("aubo-run-policy: error: ROS 1 for Python is not installed") and "apt-get install ros-core" in line


def test_an_aacher_her_model_and_vecnormalize_statistics_load(tmp_path, capsys):
    env = gym.make("AuboReachFixed-v0")
    # Saved with HER's buffer, which needs an env to load: the runner loads the policy without it.
    aacher = AACHER(
        "MultiInputPolicy",
        env,
        n_actors=2,
        n_critics=2,
        buffer_size=1_000,
        replay_buffer_class=FastHerReplayBuffer,
        policy_kwargs={"net_arch": [8]},
    )
    aacher.save(tmp_path / "a.zip")
    statistics = VecNormalize(DummyVecEnv([lambda: gym.make("AuboReachFixed-v0")]))
    statistics.obs_rms["observation"].update(np.ones((4, 8)))
    with open(tmp_path / "vecnormalize.pkl", "wb") as file:
        pickle.dump(statistics, file)
    argv = ["--model", str(tmp_path / "a.zip"), "--vecnormalize", str(tmp_path / "vecnormalize.pkl"), "--backend", "sim"]
    assert run(argv) == 0
    out = capsys.readouterr().out
    assert "running AACHER from" in out and "episode 1/1:" in out


@pytest.mark.slow
@needs_ros
def test_a_trained_ddpg_policy_reaches_the_fixed_goal_over_ros(sim_node, tmp_path, capsys):
    # As tests/aubo_envs/test_aubo_learning.py: DDPG+HER on the fixed goal with joint-delta actions, 5,000 steps.
    env_kwargs = {"goal": "fixed", "action_mode": "delta"}
    model = DDPG(
        "MultiInputPolicy",
        gym.make("AuboReach-v0", **env_kwargs),
        learning_starts=200,
        batch_size=128,
        learning_rate=1e-3,
        gamma=0.95,
        tau=0.05,
        action_noise=NormalActionNoise(np.zeros(4), 0.2 * np.ones(4)),
        policy_kwargs={"net_arch": [64, 64]},
        seed=1,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
    )
    model.learn(5_000)
    model.save(tmp_path / "reach.zip")
    kwargs = ["--env-kwargs", "goal=fixed", "action_mode=delta"]
    common = ["--model", str(tmp_path / "reach.zip"), "--env", "AuboReach-v0", *kwargs]
    assert run([*common, "--backend", "sim"]) == 0
    assert "success 1/1" in capsys.readouterr().out
    assert run([*common, *ros_args(sim_node), "--yes", "--speed-scale", "1"]) == 0
    assert "success 1/1" in capsys.readouterr().out
