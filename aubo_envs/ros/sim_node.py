"""
``aubo-sim-node``: a ROS 1 node that runs the MuJoCo Aubo i5 and speaks the robot's topics, as Gazebo would.

It subscribes to ``joint_path_command`` (``trajectory_msgs/JointTrajectory``) and publishes ``joint_states``
(``sensor_msgs/JointState``, named as ``aubo_description`` names the joints) at ``--rate`` Hz, while the physics runs
in real time (or ``--real-time-factor`` times it). A trajectory starts at its ``header.stamp`` (now when zero), is
interpolated between its points (cubic with the points' velocities, else linear) and moves the position servos'
set-points physics step by physics step; a trajectory that arrives late is followed from where it should be by now.
An empty trajectory stops the arm where its set-points are. Trajectories outside the joint or velocity limits, or
lacking joints, are refused with an error in the log, as a robot controller would refuse them.

The stamps are the simulation's clock: the wall time at start plus the simulated time. When the machine cannot keep
up, the simulation falls behind the wall clock rather than rush to catch up, so a client that schedules by the stamps
(as :class:`~aubo_envs.ros.RosJointBackend` does) sees the same motion either way.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from aubo_envs.kinematics import JOINT_NAMES
from aubo_envs.robot import AUBO_I5_MAX_VELOCITY, MujocoBackend, load_model
from aubo_envs.ros._rospy import Ros, RosUnavailableError, load_ros
from aubo_envs.ros.backend import AUBO_JOINT_NAMES

#: The folder that holds the ``aubo_envs`` ROS package (``package.xml``, the launch file and its node script).
PACKAGE_PATH = Path(__file__).resolve().parent / "launch"
#: When the simulation is this far behind the wall clock (s), it gives the time up instead of catching up.
MAX_LAG = 0.02


@dataclass(frozen=True)
class Trajectory:
    """A received trajectory in robot-clock seconds: ``times`` from ``start``, one row of ``positions`` per point."""

    start: float
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None

    def at(self, t: float) -> np.ndarray:
        """
        :param t: robot-clock time in s
        :return: the set-points at ``t`` (the first point before the start, the last after the end)
        """
        tau = t - self.start
        if tau <= self.times[0]:
            return self.positions[0]
        if tau >= self.times[-1]:
            return self.positions[-1]
        k = int(np.searchsorted(self.times, tau, side="right")) - 1
        length = self.times[k + 1] - self.times[k]
        s = (tau - self.times[k]) / length
        p0, p1 = self.positions[k], self.positions[k + 1]
        if self.velocities is None:
            return p0 + s * (p1 - p0)
        v0, v1 = self.velocities[k] * length, self.velocities[k + 1] * length
        # Cubic Hermite: positions and velocities of both points (linear when both velocities equal the chord's).
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * p0 + h10 * v0 + h01 * p1 + h11 * v1

    @classmethod
    def hold(cls, positions: np.ndarray) -> Trajectory:
        """:return: a trajectory that stays at ``positions``"""
        return cls(0.0, np.zeros(1), positions[None].copy(), None)


class SimNode:
    """
    The simulated Aubo i5 behind ROS topics.

    :param ros: the ROS 1 modules (:func:`~aubo_envs.ros._rospy.load_ros`); the node must be initialised
    :param model: a MuJoCo model with the six Aubo i5 joints and a position servo on each
    :param robot_joint_names: the names the six joints have on the topics, base to tool
    :param rate: joint states per second
    :param real_time_factor: simulated seconds per wall-clock second
    :param initial_positions: where the arm starts, in rad
    :param command_topic: where trajectories come from
    :param state_topic: where joint states go
    """

    def __init__(
        self,
        *,
        ros: Ros,
        model: mujoco.MjModel,
        robot_joint_names: tuple[str, ...],
        rate: float,
        real_time_factor: float,
        initial_positions: np.ndarray,
        command_topic: str,
        state_topic: str,
    ) -> None:
        self._ros = ros
        self.robot_joint_names = tuple(robot_joint_names)
        self.sim = MujocoBackend(model=model, joint_names=JOINT_NAMES, frame_skip=1)
        self.sim.reset(np.asarray(initial_positions, dtype=np.float64))
        self.low, self.high = model.jnt_range[[model.joint(name).id for name in JOINT_NAMES]].T
        self.max_velocity = np.array([AUBO_I5_MAX_VELOCITY[name] for name in JOINT_NAMES])
        self.steps_per_state = max(1, round(1.0 / (rate * model.opt.timestep)))
        self.real_time_factor = real_time_factor
        self.received = 0
        self.refused = 0
        self.stop_requested = False
        self._lock = threading.Lock()
        self._active = Trajectory.hold(self.sim.setpoints)
        self._pending: Trajectory | None = None
        self._origin = ros.rospy.get_time()  # robot clock = origin + simulated time
        self._publisher = ros.rospy.Publisher(state_topic, ros.JointStateMsg, queue_size=10)
        self._subscriber = ros.rospy.Subscriber(
            command_topic, ros.JointTrajectoryMsg, self._on_trajectory, queue_size=10, tcp_nodelay=True
        )

    @property
    def command_topic(self) -> str:
        """:return: the resolved topic trajectories come from"""
        return str(self._subscriber.resolved_name)

    @property
    def state_topic(self) -> str:
        """:return: the resolved topic joint states go to"""
        return str(self._publisher.resolved_name)

    @property
    def now(self) -> float:
        """:return: the robot clock: wall time at start plus simulated time, in s"""
        return self._origin + self.sim.time

    def _on_trajectory(self, message: Any) -> None:
        rospy = self._ros.rospy
        if not message.points:
            with self._lock:
                self._active, self._pending = Trajectory.hold(self.sim.setpoints), None
            rospy.loginfo("empty trajectory: stopped")
            return
        try:
            trajectory = self._parse(message)
        except (ValueError, IndexError) as error:  # IndexError: a point with fewer positions than joint names
            self.refused += 1
            rospy.logerr(f"refused a trajectory on {self.command_topic}: {error}")
            return
        with self._lock:
            self._pending = trajectory
            self.received += 1

    def _parse(self, message: Any) -> Trajectory:
        names = list(message.joint_names)
        missing = [name for name in self.robot_joint_names if name not in names]
        if missing:
            raise ValueError(f"it lacks the joints {missing} (it names {names})")
        index = [names.index(name) for name in self.robot_joint_names]
        times = np.array([point.time_from_start.to_sec() for point in message.points])
        positions = np.array([[point.positions[i] for i in index] for point in message.points], dtype=np.float64)
        with_velocities = all(len(point.velocities) == len(names) for point in message.points)
        velocities = (
            np.array([[point.velocities[i] for i in index] for point in message.points], dtype=np.float64)
            if with_velocities
            else None
        )
        outside = ~np.isfinite(positions) | (positions < self.low) | (positions > self.high)
        if np.any(outside):
            joints = [self.robot_joint_names[j] for j in np.flatnonzero(outside.any(axis=0))]
            raise ValueError(f"positions of {joints} are outside the joint limits [{self.low[0]}, {self.high[0]}] rad")
        if np.any(np.diff(times) <= 0) or times[0] < 0:
            raise ValueError(f"time_from_start must increase from >= 0, got {times.tolist()}")
        start = message.header.stamp.to_sec() or self.now
        if times[0] > 0:
            # ROS convention: the motion to the first point starts from the current set-points.
            with self._lock:
                current = self._active.at(self.now)
            times, positions = np.concatenate([[0.0], times]), np.vstack([current, positions])
            if velocities is not None:
                velocities = np.vstack([np.zeros(len(index)), velocities])
        speed = np.abs(np.diff(positions, axis=0)) / np.diff(times)[:, None]
        if np.any(speed > self.max_velocity * 1.001 + 1e-9):
            raise ValueError(f"it moves faster than the Aubo i5's limits {self.max_velocity.tolist()} rad/s")
        return Trajectory(start, times, positions, velocities)

    def _setpoint(self, t: float) -> np.ndarray:
        with self._lock:
            if self._pending is not None and t >= self._pending.start:
                self._active, self._pending = self._pending, None
            return self._active.at(t)

    def step(self) -> None:
        """Simulate until the next joint state and publish it."""
        dt = self.sim.model.opt.timestep
        for _ in range(self.steps_per_state):
            # The set-point for a physics step is the trajectory's value at the step's end, as MujocoBackend ramps.
            self.sim.servo_step(self._setpoint(self.now + dt))
        state = self.sim.read()
        message = self._ros.JointStateMsg()
        message.header.stamp = self._ros.rospy.Time.from_sec(self.now)
        message.name = list(self.robot_joint_names)
        message.position = state.positions.tolist()
        message.velocity = state.velocities.tolist()
        self._publisher.publish(message)

    def spin(self) -> None:
        """Run until :attr:`stop_requested` (Ctrl-C, SIGTERM) or ROS shuts the node down (``rosnode kill``)."""
        rospy = self._ros.rospy
        wall_origin = time.monotonic()
        while not (self.stop_requested or rospy.is_shutdown()):
            self.step()
            behind = time.monotonic() - (wall_origin + self.sim.time / self.real_time_factor)
            if behind > MAX_LAG:
                wall_origin += behind  # fall behind the wall clock instead of racing ahead of the messages
            time.sleep(max(0.0, -behind))
        self._subscriber.unregister()
        self._publisher.unregister()
        rospy.signal_shutdown("stopped")


def load_scene(model: str) -> mujoco.MjModel:
    """
    :param model: an MJCF file, or the name of a scene in ``aubo_envs/assets``
    :return: the compiled model
    :raise ValueError: the file is missing or lacks a servo on one of the six joints
    """
    path = Path(model)
    try:
        if path.is_file():
            compiled = mujoco.MjModel.from_xml_path(str(path))
        elif (resources.files("aubo_envs") / "assets" / model).is_file():
            compiled = load_model(model)
        else:
            raise ValueError(
                f"--model {model} is neither an MJCF file nor a scene in aubo_envs/assets; pass a file that exists, "
                "reach_scene.xml or door_scene.xml"
            )
    except ValueError as error:
        # MuJoCo's parse errors span lines: keep them on one.
        raise ValueError(" ".join(str(error).split())) from None
    for name in JOINT_NAMES:
        if mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_ACTUATOR, name) < 0:
            raise ValueError(f"--model {model} has no position servo named {name!r}; the node drives {list(JOINT_NAMES)}")
    return compiled


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aubo-sim-node",
        description="Run the MuJoCo Aubo i5 as a ROS 1 node: joint_path_command in, joint_states out. "
        "ROS remappings (name:=value, __ns:=/robot) pass through.",
    )
    parser.add_argument("--model", default="reach_scene.xml", help="MJCF file or aubo_envs scene (default reach_scene.xml)")
    parser.add_argument("--rate", type=float, default=250.0, help="joint states per second (default 250)")
    parser.add_argument("--real-time-factor", type=float, default=1.0, help="simulated s per wall s (default 1)")
    parser.add_argument(
        "--initial-positions", type=float, nargs=6, default=[0.0] * 6, metavar="RAD", help="start pose (default zeros)"
    )
    parser.add_argument("--command-topic", default="joint_path_command", help="default joint_path_command")
    parser.add_argument("--state-topic", default="joint_states", help="default joint_states")
    parser.add_argument(
        "--joint-names",
        default=",".join(AUBO_JOINT_NAMES.values()),
        help="the six joints' names on the topics, base to tool, comma-separated (default aubo_description's)",
    )
    parser.add_argument(
        "--print-package-path", action="store_true", help="print the folder to add to ROS_PACKAGE_PATH for roslaunch"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aubo-sim-node``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    remappings = [arg for arg in argv if ":=" in arg]
    parser = _parser()
    args = parser.parse_args([arg for arg in argv if ":=" not in arg])
    if args.print_package_path:
        print(PACKAGE_PATH)
        return 0
    if not args.rate > 0:
        parser.error(f"--rate={args.rate} must be > 0")
    if not args.real_time_factor > 0:
        parser.error(f"--real-time-factor={args.real_time_factor} must be > 0")
    robot_joint_names = tuple(name.strip() for name in args.joint_names.split(","))
    if len(robot_joint_names) != len(JOINT_NAMES) or len(set(robot_joint_names)) != len(JOINT_NAMES):
        parser.error(f"--joint-names={args.joint_names} must be six different names, base to tool")
    try:
        model = load_scene(args.model)
    except ValueError as error:
        parser.error(str(error))
    low, high = model.jnt_range[[model.joint(name).id for name in JOINT_NAMES]].T
    initial = np.array(args.initial_positions)
    if np.any(initial < low) or np.any(initial > high):
        parser.error(f"--initial-positions {args.initial_positions} must lie within the joint limits [{low[0]}, {high[0]}]")
    try:
        ros = load_ros()
    except RosUnavailableError as error:
        print(f"aubo-sim-node: error: {error}", file=sys.stderr)
        return 1
    master = ros.rosgraph.get_master_uri()
    if not ros.rosgraph.is_master_online(master_uri=master):
        print(
            f"aubo-sim-node: error: no ROS master at {master} (ROS_MASTER_URI): start roscore first, "
            "or use `roslaunch aubo_envs aubo_i5_sim.launch`, which starts one",
            file=sys.stderr,
        )
        return 1
    # rospy's own signal handler shuts down from inside whatever the main thread is doing, a publish() holding a lock
    # included; a flag that the loop checks stops it between steps instead.
    ros.rospy.init_node("aubo_sim", argv=["aubo-sim-node", *remappings], disable_signals=True)
    node = SimNode(
        ros=ros,
        model=model,
        robot_joint_names=robot_joint_names,
        rate=args.rate,
        real_time_factor=args.real_time_factor,
        initial_positions=initial,
        command_topic=args.command_topic,
        state_topic=args.state_topic,
    )
    ros.rospy.loginfo(
        f"aubo-sim-node: {node.command_topic} -> MuJoCo -> {node.state_topic} "
        f"at {args.rate:g} Hz, real-time factor {args.real_time_factor:g}"
    )

    def request_stop(signum: int, frame: Any) -> None:
        node.stop_requested = True

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    node.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
