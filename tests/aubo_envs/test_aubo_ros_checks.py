"""What the ROS parts decide before they touch ROS, so these run everywhere: the segment a command sends equals the
MuJoCo backend's, the sim node's interpolation, bad arguments, and one line when ROS is missing."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

import subprocess  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from aubo_envs.kinematics import JOINT_NAMES  # noqa: E402
from aubo_envs.robot import AUBO_I5_MAX_VELOCITY, MujocoBackend, load_model  # noqa: E402
from aubo_envs.ros import RosJointBackend  # noqa: E402
from aubo_envs.ros.backend import ramp  # noqa: E402
from aubo_envs.ros.sim_node import Trajectory  # noqa: E402
from aubo_envs.ros.sim_node import main as sim_node_main  # noqa: E402

#: gymnasium-robotics 1.4.2 prints this notice on stderr whenever it is imported; it is not ours.
THIRD_PARTY_NOTICE = "AdroitHand"


def own_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip() and not line.startswith(THIRD_PARTY_NOTICE)]


def test_a_command_sends_the_segment_the_mujoco_backend_executes_in_one_period():
    sim = MujocoBackend(model=load_model("reach_scene.xml"), joint_names=JOINT_NAMES, frame_skip=25)
    sim.reset(np.zeros(6))
    max_step = np.array([AUBO_I5_MAX_VELOCITY[name] for name in JOINT_NAMES]) * 0.05
    rng = np.random.default_rng(0)
    setpoint = np.zeros(6)
    for target in [*rng.uniform(-1.7, 1.7, size=(8, 6)), np.full(6, 0.01), np.full(6, 0.01)]:
        end, share = ramp(setpoint, target, max_step)
        sim.command(target)
        np.testing.assert_allclose(end, sim.setpoints, atol=1e-12)
        assert 0.0 <= share <= 1.0 and np.all(np.abs(end - setpoint) <= max_step + 1e-12)
        setpoint = end
    assert share < 1.0 and np.array_equal(end, np.full(6, 0.01))  # a near target is reached within the period


def test_the_sim_node_interpolates_linearly_or_by_hermite_and_holds_at_the_ends():
    positions = np.array([[0.0] * 6, [0.1] * 6, [0.3] * 6])
    linear = Trajectory(start=10.0, times=np.array([0.0, 0.1, 0.2]), positions=positions, velocities=None)
    np.testing.assert_allclose(linear.at(9.0), positions[0])  # before the start: the first point
    np.testing.assert_allclose(linear.at(10.05), np.full(6, 0.05))
    np.testing.assert_allclose(linear.at(10.15), np.full(6, 0.2))
    np.testing.assert_allclose(linear.at(11.0), positions[-1])
    # Rest to rest: a smooth step that passes the middle at the mean speed's 1.5 times.
    rest = Trajectory(start=0.0, times=np.array([0.0, 1.0]), positions=positions[[0, 2]], velocities=np.zeros((2, 6)))
    np.testing.assert_allclose(rest.at(0.5), np.full(6, 0.15))
    np.testing.assert_allclose((rest.at(0.501) - rest.at(0.499)) / 0.002, np.full(6, 0.45), rtol=1e-4)
    # Both velocities equal to the chord's: the same straight line as linear interpolation.
    chord = Trajectory(start=0.0, times=np.array([0.0, 1.0]), positions=positions[[0, 2]], velocities=np.full((2, 6), 0.3))
    np.testing.assert_allclose(chord.at(0.25), np.full(6, 0.075))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"speed_scale": 0.0}, "speed_scale=0.0 must be in (0, 1]"),
        ({"speed_scale": 1.5}, "speed_scale=1.5 must be in (0, 1]"),
        ({"timeout": 0}, "timeout=0 must be > 0"),
        ({"max_velocity": {**AUBO_I5_MAX_VELOCITY, "wrist1": 5.0}}, "max_velocity['wrist1']=5.0 must be in (0, 2.6] rad/s"),
        ({"position_limits": {name: (-3.5, 3.5) for name in JOINT_NAMES}}, "position_limits['shoulder']=(-3.5, 3.5) must be"),
        ({"joint_name_map": {"shoulder": "shoulder_joint"}}, "joint_name_map lacks the env joints ['upperArm',"),
    ],
)
def test_bad_backend_arguments_are_refused_before_any_ros(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", "\\(").replace(")", "\\)").replace("[", "\\[")):
        RosJointBackend(**kwargs)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--model", "/nowhere/arm.xml"], "--model /nowhere/arm.xml is neither an MJCF file nor a scene in aubo_envs/assets"),
        (["--rate", "0"], "--rate=0.0 must be > 0"),
        (["--joint-names", "a,b,c"], "--joint-names=a,b,c must be six different names"),
        (["--initial-positions", "0", "0", "0", "4", "0", "0"], "--initial-positions [0.0, 0.0, 0.0, 4.0, 0.0, 0.0] must lie"),
    ],
)
def test_the_sim_node_refuses_bad_input_in_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        sim_node_main(argv)
    assert exit_info.value.code == 2
    assert own_lines(capsys.readouterr().err)[-1].startswith(f"aubo-sim-node: error: {message}")


def test_the_sim_node_refuses_an_mjcf_without_the_aubo_servos(tmp_path, capsys):
    model = tmp_path / "box.xml"
    model.write_text('<mujoco><worldbody><body><joint name="hinge"/><geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(SystemExit):
        sim_node_main(["--model", str(model)])
    line = own_lines(capsys.readouterr().err)[-1]
    assert line.endswith(f"has no position servo named 'shoulder'; the node drives {list(JOINT_NAMES)}")


BLOCK_ROS = "import sys; sys.modules['rospy'] = sys.modules['rosgraph'] = None; "


def test_without_ros_the_backend_and_the_node_say_in_one_line_what_to_install():
    backend = subprocess.run(
        [sys.executable, "-c", BLOCK_ROS + "from aubo_envs.ros import RosJointBackend; RosJointBackend()"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    # The import worked with rospy unimportable; only the constructor needs ROS.
    assert backend.returncode == 1 and "RosUnavailableError: ROS 1 for Python is not installed" in backend.stderr
    node = subprocess.run(
        [sys.executable, "-c", BLOCK_ROS + "from aubo_envs.ros.sim_node import main; sys.exit(main([]))"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert node.returncode == 1
    (line,) = own_lines(node.stderr)  # one line, no traceback
    assert line.startswith("aubo-sim-node: error: ROS 1 for Python is not installed")
    assert "apt-get install ros-core python3-rospy python3-sensor-msgs python3-trajectory-msgs python3-std-msgs" in line
