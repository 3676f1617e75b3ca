"""bubble_installation supervises the graph: a killed or hung node is restarted, logged, and the graph recovers."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from bubble_ros.apps.installation_config import BackoffConfig, InstallationError, load_config, parse_config
from bubble_ros.apps.processes import stop_process
from conftest import BIN, REPO
from test_graph_processes import Probe, _light_default_scene

pytestmark = [pytest.mark.ros, pytest.mark.slow]
START_TIMEOUT_S = 300.0   # the first start of a simulator may compile its numba kernels
RECOVER_TIMEOUT_S = 120.0


def _config(tmp_path: Path, domain: int, nodes: dict, **top) -> Path:
    data = {"installation": {
        "log_dir": str(tmp_path / "log"), "working_directory": str(REPO),
        "environment": {"ROS_DOMAIN_ID": str(domain), "NUMBA_NUM_THREADS": "1"},
        "restart": {"initial_s": 0.2, "factor": 2.0, "max_s": 5.0, "stable_after_s": 30.0},
        "stop_timeout_s": 10.0, **top, "nodes": nodes}}
    path = tmp_path / "installation.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _light_graph(tmp_path: Path, visualizer: bool = False) -> dict:
    nodes = {
        "simulator": {"params_file": "config/simulator.yaml", "params": {"scene": str(_light_default_scene(tmp_path))}},
        "stabilizer": {"params_file": "config/stabilizer.yaml"},
        "skeleton_publisher": {"params": {"source": "synthetic", "gesture": "blow_and_close", "loop": True}},
    }
    if visualizer:
        nodes["visualizer"] = {"params": {"output": "save", "rrd_path": str(tmp_path / "out" / "bubble.rrd")}}
    return nodes


class Installation:
    """bubble_installation as a subprocess of the test, with its log dir."""

    def __init__(self, config: Path, log_dir: Path) -> None:
        self.log_dir = log_dir
        self._out = open(config.parent / "supervisor.out", "w")
        self.proc = subprocess.Popen([str(BIN / "bubble_installation"), "--config", str(config)],
                                     stdout=self._out, stderr=subprocess.STDOUT, cwd=REPO)

    def status(self) -> dict:
        try:
            return json.loads((self.log_dir / "status.json").read_text())["nodes"]
        except (FileNotFoundError, json.JSONDecodeError):
            return {}

    def pid(self, node: str) -> int:
        return int((self.log_dir / f"{node}.pid").read_text())

    def log(self) -> str:
        self._out.flush()
        parts = [(self.log_dir.parent / "supervisor.out").read_text()]
        for path in sorted(self.log_dir.glob("*.log")):
            parts.append(f"--- {path.name}\n{path.read_text(errors='replace')[-3000:]}")
        return "\n".join(parts)

    def restarts(self, node: str) -> int:
        return self.status().get(node, {}).get("restarts", 0)

    def running(self, node: str) -> bool:
        return self.status().get(node, {}).get("state") == "running"

    def stop(self, sig: int = signal.SIGINT, timeout: float = 60.0) -> int:
        returncode = stop_process(self.proc, timeout, sig)
        self._out.close()
        return returncode


@pytest.fixture
def installation(tmp_path, ros_domain):
    started: list[Installation] = []

    def start(nodes: dict, **top) -> Installation:
        inst = Installation(_config(tmp_path, ros_domain, nodes, **top), tmp_path / "log")
        started.append(inst)
        return inst

    yield start
    for inst in started:
        inst.stop()


@pytest.fixture
def probe(ros_domain):
    """The graph tests' probe, also collecting skeletons."""
    from bubble_ros_msgs.msg import Skeleton
    from diagnostic_msgs.msg import DiagnosticArray

    import bubble_ros.io.messages as conv
    from bubble_ros.nodes import qos

    p = Probe(ros_domain)
    p.skeletons = []
    p.node.create_subscription(Skeleton, qos.SKELETON, p.skeletons.append, qos.SKELETON_QOS)
    p.visualizer_health = []  # (publisher's wall-clock stamp ns, the visualizer's figures)

    def on_diagnostics(msg, info) -> None:
        for name, values in conv.diagnostics_values(msg).items():
            if name == "bubble_ros/visualizer":
                p.visualizer_health.append((info["source_timestamp"], values))

    p.node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS_QOS)
    yield p
    p.close()


