"""
:class:`RosJointBackend`: the Aubo envs' :class:`~aubo_envs.robot.JointBackend` on a real Aubo i5 (or on
``aubo-sim-node``) over ROS 1.

It speaks the ROS-Industrial driver interface, as Aubo's own stack does (``aubo_controller``'s trajectory node
subscribes to ``joint_path_command``, ``aubo_driver`` publishes ``joint_states``): each command goes out as a
``trajectory_msgs/JointTrajectory`` on ``joint_path_command``, and the arm's ``sensor_msgs/JointState`` comes back on
``joint_states``. Each command is the same short joint-space segment that :class:`~aubo_envs.robot.MujocoBackend`
executes in one control period, so a policy trained in simulation sees the same kind of steps on the robot.
"""

from __future__ import annotations

import math
import threading
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np

from aubo_envs.kinematics import JOINT_NAMES
from aubo_envs.robot import AUBO_I5_MAX_VELOCITY, JointState
from aubo_envs.ros._rospy import Ros, load_ros

#: The env's joints and their names on the robot (``aubo_description``'s URDF, ``aubo_driver``'s ``joint_states``).
AUBO_JOINT_NAMES: dict[str, str] = {
    "shoulder": "shoulder_joint",
    "upperArm": "upperArm_joint",
    "foreArm": "foreArm_joint",
    "wrist1": "wrist1_joint",
    "wrist2": "wrist2_joint",
    "wrist3": "wrist3_joint",
}
#: Joint position limit the backend enforces (rad): the MuJoCo model's +-3.04, inside aubo_description's +-3.05.
AUBO_I5_POSITION_LIMIT = 3.04
#: A rest-to-rest move interpolated by a quintic (as aubo_controller does) peaks at 1.875 times its mean speed.
REST_TO_REST_PEAK = 1.875


class RobotConnectionError(RuntimeError):
    """The robot (its driver, ``aubo-sim-node``) or the ROS master cannot be reached, or stopped answering."""


class RobotTimeoutError(RobotConnectionError):
    """No fresh joint state arrived, or the arm did not settle, within the timeout."""


class CommandRefused(ValueError):
    """A command broke a safety limit and was not sent."""


class JointNameError(ValueError):
    """The robot's joint states lack some of the joints the env controls."""


@dataclass(frozen=True)
class CommandReport:
    """
    What became of the last command or reset.

    ``status`` is ``"reached"`` (the arm ended the period within ``reach_tolerance`` of the targets), ``"moving"``
    (the period ran and the arm is still on its way), ``"timed_out"`` (no joint state came back in time) or
    ``"refused"`` (a limit was broken and nothing was sent).
    """

    status: str
    reason: str
    #: the joint targets asked for, in rad (env order)
    targets: np.ndarray
    #: where the segment that was sent ends, in rad (``None`` when nothing was sent)
    setpoint: np.ndarray | None
    #: the largest distance between measured joints and targets at the end, in rad (``nan`` when unknown)
    error: float


def ramp(setpoint: np.ndarray, targets: np.ndarray, max_step: np.ndarray) -> tuple[np.ndarray, float]:
    """
    The joint-space segment one control period executes: along the straight line from ``setpoint`` to ``targets``,
    all joints arriving together, no joint moving more than its ``max_step``. This is what
    :class:`~aubo_envs.robot.MujocoBackend` does in one period.

    :param setpoint: where the previous segment ended, in rad
    :param targets: the joint targets, in rad
    :param max_step: the largest move of each joint in one period, in rad (velocity limit times period)
    :return: where the segment ends, and the share of the period it takes (1.0 when the targets are out of reach)
    """
    gap = targets - setpoint
    periods = float(np.max(np.abs(gap) / max_step))
    if periods <= 1.0:
        return targets.copy(), periods
    return setpoint + gap / periods, 1.0


@dataclass
class _Latest:
    stamp: float
    positions: np.ndarray
    velocities: np.ndarray


