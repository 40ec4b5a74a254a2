"""
Helpers to test against ROS 1 without a robot: a ROS master on a free loopback port and ``aubo-sim-node`` processes.

Everything stays on 127.0.0.1 and is stopped by the helpers (context managers), so a test leaves no process behind.
rospy talks to one master per process, so :func:`process_master` gives every test of a run the same one.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import TracebackType

from aubo_envs.ros._rospy import INSTALL_HINT, RosUnavailableError, load_ros


def free_loopback_port() -> int:
    """:return: a TCP port on 127.0.0.1 that nothing listens on now"""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _stop(process: subprocess.Popen, grace: float) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class RosMaster:
    """
    A ``rosmaster`` on a free port of 127.0.0.1, with its logs in a temporary folder.

    :param start_timeout: seconds to wait for it to answer
    """

    def __init__(self, *, start_timeout: float = 20.0) -> None:
        self.check_installed()
        self._ros = load_ros()
        self.home = Path(tempfile.mkdtemp(prefix="aubo-ros-"))
        self._process: subprocess.Popen | None = None
        for _ in range(3):  # another process may take the free port between the probe and the master's bind
            self.port = free_loopback_port()
            self.uri = f"http://127.0.0.1:{self.port}"
            self._process = subprocess.Popen(
                ["rosmaster", "--core", "-p", str(self.port)],
                env={**os.environ, **self.environ()},
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            deadline = time.monotonic() + start_timeout
            while self._process.poll() is None and time.monotonic() < deadline:
                if self._ros.rosgraph.is_master_online(master_uri=self.uri):
                    return
                time.sleep(0.05)
            _stop(self._process, grace=2.0)
        self.stop()
        raise RuntimeError(f"rosmaster did not start on 127.0.0.1 within {start_timeout} s")

    @staticmethod
    def check_installed() -> None:
        """:raise RosUnavailableError: when ``rosmaster`` or ``roslaunch`` is not on PATH"""
        for command in ("rosmaster", "roslaunch"):
            if shutil.which(command) is None:
                raise RosUnavailableError(f"{command} is not on PATH: {INSTALL_HINT}")

    def environ(self) -> dict[str, str]:
        """:return: the environment variables that point a ROS process at this master, on loopback"""
        return {"ROS_MASTER_URI": self.uri, "ROS_IP": "127.0.0.1", "ROS_HOME": str(self.home)}

    def stop(self) -> None:
        """Stop the master and remove its logs (harmless twice)."""
        if self._process is not None:
            _stop(self._process, grace=5.0)
            self._process = None
        shutil.rmtree(self.home, ignore_errors=True)

    def __enter__(self) -> RosMaster:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self.stop()


_PROCESS_MASTER: RosMaster | None = None
_SAVED_ENVIRON: dict[str, str | None] = {}
# rospy.init_node gives the root logger a file handler (into ROS_HOME) and level INFO: undone at the end.
_SAVED_ROOT_LEVEL = logging.WARNING


def process_master() -> RosMaster:
    """
    The master of this process, started on first call; this process's environment points at it, so the rospy node
    that a :class:`~aubo_envs.ros.RosJointBackend` starts talks to it. Stop it with :func:`stop_process_master`.
    """
    global _PROCESS_MASTER, _SAVED_ROOT_LEVEL
    if _PROCESS_MASTER is None:
        _SAVED_ROOT_LEVEL = logging.root.level
        _PROCESS_MASTER = RosMaster()
        for key, value in _PROCESS_MASTER.environ().items():
            _SAVED_ENVIRON[key] = os.environ.get(key)
            os.environ[key] = value
    return _PROCESS_MASTER


def stop_process_master() -> None:
    """Shut this process's rospy node down, stop the master, restore the environment and the root logger (harmless
    twice)."""
    global _PROCESS_MASTER
    if _PROCESS_MASTER is None:
        return
    rospy = load_ros().rospy
    if rospy.core.is_initialized():
        rospy.signal_shutdown("the tests are done")
    for handler in list(logging.root.handlers):
        if isinstance(handler, logging.FileHandler) and handler.baseFilename.startswith(str(_PROCESS_MASTER.home)):
            logging.root.removeHandler(handler)
            handler.close()
    logging.root.setLevel(_SAVED_ROOT_LEVEL)
    _PROCESS_MASTER.stop()
    _PROCESS_MASTER = None
    for key, value in _SAVED_ENVIRON.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    _SAVED_ENVIRON.clear()


def ensure_node(name: str = "aubo_envs_tests") -> None:
    """Start this process's rospy node (made unique) unless it runs one; Ctrl-C stays Python's."""
    rospy = load_ros().rospy
    if not rospy.core.is_initialized():
        rospy.init_node(name, anonymous=True, disable_signals=True)


def sim_node_command() -> list[str]:
    """:return: the command that runs ``aubo-sim-node`` with this interpreter"""
    script = Path(sys.executable).with_name("aubo-sim-node")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "aubo_envs.ros.sim_node"]


class SimNodeProcess:
    """
    ``aubo-sim-node`` in a child process, its topics in the namespace ``namespace`` of ``master``.

    :param master: the master it registers with
    :param namespace: its namespace, e.g. ``"/robot1"``; its topics are ``<namespace>/joint_path_command`` and
        ``<namespace>/joint_states``
    :param args: more ``aubo-sim-node`` arguments
    """

    def __init__(self, *, master: RosMaster, namespace: str, args: tuple[str, ...] = ()) -> None:
        self.namespace = namespace.rstrip("/")
        self.command_topic = f"{self.namespace}/joint_path_command"
        self.state_topic = f"{self.namespace}/joint_states"
        self.log = master.home / f"sim_node{self.namespace.replace('/', '_')}.log"
        with open(self.log, "wb") as log:
            self.process = subprocess.Popen(
                [*sim_node_command(), *args, f"__ns:={self.namespace}"],
                env={**os.environ, **master.environ()},
                stdout=log,
                stderr=subprocess.STDOUT,
            )

    def kill(self) -> None:
        """Kill it at once (SIGKILL), as a crash would."""
        self.process.kill()
        self.process.wait()

    def stop(self) -> None:
        """Stop it with Ctrl-C (harmless twice)."""
        _stop(self.process, grace=10.0)

    def output(self) -> str:
        """:return: what it printed so far"""
        return self.log.read_text(errors="replace") if self.log.is_file() else ""

    def __enter__(self) -> SimNodeProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self.stop()
