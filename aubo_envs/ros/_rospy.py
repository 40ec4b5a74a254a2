"""
Import ROS 1 (rospy and the three message packages) on first use, so that nothing else in ``aubo_envs`` needs ROS.

ROS 1 for Python comes from the system (Debian's ``python3-rospy`` etc. in ``/usr/lib/python3/dist-packages``, or a
ROS distribution's ``/opt/ros/<distro>/lib/python3/dist-packages`` after ``source setup.bash``), not from PyPI. A virtual
environment does not see the system's packages, so when ``import rospy`` fails this module appends those folders to
``sys.path`` (after everything else, so the environment's own packages win) and tries once more; Debian's folder only
when the system Python has this interpreter's version (its C extensions must match).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

#: What to install or do when ROS 1 is missing, for the one-line error.
INSTALL_HINT = (
    "on Debian 12 run `apt-get install ros-core python3-rospy python3-sensor-msgs python3-trajectory-msgs "
    "python3-std-msgs` as root (`make setup` does it), elsewhere `source /opt/ros/<distro>/setup.bash` first"
)


class RosUnavailableError(RuntimeError):
    """ROS 1 for Python (rospy and the messages the backend uses) cannot be imported."""


@dataclass(frozen=True)
class Ros:
    """The ROS 1 modules and message classes that the backend and the sim node use."""

    rospy: ModuleType
    rosgraph: ModuleType
    JointStateMsg: Any
    JointTrajectoryMsg: Any
    JointTrajectoryPointMsg: Any


def _system_paths() -> list[str]:
    paths = []
    debian = Path("/usr/lib/python3/dist-packages")
    if debian.is_dir() and Path(f"/usr/lib/python{sys.version_info.major}.{sys.version_info.minor}").is_dir():
        paths.append(str(debian))
    paths += sorted(str(path) for path in Path("/opt/ros").glob("*/lib/python3/dist-packages"))
    return [path for path in paths if path not in sys.path]


def _import() -> Ros:
    import rosgraph
    import rospy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    return Ros(rospy, rosgraph, JointState, JointTrajectory, JointTrajectoryPoint)


_ROS: Ros | None = None


def load_ros() -> Ros:
    """
    :return: the ROS 1 modules, imported once per process
    :raise RosUnavailableError: with one line saying what to install when they cannot be imported
    """
    global _ROS
    if _ROS is not None:
        return _ROS
    try:
        _ROS = _import()
    except ImportError:
        sys.path.extend(_system_paths())
        try:
            _ROS = _import()
        except ImportError as error:
            raise RosUnavailableError(f"ROS 1 for Python is not installed ({error}): {INSTALL_HINT}") from None
    return _ROS
