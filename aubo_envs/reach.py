"""AuboReach: move four joints of the Aubo i5 to a goal joint configuration."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from aubo_envs.base import AuboGoalEnv
from aubo_envs.robot import JointBackend

#: The dissertation's fixed goal for shoulder, upperArm, foreArm and wrist1 in rad.
FIXED_GOAL = np.array([-0.503, 0.605, -1.676, 1.391])
#: Each moving joint stays within +-1.7 rad.
JOINT_LIMIT = 1.7
#: The four moving joints (the first four of the arm); wrist2 and wrist3 are held at 0.
N_MOVING = 4
#: Every link must stay this far above the floor in sampled start and goal configurations (m).
FLOOR_CLEARANCE = 0.02


class AuboReachEnv(AuboGoalEnv):
    """
    Reach a joint configuration with the shoulder, upperArm, foreArm and wrist1 joints of a simulated Aubo i5.

    Observation ``observation``: the four joint positions and velocities (8,); ``achieved_goal``: the four joint
    positions (4,); ``desired_goal``: the goal configuration (4,). Success is a Euclidean joint-space distance below
    ``distance_threshold``; the sparse reward is ``-(distance >= threshold)``, the dense one ``-distance``.

    :param goal: ``"random"``: start and goal are drawn uniformly from [-1.7, 1.7]^4 at every reset, rejecting any
        configuration that puts a link into the floor; ``"fixed"``: start upright at zero, goal
        [-0.503, 0.605, -1.676, 1.391] (the dissertation's)
    :param action_mode: ``"delta"``: the joint targets move by ``joint_step * action`` (the authors' random
        variant); ``"absolute"``: the joint targets are ``1.7 * action`` (the authors' fixed variant)
    :param reward_type: ``"sparse"`` or ``"dense"``
    :param joint_step: largest target change per step in ``"delta"`` mode, in rad. The authors' env added
        ``0.05 * a`` with ``a`` in [-1.7, 1.7] unclipped, i.e. up to 0.085 rad: pass 0.085 for their setting. Both it
        and the default 0.1 cross the 3.4 rad range within 50 steps.
    :param distance_threshold: success radius in rad
    :param render_mode: ``None`` or ``"rgb_array"``
    :param width: rendered image width in pixels
    :param height: rendered image height in pixels
    :param camera: scene camera for rendering
    :param backend: the robot that executes the joint targets; ``None`` simulates it in MuJoCo
    """

    def __init__(
        self,
        *,
        goal: str = "random",
        action_mode: str = "delta",
        reward_type: str = "sparse",
        joint_step: float = 0.1,
        distance_threshold: float = 0.1,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera: str = "overview",
        backend: JointBackend | None = None,
    ) -> None:
        if goal not in ("random", "fixed"):
            raise ValueError(f"{goal=} must be 'random' or 'fixed'")
        if action_mode not in ("delta", "absolute"):
            raise ValueError(f"{action_mode=} must be 'delta' or 'absolute'")
        if reward_type not in ("sparse", "dense"):
            raise ValueError(f"{reward_type=} must be 'sparse' or 'dense'")
        if joint_step <= 0:
            raise ValueError(f"{joint_step=} must be a positive angle in rad")
        if distance_threshold <= 0:
            raise ValueError(f"{distance_threshold=} must be a positive angle in rad")
        init_kwargs = {key: value for key, value in locals().items() if key not in ("self", "__class__")}
        super().__init__(
            asset="reach_scene.xml",
            init_kwargs=init_kwargs,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
            backend=backend,
        )
        self.goal_mode, self.action_mode, self.reward_type = goal, action_mode, reward_type
        self.joint_step, self.distance_threshold = joint_step, distance_threshold
        self.action_space = spaces.Box(-1.0, 1.0, shape=(N_MOVING,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, shape=(2 * N_MOVING,), dtype=np.float64),
                "achieved_goal": spaces.Box(-np.inf, np.inf, shape=(N_MOVING,), dtype=np.float64),
                "desired_goal": spaces.Box(-np.inf, np.inf, shape=(N_MOVING,), dtype=np.float64),
            }
        )
        self._goal_marker = self.model.site("goal_tip").id
        self.goal = FIXED_GOAL.copy()
        self.joint_targets = np.zeros(N_MOVING)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        Reward of goal pairs, vectorised over any leading batch dimensions (as HER relabels them).

        :param achieved_goal: reached joint positions, shape (..., 4)
        :param desired_goal: goal joint positions, shape (..., 4)
        :param info: ignored (the reward depends on the goals only)
        :return: the rewards, shape (...)
        """
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        if self.reward_type == "sparse":
            return -(distance >= self.distance_threshold).astype(np.float64)
        return -distance

    def _is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1) < self.distance_threshold

    def _clear_of_floor(self, configuration: np.ndarray) -> bool:
        return self.kinematics.lowest_point(np.concatenate([configuration, np.zeros(2)])) >= FLOOR_CLEARANCE

    def _sample_configuration(self) -> np.ndarray:
        # About 70 % of uniform draws keep every link above the floor, so this loop ends after a few tries.
        while True:
            configuration = self.np_random.uniform(-JOINT_LIMIT, JOINT_LIMIT, size=N_MOVING)
            if self._clear_of_floor(configuration):
                return configuration

    def _reset_task(self, options: dict[str, Any]) -> None:
        """
        Reset options: ``"start"`` and ``"goal"``, each four joint angles within +-1.7 rad, override the sampled ones.
        """
        unknown = set(options) - {"start", "goal"}
        if unknown:
            raise ValueError(f"reset options {sorted(unknown)} are not supported; AuboReach accepts 'start' and 'goal'")
        if self.goal_mode == "random":
            start, self.goal = self._sample_configuration(), self._sample_configuration()
        else:
            start, self.goal = np.zeros(N_MOVING), FIXED_GOAL.copy()
        for key in ("start", "goal"):
            if key in options:
                value = np.asarray(options[key], dtype=np.float64)
                if value.shape != (N_MOVING,) or np.any(np.abs(value) > JOINT_LIMIT):
                    raise ValueError(f"options[{key!r}]={options[key]} must be 4 joint angles within +-{JOINT_LIMIT} rad")
                if key == "start":
                    start = value
                else:
                    self.goal = value
        self.joint_targets = start.copy()
        self.joint_state = self.backend.reset(np.concatenate([start, np.zeros(2)]))
        self._place_goal_marker()

    def _place_goal_marker(self) -> None:
        # The marker is a world site, so moving it in the model only changes what is drawn.
        goal_tip, _ = self.kinematics.site_pose(np.concatenate([self.goal, np.zeros(2)]))
        self.model.site_pos[self._goal_marker] = goal_tip

    def _apply_action(self, action: np.ndarray) -> None:
        if self.action_mode == "delta":
            self.joint_targets = np.clip(self.joint_targets + self.joint_step * action, -JOINT_LIMIT, JOINT_LIMIT)
        else:
            self.joint_targets = JOINT_LIMIT * action
        self.joint_state = self.backend.command(np.concatenate([self.joint_targets, np.zeros(2)]))

    def _get_obs(self) -> dict[str, np.ndarray]:
        positions = self.joint_state.positions[:N_MOVING]
        return {
            "observation": np.concatenate([positions, self.joint_state.velocities[:N_MOVING]]),
            "achieved_goal": positions.copy(),
            "desired_goal": self.goal.copy(),
        }

    def _task_state(self) -> dict[str, Any]:
        return {"goal": self.goal.copy(), "joint_targets": self.joint_targets.copy()}

    def _set_task_state(self, state: dict[str, Any]) -> None:
        self.goal = state["goal"].copy()
        self.joint_targets = state["joint_targets"].copy()
        self._place_goal_marker()