def _mesh_readers(probe: Probe) -> set[bytes]:
    """GIDs of the mesh subscriptions other than the probe's own (the visualizer's)."""
    return {bytes(i.endpoint_gid) for i in probe.node.get_subscriptions_info_by_topic("/bubble/film/mesh")
            if i.node_name != "probe"}


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out.update(int(p) for p in (task / "children").read_text().split())
        except FileNotFoundError:
            continue
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _tracked(msg) -> bool:
    return bool(msg.left.tracked or msg.right.tracked)


def _wait_flowing(probe: Probe, inst: Installation, timeout: float = START_TIMEOUT_S) -> None:
    ok = probe.spin_until(lambda: len(probe.meshes) >= 10 and sum(map(_tracked, probe.wands)) >= 10, timeout)
    assert ok, f"{len(probe.wands)} wands, {len(probe.meshes)} meshes\n" + inst.log()


def test_supervisor_restarts_a_killed_node_and_stops_all_on_sigterm(installation, probe, tmp_path):
    inst = installation(_light_graph(tmp_path))
    _wait_flowing(probe, inst)
    pids = {name: inst.pid(name) for name in ("simulator", "stabilizer", "skeleton_publisher")}
    assert set(pids.values()) <= _children(inst.proc.pid), "the nodes must be direct children of the supervisor"

    os.kill(pids["simulator"], signal.SIGKILL)
    assert probe.spin_until(lambda: inst.restarts("simulator") == 1 and inst.running("simulator"), 60), inst.log()
    assert inst.pid("simulator") != pids["simulator"]
    log = (inst.log_dir / "installation.log").read_text()
    assert "restarted simulator (restart 1, reason: killed by SIGKILL" in log, log
    assert "start 2 of simulator" in (inst.log_dir / "simulator.log").read_text()
    n = len(probe.meshes)
    assert probe.spin_until(lambda: len(probe.meshes) >= n + 10, RECOVER_TIMEOUT_S), inst.log()
    assert inst.restarts("stabilizer") == inst.restarts("skeleton_publisher") == 0

    children = _children(inst.proc.pid)
    assert len(children) == 3
    assert inst.stop(signal.SIGTERM) == 0, inst.log()
    assert not [pid for pid in children if _alive(pid)], "children left after the supervisor stopped"
    assert not list(inst.log_dir.glob("*.pid")), "pid files left behind"
    assert all(s["state"] == "stopped" for s in inst.status().values())


