"""The four executables as separate OS processes exchanging the custom messages (no launch)."""
from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy as rclpy

import bubble_ros.io.messages as conv
from conftest import BIN, REPO

pytestmark = [pytest.mark.ros, pytest.mark.slow]
BAG = REPO / "bags" / "straight"


class Probe:
    """A test-side node (own context and domain) collecting wands and meshes."""

    def __init__(self, domain: int) -> None:
        from bubble_ros_msgs.msg import FilmMesh, FilmTopology, WandPair
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor

        from bubble_ros.nodes import qos

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("probe", context=self.context)
        self.wands: list = []
        self.meshes: list = []
        self.topologies: list = []
        self.node.create_subscription(WandPair, qos.WANDS, self.wands.append, qos.WANDS_QOS)
        self.node.create_subscription(FilmMesh, qos.FILM_MESH, self.meshes.append, qos.MESH_QOS)
        self.node.create_subscription(FilmTopology, qos.FILM_TOPOLOGY, self.topologies.append, qos.LATCHED_QOS)
        self.diagnostics: list = []
        self.node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self.diagnostics.append, qos.DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout: float) -> bool:
        from bubble_ros.nodes.runner import spin_until

        return spin_until(self.executor, predicate, timeout)

    def stabilizer_wand_subscribers(self) -> int:
        """Matched subscribers of the stabilizer's wand publisher, from its newest diagnostics (0 before any)."""
        for msg in reversed(self.diagnostics):
            values = conv.diagnostics_values(msg).get("bubble_ros/stabilizer")
            if values is not None and "wand_subscribers" in values:
                return int(values["wand_subscribers"])
        return 0

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def probe(ros_domain):
    p = Probe(ros_domain)
    yield p
    p.close()


def _wand_midpoints(wands) -> dict[int, np.ndarray]:
    out = {}
    for w in wands:
        left, right = conv.msg_to_wand_views(w)
        out[conv.stamp_to_ns(w.header.stamp)] = 0.5 * (left.position + right.position)
    return out


def _light_default_scene(tmp_path) -> Path:
    """The default scene at 1,000 particles: this test is about the graph, so the film keeps up on a loaded
    machine (the simulator steps by stamps; a slower film only publishes fewer, larger steps)."""
    import yaml

    data = yaml.safe_load((REPO / "config" / "scenes" / "default.yaml").read_text())
    data["tool"]["particles"] = 1000
    path = tmp_path / "default_1000.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_bag_drives_the_four_process_graph(node_procs, probe, tmp_path):
    assert BAG.is_dir(), "bags/straight is missing: run `make bags`"
    rrd = tmp_path / "graph.rrd"
    # lossless: every wand is stepped, so the mesh count does not depend on the machine's speed (the default
    # newest-wins input is tested under a flood in test_graph_rates.py).
    sim = node_procs("simulator", args=["--ros-args", "--params-file", str(REPO / "config" / "simulator.yaml")],
                     scene=str(_light_default_scene(tmp_path)), lossless=True)
    stab = node_procs("stabilizer", args=["--ros-args", "--params-file", str(REPO / "config" / "stabilizer.yaml")])
    viz = node_procs("visualizer", rrd_path=str(rrd), film_interval_s=0.0)
    # The simulator compiles its kernels (numba cache) on first start: wait until it subscribes.
    assert probe.spin_until(lambda: probe.node.count_publishers("/bubble/film/topology") > 0, 120), sim.log()
    assert probe.spin_until(lambda: probe.node.count_subscribers("/bubble/skeleton") >= 2, 60), stab.log() + viz.log()
    # Wands matched to the probe, the simulator and the visualizer before the first skeleton.
    assert probe.spin_until(lambda: probe.stabilizer_wand_subscribers() >= 3, 60), stab.log() + sim.log() + viz.log()
    skel = node_procs("skeleton_publisher", source="bag", bag_path=str(BAG))
    assert probe.spin_until(lambda: skel.proc.poll() is not None, 120) and skel.proc.returncode == 0, skel.log()
    # The simulator may lag on a loaded machine: wait until it has stepped up to the last wand stamp.
    probe.spin_until(lambda: False, 1.0)
    last_wand = conv.stamp_to_ns(probe.wands[-1].header.stamp) if probe.wands else 0
    probe.spin_until(lambda: probe.meshes and conv.stamp_to_ns(probe.meshes[-1].header.stamp) >= last_wand - 40_000_000,
                     180)

    assert len(probe.wands) > 100, stab.log()
    assert len(probe.meshes) > 50, sim.log()
    assert probe.topologies, "no topology was published (transient-local)"
    mids = _wand_midpoints(probe.wands)
    stamps = np.array(sorted(mids))
    centroids, wand_mid = [], []
    for mesh in probe.meshes:
        positions = conv.read_float32(mesh.positions, 3)
        assert positions.size and np.all(np.isfinite(positions)), "non-finite film positions"
        # the film hangs on the wands: both wand tips are at the film's rim
        stamp = conv.stamp_to_ns(mesh.header.stamp)
        nearest = stamps[np.argmin(np.abs(stamps - stamp))]
        offsets = np.asarray(mesh.film_offsets)
        attached = positions[: offsets[1]] if len(offsets) > 1 else positions
        centroids.append(attached.mean(axis=0))
        wand_mid.append(mids[nearest])
    centroids, wand_mid = np.array(centroids), np.array(wand_mid)
    moving = np.ptp(wand_mid, axis=0) > 0.1
    assert moving.any(), "the gesture did not move the wands"
    for axis in np.flatnonzero(moving):  # the film follows the wands along every axis they move
        r = np.corrcoef(centroids[:, axis], wand_mid[:, axis])[0, 1]
        assert r > 0.8, f"film centroid does not follow the wands on axis {axis}: r = {r:.2f}"

    for proc in (viz, stab, sim):
        assert proc.stop() == 0, proc.log()
    assert rrd.stat().st_size > 10_000
    assert "camera pose from /tf_static" in viz.log(), viz.log_tail()  # the stabilizer's latched camera pose


