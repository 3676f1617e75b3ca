"""Shared fixtures: a ROS domain per test, and node executables started as separate OS processes."""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PROFILE = REPO / "config" / "fastdds_localhost.xml"

# DDS stays on loopback and shared memory for every test and every child process.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))

_domains = itertools.count()


@pytest.fixture
def ros_domain() -> int:
    """A ROS domain id of this test alone (pid-spread so parallel pytest runs do not cross-talk)."""
    return 1 + (os.getpid() * 13 + next(_domains) * 7) % 100


class NodeProcess:
    """One console-script node started as `exe --ros-args -p k:=v ...` in its own process."""

    def __init__(self, exe: str, params: dict, domain: int, log_dir: Path, args: list[str] | None = None) -> None:
        cmd = [str(BIN / exe), *(args or []), "--ros-args"]
        for key, value in params.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            cmd += ["-p", f"{key}:={text}"]
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
        self.log_path = log_dir / f"{exe}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then wait; returns the exit code (kills after timeout)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def node_procs(tmp_path, ros_domain):
    """Factory starting node processes in this test's domain; all are stopped at teardown."""
    started: list[NodeProcess] = []

    def start(exe: str, args: list[str] | None = None, **params) -> NodeProcess:
        proc = NodeProcess(exe, params, ros_domain, tmp_path, args)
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
