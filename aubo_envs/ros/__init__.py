"""
The Aubo envs on a robot over ROS 1: :class:`RosJointBackend` (a :class:`~aubo_envs.robot.JointBackend` that drives
the arm through ``joint_path_command`` and reads ``joint_states``) and ``aubo-sim-node`` (:mod:`aubo_envs.ros.sim_node`,
the MuJoCo arm behind the same topics).

Importing this package does not import rospy: the backend and the node import it when they start, and say in one line
what to install when it is missing.

.. code-block:: python

    import gymnasium as gym
    import aubo_envs
    from aubo_envs.ros import RosJointBackend

    env = gym.make("AuboReachFixed-v0", backend=RosJointBackend(speed_scale=0.1))
"""

from aubo_envs.ros._rospy import RosUnavailableError, load_ros
from aubo_envs.ros.backend import (
    AUBO_I5_POSITION_LIMIT,
    AUBO_JOINT_NAMES,
    CommandRefused,
    CommandReport,
    JointNameError,
    RobotConnectionError,
    RobotTimeoutError,
    RosJointBackend,
)

__all__ = [
    "AUBO_I5_POSITION_LIMIT",
    "AUBO_JOINT_NAMES",
    "CommandRefused",
    "CommandReport",
    "JointNameError",
    "RobotConnectionError",
    "RobotTimeoutError",
    "RosJointBackend",
    "RosUnavailableError",
    "load_ros",
]
