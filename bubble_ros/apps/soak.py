"""bubble_soak: the whole graph as separate processes for a long run, with RSS and topic rates sampled.

Starts simulator, stabilizer, visualizer (and optionally bag_recorder) as console-script processes, then
skeleton_publisher on a looping synthetic visitor whose gesture changes every loop (`gesture:=random`),
samples every process's VmRSS and the rates of /bubble/wands, /bubble/film/mesh and /diagnostics (an
rclpy probe in this process) every `--sample-s` seconds, restarts a process that died (counted), and
prints a summary: RSS at minute 1 and at the end with the growth, rates min/median, diagnostics levels.

    bubble_soak --minutes 60                       # the day-long check of README "Running an installation"
    bubble_soak --minutes 3 --particles 1000 --json out/soak.json
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import sys
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from bubble_ros.apps.processes import NodeProcess
from bubble_ros.paths import data_path

RATE_TOPICS = ("/bubble/wands", "/bubble/film/mesh", "/diagnostics")
LEVELS = ("OK", "WARN", "ERROR", "STALE")


class SoakError(Exception):
    """The soak could not start the graph (a node did not come up, a scene is wrong)."""


class Role(Enum):
    """The processes of the soak, in start order."""

    SIMULATOR = "simulator"
    STABILIZER = "stabilizer"
    VISUALIZER = "visualizer"
    RECORDER = "bag_recorder"
    SKELETON = "skeleton_publisher"


# --- helpers shared with the tests ------------------------------------------------------------------

def nonfinite_fields(msg: Any, path: str = "") -> list[str]:
    """Paths of the float fields of a ROS message (recursively) holding NaN or inf; also diagnostic
    KeyValue values that read as a non-finite number ("nan", "inf")."""
    import array

    bad: list[str] = []
    if isinstance(msg, float):
        return [] if math.isfinite(msg) else [path or "value"]
    if isinstance(msg, array.array):
        if msg.typecode in "fd" and len(msg) and not np.all(np.isfinite(np.frombuffer(msg, dtype=msg.typecode))):
            bad.append(path)
        return bad
    if isinstance(msg, np.ndarray):
        return [path] if msg.dtype.kind == "f" and not np.all(np.isfinite(msg)) else []
    if isinstance(msg, (list, tuple)):
        for i, item in enumerate(msg):
            bad += nonfinite_fields(item, f"{path}[{i}]")
        return bad
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is None:
        return bad
    for name in fields():
        value = getattr(msg, name)
        where = f"{path}.{name}" if path else name
        if isinstance(value, str):
            if name == "value" and type(msg).__name__ == "KeyValue" and _nonfinite_text(value):
                bad.append(f"{where}={value!r}")
        elif not isinstance(value, (bool, int, bytes)):
            bad += nonfinite_fields(value, where)
    return bad


def _nonfinite_text(text: str) -> bool:
    try:
        return not math.isfinite(float(text))
    except ValueError:
        return False


def light_scene(scene: str, particles: int, folder: Path) -> Path:
    """A copy of `scene` (name or YAML path) with tool.particles = particles, written into folder (FilmError
    for an unknown or invalid scene, or a particle count out of range)."""
    import yaml

    from bubble_ros.core.scene import load_scene

    source = load_scene(scene)
    data = yaml.safe_load(source.to_yaml())
    data["tool"]["particles"] = int(particles)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{source.name}_{particles}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    load_scene(path)
    return path


def read_rss_kb(pid: int) -> int | None:
    """VmRSS of a process in kB from /proc/<pid>/status (None when it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


# --- configuration and results ----------------------------------------------------------------------

@dataclass
class SoakConfig:
    """What to run and how often to look."""

    minutes: float = 60.0
    scene: str = "default"
    particles: int = 0              # 0 = the scene's own count
    gesture: str = "random"         # a Gesture value or "random" (a new gesture every loop)
    seed: int = 1
    sample_s: float = 10.0
    baseline_s: float = 60.0        # RSS growth is measured from the first sample at or after this
    log_dir: Path = Path("out/soak")
    domain: int = 0
    record: bool = False
    restart: bool = True            # restart a process that exited (counted); False: leave it dead
    startup_timeout_s: float = 180.0
    extra_params: dict[str, dict[str, str]] = field(default_factory=dict)   # role value -> {param: value}


@dataclass
class Sample:
    """One look at the graph: seconds since the visitor started, RSS per process, messages per topic."""

    t_s: float
    window_s: float
    rss_kb: dict[str, int | None]
    counts: dict[str, int]
    alive: dict[str, bool]


@dataclass
class ProcessSummary:
    name: str
    rss_baseline_mb: float | None
    rss_end_mb: float | None
    rss_peak_mb: float | None
    growth_pct: float | None
    restarts: int
    alive: bool                 # at the end of the run, before the stop
    exit_codes: list[int]       # of the exits that caused restarts
    stop_code: int | None       # exit status on the final SIGINT (0 = clean)


@dataclass
class RateSummary:
    topic: str
    windows: int
    min_hz: float
    median_hz: float
    max_hz: float
    total: int


@dataclass
class SoakSummary:
    config: dict[str, Any]
    duration_s: float
    processes: list[ProcessSummary]
    rates: list[RateSummary]
    diagnostics: dict[str, dict[str, int]]          # status name -> level name -> count
    diagnostics_messages: dict[str, str]            # status name -> last non-OK message
    meshes: int
    nonfinite_meshes: int
    empty_windows: dict[str, int]                   # topic -> windows (after the first) with no message
    samples: list[Sample]

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, default=str)


