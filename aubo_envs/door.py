"""DoorOpening: the Aubo i5 pushes a hinged door open to a target angle."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from aubo_envs.base import AuboGoalEnv
from aubo_envs.robot import MujocoBackend

#: Orientation the tool keeps (columns: tool x, y, z in the world): the finger points along +x, at the door.
TOOL_ROTATION = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
#: An elbow-up arm pose with the tool at (0.33, -0.26, 0.44) pointing at the door; IK starts every reset from here.
HOME_JOINTS = np.array([1.4906, -0.3077, -1.7942, 1.6552, -0.0802, 1.5708])
#: The box the tool tip starts in at every reset (low corner, high corner), in front of the door near the handle.
START_TIP_BOX = (np.array([0.30, -0.30, 0.38]), np.array([0.36, -0.18, 0.48]))
#: The box tool-tip targets are clipped to: it keeps the arm off the floor and within reach.
WORKSPACE_BOX = (np.array([0.15, -0.6, 0.15]), np.array([0.95, 0.35, 0.85]))
#: Distance from the handle's grip point to the door's face along the door's normal (m), from door_scene.xml.
HANDLE_STANDOFF = 0.06


class DoorOpeningEnv(AuboGoalEnv):
    """
    Push a door on a damped hinge open to a target angle with the tool tip of a simulated Aubo i5.

    Actions (3,) in [-1, 1] move the tool-tip target by up to ``max_tip_step`` m along x, y and z from the measured tip
    position; damped-least-squares IK on all six joints turns the target (with the tool held pointing at the door) into
    joint targets for the position servos. Cartesian actions make the pushing learnable, as the authors' mocap xyz
    actions did, while the arm stays a real jointed robot whose contacts with the door are MuJoCo contacts.

    Observation ``observation`` (23,): tool-tip position (3), joint positions (6) and velocities (6), door angle and
    angular velocity (2), handle position (3), handle minus tip (3). ``achieved_goal`` is the door's hinge angle (1,)
    and ``desired_goal`` the target angle (1,), drawn per episode from ``target_range``; success is an angle error
    below ``angle_tolerance``. The reward, sparse ``-(error >= tolerance)`` or dense ``-error``, depends on the goals
    only, so HER can relabel any hinge angle the door went through as a goal.

    :param reward_type: ``"sparse"`` or ``"dense"``
    :param angle_tolerance: success tolerance on the hinge angle in rad
    :param target_range: (low, high) of the uniformly sampled target opening angle in rad, within the hinge's (0, 1.4)
    :param max_tip_step: largest tool-tip target move per step in m
    :param render_mode: ``None`` or ``"rgb_array"``
    :param width: rendered image width in pixels
    :param height: rendered image height in pixels
    :param camera: scene camera for rendering
    """

    def __init__(
        self,
        *,
        reward_type: str = "sparse",
        angle_tolerance: float = 0.05,
        target_range: tuple[float, float] = (0.3, 0.9),
        max_tip_step: float = 0.05,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera: str = "door_view",
    ) -> None:
        if reward_type not in ("sparse", "dense"):
            raise ValueError(f"{reward_type=} must be 'sparse' or 'dense'")
        if angle_tolerance <= 0:
            raise ValueError(f"{angle_tolerance=} must be a positive angle in rad")
        low, high = target_range
        if not 0.0 < low <= high < 1.4:
            raise ValueError(f"{target_range=} must be (low, high) with 0 < low <= high < 1.4 rad (the hinge's range)")
        if max_tip_step <= 0:
            raise ValueError(f"{max_tip_step=} must be a positive distance in m")
        init_kwargs = {key: value for key, value in locals().items() if key not in ("self", "__class__", "low", "high")}
        # The door exists only in the simulation, so this task always runs on the MuJoCo backend.
        super().__init__(
            asset="door_scene.xml",
            init_kwargs=init_kwargs,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
            backend=None,
        )
        assert isinstance(self.backend, MujocoBackend)  # built by the base class from backend=None
        self._simulation: MujocoBackend = self.backend
        self.reward_type, self.angle_tolerance = reward_type, angle_tolerance
        self.target_range, self.max_tip_step = (float(low), float(high)), max_tip_step
        self._door_origin = self.model.body("door").pos.copy()
        self._handle_local = self.model.site("handle").pos.copy()
        self._target_marker = self.model.site("target_handle").id
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, shape=(23,), dtype=np.float64),
                "achieved_goal": spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64),
                "desired_goal": spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64),
            }
        )
        self.target_angle = np.array([low])

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        Reward of goal pairs, vectorised over any leading batch dimensions (as HER relabels them).

        :param achieved_goal: hinge angles, shape (..., 1)
        :param desired_goal: target angles, shape (..., 1)
        :param info: ignored (the reward depends on the goals only)
        :return: the rewards, shape (...)
        """
        error = np.abs(np.asarray(achieved_goal) - np.asarray(desired_goal))[..., 0]
        if self.reward_type == "sparse":
            return -(error >= self.angle_tolerance).astype(np.float64)
        return -error

    def _is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        return np.abs(achieved_goal - desired_goal)[..., 0] < self.angle_tolerance

    @property
    def door_angle(self) -> float:
        """:return: the hinge angle in rad (0 closed, positive open)"""
        return self._simulation.read_joint("door_hinge")[0]

    def handle_position(self, door_angle: float) -> np.ndarray:
        """
        :param door_angle: hinge angle in rad
        :return: world position of the handle's grip point when the door stands at ``door_angle``
        """
        cos, sin = np.cos(door_angle), np.sin(door_angle)
        x, y, z = self._handle_local
        return self._door_origin + np.array([cos * x - sin * y, sin * x + cos * y, z])

    def _reset_task(self, options: dict[str, Any]) -> None:
        """Reset options: ``"target_angle"`` (rad, within the hinge's range) overrides the sampled target."""
        unknown = set(options) - {"target_angle"}
        if unknown:
            raise ValueError(f"reset options {sorted(unknown)} are not supported; DoorOpening accepts 'target_angle'")
        target = self.np_random.uniform(*self.target_range)
        tip = self.np_random.uniform(*START_TIP_BOX)
        if "target_angle" in options:
            target = float(options["target_angle"])
            if not 0.0 < target < 1.4:
                raise ValueError(f"options['target_angle']={target} must lie in the hinge's range (0, 1.4) rad")
        self.target_angle = np.array([target])
        self.model.site_pos[self._target_marker] = self.handle_position(target)
        start = self.kinematics.solve_ik(HOME_JOINTS, tip, TOOL_ROTATION, iterations=30)
        self.joint_state = self.backend.reset(start)

    def _apply_action(self, action: np.ndarray) -> None:
        # Targets start from the measured tip, so pushing against the door never winds up into large forces.
        tip, _ = self.kinematics.site_pose(self.joint_state.positions)
        target = np.clip(tip + self.max_tip_step * action, *WORKSPACE_BOX)
        joint_targets = self.kinematics.solve_ik(self.joint_state.positions, target, TOOL_ROTATION)
        self.joint_state = self.backend.command(joint_targets)

    def _get_obs(self) -> dict[str, np.ndarray]:
        tip, _ = self.kinematics.site_pose(self.joint_state.positions)
        angle, angular_velocity = self._simulation.read_joint("door_hinge")
        handle = self.handle_position(angle)
        door = np.array([angle, angular_velocity])
        return {
            "observation": np.concatenate(
                [tip, self.joint_state.positions, self.joint_state.velocities, door, handle, handle - tip]
            ),
            "achieved_goal": np.array([angle]),
            "desired_goal": self.target_angle.copy(),
        }

    def _task_state(self) -> dict[str, Any]:
        return {"target_angle": self.target_angle.copy()}

    def _set_task_state(self, state: dict[str, Any]) -> None:
        self.target_angle = state["target_angle"].copy()
        self.model.site_pos[self._target_marker] = self.handle_position(float(self.target_angle[0]))
