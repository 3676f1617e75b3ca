"""bench_flood: stabilizer + simulator (+ visualizer) as processes under a skeleton flood, beside a 30 Hz baseline.

An in-process publisher sends node-clock-stamped skeletons (so "mesh arrival - mesh stamp" is the
end-to-end latency) first at the camera rate, then at the flood rate, and prints for each phase the
mesh rate and latency, the wand rate, the stabilizer's coalesced and the simulator's skipped counters
and the load average. The stabilizer's max_rate_hz and the simulator's newest-wins subscription are
what keep the mesh rate up. `--visualizer --no-flood --scene fig11b --threads 2` is the end-to-end figure of
the four-process graph (this in-process publisher standing in for the skeleton publisher): delivered mesh rate,
latency p50/p99 from skeleton stamp to mesh received, CPU and RSS per process.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bubble_ros.apps.processes import NodeProcess
from bubble_ros.apps.soak import read_rss_kb

NS_PER_S = 1_000_000_000
# Diagnostics values printed after the table.
_SHOWN = ("real_time_factor", "callback_s", "frames_stepped", "particles", "substeps", "coalesced", "skeletons",
          "published")


@dataclass
class PhaseStats:
    """What one phase of input produced, from the flooder's subscriptions and the nodes' diagnostics."""

    name: str
    input_hz: float
    duration_s: float
    skeletons_sent: int
    wands: int
    meshes: int
    latency_ms: np.ndarray
    coalesced: int
    skipped: int
    skeletons_received: int
    load: tuple[float, float, float]
    health: dict[str, tuple[int, str, dict[str, str]]] = field(default_factory=dict)  # status name: level, message
    cpu: dict[str, float] = field(default_factory=dict)  # process: % of one core over the phase
    rss_mb: dict[str, float] = field(default_factory=dict)  # process: VmRSS at the end of the phase, MB

    def row(self) -> str:
        lat = self.latency_ms
        med, p99, worst = (np.percentile(lat, [50, 99, 100]) if lat.size else (np.nan,) * 3)
        return (f"{self.name:<9} {self.skeletons_sent / self.duration_s:8.0f} {self.skeletons_received:8d} "
                f"{self.wands / self.duration_s:8.1f} {self.meshes / self.duration_s:8.1f} {med:7.0f} {p99:7.0f} "
                f"{worst:7.0f} {self.coalesced:9d} {self.skipped:8d}   {self.load[0]:5.2f}   "
                + " ".join(f"{self.cpu.get(n, float('nan')):4.0f}" for n in _CPU_NAMES) + "   "
                + " ".join(f"{self.rss_mb.get(n, float('nan')):4.0f}" for n in _CPU_NAMES))


_CPU_NAMES = ("stabilizer", "simulator", "visualizer", "flooder")
HEADER = (f"{'phase':<9} {'skel/s':>8} {'skel_rx':>8} {'wands/s':>8} {'mesh/s':>8} {'lat50':>7} {'lat99':>7} "
          f"{'latmax':>7} {'coalesced':>9} {'skipped':>8}   load1   cpu% stab sim  viz flood   "
          f"RSS MB stab sim viz flood")


def cpu_seconds(pid: int | str = "self") -> float:
    """User + system CPU seconds of a process so far (Linux /proc; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class _Received:
    wand_stamps: list[int] = field(default_factory=list)   # header stamps, in arrival order
    wand_arrivals: list[int] = field(default_factory=list)  # flooder node clock
    mesh_stamps: list[int] = field(default_factory=list)
    mesh_arrivals: list[int] = field(default_factory=list)
    diagnostics: list = field(default_factory=list)         # (arrival ns, header stamp ns, DiagnosticStatus)


class Flooder:
    """A node of its own (context, domain) publishing skeletons stamped with its clock and collecting
    wands, meshes and diagnostics. Used by bench_flood and tests/test_graph_rates.py."""

    def __init__(self, domain: int, gesture: str = "both_circle") -> None:
        import rclpy
        from bubble_ros_msgs.msg import FilmMesh, Skeleton, WandPair
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from bubble_ros.input.synthetic import Gesture, SyntheticSource
        from bubble_ros.io import messages as conv
        from bubble_ros.nodes import qos

        self._rclpy, self._conv = rclpy, conv
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("flooder", context=self.context)
        self.pub = self.node.create_publisher(Skeleton, qos.SKELETON, qos.SKELETON_QOS)
        self.got = _Received()
        self.node.create_subscription(WandPair, qos.WANDS, self._on_wands, qos.WANDS_QOS)
        self.node.create_subscription(FilmMesh, qos.FILM_MESH, self._on_mesh, qos.MESH_QOS)
        self.node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self._on_diag, qos.DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # Noise-free frames of a looping gesture at 240 Hz: re-stamped on publication, so any rate works.
        source = SyntheticSource(Gesture(gesture), seed=1, rate_hz=240.0)
        self._msgs = [conv.skeleton_to_msg(s.truth, "camera") for s in source]
        self._next = 0
        self.sent = 0

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def _on_wands(self, msg) -> None:
        self.got.wand_stamps.append(self._conv.stamp_to_ns(msg.header.stamp))
        self.got.wand_arrivals.append(self.now_ns())

    def _on_mesh(self, msg) -> None:
        self.got.mesh_stamps.append(self._conv.stamp_to_ns(msg.header.stamp))
        self.got.mesh_arrivals.append(self.now_ns())

    def _on_diag(self, msg) -> None:
        now, stamp = self.now_ns(), self._conv.stamp_to_ns(msg.header.stamp)
        self.got.diagnostics.extend((now, stamp, s) for s in msg.status)

    def publish_one(self, stamp_ns: int | None = None) -> None:
        msg = self._msgs[self._next]
        self._next = (self._next + 1) % len(self._msgs)
        msg.header.stamp = self._conv.ns_to_stamp(self.now_ns() if stamp_ns is None else stamp_ns)
        self.pub.publish(msg)
        self.sent += 1

    def spin(self, seconds: float, rate_hz: float = 0.0) -> int:
        """Spin for `seconds`, publishing skeletons at `rate_hz` (0: none) in catch-up bursts; returns how many."""
        start = time.monotonic()
        sent = 0
        while True:
            elapsed = time.monotonic() - start
            if elapsed >= seconds:
                return sent
            due = int(elapsed * rate_hz) + 1 if rate_hz > 0 else 0
            while sent < due:
                self.publish_one()
                sent += 1
            self.executor.spin_once(timeout_sec=min(0.005, 1.0 / rate_hz) if rate_hz > 0 else 0.005)

    def spin_until(self, predicate, timeout: float) -> bool:
        from bubble_ros.nodes.runner import spin_until

        return spin_until(self.executor, predicate, timeout)

    def latest(self, name: str) -> dict[str, str]:
        """The newest diagnostics values of status `name` ({} before any)."""
        for _, _, status in reversed(self.got.diagnostics):
            if status.name == name:
                return {kv.key: kv.value for kv in status.values}
        return {}

    def statuses(self, name: str, since_ns: int = 0) -> list:
        """DiagnosticStatus entries named `name` that arrived at or after `since_ns` (flooder clock)."""
        return [s for t, _, s in self.got.diagnostics if s.name == name and t >= since_ns]

    def diagnostics_stamps(self, name: str, since_ns: int = 0) -> list[int]:
        """Header stamps of the DiagnosticArrays holding `name`, arrived at or after `since_ns`."""
        return [stamp for t, stamp, s in self.got.diagnostics if s.name == name and t >= since_ns]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def _counter(values: dict[str, str], key: str) -> int:
    try:
        return int(float(values.get(key, "0")))
    except ValueError:
        return 0


def run_phase(flooder: Flooder, name: str, rate_hz: float, duration_s: float, settle_s: float = 1.5,
              pids: dict[str, int | str] | None = None) -> PhaseStats:
    """`duration_s` of skeletons at `rate_hz`, then `settle_s` of silence for the last meshes/diagnostics;
    `pids` (name: pid) are the processes whose CPU share is reported."""
    pids = pids or {}
    stab0, sim0 = flooder.latest("bubble_ros/stabilizer"), flooder.latest("bubble_ros/simulator")
    cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
    t0 = flooder.now_ns()
    sent = flooder.spin(duration_s, rate_hz)
    t1 = flooder.now_ns()
    cpu = {n: 100.0 * (cpu_seconds(p) - cpu0[n]) / ((t1 - t0) / NS_PER_S) for n, p in pids.items()}
    rss = {n: (read_rss_kb(os.getpid() if p == "self" else int(p)) or 0) / 1024.0 for n, p in pids.items()}
    load = os.getloadavg()
    flooder.spin(settle_s)
    stab1, sim1 = flooder.latest("bubble_ros/stabilizer"), flooder.latest("bubble_ros/simulator")
    g = flooder.got
    wands = sum(1 for a in g.wand_arrivals if t0 <= a < t1)
    mesh = [(a, s) for a, s in zip(g.mesh_arrivals, g.mesh_stamps, strict=True) if t0 <= a < t1 and s >= t0]
    latency = np.array([(a - s) / 1e6 for a, s in mesh])
    health = {}  # the last report of each node that arrived during the phase
    for arrival, _, status in g.diagnostics:
        if t0 <= arrival < t1:
            health[status.name] = (status.level[0], status.message, {kv.key: kv.value for kv in status.values})
    return PhaseStats(name, rate_hz, (t1 - t0) / NS_PER_S, sent, wands, len(mesh), latency,
                      _counter(stab1, "coalesced") - _counter(stab0, "coalesced"),
                      _counter(sim1, "skipped_messages") - _counter(sim0, "skipped_messages"),
                      _counter(stab1, "skeletons") - _counter(stab0, "skeletons"), load, health, cpu, rss)


def light_scene(particles: int, directory: Path) -> Path:
    """The default scene with `particles` particles (the bench is about the graph, not the film's size)."""
    import yaml

    from bubble_ros.paths import data_path

    data = yaml.safe_load(data_path("config", "scenes", "default.yaml").read_text())
    data["tool"]["particles"] = int(particles)
    path = directory / f"default_{particles}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _pid(proc: NodeProcess) -> int:
    """The pid of a started node process."""
    if proc.pid is None:
        raise RuntimeError(f"{proc.name} was not started")
    return proc.pid


def _start(exe: str, params: dict, domain: int, log_dir: Path, env: dict[str, str] | None = None) -> NodeProcess:
    proc = NodeProcess(exe, params, domain, log_dir / f"{exe}.log", env=env)
    proc.start()
    return proc


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="flood rate of skeletons, Hz (default 1000)")
    parser.add_argument("--baseline-rate", type=float, default=30.0, help="camera-like rate first, Hz (default 30)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per phase (default 10)")
    parser.add_argument("--scene", default=None, help="scene name or YAML (default: the default scene, --particles)")
    parser.add_argument("--particles", type=int, default=1000, help="particles of the default scene (default 1000)")
    parser.add_argument("--max-rate-hz", type=float, default=60.0, help="stabilizer max_rate_hz (default 60)")
    parser.add_argument("--lossless", action="store_true", help="simulator lossless:=true (the deep-queue behaviour)")
    parser.add_argument("--domain", type=int, default=None, help="ROS domain id (default: from the pid)")
    parser.add_argument("--visualizer", action="store_true",
                        help="also run the visualizer (saving to a temporary .rrd): the four-process graph")
    parser.add_argument("--no-flood", action="store_true", help="only the baseline phase (the end-to-end figure)")
    parser.add_argument("--threads", type=int, default=1, help="simulator numba threads (default 1)")
    parser.add_argument("--write-doc", action="store_true",
                        help="also write the end-to-end row into README's bench_flood:threads<N> block")
    return parser.parse_args(argv)