class RosJointBackend:
    """
    The Aubo i5 over ROS 1: joint targets out as ``trajectory_msgs/JointTrajectory``, joint states in as
    ``sensor_msgs/JointState``.

    Every :meth:`command` sends one segment: from where the previous one ended towards the targets, as far as the
    joints get in one ``control_period`` at ``speed_scale`` times the Aubo i5's velocity limits, scheduled in the
    robot's clock (the stamps of its joint states) to start ``start_delay`` after its latest state. It then waits for
    the first joint state stamped after the period and returns it. ``speed_scale`` slows the robot's clock: the
    segment the simulation runs in 50 ms takes 50 ms / ``speed_scale`` on the robot, and the velocities returned are
    the measured ones divided by ``speed_scale``, i.e. in the env's time, as the policy was trained. Targets outside
    ``position_limits`` (or not finite), and any command while the arm is further than ``max_tracking_error`` from its
    set-point, are refused before anything is sent. :meth:`reset` moves the arm to the start along a straight joint
    line at the scaled speed and waits until it has settled there.

    rospy is imported on first use; a node named ``node_name`` (made unique) is started unless this process already
    runs one. The master is the one ``ROS_MASTER_URI`` names.

    :param command_topic: where the trajectories go (resolved in the node's namespace)
    :param state_topic: where the joint states come from
    :param joint_name_map: the robot's name of each env joint
    :param control_period: seconds of env time one command lasts (the envs' 0.05)
    :param speed_scale: share of the Aubo i5's velocity limits to move at, in (0, 1]; slow by default
    :param max_velocity: the velocity limit of each env joint at ``speed_scale=1``, rad/s, at most the Aubo i5's
    :param position_limits: (low, high) of each env joint in rad; ``None``: +-3.04 for every joint
    :param timeout: seconds to wait for joint states beyond the time a command or reset should take
    :param connect_timeout: seconds to wait for the first joint state and for the driver to subscribe
    :param start_delay: robot-clock seconds between the latest joint state and the start of the next segment (covers
        the message's way to the robot)
    :param reach_tolerance: largest joint error (rad) at which a command counts as reached and a reset as arrived
    :param settle_velocity: largest joint speed (rad/s, robot time) at which a reset counts as settled
    :param max_tracking_error: largest distance (rad) between measured joints and the set-point before commands are
        refused (the arm is blocked, or something else moves it)
    :param node_name: name of the ROS node this process starts if it has none
    """

    def __init__(
        self,
        *,
        command_topic: str = "joint_path_command",
        state_topic: str = "joint_states",
        joint_name_map: Mapping[str, str] = AUBO_JOINT_NAMES,
        control_period: float = 0.05,
        speed_scale: float = 0.1,
        max_velocity: Mapping[str, float] = AUBO_I5_MAX_VELOCITY,
        position_limits: Mapping[str, tuple[float, float]] | None = None,
        timeout: float = 2.0,
        connect_timeout: float = 10.0,
        start_delay: float = 0.01,
        reach_tolerance: float = 0.01,
        settle_velocity: float = 0.05,
        max_tracking_error: float = 0.3,
        node_name: str = "aubo_envs_backend",
    ) -> None:
        if not 0.0 < speed_scale <= 1.0:
            raise ValueError(f"{speed_scale=} must be in (0, 1]: the share of the Aubo i5's velocity limits to move at")
        for name, value in {
            "control_period": control_period,
            "timeout": timeout,
            "connect_timeout": connect_timeout,
            "reach_tolerance": reach_tolerance,
            "settle_velocity": settle_velocity,
            "max_tracking_error": max_tracking_error,
        }.items():
            if not value > 0:
                raise ValueError(f"{name}={value!r} must be > 0")
        if not start_delay >= 0:
            raise ValueError(f"{start_delay=} must be >= 0 seconds")
        missing = [name for name in JOINT_NAMES if name not in joint_name_map]
        if missing:
            raise ValueError(
                f"joint_name_map lacks the env joints {missing}; map each of {list(JOINT_NAMES)} to a robot joint"
            )
        for name in JOINT_NAMES:
            if name not in max_velocity or not 0 < max_velocity[name] <= AUBO_I5_MAX_VELOCITY[name]:
                raise ValueError(
                    f"max_velocity[{name!r}]={max_velocity.get(name)} must be in (0, {AUBO_I5_MAX_VELOCITY[name]}] rad/s, "
                    "the Aubo i5's limit"
                )
        limits = position_limits or {name: (-AUBO_I5_POSITION_LIMIT, AUBO_I5_POSITION_LIMIT) for name in JOINT_NAMES}
        for name in JOINT_NAMES:
            low, high = limits.get(name, (math.nan, math.nan))
            if not -AUBO_I5_POSITION_LIMIT <= low < high <= AUBO_I5_POSITION_LIMIT:
                raise ValueError(
                    f"position_limits[{name!r}]={limits.get(name)} must be (low, high) within "
                    f"+-{AUBO_I5_POSITION_LIMIT} rad, the Aubo i5's range"
                )
        self.joint_names = JOINT_NAMES
        self.robot_joint_names = tuple(joint_name_map[name] for name in JOINT_NAMES)
        self.control_period = control_period
        self.speed_scale = speed_scale
        self.timeout, self.connect_timeout, self.start_delay = timeout, connect_timeout, start_delay
        self.reach_tolerance, self.settle_velocity = reach_tolerance, settle_velocity
        self.max_tracking_error = max_tracking_error
        self.low = np.array([limits[name][0] for name in JOINT_NAMES])
        self.high = np.array([limits[name][1] for name in JOINT_NAMES])
        #: The env's velocity limits (rad/s of env time); the robot moves at ``speed_scale`` times them.
        self.max_velocity = np.array([max_velocity[name] for name in JOINT_NAMES])
        #: What became of the last command or reset (``None`` before the first).
        self.last_report: CommandReport | None = None
        self._condition = threading.Condition()
        self._latest: _Latest | None = None
        self._seen_names: tuple[str, ...] = ()
        self._closed = False
        #: Whether :meth:`close` got the stop command out.
        self.stopped_on_close = False
        self._moved = False
        self._ros: Ros = load_ros()
        self._connect(command_topic, state_topic, node_name)

    # --- connection ------------------------------------------------------------------------------------------------

    def _connect(self, command_topic: str, state_topic: str, node_name: str) -> None:
        ros = self._ros
        master = ros.rosgraph.get_master_uri()
        if not ros.rosgraph.is_master_online(master_uri=master):
            raise RobotConnectionError(
                f"no ROS master at {master} (ROS_MASTER_URI): start roscore, the robot's bringup or "
                "`roslaunch aubo_envs aubo_i5_sim.launch`, or point ROS_MASTER_URI at the master"
            )
        if not ros.rospy.core.is_initialized():
            ros.rospy.init_node(node_name, anonymous=True, disable_signals=True)
        self._subscriber = ros.rospy.Subscriber(
            state_topic, ros.JointStateMsg, self._on_joint_state, queue_size=10, tcp_nodelay=True
        )
        self.state_topic = self._subscriber.resolved_name
        with warnings.catch_warnings():
            # No queue_size: publish() writes to the socket before it returns, so a stop is out before close().
            warnings.simplefilter("ignore", SyntaxWarning)
            self._publisher = ros.rospy.Publisher(command_topic, ros.JointTrajectoryMsg)
        self.command_topic = self._publisher.resolved_name
        try:
            self._wait_for_first_state()
            self._wait_for_subscriber()
        except BaseException:
            self._unregister()
            raise
        assert self._latest is not None
        self._setpoint = self._latest.positions.copy()
        self._segment_end = self._latest.stamp

    def _wait_for_first_state(self) -> None:
        deadline = time.monotonic() + self.connect_timeout
        with self._condition:
            self._condition.wait_for(lambda: self._latest is not None or bool(self._seen_names), timeout=self.connect_timeout)
            # States without all the joints are coming: give a complete one a second more, not the whole timeout.
            grace = min(1.0, deadline - time.monotonic())
            self._condition.wait_for(lambda: self._latest is not None, timeout=max(grace, 0.0))
            if self._latest is not None:
                return
            if self._seen_names:
                missing = [name for name in self.robot_joint_names if name not in self._seen_names]
                raise JointNameError(
                    f"the joint states on {self.state_topic} have no joints {missing} (they name {list(self._seen_names)}): "
                    f"pass joint_name_map={{env joint: robot joint}} for the env joints {list(JOINT_NAMES)}"
                )
        raise RobotConnectionError(
            f"no sensor_msgs/JointState on {self.state_topic} within {self.connect_timeout} s: start the robot's driver "
            "(or aubo-sim-node) or pass state_topic"
        )

    def _wait_for_subscriber(self) -> None:
        deadline = time.monotonic() + self.connect_timeout
        while self._publisher.get_num_connections() == 0:
            if time.monotonic() >= deadline:
                raise RobotConnectionError(
                    f"nothing subscribes to {self.command_topic} within {self.connect_timeout} s: start the robot's "
                    "trajectory driver (or aubo-sim-node) or pass command_topic"
                )
            time.sleep(0.02)

    def _on_joint_state(self, message: Any) -> None:
        names = tuple(message.name)
        try:
            index = [names.index(name) for name in self.robot_joint_names]
        except ValueError:
            # Other publishers (a gripper, say) may share the topic: only a complete arm state counts.
            with self._condition:
                self._seen_names = names
                self._condition.notify_all()
            return
        positions = np.array([message.position[i] for i in index], dtype=np.float64)
        stamp = message.header.stamp.to_sec() or self._ros.rospy.get_time()
        with self._condition:
            previous = self._latest
            if len(message.velocity) == len(names):
                velocities = np.array([message.velocity[i] for i in index], dtype=np.float64)
            elif previous is not None and stamp > previous.stamp:
                # aubo_driver publishes positions only: differentiate.
                velocities = (positions - previous.positions) / (stamp - previous.stamp)
            else:
                velocities = np.zeros(len(index))
            self._latest = _Latest(stamp, positions, velocities)
            self._condition.notify_all()

    def _check_open(self) -> None:
        if self._closed:
            raise RobotConnectionError(f"this {type(self).__name__} is closed; make a new one to drive the robot again")

    def _state_after(self, stamp: float, wall_timeout: float) -> _Latest | None:
        with self._condition:
            self._condition.wait_for(lambda: self._latest is not None and self._latest.stamp >= stamp, timeout=wall_timeout)
            latest = self._latest
        return latest if latest is not None and latest.stamp >= stamp else None

    def _current(self) -> _Latest:
        with self._condition:
            assert self._latest is not None
            return self._latest

    # --- sending ---------------------------------------------------------------------------------------------------

    def _refuse(self, targets: np.ndarray, reason: str) -> NoReturn:
        self.last_report = CommandReport("refused", reason, targets, None, math.nan)
        raise CommandRefused(f"refused joint targets {np.round(targets, 4).tolist()}: {reason}; nothing was sent")

    def _checked(self, targets: Any) -> np.ndarray:
        targets = np.asarray(targets, dtype=np.float64)
        if targets.shape != (len(JOINT_NAMES),):
            self._refuse(
                np.full(len(JOINT_NAMES), np.nan), f"pass one target per joint {list(JOINT_NAMES)}, not shape {targets.shape}"
            )
        if not np.all(np.isfinite(targets)):
            self._refuse(targets, "targets must be finite numbers")
        outside = [
            f"{name}={value:.3f} rad outside [{low}, {high}]"
            for name, value, low, high in zip(JOINT_NAMES, targets, self.low, self.high)
            if not low <= value <= high
        ]
        if outside:
            self._refuse(targets, ", ".join(outside))
        return targets

    def _send(self, start: float, points: list[tuple[np.ndarray, np.ndarray, float]]) -> None:
        ros = self._ros
        if self._publisher.get_num_connections() == 0:
            raise RobotConnectionError(
                f"nothing subscribes to {self.command_topic} any more: the robot's driver (or aubo-sim-node) stopped; "
                "nothing was sent"
            )
        message = ros.JointTrajectoryMsg()
        message.header.stamp = ros.rospy.Time.from_sec(start)
        message.joint_names = list(self.robot_joint_names)
        for positions, velocities, time_from_start in points:
            point = ros.JointTrajectoryPointMsg()
            point.positions = positions.tolist()
            point.velocities = velocities.tolist()
            point.accelerations = [0.0] * len(positions)  # aubo_controller's interpolation reads them
            point.time_from_start = ros.rospy.Duration.from_sec(time_from_start)
            message.points.append(point)
        self._publisher.publish(message)
        self._moved = True

    def _env_state(self, latest: _Latest) -> JointState:
        return JointState(latest.positions.copy(), latest.velocities / self.speed_scale)

    def command(self, targets: np.ndarray) -> JointState:
        """
        Send the segment one control period executes towards ``targets`` and wait for the state at its end.

        :param targets: joint position targets in rad, env order
        :return: the joint state at the end of the period (velocities in env time)
        :raise CommandRefused: a target is outside the limits or the arm is off its set-point; nothing was sent
        :raise RobotTimeoutError: no joint state stamped after the period arrived within ``timeout``
        """
        self._check_open()
        targets = self._checked(targets)
        latest = self._current()
        off = np.abs(latest.positions - self._setpoint)
        if off.max() > self.max_tracking_error:
            joint = JOINT_NAMES[int(off.argmax())]
            self._refuse(
                targets,
                f"the arm is {off.max():.3f} rad from its set-point on {joint} (blocked, or moved by something else), "
                f"more than max_tracking_error={self.max_tracking_error}; reset the env",
            )
        end, share = ramp(self._setpoint, targets, self.max_velocity * self.control_period)
        period = self.control_period / self.speed_scale  # robot seconds
        start = max(latest.stamp + self.start_delay, self._segment_end)
        duration = share * period
        if duration > 1e-9:
            velocity = (end - self._setpoint) / duration
            self._send(start, [(self._setpoint, velocity, 0.0), (end, velocity, duration)])
        else:
            still = np.zeros(len(JOINT_NAMES))
            self._send(start, [(self._setpoint, still, 0.0), (end, still, period)])
        self._setpoint, self._segment_end = end, start + duration
        state = self._state_after(start + period, wall_timeout=period + self.start_delay + self.timeout)
        if state is None:
            self._timed_out(targets, end)
        error = float(np.max(np.abs(state.positions - targets)))
        status = "reached" if error <= self.reach_tolerance else "moving"
        self.last_report = CommandReport(status, f"largest joint error {error:.4f} rad", targets, end, error)
        return self._env_state(state)

    def _timed_out(self, targets: np.ndarray, setpoint: np.ndarray | None) -> NoReturn:
        reason = (
            f"no joint state on {self.state_topic} for {self.timeout} s past the expected end: the robot's driver "
            "(or aubo-sim-node) stopped or the network is down; the arm holds its last set-point"
        )
        self.last_report = CommandReport("timed_out", reason, targets, setpoint, math.nan)
        raise RobotTimeoutError(reason)

    def reset(self, positions: np.ndarray) -> JointState:
        """
        Move the arm from where it is to ``positions`` along a straight joint line, rest to rest, at the scaled
        speed, and wait until it has settled there.

        :param positions: joint positions in rad, env order
        :return: the joint state once settled (velocities in env time)
        :raise CommandRefused: a position is outside the limits; nothing was sent
        :raise RobotTimeoutError: the arm did not settle within the move's duration plus ``timeout``
        """
        self._check_open()
        targets = self._checked(positions)
        latest = self._current()
        start = max(latest.stamp + self.start_delay, self._segment_end)
        # The peak speed of the rest-to-rest profile stays within the scaled limits.
        robot_velocity = self.speed_scale * self.max_velocity
        duration = max(float(np.max(REST_TO_REST_PEAK * np.abs(targets - latest.positions) / robot_velocity)), 0.1)
        still = np.zeros(len(JOINT_NAMES))
        self._send(start, [(latest.positions, still, 0.0), (targets, still, duration)])
        self._setpoint, self._segment_end = targets, start + duration
        deadline = time.monotonic() + self.start_delay + duration + self.timeout
        state = self._state_after(start + duration, wall_timeout=self.start_delay + duration + self.timeout)
        while state is not None:
            error = np.abs(state.positions - targets)
            if error.max() <= self.reach_tolerance and np.abs(state.velocities).max() <= self.settle_velocity:
                self.last_report = CommandReport(
                    "reached", f"settled, largest joint error {error.max():.4f} rad", targets, targets, float(error.max())
                )
                return self._env_state(state)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                joint = JOINT_NAMES[int(error.argmax())]
                reason = (
                    f"the arm did not settle at the reset pose within {duration + self.timeout:.1f} s: {joint} is "
                    f"{error.max():.4f} rad off (reach_tolerance={self.reach_tolerance})"
                )
                self.last_report = CommandReport("timed_out", reason, targets, targets, float(error.max()))
                raise RobotTimeoutError(reason)
            state = self._state_after(state.stamp + 1e-6, wall_timeout=min(remaining, self.timeout))
        self._timed_out(targets, targets)

    def stop(self) -> bool:
        """
        Stop the arm where it is: send an empty trajectory, which ROS-Industrial drivers (and ``aubo-sim-node``) take
        as a stop. The next command starts from the measured joints.

        :return: whether the stop went out (``False``: nothing subscribes to the command topic any more)
        """
        self._check_open()
        sent = self._publisher.get_num_connections() > 0
        if sent:
            message = self._ros.JointTrajectoryMsg()
            message.joint_names = list(self.robot_joint_names)
            self._publisher.publish(message)
        latest = self._current()
        self._setpoint, self._segment_end = latest.positions.copy(), latest.stamp
        return sent

    def read(self) -> JointState:
        """:return: the latest joint state (velocities in env time)"""
        return self._env_state(self._current())

    def close(self) -> None:
        """
        Stop the arm (if this backend has moved it) and leave the topics; calling it twice is harmless. The process's
        ROS node stays up. :attr:`stopped_on_close` says whether a stop went out.
        """
        if self._closed:
            return
        try:
            # A backend that never moved the arm leaves it alone: someone else may be driving it.
            self.stopped_on_close = self._moved and self.stop()
        except Exception:
            pass  # closing a dead connection must not hide the error that ended the episode
        self._closed = True
        self._unregister()

    def _unregister(self) -> None:
        self._subscriber.unregister()
        self._publisher.unregister()

    # --- copying ---------------------------------------------------------------------------------------------------

    def __deepcopy__(self, memo: dict[int, Any]) -> RosJointBackend:
        # gymnasium deep-copies env specs, whose kwargs hold this backend: share the one live connection.
        return self

    def __copy__(self) -> RosJointBackend:
        return self

    def __reduce__(self) -> NoReturn:
        raise TypeError(
            f"{type(self).__name__} on {self.command_topic} cannot be pickled: an env cannot carry a live robot "
            "connection to another process; build the env and its backend where it is stepped (DummyVecEnv, not "
            "SubprocVecEnv)"
        )
