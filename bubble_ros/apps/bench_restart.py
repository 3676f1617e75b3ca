"""bench_restart: what restarting one node of the graph costs, phase by phase, and until the next node sees output.

Phases, each node on its own (median of --repeats runs):
  interpreter   `python -c pass`, with the venv's .pth bootstrapper re-exec (a fresh start) and without it
                (an environment already bootstrapped, as every child of bubble_installation gets)
  imports       `import bubble_ros.nodes.<node>` (rclpy, numpy, numba, scipy, messages, the core)
  prewarm       what a standby does in advance (`bubble_ros.nodes.standby`: numba's set-up, the simulator's
                scene built and stepped once, inspect's module map)
  construct     rclpy.init + the node's constructor (parameters, warm-ups, scene build, numba cache loads)
  discovery     constructor done -> its output endpoint matched by this benchmark's probe (DDS discovery)
Then in a running graph (the nodes of --config, e.g. config/installation.yaml): SIGKILL node X, start it
again at once, and time the first output downstream of it as the probe sees it:
  skeleton_publisher -> first tracked WandPair after its first new Skeleton   stabilizer -> first WandPair
  simulator -> first FilmMesh                      visualizer -> its /diagnostics count a mesh shown
Run: `bench_restart [--repeats 3] [--scene default] [--nodes stabilizer,simulator]`; prints the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from bubble_ros.apps.installation_config import InstallationConfig, NodeConfig, load_config
from bubble_ros.apps.processes import stop_process, wait_or_kill
from bubble_ros.paths import data_path

NODES = ("skeleton_publisher", "stabilizer", "simulator", "visualizer")
NODE_CLASS = {"skeleton_publisher": "SkeletonPublisherNode", "stabilizer": "StabilizerNode",
              "simulator": "SimulatorNode", "visualizer": "VisualizerNode"}
# the endpoint whose matching ends "discovery": (topic, pub = its publisher / sub = its subscription)
ENDPOINT = {"skeleton_publisher": ("/bubble/skeleton", "pub"), "stabilizer": ("/bubble/wands", "pub"),
            "simulator": ("/bubble/film/mesh", "pub"), "visualizer": ("/bubble/film/mesh", "sub")}
DOWNSTREAM = {"skeleton_publisher": "first tracked WandPair", "stabilizer": "first WandPair",
              "simulator": "first FilmMesh", "visualizer": "first mesh shown, by its /diagnostics"}
TIMEOUT_S = 60.0

# Run in a child interpreter: phase timings of one node, as JSON on the last stdout line.
CHILD = r"""
import time
t_start = time.time()
c0, p0 = time.process_time(), time.perf_counter()
import importlib, json, sys
name, cls_name, topic, role = sys.argv[1:5]
module = importlib.import_module("bubble_ros.nodes." + name)
c1, p1 = time.process_time(), time.perf_counter()
import rclpy
from bubble_ros.nodes.runner import configure_middleware
from bubble_ros.nodes.standby import prewarm
prewarm(name, sys.argv[5:])  # what a standby has done before its "start"
cw, pw = time.process_time(), time.perf_counter()
configure_middleware()
rclpy.init(args=["child", *sys.argv[5:]])
node = getattr(module, cls_name)()
c2, p2 = time.process_time(), time.perf_counter()
entities = node.publishers if role == "pub" else node.subscriptions
entity = next(e for e in entities if e.topic_name == topic)
count = entity.get_subscription_count if role == "pub" else entity.get_publisher_count
while count() == 0 and time.perf_counter() - p2 < 30.0:
    rclpy.spin_once(node, timeout_sec=0.005)
