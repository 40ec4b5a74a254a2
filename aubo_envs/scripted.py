"""Scripted controllers that solve the tasks from their observations: proof of solvability and a baseline to beat."""

from __future__ import annotations

import numpy as np

from aubo_envs.door import HANDLE_STANDOFF
from aubo_envs.reach import JOINT_LIMIT

#: The door controller pushes the door's face this far below the handle's grip point (m), clear of the lever.
PUSH_BELOW_HANDLE = 0.07
#: How far in front of the door's face the tip lines up before it pushes (m).
APPROACH_GAP = 0.05
#: The tip counts as lined up with the push point when it is within this distance of the push line (m).
LINED_UP = 0.02
#: Push depth behind the door's face per rad of remaining opening (m/rad): the push slows as the door nears its target.
PUSH_GAIN = 0.25


def reach_action(observation: dict[str, np.ndarray], *, action_mode: str, joint_step: float = 0.1) -> np.ndarray:
    """
    Oracle for AuboReach: head straight for the goal in joint space.

    :param observation: the AuboReach observation dict
    :param action_mode: the environment's ``action_mode``, ``"delta"`` or ``"absolute"``
    :param joint_step: the environment's ``joint_step`` (delta mode only)
    :return: the action, shape (4,)
    """
    goal = observation["desired_goal"]
    if action_mode == "absolute":
        return (goal / JOINT_LIMIT).astype(np.float32)
    if action_mode != "delta":
        raise ValueError(f"{action_mode=} must be 'delta' or 'absolute'")
    # Half the remaining error per step: the joint targets run ahead of the lagging joints, so a full step overshoots.
    step = 0.5 * (goal - observation["achieved_goal"]) / joint_step
    # Scaling the whole vector (not clipping each joint) keeps the motion on the straight line to the goal.
    return (step / max(1.0, float(np.max(np.abs(step))))).astype(np.float32)


def door_action(observation: dict[str, np.ndarray], *, max_tip_step: float = 0.05) -> np.ndarray:
    """
    Scripted door opener: line the tip up with the door's face below the handle, then push along the door's normal,
    less and less deep as the hinge angle nears the target, and back off once it is reached.

    :param observation: the DoorOpening observation dict
    :param max_tip_step: the environment's ``max_tip_step``
    :return: the action, shape (3,)
    """
    state = observation["observation"]
    tip, angle, handle = state[0:3], state[15], state[17:20]
    normal = np.array([np.cos(angle), np.sin(angle), 0.0])  # the door's face normal, pointing away from the robot
    push_point = handle + HANDLE_STANDOFF * normal - np.array([0.0, 0.0, PUSH_BELOW_HANDLE])
    offset = tip - push_point
    off_line = offset - np.dot(offset, normal) * normal
    if np.linalg.norm(off_line) > LINED_UP:
        goal = push_point - APPROACH_GAP * normal
    else:
        remaining = float(observation["desired_goal"][0] - angle)
        goal = push_point + np.clip(PUSH_GAIN * remaining, -APPROACH_GAP, max_tip_step) * normal
    return np.clip((goal - tip) / max_tip_step, -1.0, 1.0).astype(np.float32)
