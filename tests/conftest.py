"""Shared fixtures: a ROS domain per test, and node executables started as separate OS processes."""
from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

import pytest

from bubble_ros.apps.processes import BIN, NodeProcess  # noqa: F401 (tests import BIN from here)

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "config" / "fastdds_localhost.xml"

# DDS stays on loopback and shared memory for every test and every child process.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))

_domains = itertools.count()


@pytest.fixture
def ros_domain() -> int:
    """A ROS domain id of this test alone (pid-spread so parallel pytest runs do not cross-talk)."""
    return 1 + (os.getpid() * 13 + next(_domains) * 7) % 100


@pytest.fixture
def node_procs(tmp_path, ros_domain):
    """Factory starting node processes (`exe --ros-args -p k:=v ...`, log in tmp_path) in this test's domain;
    all are stopped at teardown."""
    started: list[NodeProcess] = []

    def start(exe: str, args: list[str] | None = None, **params) -> NodeProcess:
        proc = NodeProcess(exe, params, ros_domain, tmp_path / f"{exe}.log", args=args or (), cwd=REPO)
        proc.start()
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.stop()


def wait_until(predicate, timeout: float, step: float = 0.05) -> bool:
    """Poll predicate until true or timeout (seconds); returns the last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())