E2E_HEADER = ("| simulator threads | meshes/s | latency p50 / p99 ms | CPU % of a core: simulator, stabilizer, "
              "visualizer | RSS MB: simulator, stabilizer, visualizer | load1 |")
E2E_RULE = "|---:|---:|---:|---|---|---:|"


def end_to_end_row(phase: PhaseStats, threads: int) -> str:
    """README's end-to-end row: threads, mesh rate, latency p50/p99, CPU and RSS per process, load."""
    lat = phase.latency_ms
    p50, p99 = (np.percentile(lat, [50, 99]) if lat.size else (np.nan, np.nan))
    cpu = ", ".join(f"{phase.cpu.get(n, float('nan')):.0f}" for n in ("simulator", "stabilizer", "visualizer"))
    rss = ", ".join(f"{phase.rss_mb.get(n, float('nan')):.0f}" for n in ("simulator", "stabilizer", "visualizer"))
    return (f"| {threads} | {phase.meshes / phase.duration_s:.1f} | {p50:.0f} / {p99:.0f} | {cpu} | {rss} | "
            f"{phase.load[0]:.2f} |")


def write_doc(args: argparse.Namespace, raw: list[str], phase: PhaseStats) -> None:
    """README's block for this thread count, with the command and the date."""
    from datetime import datetime, timezone

    from bubble_ros.apps.doc_blocks import README, replace_block

    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"`{shlex.join(['bench_flood', *raw])}` — {stamp}", "", E2E_HEADER, E2E_RULE,
             end_to_end_row(phase, args.threads)]
    replace_block(README, lines, "bench_flood", f"threads{args.threads}")