def test_wrong_parameter_stops_with_its_name_and_range(ros_domain):
    out = subprocess.run([str(BIN / "simulator"), "--ros-args", "-p", "max_catchup_frames:=0"],
                         capture_output=True, text=True, timeout=120,
                         env={**__import__("os").environ, "ROS_DOMAIN_ID": str(ros_domain)})
    assert out.returncode == 2
    assert "max_catchup_frames" in out.stderr and "[1, 500]" in out.stderr, out.stderr


def test_unknown_scene_is_a_clear_error(ros_domain):
    out = subprocess.run([str(BIN / "simulator"), "--ros-args", "-p", "scene:=no_such_scene"],
                         capture_output=True, text=True, timeout=120,
                         env={**__import__("os").environ, "ROS_DOMAIN_ID": str(ros_domain)})
    assert out.returncode == 2 and "scene" in out.stderr and "no_such_scene" in out.stderr, out.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_nodes_exit_cleanly_on_signals(node_procs, probe, sig):
    stab = node_procs("stabilizer")
    assert probe.spin_until(lambda: probe.node.count_publishers("/bubble/wands") > 0, 60), stab.log()
    stab.proc.send_signal(sig)
    assert stab.proc.wait(20) == 0, stab.log()


def _canonical(msg, msgtype: str) -> bytes:
    from rclpy.serialization import serialize_message

    from bubble_ros.io.bags import canonical_cdr

    return canonical_cdr(serialize_message(msg), msgtype)


