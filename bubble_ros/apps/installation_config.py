"""Typed, validated configuration of `bubble_installation` (config/installation.yaml).

One YAML file names the nodes to run as child processes, how each is started (executable, params file,
`-p` overrides, environment), when it is restarted (policy, backoff) and how a hung one is recognised
(no /diagnostics heartbeat for a while). A wrong key or value stops the supervisor with a message naming it.
"""
from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import yaml

from bubble_ros.apps.processes import node_command
from bubble_ros.config import flatten_mapping
from bubble_ros.core.params import check_fields, check_range, parse_enum, ranged


class InstallationError(Exception):
    """The installation config is wrong (the message names the key), or a child cannot be started."""


class RestartPolicy(Enum):
    """When a child that ended is started again (systemd's names)."""

    ALWAYS = "always"          # any exit, the installation runs all day
    ON_FAILURE = "on-failure"  # not after exit status 0 (a finite source that finished)
    NEVER = "never"


@dataclass(frozen=True)
class BackoffConfig:
    """Delay before restart k of a failing child: initial_s * factor**(k-1), at most max_s; a child that ran
    stable_after_s counts as healthy again (the next failure restarts after initial_s)."""

    initial_s: float = ranged(0.5, 0.0, 3600.0, "Delay before the first restart of a failing child, s")
    factor: float = ranged(2.0, 1.0, 100.0, "Each further failure multiplies the delay by this")
    max_s: float = ranged(30.0, 0.0, 86400.0, "Longest restart delay, s (at least initial_s)")
    stable_after_s: float = ranged(30.0, 0.0, 86400.0, "A child that ran this long counts as healthy again, s")

    def __post_init__(self) -> None:
        check_fields(self, "restart", InstallationError)
        check_range("restart.max_s", self.max_s, self.initial_s, 86400.0, error=InstallationError)

    def delay_s(self, failures: int) -> float:
        """Delay before the restart after `failures` consecutive failures (>= 1)."""
        return min(self.max_s, self.initial_s * self.factor ** max(0, failures - 1))


@dataclass(frozen=True)
class NodeConfig:
    """One child process: `executable [args] --ros-args --params-file F -p k:=v ...` with its environment."""

    name: str
    executable: str
    enabled: bool = True
    params_file: tuple[str, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)
    args: tuple[str, ...] = ()
    environment: Mapping[str, str] = field(default_factory=dict)
    restart: RestartPolicy = RestartPolicy.ALWAYS
    heartbeat_name: str = ""          # DiagnosticStatus.name of this node ('' = bubble_ros/<name>)
    heartbeat_timeout_s: float = ranged(0.0, 0.0, 3600.0, "Hung when no heartbeat for this long, s (0 = no hang "
                                                          "detection; else at least 0.5) ...")
    startup_timeout_s: float = ranged(120.0, 1.0, 3600.0, "... once this long after a start (a first input may "
                                                          "compile kernels), s")
    standby: bool = False             # keep a second, imported and warmed process waiting: a restart takes it

    def __post_init__(self) -> None:
        check_fields(self, f"nodes.{self.name}", InstallationError)
        if self.heartbeat_timeout_s:
            check_range(f"nodes.{self.name}.heartbeat_timeout_s", self.heartbeat_timeout_s, 0.5, 3600.0,
                        error=InstallationError)

    @property
    def status_name(self) -> str:
        return self.heartbeat_name or f"bubble_ros/{self.name}"


