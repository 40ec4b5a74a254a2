"""Shared test set-up: headless MuJoCo, one torch thread, and the Fetch tasks registered."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import gymnasium as gym  # noqa: E402
import gymnasium_robotics  # noqa: E402
import torch as th  # noqa: E402

th.set_num_threads(1)
gym.register_envs(gymnasium_robotics)
