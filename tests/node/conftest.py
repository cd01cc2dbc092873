"""A real ROS 1 master for the node tests: ``roscore -p PORT`` on a free port, per session.

Without ROS 1 (rospy not importable from this Python, or no ``roscore``) the tests that need
it skip with the reason; under CI=true they fail instead.
"""

from __future__ import annotations

import importlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest


def pytest_configure(config: pytest.Config) -> None:
    # rospy's own use of a deprecated threading name, once per subscription.
    config.addinivalue_line("filterwarnings", "ignore:notifyAll:DeprecationWarning")


ROS_MODULES = ("rospy", "sensor_msgs.msg", "visualization_msgs.msg", "diagnostic_msgs.msg")


def _ros_missing() -> str | None:
    for name in ROS_MODULES:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            return f"ROS 1 is absent: cannot import {name} ({exc}); see README 'Live node (ROS 1)'"
    if shutil.which("roscore") is None:
        return "ROS 1 is absent: no roscore on PATH (apt-get install ros-core)"
    return None


def _need_ros() -> None:
    reason = _ros_missing()
    if reason is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {reason}")
        pytest.skip(reason)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


@dataclass
class Master:
    uri: str
    env: dict[str, str]
    home: Path


def _wait_master(uri: str, proc: subprocess.Popen[bytes], timeout: float = 60.0) -> None:
    import xmlrpc.client

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"roscore exited with {proc.returncode}")
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri).getSystemState("/test")
            if code == 1:
                return
        except OSError:
            pass
        time.sleep(0.2)
    raise RuntimeError(f"roscore at {uri} did not answer within {timeout:g} s")


@pytest.fixture(scope="session")
def roscore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Master]:
    """A roscore of its own, cleaned up after the session; the test process joins it as a
    node (``rospy.init_node`` once per process)."""
    _need_ros()
    home = tmp_path_factory.mktemp("ros_home")
    port = free_port()
    uri = f"http://localhost:{port}"
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_HOME": str(home), "ROS_LOG_DIR": str(home)}
    env.pop("ROS_NAMESPACE", None)
    proc = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        _wait_master(uri, proc)
        os.environ.update(ROS_MASTER_URI=uri, ROS_HOME=str(home), ROS_LOG_DIR=str(home))
        import rospy

        rospy.init_node("reflectfilter_test", anonymous=True, disable_signals=True)
        yield Master(uri, env, home)
    finally:
        _stop(proc)


def _stop(proc: subprocess.Popen[Any], timeout: float = 15.0) -> None:
    """SIGINT to the process group (roscore's rosmaster and rosout), SIGKILL if stuck."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout)
        except ProcessLookupError:
            pass


class NodeProcess:
    """``python -m reflectfilter.node.ros1`` with ROS arguments, as a subprocess."""

    def __init__(self, master: Master, name: str, args: list[str], cli: bool = False) -> None:
        self.name = name
        # Not ROS_HOME itself: rospy writes its own log there under the node's name.
        folder = master.home / "captured"
        folder.mkdir(exist_ok=True)
        self.log, self.err = folder / f"{name}.out", folder / f"{name}.err"
        self._log, self._err = self.log.open("wb"), self.err.open("wb")
        entry = ["reflectfilter.cli", "node"] if cli else ["reflectfilter.node.ros1"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", *entry, f"__name:={name}", *args],
            env=master.env,
            stdout=self._log,
            stderr=self._err,
            start_new_session=True,
        )

    def rss_kb(self) -> int:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise RuntimeError("no VmRSS")

    def output(self) -> str:
        """What the node wrote (stdout, then stderr)."""
        return self.log.read_text(errors="replace") + self.errors()

    def errors(self) -> str:
        return self.err.read_text(errors="replace")

    def stop(self) -> None:
        _stop(self.proc)
        self._log.close()
        self._err.close()


@pytest.fixture
def start_node(roscore: Master) -> Iterator[Any]:
    nodes: list[NodeProcess] = []

    def start(name: str, *args: str, cli: bool = False) -> NodeProcess:
        node = NodeProcess(roscore, name, list(args), cli)
        nodes.append(node)
        return node

    yield start
    for n in nodes:
        n.stop()


@pytest.fixture
def publisher() -> Iterator[Any]:
    """Makes PointCloud2 publishers on topics (``publisher(topic)``), unregistered after."""
    import rospy
    from sensor_msgs.msg import PointCloud2

    made: list[Any] = []

    def make(topic: str) -> Any:
        pub = rospy.Publisher(topic, PointCloud2, queue_size=1000)
        made.append(pub)
        return pub

    yield make
    for p in made:
        p.unregister()


@pytest.fixture
def ros_msgs() -> None:
    """rospy's message classes, without a master (skip or fail as above when absent)."""
    _need_ros()