# --- the probe --------------------------------------------------------------------------------------

class Probe:
    """An rclpy node in its own context counting wands, meshes and diagnostics (and checking meshes)."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from bubble_ros_msgs.msg import FilmMesh, WandPair
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from bubble_ros.nodes import qos

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("soak_probe", context=self.context)
        self.window: Counter[str] = Counter()
        self.meshes = 0
        self.nonfinite_meshes = 0
        self.levels: dict[str, Counter[str]] = {}
        self.messages: dict[str, str] = {}
        self.node.create_subscription(WandPair, qos.WANDS, lambda m: self._count(qos.WANDS), qos.WANDS_QOS)
        self.node.create_subscription(FilmMesh, qos.FILM_MESH, self._on_mesh, qos.MESH_QOS)
        self.node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self._on_diagnostics, qos.DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _count(self, topic: str) -> None:
        self.window[topic] += 1

    def _on_mesh(self, msg) -> None:
        self.window["/bubble/film/mesh"] += 1
        self.meshes += 1
        if nonfinite_fields(msg):
            self.nonfinite_meshes += 1

    def _on_diagnostics(self, msg) -> None:
        self.window["/diagnostics"] += 1
        for status in msg.status:
            level = status.level[0] if isinstance(status.level, (bytes, bytearray)) else int(status.level)
            name = LEVELS[level] if level < len(LEVELS) else str(level)
            self.levels.setdefault(status.name, Counter())[name] += 1
            if level != 0:
                self.messages[status.name] = status.message

    def take_window(self) -> dict[str, int]:
        counts = {t: self.window[t] for t in RATE_TOPICS}
        self.window.clear()
        return counts

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate, timeout_s: float) -> bool:
        from bubble_ros.nodes.runner import spin_until

        return spin_until(self.executor, predicate, timeout_s)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# --- processes --------------------------------------------------------------------------------------

class SoakProcess(NodeProcess):
    """A node of the soak, logging to <log_dir>/<role>.log (appended on restart and across runs); counts restarts."""

    def __init__(self, role: Role, params: dict[str, str], params_file: Path | None, domain: int,
                 log_dir: Path) -> None:
        files = [params_file] if params_file is not None and params_file.is_file() else []
        super().__init__(role.value, params, domain, log_dir / f"{role.value}.log", params_files=files, append=True)
        self.role = role
        self.restarts = 0
        self.exit_codes: list[int] = []

    def restart_if_dead(self) -> bool:
        """Start again when the process exited; True when it did."""
        if self.proc is None or self.proc.poll() is None:
            return False
        self.exit_codes.append(int(self.proc.returncode))
        self.restarts += 1
        self.start()
        return True

    def stop(self, timeout_s: float = 15.0) -> int | None:
        return super().stop(timeout_s)


# --- the soak ---------------------------------------------------------------------------------------

class Soak:
    """Start the graph, sample it, stop it, summarise. `run` does all four; the steps are public for tests."""

    def __init__(self, config: SoakConfig) -> None:
        self.config = config
        self.log_dir = Path(config.log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[Role, SoakProcess] = {}
        self.samples: list[Sample] = []
        self.probe: Probe | None = None
        self._t0: float | None = None
        self._last_sample: float | None = None

    def _params(self) -> dict[Role, dict[str, str]]:
        c = self.config
        scene = c.scene
        if c.particles > 0:
            scene = str(light_scene(c.scene, c.particles, self.log_dir))
        params = {
            Role.SIMULATOR: {"scene": scene},
            Role.STABILIZER: {},
            Role.VISUALIZER: {"output": "save", "rrd_path": str(self.log_dir / "soak.rrd")},
            Role.RECORDER: {"output": str(self.log_dir / f"bag_{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}")},
            Role.SKELETON: {"source": "synthetic", "gesture": c.gesture, "loop": "true", "seed": str(c.seed)},
        }
        for role, extra in c.extra_params.items():
            params[Role(role)].update(extra)
        return params

    def start(self) -> None:
        """Downstream nodes first; the visitor once the simulator and stabilizer are subscribed."""
        from bubble_ros.core.errors import FilmError
        from bubble_ros.nodes import qos
        from bubble_ros.nodes.runner import configure_middleware

        configure_middleware()
        try:
            params = self._params()
        except FilmError as exc:
            raise SoakError(f"--scene {self.config.scene!r}: {exc}") from exc
        self.probe = Probe(self.config.domain)
        roles = [Role.SIMULATOR, Role.STABILIZER, Role.VISUALIZER] + ([Role.RECORDER] if self.config.record else [])
        for role in roles:
            self._spawn(role, params[role])
        node = self.probe.node
        ready = self.probe.spin_until(
            lambda: node.count_publishers(qos.FILM_TOPOLOGY) > 0 and node.count_subscribers(qos.SKELETON) >= 2
            and node.count_subscribers(qos.WANDS) >= 3, self.config.startup_timeout_s)
        dead = [p.name for p in self.procs.values() if not p.alive()]
        if not ready or dead:
            tails = "\n".join(f"--- {p.name}:\n{p.log_tail()}" for p in self.procs.values())
            raise SoakError(f"the graph did not come up in {self.config.startup_timeout_s:.0f} s "
                            f"(exited: {dead or 'none'})\n{tails}")
        self._spawn(Role.SKELETON, params[Role.SKELETON])
        self._t0 = self._last_sample = time.monotonic()
        self.probe.take_window()

    def _spawn(self, role: Role, params: dict[str, str]) -> None:
        params_file = data_path("config", f"{role.value}.yaml")
        proc = SoakProcess(role, params, params_file, self.config.domain, self.log_dir)
        proc.start()
        self.procs[role] = proc

    def elapsed_s(self) -> float:
        return 0.0 if self._t0 is None else time.monotonic() - self._t0

    def sample(self) -> Sample:
        """Spin the probe until the next sampling time, then read RSS, liveness and the window's counts."""
        assert self.probe is not None and self._last_sample is not None and self._t0 is not None
        self.probe.spin_for(max(0.0, self._last_sample + self.config.sample_s - time.monotonic()))
        now = time.monotonic()
        alive = {p.name: p.alive() for p in self.procs.values()}
        rss = {p.name: read_rss_kb(p.pid) if alive[p.name] and p.pid else None for p in self.procs.values()}
        s = Sample(t_s=now - self._t0, window_s=now - self._last_sample, rss_kb=rss,
                   counts=self.probe.take_window(), alive=alive)
        self._last_sample = now
        self.samples.append(s)
        if self.config.restart:
            for p in self.procs.values():
                if p.restart_if_dead():
                    print(f"bubble_soak: {p.name} exited ({p.exit_codes[-1]}) at {s.t_s:.0f} s, restarted",
                          file=sys.stderr)
        return s

    def stop(self) -> dict[str, int | None]:
        codes = {}
        for role in reversed(list(self.procs)):
            codes[role.value] = self.procs[role].stop()
        if self.probe is not None:
            self.probe.close()
            self.probe = None
        return codes

    def run(self, progress: bool = True) -> SoakSummary:
        total = self.config.minutes * 60.0
        self.start()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(total), unit="s", file=sys.stderr, desc="bubble_soak", leave=False)
        try:
            while self.elapsed_s() < total - 1e-6:
                s = self.sample()
                if bar is not None:
                    bar.n = min(round(s.t_s), bar.total)
                    mesh_hz = s.counts["/bubble/film/mesh"] / max(s.window_s, 1e-9)
                    rss = sum(v for v in s.rss_kb.values() if v) / 1024
                    bar.set_postfix(mesh_hz=f"{mesh_hz:.1f}", rss_mb=f"{rss:.0f}")
        except KeyboardInterrupt:
            print("bubble_soak: interrupted, summarising what was sampled", file=sys.stderr)
        finally:
            if bar is not None:
                bar.close()
            alive_at_end = {p.name: p.alive() for p in self.procs.values()}
            probe = self.probe
            diag = {k: dict(v) for k, v in probe.levels.items()} if probe else {}
            messages = dict(probe.messages) if probe else {}
            meshes, bad = (probe.meshes, probe.nonfinite_meshes) if probe else (0, 0)
            codes = self.stop()
        return summarise(self.config, self.samples, self.procs.values(), alive_at_end, codes, diag, messages,
                         meshes, bad)