def test_live_graph_equals_offline_replay(node_procs, probe, tmp_path):
    """Same bag: the separate-process graph publishes the messages bubble_replay writes, bit for bit."""
    from bubble_ros.io.bags import BagReader

    bag = REPO / "bags" / "twisted_redirections"
    replayed = tmp_path / "replay"
    out = subprocess.run([str(BIN / "bubble_replay"), str(bag), "-o", str(replayed), "--no-progress"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    offline = [m for m in BagReader(replayed) if m.topic in ("/bubble/wands", "/bubble/film/mesh")]

    expected = sorted((m.stamp_ns, 0 if m.topic == "/bubble/wands" else 1, m.data) for m in offline)
    n_wands = sum(1 for _, k, _ in expected if k == 0)
    last_stamp = offline[-1].stamp_ns
    for _attempt in range(2):  # best effort may drop a skeleton on a loaded machine: then run the graph again
        # lossless: every wand message is stepped (the live default steps to the newest and skips the rest).
        sim = node_procs("simulator", args=["--ros-args", "--params-file", str(REPO / "config" / "simulator.yaml")],
                         lossless=True)
        # No held-wand messages: on a loaded machine a stalled publisher could otherwise trigger them.
        stab = node_procs("stabilizer", args=["--ros-args", "--params-file", str(REPO / "config" / "stabilizer.yaml")],
                          hold_after_s=60.0)
        assert probe.spin_until(lambda: probe.node.count_publishers("/bubble/film/topology") > 0, 120), sim.log()
        assert probe.spin_until(lambda: probe.node.count_subscribers("/bubble/skeleton") >= 1, 60), stab.log()
        # The stabilizer's wand publisher matched both the probe and the simulator: no early wand is lost.
        assert probe.spin_until(lambda: probe.stabilizer_wand_subscribers() >= 2, 60), stab.log() + sim.log()
        probe.wands.clear()
        probe.meshes.clear()
        skel = node_procs("skeleton_publisher", source="bag", bag_path=str(bag), speed=0.5)
        finished = probe.spin_until(lambda: skel.proc.poll() is not None, 120)  # noqa: B023 (called right here)
        assert finished and skel.proc.returncode == 0, skel.log()
        # lossless: the simulator steps every queued wand; on a loaded machine that takes a while
        probe.spin_until(lambda: probe.meshes and conv.stamp_to_ns(probe.meshes[-1].header.stamp) >= last_stamp, 180)
        live = sorted(
            [(conv.stamp_to_ns(m.header.stamp), 0, _canonical(m, "bubble_ros_msgs/msg/WandPair")) for m in probe.wands]
            + [(conv.stamp_to_ns(m.header.stamp), 1, _canonical(m, "bubble_ros_msgs/msg/FilmMesh"))
               for m in probe.meshes])
        live = [(s, k, d) for s, k, d in live if s <= last_stamp]
        complete = sum(1 for _, k, _ in live if k == 0) == n_wands
        for proc in (stab, sim):
            assert proc.stop() == 0, proc.log()
        if complete:
            break
        probe.spin_until(lambda: False, 1.0)
    assert complete, "a skeleton was dropped on the way in both runs (best-effort QoS)"
    assert [s for s, _, _ in live] == [s for s, _, _ in expected]
    mismatched = [s for (s, _, a), (_, _, b) in zip(live, expected, strict=True) if a != b]
    assert not mismatched, f"{len(mismatched)} of {len(live)} messages differ, first at {mismatched[0]} ns"


def test_killed_recorder_keeps_all_but_the_last_second(node_procs, probe, tmp_path):
    from bubble_ros.io.bags import BagReader

    bag = tmp_path / "killed"
    rec = node_procs("bag_recorder", output=str(bag), topics="['/bubble/skeleton', '/bubble/skeleton/ground_truth']")
    node_procs("skeleton_publisher", source="synthetic", loop=True)
    assert probe.spin_until(lambda: probe.node.count_subscribers("/bubble/skeleton") >= 1, 60), rec.log()
    probe.spin_until(lambda: False, 4.0)
    killed_at_ns = time.time_ns()
    rec.proc.send_signal(signal.SIGKILL)
    rec.proc.wait(10)
    reader = BagReader(bag)
    messages = list(reader)
    assert reader.recovered, "a killed recorder cannot have closed its bag"
    assert len(messages) > 50
    newest = max(m.stamp_ns for m in messages)
    assert killed_at_ns - newest <= 1_000_000_000 + 200_000_000, f"lost {(killed_at_ns - newest) / 1e9:.2f} s"
    for m in messages[:5]:
        reader.deserialize(m)  # decodes as the recorded type


def test_markers_source_bridges_a_published_marker_array(node_procs, probe):
    """skeleton_publisher source=markers turns Azure Kinect body-tracking MarkerArrays into Skeletons."""
    from bubble_ros_msgs.msg import Skeleton
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker, MarkerArray

    from bubble_ros.nodes import qos

    skeletons: list = []
    probe.node.create_subscription(Skeleton, qos.SKELETON, skeletons.append, qos.SKELETON_QOS)
    pub = probe.node.create_publisher(MarkerArray, "/body_tracking_data", 10)
    skel = node_procs("skeleton_publisher", source="markers")
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 60), skel.log()
    for k in range(10):
        array = MarkerArray()
        for joint, (x, y, z) in ((7, (0.3, -0.2, 2.1)), (14, (-0.3, -0.25, 2.2)), (0, (0.0, 0.1, 2.5))):
            m = Marker()
            m.header.stamp = Time(sec=5, nanosec=k * 33_000_000)
            m.id = 300 + joint  # body 3
            m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
            array.markers.append(m)
        pub.publish(array)
        probe.spin_until(lambda: False, 0.05)
    assert probe.spin_until(lambda: len(skeletons) >= 5, 20), skel.log()
    frame = conv.msg_to_skeleton(skeletons[-1])
    assert frame.body_id == 3
    # optical (x right, y down) -> Kinect camera space (x sensor's left, y up)
    np.testing.assert_allclose(frame.position("wrist_left"), [-0.3, 0.2, 2.1], rtol=1e-6)
    assert frame.state("wrist_left") == 2 and frame.state("head") == 0


def test_simulator_node_runs_every_shipped_scene():
    """Each scene of config/scenes builds in the simulator node and publishes finite meshes for wand input."""
    from bubble_ros_msgs.msg import WandPair
    from rclpy.parameter import Parameter

    from bubble_ros.core.scene import available_scenes
    from bubble_ros.input.stabilizer import StabilizerConfig
    from bubble_ros.nodes.simulator import SimulatorNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=0)
    try:
        rest = StabilizerConfig()
        for scene in available_scenes():
            node = SimulatorNode(context=context, parameter_overrides=[Parameter("scene", value=scene)])
            published = []
            node.mesh_pub.publish = published.append  # capture instead of sending
            for k in range(4):
                msg = WandPair()
                msg.header.stamp.nanosec = k * 40_000_000
                for wand, p in ((msg.left, rest.rest_left_m), (msg.right, rest.rest_right_m)):
                    wand.pose.position.x, wand.pose.position.y = p[0], p[1] + 0.01 * k
                    wand.pose.position.z = p[2]
                    wand.tracked = True
                node.on_wands(msg, None)
            assert published, f"scene {scene}: no mesh"
            positions = conv.read_float32(published[-1].positions, 3)
            assert positions.size and np.all(np.isfinite(positions)), f"scene {scene}: non-finite film"
            assert node.failures == 0, f"scene {scene}: rejected frames"
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