def main(argv: list[str] | None = None) -> int:
    raw = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(raw)
    from bubble_ros.nodes.runner import configure_middleware

    configure_middleware()
    domain = args.domain if args.domain is not None else 100 + os.getpid() % 100
    with tempfile.TemporaryDirectory(prefix="bench_flood_") as tmp:
        tmp_dir = Path(tmp)
        scene = args.scene or str(light_scene(args.particles, tmp_dir))
        procs = [_start("simulator", {"scene": scene, "lossless": args.lossless, "threads": args.threads}, domain,
                        tmp_dir, {"NUMBA_NUM_THREADS": str(max(args.threads, 1))}),
                 _start("stabilizer", {"max_rate_hz": args.max_rate_hz}, domain, tmp_dir)]
        if args.visualizer:
            procs.append(_start("visualizer", {"output": "save", "rrd_path": str(tmp_dir / "bench.rrd")}, domain,
                                tmp_dir))
        flooder = Flooder(domain)
        try:
            ready = flooder.spin_until(lambda: flooder.node.count_publishers("/bubble/film/mesh") > 0
                                       and flooder.node.count_subscribers("/bubble/skeleton") > 0
                                       and flooder.node.count_publishers("/bubble/wands") > 0, 180)
            if not ready:
                for p in procs:
                    print(p.log(), file=sys.stderr)
                print("bench_flood: the nodes did not come up", file=sys.stderr)
                return 1
            # Warm-up: the film's first frames load its kernels (seconds on a loaded machine); not measured.
            deadline = time.monotonic() + 120.0
            while len(flooder.got.mesh_stamps) < 30 and time.monotonic() < deadline:
                flooder.spin(0.5, args.baseline_rate)
            flooder.spin(1.5)
            pids: dict[str, int | str] = {"simulator": _pid(procs[0]), "stabilizer": _pid(procs[1]), "flooder": "self"}
            if args.visualizer:
                pids["visualizer"] = _pid(procs[2])
            phases = [run_phase(flooder, "baseline", args.baseline_rate, args.duration, pids=pids)]
            if not args.no_flood:
                phases.append(run_phase(flooder, "flood", args.rate, args.duration, pids=pids))
        finally:
            flooder.close()
            codes = [p.stop() for p in procs]
    print(f"bench_flood: scene {Path(scene).name}, stabilizer max_rate_hz {args.max_rate_hz:g}, simulator "
          f"{'lossless (deep queue)' if args.lossless else 'newest wins'}, {args.threads} thread(s), "
          f"{'with' if args.visualizer else 'without'} visualizer, {args.duration:g} s per phase, "
          f"{os.cpu_count()} cores")
    print(HEADER)
    for phase in phases:
        print(phase.row())
    for phase in phases:
        for name, (level, message, values) in phase.health.items():
            figures = ", ".join(f"{k} {values[k]}" for k in _SHOWN if k in values)
            print(f"{phase.name}, last report of {name}: level {level}, {message!r}; {figures}")
    print("(skel/s sent, skel_rx = skeletons the stabilizer received, latency ms = mesh arrival - mesh stamp, "
          "the skeletons being stamped with the node clock; coalesced/skipped = stabilizer/simulator counters; "
          "load1 = 1-minute load average at the end of the phase; cpu% = share of one core per process; "
          "RSS = VmRSS at the end of the phase)")
    if args.write_doc:
        write_doc(args, raw, phases[0])
    return 0 if all(c == 0 for c in codes) else 1


if __name__ == "__main__":
    raise SystemExit(main())