def _mb(kb: int | None) -> float | None:
    return None if kb is None else kb / 1024.0


def summarise(config: SoakConfig, samples: list[Sample], procs: Iterable[SoakProcess], alive: dict[str, bool],
              stop_codes: dict[str, int | None], diagnostics: dict[str, dict[str, int]], messages: dict[str, str],
              meshes: int, nonfinite_meshes: int) -> SoakSummary:
    """The figures of a run: RSS baseline (first sample at or after baseline_s) vs end, rates per window."""
    processes = []
    for p in procs:
        series = [(s.t_s, kb) for s in samples if (kb := s.rss_kb.get(p.name))]
        base = next((kb for t, kb in series if t >= config.baseline_s), series[0][1] if series else None)
        end = series[-1][1] if series else None
        peak = max((kb for _, kb in series), default=None)
        growth = None if not base or end is None else 100.0 * (end - base) / base
        processes.append(ProcessSummary(p.name, _mb(base), _mb(end), _mb(peak), growth, p.restarts,
                                        alive.get(p.name, False), list(p.exit_codes), stop_codes.get(p.name)))
    rates, empty = [], {}
    steady = samples[1:] if len(samples) > 1 else samples   # the first window holds the start-up
    for topic in RATE_TOPICS:
        hz = [s.counts[topic] / s.window_s for s in steady if s.window_s > 0]
        total = sum(s.counts[topic] for s in samples)
        rates.append(RateSummary(topic, len(hz), min(hz, default=0.0), statistics.median(hz) if hz else 0.0,
                                 max(hz, default=0.0), total))
        empty[topic] = sum(1 for s in steady if s.counts[topic] == 0)
    return SoakSummary(config={k: str(v) for k, v in asdict(config).items()},
                       duration_s=samples[-1].t_s if samples else 0.0, processes=processes, rates=rates,
                       diagnostics=diagnostics, diagnostics_messages=messages, meshes=meshes,
                       nonfinite_meshes=nonfinite_meshes, empty_windows=empty, samples=samples)


