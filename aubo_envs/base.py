"""What the Aubo i5 goal environments share: the MuJoCo model and backend, rendering, pickling and the GoalEnv API."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium_robotics.core import GoalEnv

from aubo_envs.kinematics import JOINT_NAMES, ArmKinematics
from aubo_envs.robot import JointBackend, JointState, MujocoBackend, load_model

#: Physics steps per environment step: 25 x 2 ms = 50 ms of robot time per action (20 actions per second).
FRAME_SKIP = 25


class AuboGoalEnv(GoalEnv):
    """
    Base of the Aubo i5 goal environments.

    Subclasses implement the task through :meth:`_reset_task`, :meth:`_apply_action`, :meth:`_get_obs`,
    :meth:`compute_reward` and :meth:`_task_state` / :meth:`_set_task_state`, and talk to the arm only through
    ``self.backend`` (a :class:`~aubo_envs.robot.JointBackend`). ``self.kinematics`` answers kinematic questions on
    a private copy of the model, so it works whatever the backend is. :meth:`close` closes the backend too.

    :param asset: the MJCF scene in ``aubo_envs/assets``
    :param init_kwargs: the subclass's constructor arguments, kept to rebuild the environment when it is unpickled
    :param render_mode: ``None`` or ``"rgb_array"``
    :param width: rendered image width in pixels
    :param height: rendered image height in pixels
    :param camera: name of the scene camera that renders the images
    :param backend: the robot that executes joint targets; ``None`` builds the MuJoCo simulation of the scene
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / (FRAME_SKIP * 0.002))}

    def __init__(
        self,
        *,
        asset: str,
        init_kwargs: dict[str, Any],
        render_mode: str | None,
        width: int,
        height: int,
        camera: str,
        backend: JointBackend | None,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"{render_mode=} is not supported; pass None or 'rgb_array'")
        self._init_kwargs = init_kwargs
        self.render_mode = render_mode
        self.model = load_model(asset)
        if camera not in [self.model.camera(i).name for i in range(self.model.ncam)]:
            raise ValueError(f"{camera=} is not a camera of {asset}; pick one of its <camera> names")
        if width > self.model.vis.global_.offwidth or height > self.model.vis.global_.offheight:
            raise ValueError(f"{width=}, {height=} exceed the model's offscreen buffer; use at most 1280 x 960")
        self.width, self.height, self.camera = width, height, camera
        self.kinematics = ArmKinematics(model=self.model)
        self.backend: JointBackend = (
            backend if backend is not None else MujocoBackend(model=self.model, joint_names=JOINT_NAMES, frame_skip=FRAME_SKIP)
        )
        if tuple(self.backend.joint_names) != JOINT_NAMES:
            raise ValueError(f"backend.joint_names={self.backend.joint_names} must be the six Aubo i5 joints {JOINT_NAMES}")
        self.joint_state = JointState(np.zeros(len(JOINT_NAMES)), np.zeros(len(JOINT_NAMES)))
        self._renderer: mujoco.Renderer | None = None

    @property
    def dt(self) -> float:
        """:return: seconds of robot time per environment step"""
        return self.backend.control_period

    # --- the GoalEnv API -------------------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._reset_task(dict(options or {}))
        obs = self._get_obs()
        return obs, {"is_success": float(self._is_success(obs["achieved_goal"], obs["desired_goal"]))}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action has shape {action.shape}; pass an array of shape {self.action_space.shape}")
        # Out-of-range actions are clipped, as in the Fetch environments.
        self._apply_action(np.clip(action, self.action_space.low, self.action_space.high))
        obs = self._get_obs()
        info = {"is_success": float(self._is_success(obs["achieved_goal"], obs["desired_goal"]))}
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        terminated = bool(self.compute_terminated(obs["achieved_goal"], obs["desired_goal"], info))
        truncated = bool(self.compute_truncated(obs["achieved_goal"], obs["desired_goal"], info))
        return obs, reward, terminated, truncated, info

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        Episodes never end early (reaching the goal and staying there is the task); the time limit ends them.

        :return: ``False`` for every goal pair (broadcast over a leading batch dimension)
        """
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        Truncation comes from the ``TimeLimit`` wrapper that registration adds (50 steps), not from the goal.

        :return: ``False`` for every goal pair (broadcast over a leading batch dimension)
        """
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def render(self) -> np.ndarray | None:
        """:return: an RGB image (height, width, 3) of the scene in ``"rgb_array"`` mode, else ``None``"""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
        self._renderer.update_scene(self._scene_data(), camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        """Close the renderer and the backend (a robot connection stops the arm and disconnects)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.backend.close()

    # --- the parts a task provides ---------------------------------------------------------------------------------

    def _reset_task(self, options: dict[str, Any]) -> None:
        """Place the robot and sample the goal; ``options`` are the reset options the task accepts."""
        raise NotImplementedError

    def _apply_action(self, action: np.ndarray) -> None:
        """Turn a (clipped) action into joint targets, send them to the backend and store the new joint state."""
        raise NotImplementedError

    def _get_obs(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _task_state(self) -> dict[str, Any]:
        """The task's variables beyond the physics (goal, joint targets), for pickling."""
        raise NotImplementedError

    def _set_task_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    # --- rendering and pickling ------------------------------------------------------------------------------------

    def _scene_data(self) -> mujoco.MjData:
        """The state to draw, on the kinematics' copy: the whole simulated scene, or the model posed at the measured
        joints for another backend."""
        data = self.kinematics.data
        if isinstance(self.backend, MujocoBackend):
            data.qpos[:] = self.backend.scene_positions()
        else:
            self.kinematics.site_pose(self.joint_state.positions)
        # mj_forward also places the cameras and lights, which mj_kinematics leaves alone.
        mujoco.mj_forward(self.model, data)
        return data

    def __getstate__(self) -> dict[str, Any]:
        # MjModel, MjData and the renderer do not pickle: keep what rebuilds the environment in exactly this state.
        # Another backend travels in init_kwargs, and one holding a live robot connection refuses to be pickled.
        state: dict[str, Any] = {
            "init_kwargs": self._init_kwargs,
            "np_random_state": None if self._np_random is None else self._np_random.bit_generator.state,
            "joint_state": self.joint_state,
            "task": self._task_state(),
        }
        if isinstance(self.backend, MujocoBackend):
            state["physics"] = self.backend.get_state()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        type(self).__init__(self, **state["init_kwargs"])
        if state["np_random_state"] is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["np_random_state"]
        self.joint_state = state["joint_state"]
        self._set_task_state(state["task"])
        if "physics" in state and isinstance(self.backend, MujocoBackend):
            self.backend.set_state(state["physics"])
