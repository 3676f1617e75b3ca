"""Starting and stopping the node processes that the supervisor, the benchmarks and the tests run.

A node is a console script started as `exe [args] --ros-args [--params-file F] -p k:=v ...` (node_command).
It ends cleanly on SIGINT (bubble_ros.nodes.runner); one that does not within its timeout is SIGKILLed.
Either way the process is reaped, so no zombie is left behind. This module lives in apps/, not nodes/:
importing bubble_ros.nodes sets OPENBLAS_NUM_THREADS, which a supervisor or a test must not inherit.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import yaml

BIN = Path(sys.executable).parent  # the console scripts of this interpreter's environment


def wait_or_kill(proc: subprocess.Popen, timeout_s: float) -> int:
    """Wait up to timeout_s for the process to end, SIGKILL it if it has not; returns its exit code."""
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return proc.returncode


def stop_process(proc: subprocess.Popen, timeout_s: float, sig: int = signal.SIGINT) -> int:
    """Send sig (SIGINT: a node's clean stop) to a running process, then wait_or_kill; returns its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
    return wait_or_kill(proc, timeout_s)


def ros_value(value: Any) -> str:
    """A parameter value as `-p name:=value` text (ROS parses it as YAML again): true/false, [a, b], str()."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return yaml.safe_dump(list(value), default_flow_style=True).strip()
    return str(value)


def node_command(executable: str | Path, params: Mapping[str, Any] | None = None,
                 params_files: Sequence[str | Path] = (), args: Sequence[str] = ()) -> list[str]:
    """The argv of a node: `executable [args] --ros-args [--params-file F ...] [-p k:=v ...]` (flat params)."""
    cmd = [str(executable), *args, "--ros-args"]
    for params_file in params_files:
        cmd += ["--params-file", str(params_file)]
    for key, value in (params or {}).items():
        cmd += ["-p", f"{key}:={ros_value(value)}"]
    return cmd


def console_script(name: str) -> str:
    """A node executable by name: next to this interpreter (the venv's bin), else the bare name (PATH)."""
    local = BIN / name
    return str(local) if local.exists() else name


class NodeProcess:
    """One console-script node in its own process and ROS domain, stdout and stderr in a log file.

    start() may be called again after an exit; each start writes a `--- <UTC time> start: <argv>` line.
    The log is truncated by the first start unless append (then it continues a previous run's log).
    """

    def __init__(self, executable: str, params: Mapping[str, Any], domain: int, log_path: Path, *,
                 params_files: Sequence[str | Path] = (), args: Sequence[str] = (), cwd: Path | None = None,
                 append: bool = False, env: Mapping[str, str] | None = None) -> None:
        self.executable = executable
        self.env = dict(env or {})           # extra environment variables of the child
        self.params = dict(params)
        self.params_files = tuple(params_files)
        self.args = tuple(args)
        self.domain = domain
        self.log_path = Path(log_path)
        self.cwd = cwd
        self.append = append
        self.proc: subprocess.Popen | None = None

    @property
    def name(self) -> str:
        return Path(self.executable).name

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def command(self) -> list[str]:
        return node_command(console_script(self.executable), self.params, self.params_files, self.args)

    def start(self) -> None:
        """Start the process (again) with ROS_DOMAIN_ID and unbuffered output; the child holds the log open."""
        cmd = self.command()
        env = dict(os.environ, **self.env, ROS_DOMAIN_ID=str(self.domain), PYTHONUNBUFFERED="1")
        mode = "a" if self.append or self.proc is not None else "w"
        with open(self.log_path, mode) as log:
            log.write(f"--- {datetime.now(timezone.utc).isoformat()} start: {' '.join(cmd)}\n")
            log.flush()
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=self.cwd)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log(self) -> str:
        """Everything the process wrote so far ('' when there is no log yet)."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def log_tail(self, chars: int = 3000) -> str:
        return self.log()[-chars:]

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT, then SIGKILL after timeout_s; the exit code (None when never started). Safe to call twice."""
        return None if self.proc is None else stop_process(self.proc, timeout_s)
