"""
The seam between the tasks and the robot: joint targets in, joint states out.

The tasks only call :class:`JointBackend`. :class:`MujocoBackend` is the simulated Aubo i5;
:class:`aubo_envs.ros.RosJointBackend` drives a real arm (or ``aubo-sim-node``) over ROS 1 with the same members, so it
drops in without touching the task logic.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

#: Joint velocity limits of the Aubo i5 in rad/s (URDF/datasheet): 3.14 for the three big joints, 2.6 for the wrists.
AUBO_I5_MAX_VELOCITY: dict[str, float] = {
    "shoulder": 3.14,
    "upperArm": 3.14,
    "foreArm": 3.14,
    "wrist1": 2.6,
    "wrist2": 2.6,
    "wrist3": 2.6,
}


def load_model(asset: str) -> mujoco.MjModel:
    """
    Compile one of the MJCF scenes shipped in ``aubo_envs/assets``.

    :param asset: file name inside the package's ``assets`` folder, e.g. ``"aubo_i5.xml"``
    :return: the compiled model
    """
    path = resources.files("aubo_envs") / "assets" / asset
    if not path.is_file():
        raise ValueError(
            f"{asset=} is not a file in aubo_envs/assets; pass 'aubo_i5.xml', 'reach_scene.xml' or 'door_scene.xml'"
        )
    return mujoco.MjModel.from_xml_path(str(path))


@dataclass(frozen=True)
class JointState:
    """Measured state of the controlled joints, in the order of :attr:`JointBackend.joint_names`."""

    positions: np.ndarray
    velocities: np.ndarray


@runtime_checkable
class JointBackend(Protocol):
    """What a task needs from a robot: place it, send it joint targets, read its joints."""

    #: Names of the joints that targets and states refer to, in order.
    joint_names: tuple[str, ...]
    #: Seconds of robot time that one :meth:`command` lasts.
    control_period: float

    def reset(self, positions: np.ndarray) -> JointState:
        """
        Put the robot at rest at ``positions`` (a simulator teleports; a real arm would move there first).

        :param positions: joint positions in rad
        :return: the joint state afterwards
        """

    def command(self, targets: np.ndarray) -> JointState:
        """
        Drive the joints towards ``targets`` for one control period.

        :param targets: joint position targets in rad
        :return: the joint state at the end of the period
        """

    def close(self) -> None:
        """Release the robot (stop it and close the connection); calling it twice is harmless."""


class MujocoBackend:
    """
    The simulated arm: position servos on the joints of a MuJoCo model.

    Each :meth:`command` moves the servo set-points towards the targets along a straight line in joint space, no
    faster than the joints' velocity limits (as a trajectory executor such as MoveIt would), while it steps the
    physics ``frame_skip`` times.

    :param model: compiled MuJoCo model with one position actuator named after each joint in ``joint_names``
    :param joint_names: the controlled joints, in order
    :param frame_skip: physics steps per control period
    :param max_velocity: set-point speed limit per joint in rad/s
    """

    def __init__(
        self,
        *,
        model: mujoco.MjModel,
        joint_names: tuple[str, ...],
        frame_skip: int,
        max_velocity: dict[str, float] = AUBO_I5_MAX_VELOCITY,
    ) -> None:
        if frame_skip < 1:
            raise ValueError(f"{frame_skip=} must be a positive number of physics steps per control period")
        self.model = model
        self.data = mujoco.MjData(model)
        self.joint_names = tuple(joint_names)
        self.frame_skip = frame_skip
        self.control_period = frame_skip * model.opt.timestep
        self._qpos_ids = np.array([model.jnt_qposadr[model.joint(name).id] for name in self.joint_names])
        self._dof_ids = np.array([model.jnt_dofadr[model.joint(name).id] for name in self.joint_names])
        self._actuator_ids = np.array([model.actuator(name).id for name in self.joint_names])
        self._max_setpoint_step = np.array([max_velocity[name] for name in self.joint_names]) * model.opt.timestep

    def read(self) -> JointState:
        """:return: the current joint state (copies, safe to keep)"""
        return JointState(self.data.qpos[self._qpos_ids].copy(), self.data.qvel[self._dof_ids].copy())

    def read_joint(self, name: str) -> tuple[float, float]:
        """
        Any one-degree-of-freedom joint of the simulated scene, controlled or not (the door's hinge).

        :param name: the joint's name in the model
        :return: its position and velocity
        """
        joint = self.model.joint(name)
        return float(self.data.qpos[joint.qposadr[0]]), float(self.data.qvel[joint.dofadr[0]])

    def scene_positions(self) -> np.ndarray:
        """:return: a copy of every joint position of the scene (``qpos``), to draw it"""
        return self.data.qpos.copy()

    def get_state(self) -> np.ndarray:
        """:return: MuJoCo's full integration state (time, positions, velocities, set-points, ...), for pickling"""
        state = np.zeros(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_getState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        return state

    def set_state(self, state: np.ndarray) -> None:
        """
        Continue from a state that :meth:`get_state` returned.

        :param state: the integration state
        """
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=np.float64), mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)

    def servo_step(self, setpoints: np.ndarray) -> None:
        """
        One physics step with the servo set-points at ``setpoints`` (a trajectory executor such as ``aubo-sim-node``
        moves them itself, physics step by physics step).

        :param setpoints: one set-point per controlled joint in rad
        """
        self.data.ctrl[self._actuator_ids] = setpoints
        mujoco.mj_step(self.model, self.data)

    @property
    def setpoints(self) -> np.ndarray:
        """:return: a copy of the servo set-points of the controlled joints in rad"""
        return self.data.ctrl[self._actuator_ids].copy()

    @property
    def time(self) -> float:
        """:return: simulated seconds since the last :meth:`reset`"""
        return float(self.data.time)

    def close(self) -> None:
        """Nothing to release: the simulation is freed with the object."""

    def reset(self, positions: np.ndarray) -> JointState:
        """
        Reset the whole simulation (every other joint to its reference pose) with the arm at rest at ``positions``.

        :param positions: joint positions in rad
        :return: the joint state afterwards
        """
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qpos_ids] = positions
        self.data.ctrl[self._actuator_ids] = positions
        mujoco.mj_forward(self.model, self.data)
        return self.read()

    def command(self, targets: np.ndarray) -> JointState:
        """
        Ramp the servo set-points towards ``targets`` within the velocity limits while stepping the physics.

        :param targets: joint position targets in rad
        :return: the joint state at the end of the control period
        """
        targets = np.asarray(targets, dtype=np.float64)
        # All joints move along the straight line in joint space and arrive together, as MoveIt times a joint-space
        # path: each physics step advances the set-point by the largest fraction that keeps every joint in its limit.
        gap = targets - self.data.ctrl[self._actuator_ids]
        steps_needed = float(np.max(np.abs(gap) / self._max_setpoint_step))
        ramp_steps = min(self.frame_skip, int(np.ceil(steps_needed)))
        for _ in range(ramp_steps):
            gap = targets - self.data.ctrl[self._actuator_ids]
            fraction = min(1.0, float(np.min(self._max_setpoint_step / np.maximum(np.abs(gap), 1e-12))))
            self.data.ctrl[self._actuator_ids] += fraction * gap
            mujoco.mj_step(self.model, self.data)
        if ramp_steps < self.frame_skip:
            # The set-point has arrived: step the rest of the period in one call, which is much faster.
            mujoco.mj_step(self.model, self.data, nstep=self.frame_skip - ramp_steps)
        return self.read()