@pytest.mark.parametrize("node", ["skeleton_publisher", "stabilizer", "simulator", "visualizer"])
def test_killed_node_is_restarted_and_the_next_node_recovers(installation, probe, tmp_path, node):
    """SIGKILL one node of the running graph: the supervisor starts it again and its output reaches the next node."""
    inst = installation(_light_graph(tmp_path, visualizer=node == "visualizer"))
    _wait_flowing(probe, inst)
    if node == "visualizer":
        assert probe.spin_until(lambda: (tmp_path / "log" / "visualizer.pid").exists(), 60), inst.log()
        assert probe.spin_until(lambda: bool(_mesh_readers(probe)), START_TIMEOUT_S), inst.log()
    old_pid, readers = inst.pid(node), _mesh_readers(probe)
    os.kill(old_pid, signal.SIGKILL)
    killed_ns = time.time_ns()
    assert probe.spin_until(lambda: inst.restarts(node) == 1 and inst.running(node), 60), inst.log()
    n_skel, n_wands, n_meshes = len(probe.skeletons), len(probe.wands), len(probe.meshes)

    if node == "skeleton_publisher":  # new skeletons, and the running stabilizer follows them again
        def recovered() -> bool:
            return len(probe.skeletons) > n_skel and sum(map(_tracked, probe.wands[n_wands:])) >= 20
    elif node == "stabilizer":
        def recovered() -> bool:
            return sum(map(_tracked, probe.wands[n_wands:])) >= 20 and len(probe.meshes) >= n_meshes + 5
    elif node == "simulator":
        def recovered() -> bool:
            return len(probe.meshes) >= n_meshes + 10
    else:  # the new visualizer subscribes the meshes again and shows them (its own count on /diagnostics)
        def recovered() -> bool:
            shown = [int(v.get("meshes", 0)) for stamp, v in probe.visualizer_health if stamp > killed_ns]
            return bool(_mesh_readers(probe) - readers) and bool(shown) and max(shown) >= 10
    assert probe.spin_until(recovered, RECOVER_TIMEOUT_S), (
        f"{len(probe.skeletons) - n_skel} skeletons, {len(probe.wands) - n_wands} wands "
        f"({sum(map(_tracked, probe.wands[n_wands:]))} tracked), {len(probe.meshes) - n_meshes} meshes "
        "after the restart\n" + inst.log())
    assert f"restarted {node} (restart 1, reason: killed by SIGKILL" in (inst.log_dir / "installation.log").read_text()
    others = [n for n in inst.status() if n != node]
    assert all(inst.restarts(n) == 0 for n in others), inst.status()
    assert inst.stop() == 0, inst.log()


def test_hung_node_is_restarted_after_its_heartbeat_stops(installation, probe, tmp_path):
    """A stabilizer that stops publishing /diagnostics (SIGSTOP: alive but frozen) is stopped and started again."""
    grace_s = 45.0  # hang detection starts this long after a start (a loaded machine starts slowly)
    nodes = {"stabilizer": {"params_file": "config/stabilizer.yaml", "heartbeat_timeout_s": 5.0,
                            "startup_timeout_s": grace_s}}
    inst = installation(nodes, stop_timeout_s=2.0)
    started = time.monotonic()
    assert probe.spin_until(lambda: inst.running("stabilizer") and probe.node.count_publishers("/bubble/wands") > 0,
                            120), inst.log()
    probe.spin_until(lambda: False, max(5.0, grace_s + 5.0 - (time.monotonic() - started)))  # beating: not hung
    assert inst.restarts("stabilizer") == 0, inst.log()
    frozen = inst.pid("stabilizer")
    os.kill(frozen, signal.SIGSTOP)
    assert probe.spin_until(lambda: inst.restarts("stabilizer") == 1 and inst.running("stabilizer"), 60), inst.log()
    assert not _alive(frozen), "the frozen stabilizer was not killed"
    log = (inst.log_dir / "installation.log").read_text()
    assert "looks hung: no /diagnostics heartbeat 'bubble_ros/stabilizer'" in log and "SIGKILL" in log, log
    assert inst.stop() == 0, inst.log()


def test_crash_loop_backs_off_exponentially(installation, tmp_path):
    """A child that keeps failing is retried with growing delays, each restart logged with its exit status."""
    failing = tmp_path / "failing_node"
    failing.write_text("#!/bin/sh\necho 'failing on purpose'\nexit 3\n")
    failing.chmod(0o755)
    inst = installation({"failing": {"executable": str(failing)}},
                        restart={"initial_s": 0.1, "factor": 2.0, "max_s": 0.8, "stable_after_s": 30.0})
    deadline = time.monotonic() + 120
    while inst.restarts("failing") < 5 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert inst.stop() == 0, inst.log()
    log = (inst.log_dir / "installation.log").read_text()
    delays = [float(line.split("; restart ")[1].split(" in ")[1].split(" s ")[0]) for line in log.splitlines()
              if "failing exit status 3 after" in line]
    assert delays[:5] == [0.1, 0.2, 0.4, 0.8, 0.8], log
    assert "restarted failing (restart 4, reason: exit status 3" in log
    node_log = (inst.log_dir / "failing.log").read_text()
    assert node_log.count("failing on purpose") >= 5 and "start 5 of failing" in node_log