def _f(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def format_summary(summary: SoakSummary) -> str:
    """Plain-text tables of a soak (what bubble_soak prints)."""
    c = summary.config
    lines = [f"bubble_soak: {summary.duration_s / 60:.1f} min, scene {c['scene']}"
             f"{' (' + c['particles'] + ' particles)' if c['particles'] != '0' else ''}, gesture {c['gesture']}, "
             f"seed {c['seed']}, sampled every {float(c['sample_s']):.0f} s, RSS baseline at "
             f"{float(c['baseline_s']):.0f} s",
             "",
             f"{'process':<20}{'RSS base MB':>12}{'RSS end MB':>12}{'peak MB':>10}{'growth %':>10}"
             f"{'restarts':>10}{'alive':>7}{'exit':>6}"]
    for p in summary.processes:
        lines.append(f"{p.name:<20}{_f(p.rss_baseline_mb, '.1f'):>12}{_f(p.rss_end_mb, '.1f'):>12}"
                     f"{_f(p.rss_peak_mb, '.1f'):>10}{_f(p.growth_pct, '+.1f'):>10}{p.restarts:>10}"
                     f"{'yes' if p.alive else 'NO':>7}{'-' if p.stop_code is None else p.stop_code:>6}")
    lines += ["", f"{'topic':<20}{'windows':>8}{'min Hz':>9}{'median Hz':>11}{'max Hz':>9}{'messages':>10}"
              f"{'empty windows':>15}"]
    for r in summary.rates:
        lines.append(f"{r.topic:<20}{r.windows:>8}{r.min_hz:>9.1f}{r.median_hz:>11.1f}{r.max_hz:>9.1f}"
                     f"{r.total:>10}{summary.empty_windows.get(r.topic, 0):>15}")
    lines += ["", f"{'diagnostics status':<28}" + "".join(f"{lvl:>8}" for lvl in LEVELS) + "  last non-OK message"]
    for name, levels in sorted(summary.diagnostics.items()):
        lines.append(f"{name:<28}" + "".join(f"{levels.get(lvl, 0):>8}" for lvl in LEVELS)
                     + f"  {summary.diagnostics_messages.get(name, '')[:80]}")
    if not summary.diagnostics:
        lines.append("(no /diagnostics received)")
    lines += ["", f"meshes received: {summary.meshes}, with non-finite values: {summary.nonfinite_meshes}"]
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="bubble_soak", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=60.0, help="length of the run (default: 60)")
    parser.add_argument("--scene", default="default", help="scene name or YAML path (default: default)")
    parser.add_argument("--particles", type=int, default=0, help="override the scene's particle count (0 = keep)")
    parser.add_argument("--gesture", default="random", help="synthetic gesture, or random (default: random, a new "
                        "gesture every loop)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the visitor's gestures and noise (default: 1)")
    parser.add_argument("--sample-s", type=float, default=10.0, help="sampling period in seconds (default: 10)")
    parser.add_argument("--baseline-s", type=float, default=60.0,
                        help="RSS growth is measured from the first sample at or after this (default: 60)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="node logs, recording and scene copies (default: out/soak_<UTC time>)")
    default_domain = int(os.environ.get("ROS_DOMAIN_ID") or 100 + os.getpid() % 100)
    parser.add_argument("--domain", type=int, default=default_domain,
                        help="ROS domain id (default: $ROS_DOMAIN_ID, else one of 100-199 from the pid, so a "
                             "graph running on this machine cannot feed the soak)")
    parser.add_argument("--record", action="store_true", help="also run bag_recorder")
    parser.add_argument("--no-restart", action="store_true", help="leave a process that exited dead")
    parser.add_argument("--json", default=None, help="also write the summary (and every sample) as JSON to this "
                        "file ('-' = stdout)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    args = parser.parse_args(argv)
    if args.minutes <= 0 or args.sample_s <= 0:
        parser.error("--minutes and --sample-s must be > 0")
    if not 0 <= args.domain <= 232:
        parser.error("--domain must be in [0, 232]")
    return args


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    log_dir = args.log_dir or Path("out") / f"soak_{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}"
    config = SoakConfig(minutes=args.minutes, scene=args.scene, particles=args.particles, gesture=args.gesture,
                        seed=args.seed, sample_s=args.sample_s, baseline_s=args.baseline_s, log_dir=log_dir,
                        domain=args.domain, record=args.record, restart=not args.no_restart)
    soak = Soak(config)
    signal.signal(signal.SIGTERM, _interrupt)   # systemd/kill: summarise and stop the nodes like Ctrl-C
    try:
        summary = soak.run(progress=not args.no_progress)
    except SoakError as exc:
        soak.stop()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json == "-":
        print(summary.to_json())
    else:
        print(format_summary(summary))
        print(f"\nlogs and recording in {log_dir}")
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(summary.to_json())
    healthy = all(p.alive and p.restarts == 0 and p.stop_code == 0 for p in summary.processes) \
        and summary.nonfinite_meshes == 0
    return 0 if healthy else 1


if __name__ == "__main__":
    raise SystemExit(main())