c3, p3 = time.process_time(), time.perf_counter()
print(json.dumps({"t_start": t_start, "imports": p1 - p0, "prewarm": pw - p1, "construct": p2 - pw,
                  "discovery": p3 - p2, "imports_cpu": c1 - c0, "prewarm_cpu": cw - c1, "construct_cpu": c2 - cw,
                  "startup_cpu": c0,
                  "matched": count() > 0}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


@dataclass
class Arrivals:
    """(monotonic arrival time, publisher's source timestamp ns, message) of what the probe saw."""

    skeletons: list
    wands: list
    meshes: list
    shown: list   # the visualizer's /diagnostics: (arrival, source stamp, meshes shown so far)


class Probe:
    """The benchmark's own node: subscribes the graph's outputs and records when each message arrived."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from bubble_ros_msgs.msg import FilmMesh, Skeleton, WandPair
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from bubble_ros.nodes import qos
        from bubble_ros.nodes.runner import configure_middleware

        configure_middleware()
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("bench_restart_probe", context=self.context)
        self.seen = Arrivals([], [], [], [])
        def keep(into: list):
            return lambda msg, info: into.append((time.monotonic(), info["source_timestamp"], msg))

        self.node.create_subscription(Skeleton, qos.SKELETON, keep(self.seen.skeletons), qos.SKELETON_QOS)
        self.node.create_subscription(WandPair, qos.WANDS, keep(self.seen.wands), qos.WANDS_QOS)
        self.node.create_subscription(FilmMesh, qos.FILM_MESH, keep(self.seen.meshes), qos.MESH_QOS)
        # rclpy also calls (msg, info) callbacks; its annotation names the one-argument form only.
        self.node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self._on_diagnostics,  # type: ignore[arg-type]
                                      qos.DIAGNOSTICS_QOS)
        self.mesh_publisher = self.node.create_publisher(FilmMesh, qos.FILM_MESH, qos.MESH_QOS)  # for the visualizer
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diagnostics(self, msg, info) -> None:
        from bubble_ros.io.messages import diagnostics_values

        values = diagnostics_values(msg).get("bubble_ros/visualizer")
        if values is not None:
            self.seen.shown.append((time.monotonic(), info["source_timestamp"], int(float(values.get("meshes", 0)))))

    def spin_until(self, predicate, timeout_s: float) -> bool:
        from bubble_ros.nodes.runner import spin_until

        return spin_until(self.executor, predicate, timeout_s, step_s=0.005)

    def drop_mesh_publisher(self) -> None:
        self.node.destroy_publisher(self.mesh_publisher)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _time_command(cmd: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def interpreter_s(repeats: int) -> tuple[float, float]:
    """Median `python -c pass`: (fresh, with the bootstrapper's re-exec; already bootstrapped)."""
    fresh = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
    booted = dict(os.environ)
    cmd = [sys.executable, "-c", "pass"]
    return (statistics.median(_time_command(cmd, fresh) for _ in range(repeats)),
            statistics.median(_time_command(cmd, booted) for _ in range(repeats)))


def top_imports(name: str, count: int) -> list[tuple[str, float]]:
    """The slowest top-level imports of one node module (`python -X importtime`), cumulative seconds."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import bubble_ros.nodes.{name}"],
                         capture_output=True, text=True, check=True).stderr
    rows = []
    for line in out.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if m and len(m.group(3)) <= 3:  # depth <= 2: packages a node pulls in, not their internals
            rows.append((m.group(4), int(m.group(2)) * 1e-6))
    return sorted(rows, key=lambda r: -r[1])[:count]


def node_phases(config: InstallationConfig, node: NodeConfig, probe: Probe, repeats: int) -> dict[str, float]:
    """Median phase timings of one node started on its own (its real params), against the probe."""
    topic, role = ENDPOINT[node.name]
    ros_args = config.command(node)[1:]  # '--ros-args ...' as the supervisor passes them
    runs = []
    for _ in range(repeats):
        spawned = time.time()
        proc = subprocess.Popen([sys.executable, "-c", CHILD, node.name, NODE_CLASS[node.name], topic, role, *ros_args],
                                env=config.child_environment(node), cwd=config.working_directory,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while proc.poll() is None:
            probe.executor.spin_once(timeout_sec=0.005)
        out, err = proc.communicate()
        if proc.returncode != 0 or not out.strip():
            raise RuntimeError(f"{node.name} child failed ({proc.returncode}):\n{err[-3000:]}")
        data = json.loads(out.strip().splitlines()[-1])
        data["interpreter"] = data.pop("t_start") - spawned
        runs.append(data)
    return {k: statistics.median(r[k] for r in runs) for k in runs[0] if k != "matched"}


class ColdGraph:
    """The installation's nodes as plain child processes of the benchmark: a restart is a fresh process at once."""

    label = "cold"

    def __init__(self, config: InstallationConfig, config_path: Path, log_dir: Path) -> None:
        self.config = config
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start_all(self) -> None:
        for node in self.config.enabled:
            self._start(node.name)

    def _start(self, name: str) -> None:
        node = next(n for n in self.config.enabled if n.name == name)
        with open(self.log_dir / f"{name}.log", "ab") as log:
            self.procs[name] = subprocess.Popen(self.config.command(node), env=self.config.child_environment(node),
                                                cwd=self.config.working_directory, stdout=log,
                                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def kill_and_restart(self, name: str) -> tuple[float, int]:
        """SIGKILL the node, start it again; (monotonic time, wall-clock ns) once the old process is dead."""
        proc = self.procs[name]
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t0 = time.monotonic(), time.time_ns()
        self._start(name)
        return t0

    def ready_for_next(self, name: str, probe: Probe) -> bool:
        return True

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            wait_or_kill(proc, 10.0)

    def log_tail(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")[-2000:]


class SupervisedGraph(ColdGraph):
    """The same nodes under bubble_installation: a restart is its backoff, then a standby or a fresh process."""

    label = "supervised"

    def __init__(self, config: InstallationConfig, config_path: Path, log_dir: Path) -> None:
        super().__init__(config, config_path, log_dir)
        self.config_path = config_path
        self.supervisor: subprocess.Popen | None = None

    def start_all(self) -> None:
        self._out = open(self.log_dir / "supervisor.out", "ab")
        command = [str(Path(sys.executable).parent / "bubble_installation"), "--config", str(self.config_path),
                   "--log-dir", str(self.log_dir)]
        self.supervisor = subprocess.Popen(command, cwd=self.config.working_directory, stdout=self._out,
                                           stderr=subprocess.STDOUT)

    def _status(self, name: str) -> dict:
        try:
            return json.loads((self.log_dir / "status.json").read_text())["nodes"].get(name, {})
        except (FileNotFoundError, json.JSONDecodeError):
            return {}

    def kill_and_restart(self, name: str) -> tuple[float, int]:
        pid = int((self.log_dir / f"{name}.pid").read_text())
        os.kill(pid, signal.SIGKILL)
        while _alive(pid):  # the supervisor reaps it
            time.sleep(0.001)
        return time.monotonic(), time.time_ns()

    def ready_for_next(self, name: str, probe: Probe) -> bool:
        """The node runs again and, if it has one, its next standby is warmed and waiting."""
        node = next(n for n in self.config.enabled if n.name == name)

        def ready() -> bool:
            status = self._status(name)
            if status.get("state") != "running":
                return False
            if not node.standby:
                return True
            pid = status.get("standby_pid")
            return pid is not None and f"standby ready (pid {pid})" in (self.log_dir / f"{name}.log").read_text(
                errors="replace")
        return probe.spin_until(ready, TIMEOUT_S + self.config.standby_delay_s)

    def stop(self) -> None:
        if self.supervisor is not None:
            stop_process(self.supervisor, 30.0)
            self._out.close()


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def _tracked(msg) -> bool:
    return bool(msg.left.tracked or msg.right.tracked)


def _steady(probe: Probe, window_s: float = 2.0) -> bool:
    """Tracked wands and meshes both arrived in the last window (a loaded machine steps the film slowly)."""
    since = time.monotonic() - window_s
    wands = sum(1 for t, _, m in probe.seen.wands[-200:] if t >= since and _tracked(m))
    meshes = sum(1 for t, _, _ in probe.seen.meshes[-100:] if t >= since)
    return wands >= 2 and meshes >= 1


def _endpoints(probe: Probe, topic: str, role: str) -> set:
    """GIDs of the graph's publishers (role pub) or subscriptions (role sub) of a topic."""
    infos = (probe.node.get_publishers_info_by_topic(topic) if role == "pub"
             else probe.node.get_subscriptions_info_by_topic(topic))
    return {bytes(i.endpoint_gid) for i in infos}


def restart_once(graph: ColdGraph, probe: Probe, name: str) -> tuple[float | None, float | None]:
    """SIGKILL `name` and have it started again; (seconds from the kill to its endpoint matched, to the first
    downstream output). A killed participant stays in the graph until its DDS lease expires, so "matched"
    means a new endpoint GID."""
    topic, role = ENDPOINT[name]
    before = _endpoints(probe, topic, role)
    n_skel, n_wand, n_mesh, n_shown = (len(probe.seen.skeletons), len(probe.seen.wands), len(probe.seen.meshes),
                                       len(probe.seen.shown))
    t0, t0_wall_ns = graph.kill_and_restart(name)
    matched = probe.spin_until(lambda: bool(_endpoints(probe, topic, role) - before), TIMEOUT_S)
    t_matched = time.monotonic() - t0 if matched else None

    def first(items: list, start: int, after_ns: int, accept=lambda m: True) -> tuple[float, int] | None:
        """(arrival, source stamp) of the first message published after `after_ns` (by the new process)."""
        return next(((t, src) for t, src, m in items[start:] if src >= after_ns and accept(m)), None)

    def output() -> tuple[float, int] | None:
        if name == "stabilizer":
            return first(probe.seen.wands, n_wand, t0_wall_ns)
        if name == "simulator":
            return first(probe.seen.meshes, n_mesh, t0_wall_ns)
        if name == "skeleton_publisher":  # a wand the stabilizer published for the new process's skeletons
            skeleton = first(probe.seen.skeletons, n_skel, t0_wall_ns)
            return skeleton and first(probe.seen.wands, n_wand, skeleton[1], _tracked)
        return first(probe.seen.shown, n_shown, t0_wall_ns, lambda shown: shown > 0)

    probe.spin_until(lambda: output() is not None, TIMEOUT_S)
    out = output()
    return t_matched, (out[0] - t0 if out is not None else None)


def _fmt(values: list[float | None]) -> str:
    got = [v for v in values if v is not None]
    if not got:
        return "none"
    text = f"{statistics.median(got):.2f}"
    if len(got) > 1:
        text += f" ({min(got):.2f}-{max(got):.2f})"
    if len(got) < len(values):
        text += f" [{len(values) - len(got)} of {len(values)} timed out]"
    return text


STABLE_AFTER_S = 1.0  # the bench's supervisor forgets earlier restarts after this long (the shipped file: 30 s)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _bench_config(path: str, scene: str | None, work: Path, domain: int) -> tuple[InstallationConfig, Path]:
    """The installation file with this run's domain, log dir, recording path (and scene): written to work/."""
    data = yaml.safe_load(Path(path).read_text())
    inst = data["installation"]
    inst["log_dir"] = str(work / "log")
    inst.setdefault("working_directory", os.getcwd())
    inst["environment"] = dict(inst.get("environment") or {}, ROS_DOMAIN_ID=str(domain))
    # Each repeat times a crash after a good run (the first backoff step), not a crash loop: the repeats come
    # a few seconds apart, which the supervisor would otherwise meet with doubling delays.
    restart = inst["restart"] = dict(inst.get("restart") or {})
    restart["stable_after_s"] = min(float(restart.get("stable_after_s", STABLE_AFTER_S)), STABLE_AFTER_S)
    for name, spec in list(inst["nodes"].items()):
        spec = inst["nodes"][name] = dict(spec or {})
        params = spec["params"] = dict(spec.get("params") or {})
        if name == "simulator" and scene:
            params["scene"] = scene
        if name == "visualizer":  # its health every 0.2 s: "a mesh shown" is timed to 0.2 s
            params.update(rrd_path=str(work / "bench.rrd"), diagnostics_period_s=0.2)
        if name not in NODES:
            spec["enabled"] = False
    out = work / "installation.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_config(out), out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_restart", description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(data_path("config", "installation.yaml")))
    parser.add_argument("--scene", default=None, help="simulator scene (default: the config's)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--nodes", default=",".join(NODES), help="comma-separated subset of " + ", ".join(NODES))
    parser.add_argument("--domain", type=int, default=90 + os.getpid() % 10)
    parser.add_argument("--imports", type=int, default=0, help="also list each node's N slowest imports")
    parser.add_argument("--mode", choices=["cold", "supervised", "both", "none"], default="both",
                        help="restarts in a running graph: a fresh process at once (cold), by bubble_installation "
                             "(supervised: its backoff, and a standby where configured), both, or none")
    args = parser.parse_args(argv)
    names = [n for n in args.nodes.split(",") if n]
    unknown = sorted(set(names) - set(NODES))
    if unknown:
        parser.error(f"unknown node(s) {', '.join(unknown)}; use {', '.join(NODES)}")
    work = Path(tempfile.mkdtemp(prefix="bench_restart_"))
    config, config_path = _bench_config(args.config, args.scene, work, args.domain)
    (work / "log").mkdir()
    by_name = {n.name: n for n in config.enabled}
    load_start = _load()
    print(f"bench_restart: {args.repeats} repeat(s), domain {args.domain}, {os.cpu_count()} cores, "
          f"load average {load_start}; logs in {work}", flush=True)
    fresh, booted = interpreter_s(max(3, args.repeats))
    print(f"interpreter: python -c pass {fresh:.3f} s with the .pth bootstrapper's re-exec, {booted:.3f} s already "
          "bootstrapped (children of bubble_installation)", flush=True)
    probe = Probe(args.domain)
    phases = {}
    for name in names:
        phases[name] = node_phases(config, by_name[name], probe, args.repeats)
        if args.imports:
            slow = ", ".join(f"{mod} {s:.2f}" for mod, s in top_imports(name, args.imports))
            print(f"  {name} slowest imports (cumulative s): {slow}", flush=True)
    probe.drop_mesh_publisher()
    graph_types: dict[str, list[type[ColdGraph]]] = {
        "cold": [ColdGraph], "supervised": [SupervisedGraph], "both": [ColdGraph, SupervisedGraph], "none": []}
    modes = graph_types[args.mode]
    restarts: dict[tuple[str, str], tuple[list, list]] = {}
    for graph_type in modes:
        log_dir = work / graph_type.label
        log_dir.mkdir()
        graph = graph_type(config, config_path, log_dir)
        try:
            graph.start_all()
            if not probe.spin_until(lambda: _steady(probe), 300.0):
                raise RuntimeError("the graph never ran steadily:\n" + "\n".join(
                    f"--- {n}\n{graph.log_tail(n)}" for n in by_name))
            for name in names:
                matched, first_out = [], []
                for _ in range(args.repeats):
                    graph.ready_for_next(name, probe)
                    m, f = restart_once(graph, probe, name)
                    matched.append(m)
                    first_out.append(f)
                    probe.spin_until(lambda: _steady(probe), 120.0)
                    probe.spin_until(lambda: False, 1.0)
                restarts[(graph.label, name)] = (matched, first_out)
                print(f"  {graph.label} restart of {name}: matched {_fmt(matched)}, first downstream output "
                      f"{_fmt(first_out)} s (load {_load()})", flush=True)
        finally:
            graph.stop()
    probe.close()
    print(f"{'node':<19} {'imports':>11} {'prewarm':>11} {'construct':>11} {'discovery':>9}   "
          "kill -> first downstream output, s: median (min-max) per restart mode")
    for name in names:
        p = phases[name]
        outs = "   ".join(f"{label} {_fmt(restarts[(label, name)][1])}" for label in ("cold", "supervised")
                           if (label, name) in restarts)
        print(f"{name:<19} {p['imports']:>5.2f} ({p['imports_cpu']:.2f}) {p['prewarm']:>5.2f} ({p['prewarm_cpu']:.2f})"
              f" {p['construct']:>5.2f} ({p['construct_cpu']:.2f})"
              f" {p['discovery']:>9.2f}   {outs or '-'}   [{DOWNSTREAM[name]}]")
    print(f"(phases: wall s (CPU s), medians of {args.repeats} solo starts, interpreter start "
          f"{statistics.median(p['interpreter'] for p in phases.values()):.2f} s in each; "
          f"load average at start {load_start}, at end {_load()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