def test_node_log_is_rotated_when_too_large(tmp_path):
    from bubble_ros.apps.installation import Supervisor

    config = parse_config({"log_dir": str(tmp_path), "max_log_bytes": 10_000, "log_backups": 2,
                           "nodes": {"stabilizer": {}}})
    supervisor = Supervisor(config)
    child = supervisor.children[0]
    log = tmp_path / "stabilizer.log"
    for k in range(3):
        log.write_text(f"run {k}\n" * 5000)
        supervisor._rotate_if_large(child)
        assert log.stat().st_size == 0
    assert (tmp_path / "stabilizer.log.1").read_text().startswith("run 2")
    assert (tmp_path / "stabilizer.log.2").read_text().startswith("run 1")
    assert not (tmp_path / "stabilizer.log.3").exists()


def test_config_errors_name_the_key(tmp_path):
    base = {"nodes": {"stabilizer": {}}}
    assert [n.name for n in parse_config(base).enabled] == ["stabilizer"]
    cases = [
        ({"nodes": {"stabilizer": {"restart": "sometimes"}}}, "nodes.stabilizer.restart"),
        ({"nodes": {"stabilizer": {"heartbeat_timeout_s": "soon"}}}, "nodes.stabilizer.heartbeat_timeout_s"),
        ({"nodes": {"stabilizer": {"colour": 1}}}, "unknown key(s) colour"),
        ({"nodes": {"stabilizer": {"enabled": False}}}, "no node is enabled"),
        ({"nodes": {}}, "nodes"),
        ({"nodes": {"stabilizer": {}}, "restart": {"factor": 0.5}}, "restart.factor"),
        ({"nodes": {"stabilizer": {}}, "stop_timeout_s": float("nan")}, "stop_timeout_s"),
        ({"nodes": {"stabilizer": {}}, "log_dirr": "x"}, "log_dirr"),
        ({"nodes": {"stabilizer": {"environment": {"ROS_DOMAIN_ID": [1]}}}}, "environment.ROS_DOMAIN_ID"),
    ]
    for data, words in cases:
        with pytest.raises(InstallationError, match=None) as info:
            parse_config(data)
        assert words in str(info.value), (data, str(info.value))
    with pytest.raises(InstallationError, match="executable"):
        parse_config({"nodes": {"x": {"executable": "no_such_exe_here"}}}).check()
    domains = {"environment": {"ROS_DOMAIN_ID": "3"},
               "nodes": {"stabilizer": {"heartbeat_timeout_s": 5.0, "environment": {"ROS_DOMAIN_ID": "4"}}}}
    with pytest.raises(InstallationError, match="heartbeat cannot be watched"):
        parse_config(domains).check()
    bad = tmp_path / "bad.yaml"
    bad.write_text("installation: [1, 2")
    with pytest.raises(InstallationError, match="not valid YAML"):
        load_config(bad)


