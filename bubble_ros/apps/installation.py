"""bubble_installation: the graph's nodes as supervised child processes, from one YAML file, all day.

`bubble_installation [--config config/installation.yaml]` starts each enabled node of the file as a direct
child process (in the file's order, downstream first), restarts one that exits or hangs (no /diagnostics
heartbeat for `heartbeat_timeout_s`) after an exponential backoff that resets once it ran `stable_after_s`,
and on SIGINT/SIGTERM sends SIGINT to every child, waits `stop_timeout_s`, SIGKILLs stragglers and exits 0.

Files under `log_dir` (a technician's and a soak script's view of the installation):
  <node>.log        the child's stdout+stderr, appended across restarts (a header line per start),
                    rotated to <node>.log.1 ... when larger than max_log_bytes
  <node>.pid        the pid of the running child (removed when it exits)
  <node>.standby.pid the pid of its hot standby (nodes with `standby: true`, see below)
  supervisor.pid    this process's pid; installation.log its own log (also on stderr, i.e. journald)
  status.json       per node: state, pid, standby pid, starts, restarts, last restart reason (on each change)

A node with `standby: true` has a second process started `standby_delay_s` after it, which does the imports
and the warm-ups and then waits (BUBBLE_ROS_STANDBY=1, `bubble_ros.nodes.standby`); a restart hands it
"start" on stdin instead of paying interpreter, imports and numba again (the next standby follows later).
Every child and standby is a direct child of this process, in its own session (the kernel SIGTERMs it if
the supervisor dies).
"""
from __future__ import annotations

import argparse
import ctypes
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import IO

from bubble_ros.apps.installation_config import (
    InstallationConfig,
    InstallationError,
    NodeConfig,
    RestartPolicy,
    load_config,
)
from bubble_ros.apps.processes import wait_or_kill
from bubble_ros.nodes.standby import ENV as STANDBY_ENV, START as STANDBY_START

LOG = logging.getLogger("bubble_installation")
DEFAULT_CONFIG = "config/installation.yaml"
LOG_CHECK_PERIOD_S = 10.0


class ChildState(Enum):
    """Where one supervised child is in its life."""

    RUNNING = "running"
    STOPPING = "stopping"    # SIGINT sent (hung, or shutting down), SIGKILL at the deadline
    WAITING = "waiting"      # dead, restart at next_start_at (backoff)
    STOPPED = "stopped"      # ended for good (restart policy) or the installation is stopping


@dataclass
class Child:
    """Bookkeeping of one node's process across its restarts."""

    node: NodeConfig
    state: ChildState = ChildState.STOPPED
    proc: subprocess.Popen | None = None
    starts: int = 0
    restarts: int = 0
    failures: int = 0                    # consecutive, reset after a stable run
    started_at: float = 0.0
    next_start_at: float = 0.0
    stop_deadline: float = 0.0
    last_heartbeat: float | None = None
    reason: str = ""                     # why it is being (or was last) restarted
    log_file: IO[bytes] | None = field(default=None, repr=False)
    standby: subprocess.Popen | None = None
    standby_at: float = float("inf")     # when the next standby is due

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None and self.proc.poll() is None else None

    def process(self) -> subprocess.Popen:
        """The process of a RUNNING or STOPPING child (every child in those states has one)."""
        if self.proc is None:
            raise InstallationError(f"{self.node.name} has no process in state {self.state.value}")
        return self.proc

    @property
    def standby_pid(self) -> int | None:
        return self.standby.pid if self.standby is not None and self.standby.poll() is None else None


def describe_exit(returncode: int) -> str:
    """`exit status 2` / `killed by SIGKILL`."""
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit status {returncode}"