@dataclass(frozen=True)
class InstallationConfig:
    """The whole installation: nodes in start order, where logs go, restart and stop timing."""

    nodes: tuple[NodeConfig, ...]
    log_dir: Path = Path("log/installation")
    working_directory: Path = Path(".")
    environment: Mapping[str, str] = field(default_factory=dict)
    backoff: BackoffConfig = field(default_factory=BackoffConfig)
    stop_timeout_s: float = ranged(10.0, 0.1, 600.0, "SIGINT, then SIGKILL after this long, s")
    poll_period_s: float = ranged(0.1, 0.01, 5.0, "How often the supervisor looks at its children, s")
    max_log_bytes: int = ranged(50_000_000, 10_000, 10**12, "A node log larger than this is rotated "
                                                            "(<node>.log.1 ...), bytes")
    log_backups: int = ranged(3, 0, 100, "Rotated logs kept per node")
    standby_delay_s: float = ranged(5.0, 0.0, 3600.0, "A new standby starts this long after the running one (not "
                                                      "to slow it), s")

    def __post_init__(self) -> None:
        check_fields(self, "", InstallationError)
        if not any(n.enabled for n in self.nodes):
            raise InstallationError("nodes: no node is enabled")

    @property
    def enabled(self) -> tuple[NodeConfig, ...]:
        return tuple(n for n in self.nodes if n.enabled)

    def child_environment(self, node: NodeConfig) -> dict[str, str]:
        """The supervisor's environment, then the installation's, then the node's own."""
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")  # child logs reach the file line by line
        env.update(self.environment)
        env.update(node.environment)
        return env

    def heartbeat_domain(self) -> int:
        """The ROS domain the supervisor watches /diagnostics in (every watched node must share it)."""
        domain = self.environment.get("ROS_DOMAIN_ID", os.environ.get("ROS_DOMAIN_ID", "0")) or "0"
        for node in self.enabled:
            own = node.environment.get("ROS_DOMAIN_ID")
            if node.heartbeat_timeout_s and own is not None and own != domain:
                raise InstallationError(f"nodes.{node.name}.environment.ROS_DOMAIN_ID = {own!r} differs from the "
                                        f"installation's {domain!r}: its heartbeat cannot be watched "
                                        "(set heartbeat_timeout_s: 0 or use one domain)")
        try:
            return int(domain)
        except ValueError as exc:
            raise InstallationError(f"environment.ROS_DOMAIN_ID = {domain!r} is not an integer") from exc

    def command(self, node: NodeConfig) -> list[str]:
        """The argv of one child."""
        return node_command(self.resolve_executable(node), flatten_mapping(node.params),
                            [self.resolve(params_file) for params_file in node.params_file], node.args)

    def resolve(self, path: str | Path) -> Path:
        p = Path(path).expanduser()
        return p if p.is_absolute() else self.working_directory / p

    def resolve_executable(self, node: NodeConfig) -> Path:
        """A bare name is looked up next to this interpreter (the venv's bin), then on PATH."""
        if "/" in node.executable:
            exe = self.resolve(node.executable)
        else:
            local = Path(sys.executable).parent / node.executable
            found = shutil.which(node.executable)
            exe = local if local.is_file() else Path(found) if found else local
        if not (exe.is_file() and os.access(exe, os.X_OK)):
            raise InstallationError(f"nodes.{node.name}.executable = {node.executable!r}: no executable {exe} "
                                    "(run `make setup`, or give a path)")
        return exe

    def check(self) -> None:
        """Everything that can be checked before starting: executables, params files, the log dir."""
        if not self.working_directory.is_dir():
            raise InstallationError(f"working_directory = {str(self.working_directory)!r} is not a directory")
        for node in self.enabled:
            self.resolve_executable(node)
            for params_file in node.params_file:
                if not self.resolve(params_file).is_file():
                    raise InstallationError(f"nodes.{node.name}.params_file: {self.resolve(params_file)} "
                                            "does not exist")
        self.heartbeat_domain()


_TOP_KEYS = {"nodes", "log_dir", "working_directory", "environment", "restart", "stop_timeout_s", "poll_period_s",
             "max_log_bytes", "log_backups", "standby_delay_s"}
_NODE_KEYS = {"executable", "enabled", "params_file", "params", "args", "environment", "restart", "heartbeat_name",
              "heartbeat_timeout_s", "startup_timeout_s", "standby"}