def test_shipped_installation_config_is_valid():
    config = load_config(REPO / "config" / "installation.yaml")
    config.check()
    names = [n.name for n in config.enabled]
    assert names == ["simulator", "stabilizer", "visualizer", "skeleton_publisher"]
    skel = config.command(next(n for n in config.enabled if n.name == "skeleton_publisher"))
    assert skel[0] == str(BIN / "skeleton_publisher") and "loop:=true" in skel and "--params-file" in skel
    out = subprocess.run([str(BIN / "bubble_installation"), "--config", str(REPO / "config" / "installation.yaml"),
                          "--check"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert out.returncode == 0 and "simulator:" in out.stdout, out.stderr
    bad = subprocess.run([str(BIN / "bubble_installation"), "--config", "no/such.yaml"], capture_output=True,
                         text=True, timeout=60, cwd=REPO)
    assert bad.returncode == 2 and "no/such.yaml" in bad.stderr


def test_backoff_grows_to_its_cap():
    backoff = BackoffConfig(initial_s=0.5, factor=2.0, max_s=3.0)
    assert [backoff.delay_s(k) for k in range(1, 6)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    with pytest.raises(InstallationError, match="restart.max_s"):
        BackoffConfig(initial_s=5.0, max_s=1.0)


def test_standby_takes_over_a_killed_node(installation, probe, tmp_path):
    """With `standby: true` a warmed second process waits; a restart hands it "start" and a new standby follows."""
    nodes = {"stabilizer": {"params_file": "config/stabilizer.yaml", "standby": True},
             "skeleton_publisher": {"params": {"source": "synthetic", "gesture": "blow_and_close", "loop": True}}}
    inst = installation(nodes, standby_delay_s=0.5)
    log_path = inst.log_dir / "stabilizer.log"

    def standby_ready() -> int | None:
        pid = inst.status().get("stabilizer", {}).get("standby_pid")
        return pid if pid and f"standby ready (pid {pid})" in log_path.read_text() else None

    assert probe.spin_until(lambda: standby_ready() and sum(map(_tracked, probe.wands)) >= 10, START_TIMEOUT_S), \
        inst.log()
    standby, active = standby_ready(), inst.pid("stabilizer")
    assert {standby, active} <= _children(inst.proc.pid)
    os.kill(active, signal.SIGKILL)
    assert probe.spin_until(lambda: inst.restarts("stabilizer") == 1 and inst.running("stabilizer"), 60), inst.log()
    assert inst.pid("stabilizer") == standby, "the restart did not use the standby"
    assert f"standby pid {standby} takes over" in (inst.log_dir / "installation.log").read_text()
    n = len(probe.wands)
    assert probe.spin_until(lambda: sum(map(_tracked, probe.wands[n:])) >= 20, RECOVER_TIMEOUT_S), inst.log()
    assert probe.spin_until(lambda: standby_ready() not in (None, standby), START_TIMEOUT_S), inst.log()
    children = _children(inst.proc.pid)
    assert inst.stop() == 0, inst.log()
    assert not [pid for pid in children if _alive(pid)], "a standby or node outlived the supervisor"


def test_standby_reads_the_parameters_its_node_will_get(tmp_path):
    from bubble_ros.nodes.standby import ros_params

    params_file = tmp_path / "sim.yaml"
    params_file.write_text("simulator:\n  ros__parameters:\n    scene: fig8\n    threads: 1\n    nested: {a: 2}\n")
    argv = ["--ros-args", "--params-file", str(params_file), "-p", "scene:=default", "-p", "lossless:=true"]
    assert ros_params(argv, "simulator") == {"scene": "default", "threads": 1, "nested.a": 2, "lossless": True}
    assert ros_params(["--ros-args", "--params-file", str(params_file)], "stabilizer") == {}


def test_standby_parses_back_the_parameters_the_supervisor_passes():
    """The supervisor's `-p` arguments for nested, bool, list and text params, read back by the standby."""
    from bubble_ros.nodes.standby import ros_params

    params = {"max_rate_hz": 60.0, "bodies": {"timeout_s": 1.5, "pick": {"nearest": True}}, "rest": [0.1, -0.2],
              "method": "one_euro"}
    config = parse_config({"working_directory": str(REPO), "nodes": {"stabilizer": {"params": params}}})
    argv = config.command(config.enabled[0])[1:]
    assert ros_params(argv, "stabilizer") == {"max_rate_hz": 60.0, "bodies.timeout_s": 1.5,
                                              "bodies.pick.nearest": True, "rest": [0.1, -0.2], "method": "one_euro"}