class HeartbeatMonitor:
    """Subscribes /diagnostics in the installation's domain and records when each status name was last seen."""

    def __init__(self, domain: int, clock: Callable[[], float] = time.monotonic) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from bubble_ros.nodes import qos
        from bubble_ros.nodes.runner import configure_middleware

        configure_middleware()
        self._rclpy = rclpy
        self._clock = clock
        self.seen: dict[str, float] = {}
        self.context = rclpy.Context()
        # our own SIGINT/SIGTERM handlers stay in charge (rclpy would shut the context down instead)
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bubble_installation", context=self.context)
        self.node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self._on_diagnostics, qos.DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diagnostics(self, msg) -> None:
        now = self._clock()
        for status in msg.status:
            self.seen[status.name] = now

    def spin(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _pdeathsig() -> Callable[[], None] | None:
    """A preexec_fn that makes the kernel SIGTERM a child whose supervisor died (even by SIGKILL)."""
    try:
        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except OSError:
        return None
    pr_set_pdeathsig, sigterm = 1, int(signal.SIGTERM)

    def set_pdeathsig() -> None:
        prctl(pr_set_pdeathsig, sigterm, 0, 0, 0)

    return set_pdeathsig


class Supervisor:
    """Starts, watches, restarts and stops the children of one InstallationConfig."""

    def __init__(self, config: InstallationConfig, clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.clock = clock
        self.children = [Child(node) for node in config.enabled]
        self.monitor: HeartbeatMonitor | None = None
        self._stop_requested = 0
        self._preexec = _pdeathsig()
        self._next_log_check = 0.0

    # --- life of the supervisor ------------------------------------------------------------------
    def run(self) -> int:
        """Run until SIGINT/SIGTERM; returns the exit status (0 after a clean stop)."""
        self.config.log_dir.mkdir(parents=True, exist_ok=True)
        (self.config.log_dir / "supervisor.pid").write_text(f"{os.getpid()}\n")
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)
        try:
            if any(c.node.heartbeat_timeout_s for c in self.children):
                self.monitor = HeartbeatMonitor(self.config.heartbeat_domain(), self.clock)
            for child in self.children:
                self._start(child)
            while not self._stop_requested:
                self._wait(self.config.poll_period_s)
                self.step()
        finally:
            self.shutdown()
            if self.monitor is not None:
                self.monitor.close()
            (self.config.log_dir / "supervisor.pid").unlink(missing_ok=True)
        return 0

    def _on_signal(self, signum, _frame) -> None:
        self._stop_requested += 1
        if self._stop_requested == 1:
            LOG.info(f"{signal.Signals(signum).name} received: stopping {len(self.children)} node(s)")
        else:  # a second signal while stopping: do not wait any more
            for child in self.children:
                for proc in (child.proc, child.standby):
                    if proc is not None and proc.poll() is None:
                        proc.kill()

    def _wait(self, seconds: float) -> None:
        if self.monitor is not None:
            self.monitor.spin(seconds)
        else:
            time.sleep(seconds)

    def step(self) -> None:
        """One supervision pass: reap exits, detect hangs, SIGKILL overdue stops, start due restarts."""
        now = self.clock()
        if self.monitor is not None:
            for child in self.children:
                beat = self.monitor.seen.get(child.node.status_name)
                if beat is not None and beat >= child.started_at:
                    child.last_heartbeat = beat
        for child in self.children:
            if child.state is ChildState.RUNNING:
                proc = child.process()
                returncode = proc.poll()
                if returncode is not None:
                    self._on_exit(child, returncode, describe_exit(returncode))
                    continue
                hung = self._hung(child, now)
                if hung:
                    LOG.warning(f"{child.node.name} (pid {proc.pid}) looks hung: {hung}; stopping it")
                    child.reason = hung
                    self._send_stop(child, now)
                elif child.failures and now - child.started_at >= self.config.backoff.stable_after_s:
                    LOG.info(f"{child.node.name} stable for {self.config.backoff.stable_after_s:g} s: backoff reset")
                    child.failures = 0
            elif child.state is ChildState.STOPPING:
                proc = child.process()
                returncode = proc.poll()
                if returncode is not None:
                    self._on_exit(child, returncode, child.reason)
                elif now >= child.stop_deadline:
                    LOG.warning(f"{child.node.name} (pid {proc.pid}) ignored SIGINT for "
                                f"{self.config.stop_timeout_s:g} s: SIGKILL")
                    proc.kill()
                    child.stop_deadline = float("inf")
            elif child.state is ChildState.WAITING and now >= child.next_start_at:
                self._start(child)
            if child.node.standby:
                self._keep_standby(child, now)
        if now >= self._next_log_check:
            self._next_log_check = now + LOG_CHECK_PERIOD_S
            for child in self.children:
                self._rotate_if_large(child)

    def _hung(self, child: Child, now: float) -> str:
        timeout = child.node.heartbeat_timeout_s
        if not timeout:
            return ""
        waited = now - child.started_at
        if waited <= child.node.startup_timeout_s:  # its first input may compile kernels (after an update)
            return ""
        if child.last_heartbeat is None:
            return f"no /diagnostics heartbeat '{child.node.status_name}' {waited:.1f} s after its start"
        silent = now - child.last_heartbeat
        return f"no /diagnostics heartbeat '{child.node.status_name}' for {silent:.1f} s" if silent > timeout else ""

    # --- one child ---------------------------------------------------------------------------------
    def _start(self, child: Child) -> None:
        node = child.node
        restart = child.starts > 0
        self._rotate_if_large(child)
        if child.log_file is None:
            child.log_file = open(self._log_path(child), "ab")
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        header = f"=== bubble_installation: start {child.starts + 1} of {node.name} at {stamp}"
        header += f" (restart {child.restarts + 1}: {child.reason}) ===\n" if restart else " ===\n"
        child.log_file.write(header.encode())
        child.log_file.flush()
        child.proc = self._activate_standby(child)
        if child.proc is None:
            try:
                child.proc = self._spawn(child, standby=False)
            except (OSError, InstallationError) as exc:
                self._schedule_restart(child, f"could not start: {exc}")
                return
        now = self.clock()
        child.starts += 1
        if restart:
            child.restarts += 1
            LOG.warning(f"restarted {node.name} (restart {child.restarts}, reason: {child.reason}) "
                        f"pid {child.proc.pid}")
        else:
            LOG.info(f"started {node.name} pid {child.proc.pid}: {' '.join(self.config.command(node))}")
        child.state, child.started_at, child.last_heartbeat = ChildState.RUNNING, now, None
        if node.standby and child.standby is None:
            child.standby_at = now + self.config.standby_delay_s
        self._pid_path(child).write_text(f"{child.proc.pid}\n")
        self._write_status()

    def _spawn(self, child: Child, standby: bool) -> subprocess.Popen:
        env = self.config.child_environment(child.node)
        if standby:
            env[STANDBY_ENV] = "1"
        return subprocess.Popen(
            self.config.command(child.node), env=env, cwd=self.config.working_directory,
            stdin=subprocess.PIPE if standby else subprocess.DEVNULL, stdout=child.log_file, stderr=subprocess.STDOUT,
            start_new_session=True,  # a terminal's Ctrl-C reaches the supervisor only; it stops the children
            preexec_fn=self._preexec)

    def _activate_standby(self, child: Child) -> subprocess.Popen | None:
        """Hand "start" to a waiting standby; None if there is none (or it died)."""
        standby, child.standby = child.standby, None
        self._standby_pid_path(child).unlink(missing_ok=True)
        if standby is None or standby.poll() is not None:
            return None
        assert standby.stdin is not None  # a standby is started with stdin=PIPE
        try:
            standby.stdin.write(STANDBY_START + b"\n")
            standby.stdin.close()
        except OSError:  # it died just now
            standby.wait()
            return None
        LOG.info(f"{child.node.name}: standby pid {standby.pid} takes over")
        return standby

    def _keep_standby(self, child: Child, now: float) -> None:
        """Start the node's next standby when due; notice one that died (retry after the backoff's maximum)."""
        if child.standby is not None and child.standby.poll() is not None:
            LOG.warning(f"{child.node.name}: standby pid {child.standby.pid} ended "
                        f"({describe_exit(child.standby.returncode)}); next one in {self.config.backoff.max_s:g} s")
            self._standby_pid_path(child).unlink(missing_ok=True)
            child.standby, child.standby_at = None, now + self.config.backoff.max_s
        if child.standby is None and child.state is ChildState.RUNNING and now >= child.standby_at:
            child.standby_at = float("inf")
            try:
                child.standby = self._spawn(child, standby=True)
            except OSError as exc:
                LOG.warning(f"{child.node.name}: no standby: {exc}")
                return
            self._standby_pid_path(child).write_text(f"{child.standby.pid}\n")
            self._write_status()

    def _send_stop(self, child: Child, now: float) -> None:
        if child.proc is not None and child.proc.poll() is None:
            child.proc.send_signal(signal.SIGINT)
        child.state, child.stop_deadline = ChildState.STOPPING, now + self.config.stop_timeout_s

    def _on_exit(self, child: Child, returncode: int, reason: str) -> None:
        self._pid_path(child).unlink(missing_ok=True)
        ran = self.clock() - child.started_at
        policy = child.node.restart
        if policy is RestartPolicy.NEVER or (policy is RestartPolicy.ON_FAILURE and returncode == 0):
            LOG.info(f"{child.node.name} ended ({describe_exit(returncode)}) after {ran:.1f} s; "
                     f"restart policy '{policy.value}': not restarted")
            child.state = ChildState.STOPPED
            self._write_status()
            return
        self._schedule_restart(child, f"{reason} after {ran:.1f} s")

    def _schedule_restart(self, child: Child, reason: str) -> None:
        child.failures += 1
        delay = self.config.backoff.delay_s(child.failures)
        child.reason, child.state = reason, ChildState.WAITING
        child.next_start_at = self.clock() + delay
        LOG.warning(f"{child.node.name} {reason}; restart {child.restarts + 1} in {delay:.2f} s "
                    f"({child.failures} failure(s) in a row)")
        self._write_status()

    def shutdown(self) -> None:
        """SIGINT every running child, wait up to stop_timeout_s, SIGKILL the rest, reap them all."""
        now = self.clock()
        for child in self.children:  # a standby ends at the end of its stdin
            if child.standby is not None:
                if child.standby.poll() is None:
                    assert child.standby.stdin is not None  # a standby is started with stdin=PIPE
                    child.standby.stdin.close()
                    child.standby.send_signal(signal.SIGINT)
                self._standby_pid_path(child).unlink(missing_ok=True)
        alive = [(c, c.proc) for c in self.children if c.proc is not None and c.proc.poll() is None]
        for _, proc in alive:
            proc.send_signal(signal.SIGINT)
        deadline = now + self.config.stop_timeout_s
        while any(proc.poll() is None for _, proc in alive) and self.clock() < deadline:
            time.sleep(0.05)
        for child, proc in alive:
            if proc.poll() is None:
                LOG.warning(f"{child.node.name} (pid {proc.pid}) still running after "
                            f"{self.config.stop_timeout_s:g} s: SIGKILL")
                proc.kill()
            proc.wait()
            LOG.info(f"{child.node.name} stopped ({describe_exit(proc.returncode)})")
        for child in self.children:
            if child.standby is not None:
                wait_or_kill(child.standby, max(0.1, deadline - self.clock()))
                child.standby = None
        for child in self.children:
            child.state = ChildState.STOPPED
            self._pid_path(child).unlink(missing_ok=True)
            if child.log_file is not None:
                child.log_file.close()
                child.log_file = None
        self._write_status()

    # --- files -------------------------------------------------------------------------------------
    def _log_path(self, child: Child) -> Path:
        return self.config.log_dir / f"{child.node.name}.log"

    def _pid_path(self, child: Child) -> Path:
        return self.config.log_dir / f"{child.node.name}.pid"

    def _standby_pid_path(self, child: Child) -> Path:
        return self.config.log_dir / f"{child.node.name}.standby.pid"

    def _rotate_if_large(self, child: Child) -> None:
        """Keep a node log under max_log_bytes: shift <node>.log.N, copy the log to .1 and truncate it (its
        writers, the child and its standby, opened it with O_APPEND and go on at the new end)."""
        path = self._log_path(child)
        try:
            if path.stat().st_size <= self.config.max_log_bytes:
                return
        except FileNotFoundError:
            return
        backups = self.config.log_backups
        for k in range(backups - 1, 0, -1):
            older = path.with_name(f"{path.name}.{k}")
            if older.exists():
                older.replace(path.with_name(f"{path.name}.{k + 1}"))
        if backups:
            with open(path, "rb") as src, open(path.with_name(f"{path.name}.1"), "wb") as dst:
                while block := src.read(1 << 20):
                    dst.write(block)
        os.truncate(path, 0)

    def _write_status(self) -> None:
        status = {
            "supervisor_pid": os.getpid(),
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "nodes": {c.node.name: {"state": c.state.value, "pid": c.pid, "standby_pid": c.standby_pid,
                                    "starts": c.starts, "restarts": c.restarts,
                                    "last_reason": c.reason, "log": str(self._log_path(c))} for c in self.children},
        }
        tmp = self.config.log_dir / "status.json.tmp"
        tmp.write_text(json.dumps(status, indent=2) + "\n")
        tmp.replace(self.config.log_dir / "status.json")


def _setup_logging(log_dir: Path) -> None:
    log_dir.mkdir(parents=True, exist_ok=True)
    fmt = logging.Formatter("%(asctime)s bubble_installation %(levelname)s: %(message)s")
    LOG.setLevel(logging.INFO)
    LOG.handlers.clear()
    for handler in (logging.StreamHandler(sys.stderr), logging.FileHandler(log_dir / "installation.log")):
        handler.setFormatter(fmt)
        LOG.addHandler(handler)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bubble_installation", description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=DEFAULT_CONFIG, help=f"installation YAML (default {DEFAULT_CONFIG})")
    parser.add_argument("--log-dir", default=None, help="override the config's log_dir")
    parser.add_argument("--check", action="store_true", help="validate the config, print the commands and exit")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config, log_dir=args.log_dir)
        config.check()
    except InstallationError as exc:
        print(f"bubble_installation: error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        for node in config.enabled:
            print(f"{node.name}: {' '.join(config.command(node))}")
        return 0
    _setup_logging(config.log_dir)
    return Supervisor(config).run()


if __name__ == "__main__":
    raise SystemExit(main())
