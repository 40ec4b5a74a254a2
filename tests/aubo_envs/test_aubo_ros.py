"""AuboReach over ROS 1 against aubo-sim-node: a real rospy, a real master on a free loopback port, real MuJoCo.

The trajectory over ROS matches the direct MuJoCo backend, limits are enforced before anything is sent, a joint-name
mismatch names the missing joints, a killed node gives a clear error, pickling refuses, and the launch file works.
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import itertools  # noqa: E402
import pickle  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import aubo_envs  # noqa: E402, F401  (registers the ids)
from aubo_envs.kinematics import JOINT_NAMES  # noqa: E402
from aubo_envs.ros import (  # noqa: E402
    CommandRefused,
    JointNameError,
    RobotConnectionError,
    RosJointBackend,
    RosUnavailableError,
    load_ros,
    testing,
)
from aubo_envs.ros.sim_node import PACKAGE_PATH  # noqa: E402
from aubo_envs.scripted import reach_action  # noqa: E402

try:
    load_ros()
    testing.RosMaster.check_installed()
except RosUnavailableError as missing:
    pytest.skip(f"ROS 1 tests skipped: {missing}", allow_module_level=True)

#: Largest difference of any joint at any step between the episode over ROS and on the direct MuJoCo backend (rad).
#: The set-points are the same; the arm differs only by the few milliseconds each segment waits for its message
#: (measured 0.015 rad on a busy 2-core AMD EPYC).
TRAJECTORY_TOLERANCE = 0.05
#: rospy 1.15 calls the deprecated Condition.notifyAll.
pytestmark = pytest.mark.filterwarnings("ignore:notifyAll.. is deprecated:DeprecationWarning")
_NAMESPACES = (f"/robot{k}" for k in itertools.count())


@pytest.fixture(scope="session")
def master():
    master = testing.process_master()
    yield master
    testing.stop_process_master()


@pytest.fixture(scope="module")
def sim_node(master):
    """One simulated arm for the tests that leave it working; each starts by moving it where it needs it."""
    with testing.SimNodeProcess(master=master, namespace=next(_NAMESPACES)) as node:
        yield node


@pytest.fixture
def own_sim_node(master):
    """A simulated arm for one test alone (it kills it)."""
    with testing.SimNodeProcess(master=master, namespace=next(_NAMESPACES)) as node:
        yield node


def backend_on(node, **kwargs) -> RosJointBackend:
    return RosJointBackend(command_topic=node.command_topic, state_topic=node.state_topic, **kwargs)


class Listener:
    """Every message on a topic, from this process's node."""

    def __init__(self, topic: str, message_class) -> None:
        testing.ensure_node()
        self.messages: list = []
        self._lock = threading.Lock()
        self._subscriber = load_ros().rospy.Subscriber(topic, message_class, self._store, tcp_nodelay=True)
        deadline = time.monotonic() + 10.0
        while self._subscriber.get_num_connections() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)  # messages sent before the connection stands would be missed

    def _store(self, message) -> None:
        with self._lock:
            self.messages.append(message)

    def count(self) -> int:
        with self._lock:
            return len(self.messages)

    def wait_for(self, count: int, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while self.count() < count and time.monotonic() < deadline:
            time.sleep(0.01)

    def close(self) -> None:
        self._subscriber.unregister()


def test_scripted_reach_over_ros_follows_the_mujoco_trajectory_and_reaches_the_goal(sim_node):
    backend = backend_on(sim_node, speed_scale=1.0)
    over_ros, direct = gym.make("AuboReachFixed-v0", backend=backend), gym.make("AuboReachFixed-v0")
    obs_ros, _ = over_ros.reset(seed=0)
    obs_sim, _ = direct.reset(seed=0)
    differences = []
    for _ in range(20):
        obs_ros, reward, _, _, info = over_ros.step(reach_action(obs_ros, action_mode="absolute"))
        obs_sim, *_ = direct.step(reach_action(obs_sim, action_mode="absolute"))
        # The segment sent is the one the simulation's servos ramp through, to rounding.
        np.testing.assert_allclose(backend.last_report.setpoint, direct.unwrapped.backend.setpoints, atol=1e-9)
        differences.append(np.abs(obs_ros["achieved_goal"] - obs_sim["achieved_goal"]).max())
    assert max(differences) < TRAJECTORY_TOLERANCE
    assert max(differences[:8]) > 1e-4  # the arm over ROS really moved by itself, it was not copied
    assert info["is_success"] == 1.0 and reward == 0.0 and backend.last_report.status == "reached"
    # The next reset drives the arm back to the start and waits until it has settled there.
    obs_ros, _ = over_ros.reset(seed=1)
    np.testing.assert_allclose(obs_ros["achieved_goal"], np.zeros(4), atol=backend.reach_tolerance)
    assert backend.last_report.status == "reached"
    over_ros.close()


def test_segments_are_sent_at_the_scaled_speed_and_velocities_come_back_in_env_time(sim_node):
    trajectory_msg = load_ros().JointTrajectoryMsg
    backend = backend_on(sim_node, speed_scale=0.5)
    backend.reset(np.zeros(6))
    listener = Listener(sim_node.command_topic, trajectory_msg)
    target = np.array([1.0, -0.5, 0.8, 0.0, 0.0, 0.0])
    for _ in range(3):
        state = backend.command(target)
    listener.wait_for(3)
    limits = 0.5 * backend.max_velocity
    for message in listener.messages:
        times = np.array([point.time_from_start.to_sec() for point in message.points])
        positions = np.array([point.positions for point in message.points])
        speed = np.abs(np.diff(positions, axis=0)) / np.diff(times)[:, None]
        assert np.all(speed <= limits + 1e-9) and speed.max() == pytest.approx(limits[0])  # the shoulder leads
        assert times[-1] == pytest.approx(0.05 / 0.5)  # one env period is two on the robot's clock
    # After three periods the shoulder has moved the three steps the simulation would (3 x 3.14 rad/s x 50 ms)...
    np.testing.assert_allclose(backend.last_report.setpoint[0], 3 * 3.14 * 0.05)
    # ... and its speed is reported in env time: about the full 3.14 rad/s, though the arm moves at half of it.
    assert 2.0 < state.velocities[0] < 3.5
    listener.close()
    backend.close()


def test_commands_outside_the_limits_are_refused_before_anything_is_sent(sim_node):
    backend = backend_on(sim_node, speed_scale=1.0)
    backend.reset(np.zeros(6))
    listener = Listener(sim_node.command_topic, load_ros().JointTrajectoryMsg)
    # On a loaded machine a connection can stand before rospy delivers on it: command until the listener hears one.
    for _ in range(5):
        backend.command(np.zeros(6))
        listener.wait_for(1, timeout=2.0)
        if listener.count():
            break
    heard = listener.count()
    assert heard >= 1  # the listener hears what is sent
    before = backend.read().positions
    with pytest.raises(CommandRefused, match=r"wrist1=3\.500 rad outside \[-3\.04, 3\.04\]; nothing was sent"):
        backend.command(np.array([0.0, 0.0, 0.0, 3.5, 0.0, 0.0]))
    assert backend.last_report.status == "refused"
    with pytest.raises(CommandRefused, match="must be finite"):
        backend.command(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    with pytest.raises(CommandRefused, match=r"not shape \(4,\)"):
        backend.command(np.zeros(4))
    with pytest.raises(CommandRefused, match="shoulder=-4.000 rad outside"):
        backend.reset(np.array([-4.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    time.sleep(0.3)
    assert listener.count() == heard
    np.testing.assert_allclose(backend.read().positions, before, atol=1e-3)

    # Something else moves the arm (a second client here): the first one refuses to drive from a stale set-point.
    other = backend_on(sim_node, speed_scale=1.0)
    other.reset(np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    other.close()
    listener.wait_for(3)  # its reset and its stop
    sent = listener.count()
    with pytest.raises(CommandRefused, match=r"the arm is 0\.[45]\d\d rad from its set-point on shoulder"):
        backend.command(np.zeros(6))
    time.sleep(0.3)
    assert listener.count() == sent
    listener.close()
    backend.close()


def test_the_sim_node_refuses_what_a_robot_controller_would(sim_node):
    ros = load_ros()
    backend = backend_on(sim_node, speed_scale=1.0)
    backend.reset(np.zeros(6))
    publisher = ros.rospy.Publisher(sim_node.command_topic, ros.JointTrajectoryMsg, queue_size=10)
    while publisher.get_num_connections() == 0:
        time.sleep(0.01)
    names = list(backend.robot_joint_names)
    for joint_names, target, seconds in (
        (names, [0.0, 0.0, 0.0, 3.5, 0.0, 0.0], 5.0),  # outside the limits
        (names, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.1),  # 10 rad/s
        (names[:5], [0.5] * 5, 1.0),  # no wrist3
    ):
        point = ros.JointTrajectoryPointMsg(positions=target, time_from_start=ros.rospy.Duration.from_sec(seconds))
        publisher.publish(ros.JointTrajectoryMsg(joint_names=joint_names, points=[point]))
    time.sleep(0.5)
    np.testing.assert_allclose(backend.read().positions, np.zeros(6), atol=1e-3)  # it never moved
    log = sim_node.output()
    assert "positions of ['wrist1_joint'] are outside the joint limits [-3.04, 3.04] rad" in log
    assert "it moves faster than the Aubo i5's limits" in log and "it lacks the joints ['wrist3_joint']" in log
    publisher.unregister()
    backend.close()


def test_a_joint_name_mismatch_names_the_missing_joints(master):
    other_names = ",".join(f"joint_{k}" for k in range(1, 7))
    with testing.SimNodeProcess(master=master, namespace=next(_NAMESPACES), args=("--joint-names", other_names)) as node:
        with pytest.raises(JointNameError) as error:
            backend_on(node)
        message = str(error.value)
        assert "have no joints ['shoulder_joint', 'upperArm_joint', 'foreArm_joint', 'wrist1_joint', 'wrist2_joint'" in message
        assert "'joint_1'" in message and "pass joint_name_map=" in message
        # Mapped, the same robot works.
        mapping = dict(zip(JOINT_NAMES, other_names.split(",")))
        backend = backend_on(node, joint_name_map=mapping, speed_scale=1.0)
        assert backend.command(np.full(6, 0.05)).positions[0] > 0.0
        backend.close()


def test_killing_the_sim_node_mid_episode_raises_a_clear_error(own_sim_node):
    env = gym.make("AuboReachFixed-v0", backend=backend_on(own_sim_node, speed_scale=1.0, timeout=1.0))
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(reach_action(obs, action_mode="absolute"))
    own_sim_node.kill()
    with pytest.raises(RobotConnectionError, match=r"the robot's driver \(or aubo-sim-node\) stopped"):
        for _ in range(5):  # the first command after the kill may still go out on the dead socket
            obs, *_ = env.step(reach_action(obs, action_mode="absolute"))
    env.close()  # closing after the loss neither raises nor hangs


def test_no_master_and_no_robot_give_clear_errors(master, monkeypatch):
    monkeypatch.setenv("ROS_MASTER_URI", f"http://127.0.0.1:{testing.free_loopback_port()}")
    with pytest.raises(RobotConnectionError, match=r"no ROS master at http://127\.0\.0\.1:\d+ \(ROS_MASTER_URI\)"):
        RosJointBackend()
    monkeypatch.setenv("ROS_MASTER_URI", master.uri)
    with pytest.raises(RobotConnectionError, match="no sensor_msgs/JointState on /nobody/joint_states within 0.5 s"):
        RosJointBackend(state_topic="/nobody/joint_states", connect_timeout=0.5)


def test_an_env_on_ros_refuses_to_be_pickled_but_its_spec_copies(sim_node):
    env = gym.make("AuboReachFixed-v0", backend=backend_on(sim_node))
    with pytest.raises(TypeError, match="cannot carry a live robot connection to another process"):
        pickle.dumps(env)
    assert env.spec is not None and env.spec.kwargs["backend"] is env.unwrapped.backend  # shared, not copied
    env.close()


def test_stop_halts_a_motion_under_way_and_the_arm_holds(sim_node):
    ros = load_ros()
    backend = backend_on(sim_node, speed_scale=1.0)
    backend.reset(np.zeros(6))
    listener = Listener(sim_node.command_topic, ros.JointTrajectoryMsg)
    # A long move (3 s to 1.5 rad on the shoulder), sent by someone else; the backend stops it half-way.
    move = ros.JointTrajectoryMsg(joint_names=list(backend.robot_joint_names))
    for positions, seconds in (([0.0] * 6, 0.0), ([1.5] + [0.0] * 5, 3.0)):
        move.points.append(
            ros.JointTrajectoryPointMsg(positions=positions, time_from_start=ros.rospy.Duration.from_sec(seconds))
        )
    publisher = ros.rospy.Publisher(sim_node.command_topic, ros.JointTrajectoryMsg, queue_size=1)
    while publisher.get_num_connections() == 0:
        time.sleep(0.01)
    publisher.publish(move)
    time.sleep(0.8)
    backend.stop()
    listener.wait_for(2)
    assert listener.messages[-1].points == []  # the stop is an empty trajectory
    time.sleep(0.5)
    held = backend.read().positions
    time.sleep(0.3)
    np.testing.assert_allclose(backend.read().positions, held, atol=2e-3)
    assert 0.1 < held[0] < 1.0  # it stopped on the way, well short of 1.5
    publisher.unregister()
    listener.close()
    backend.close()
    backend.close()  # twice is harmless
    with pytest.raises(RobotConnectionError, match="is closed"):
        backend.command(np.zeros(6))


def test_the_launch_file_starts_the_sim_node(master):
    namespace = next(_NAMESPACES)
    env = {
        **os.environ,
        **master.environ(),
        "ROS_PACKAGE_PATH": str(PACKAGE_PATH),
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
    }
    launch = subprocess.Popen(
        ["roslaunch", "aubo_envs", "aubo_i5_sim.launch", f"ns:={namespace}", "rate:=100"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        backend = RosJointBackend(
            command_topic=f"{namespace}/joint_path_command", state_topic=f"{namespace}/joint_states", speed_scale=1.0
        )
        np.testing.assert_allclose(backend.reset(np.full(6, 0.2)).positions, np.full(6, 0.2), atol=backend.reach_tolerance)
        backend.close()
    finally:
        launch.send_signal(signal.SIGINT)
        output, _ = launch.communicate(timeout=30)
    assert launch.returncode == 0, output.decode(errors="replace")[-2000:]
    assert f"{namespace}/joint_path_command -> MuJoCo -> {namespace}/joint_states at 100 Hz" in output.decode()