def load_config(path: str | Path, log_dir: str | Path | None = None) -> InstallationConfig:
    """Read and validate an installation YAML file (top key `installation`); relative paths are taken from
    `working_directory` (default: the current directory)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise InstallationError(f"cannot read {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise InstallationError(f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping) or not isinstance(data.get("installation"), Mapping):
        raise InstallationError(f"{path}: expected a mapping under the top key 'installation'")
    return parse_config(data["installation"], log_dir=log_dir)


def parse_config(data: Mapping[str, Any], log_dir: str | Path | None = None) -> InstallationConfig:
    """Build the config from the mapping under `installation` (unknown keys are errors)."""
    _no_unknown("installation", data, _TOP_KEYS)
    workdir = Path(str(data.get("working_directory", "."))).expanduser().resolve()
    nodes_data = data.get("nodes")
    if not isinstance(nodes_data, Mapping) or not nodes_data:
        raise InstallationError("nodes: expected a mapping of node name -> settings")
    nodes = tuple(_parse_node(str(name), spec) for name, spec in nodes_data.items())
    restart = data.get("restart", {}) or {}
    if not isinstance(restart, Mapping):
        raise InstallationError("restart: expected a mapping (initial_s, factor, max_s, stable_after_s)")
    _no_unknown("restart", restart, {"initial_s", "factor", "max_s", "stable_after_s"})
    backoff = BackoffConfig(**{k: _number(f"restart.{k}", v) for k, v in restart.items()})
    raw_log_dir = Path(str(log_dir if log_dir is not None else data.get("log_dir", "log/installation"))).expanduser()
    return InstallationConfig(
        nodes=nodes,
        log_dir=raw_log_dir if raw_log_dir.is_absolute() else workdir / raw_log_dir,
        working_directory=workdir,
        environment=_environment("environment", data.get("environment")),
        backoff=backoff,
        stop_timeout_s=_number("stop_timeout_s", data.get("stop_timeout_s", 10.0)),
        poll_period_s=_number("poll_period_s", data.get("poll_period_s", 0.1)),
        max_log_bytes=int(_number("max_log_bytes", data.get("max_log_bytes", 50_000_000))),
        log_backups=int(_number("log_backups", data.get("log_backups", 3))),
        standby_delay_s=_number("standby_delay_s", data.get("standby_delay_s", 5.0)),
    )


def _parse_node(name: str, spec: Any) -> NodeConfig:
    where = f"nodes.{name}"
    if spec is None:
        spec = {}
    if not isinstance(spec, Mapping):
        raise InstallationError(f"{where}: expected a mapping of settings")
    _no_unknown(where, spec, _NODE_KEYS)
    params_file = spec.get("params_file", ())
    params_file = (params_file,) if isinstance(params_file, str) else tuple(params_file or ())
    if not all(isinstance(f, str) and f for f in params_file):
        raise InstallationError(f"{where}.params_file: expected a path or a list of paths")
    params = spec.get("params", {}) or {}
    if not isinstance(params, Mapping):
        raise InstallationError(f"{where}.params: expected a mapping of parameter -> value")
    args = spec.get("args", ()) or ()
    if isinstance(args, str) or not all(isinstance(a, str) for a in args):
        raise InstallationError(f"{where}.args: expected a list of strings")
    enabled, standby = spec.get("enabled", True), spec.get("standby", False)
    for key, flag in (("enabled", enabled), ("standby", standby)):
        if not isinstance(flag, bool):
            raise InstallationError(f"{where}.{key} = {flag!r}: expected true or false")
    restart = parse_enum(f"{where}.restart", spec.get("restart", "always"), RestartPolicy, InstallationError)
    executable = spec.get("executable", name)
    if not isinstance(executable, str) or not executable:
        raise InstallationError(f"{where}.executable: expected a console-script name or a path")
    return NodeConfig(
        name=name, executable=executable, enabled=enabled, params_file=params_file, params=dict(params),
        args=tuple(args), environment=_environment(f"{where}.environment", spec.get("environment")),
        restart=restart, heartbeat_name=str(spec.get("heartbeat_name", "") or ""),
        heartbeat_timeout_s=_number(f"{where}.heartbeat_timeout_s", spec.get("heartbeat_timeout_s", 0.0)),
        startup_timeout_s=_number(f"{where}.startup_timeout_s", spec.get("startup_timeout_s", 120.0)),
        standby=standby,
    )


def _no_unknown(where: str, data: Mapping, known: set[str]) -> None:
    unknown = sorted(set(map(str, data)) - known)
    if unknown:
        raise InstallationError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InstallationError(f"{key} = {value!r}: expected a number")
    return float(value)


def _environment(key: str, value: Any) -> dict[str, str]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise InstallationError(f"{key}: expected a mapping NAME -> value")
    out = {}
    for name, text in value.items():
        if isinstance(text, (Mapping, list)) or text is None:
            raise InstallationError(f"{key}.{name} = {text!r}: expected a string or a number")
        out[str(name)] = str(text).lower() if isinstance(text, bool) else str(text)
    return out
