"""Simulator -> visualizer over DDS across many film generations: every generation's mesh is shown.

In-process nodes, each with an rclpy context of its own, in this test's ROS domain. The wand callback of the
simulator is called directly (stamps of a 1970 bag, 20 ms apart) and its film is thinned now and then, so it
bursts and re-forms: a new topology generation every few frames. Meshes and topologies travel over DDS. Two
faults of a long day are injected: a stale topology from another graph on the domain while the film keeps
its generation, and topologies lost on the way. Before the fix either left the visualizer without a film
until the next generation, which can be minutes away.
"""
from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
NS = 1_000_000_000
T0 = 5 * NS                     # a bag's stamps
TOPOLOGY_PERIOD_S = 0.5         # the simulator's topology repeat
CYCLE = 30                      # frames between two thinnings (burst, compaction, a new film after 0.3 s)


def _scene(tmp_path: Path) -> Path:
    data = yaml.safe_load((REPO / "config" / "scenes" / "default.yaml").read_text())
    data["tool"]["particles"] = 150
    path = tmp_path / "default_150.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


class Graph:
    """Simulator, visualizer and a stranger (another graph's publisher), each in its own context."""

    def __init__(self, domain: int, tmp_path: Path) -> None:
        import rclpy
        from bubble_ros_msgs.msg import FilmTopology
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        from bubble_ros.nodes import qos
        from bubble_ros.nodes.simulator import SimulatorNode
        from bubble_ros.nodes.visualizer import VisualizerNode

        self.contexts, self.executors, self.nodes = [], [], []

        def make(factory, **params):
            context = rclpy.Context()
            rclpy.init(context=context, domain_id=domain)
            node = factory(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            self.contexts.append(context)
            self.executors.append(executor)
            self.nodes.append(node)
            return node

        self.sim = make(SimulatorNode, scene=str(_scene(tmp_path)), topology_period_s=TOPOLOGY_PERIOD_S)
        self.viz = make(VisualizerNode, rrd_path=str(tmp_path / "topology.rrd"), colour_mode="thickness",
                        film_interval_s=0.0)
        self.stranger = make(lambda **kw: rclpy.create_node("stranger", **kw))
        self.stale_pub = self.stranger.create_publisher(FilmTopology, qos.FILM_TOPOLOGY, qos.LATCHED_QOS)
        # What was published, delivered and shown, by topology generation.
        self.published: list[int] = []
        self.delivered: list[int] = []
        self.topologies_delivered = 0
        self.drop_topologies = False
        self.shown: Counter[int] = Counter()
        publish = self.sim.mesh_pub.publish
        self.sim.mesh_pub.publish = lambda msg: (self.published.append(int(msg.topology_generation)), publish(msg))
        log_snapshot = self.viz.logger.log_snapshot

        def shown(stamp_ns, view):
            self.shown[int(view.topology_generation)] += 1
            return log_snapshot(stamp_ns, view)

        self.viz.logger.log_snapshot = shown
        for sub in self.viz.subscriptions:
            if sub.topic_name == qos.FILM_MESH:
                on_mesh = sub.callback
                sub.callback = lambda msg, cb=on_mesh: (self.delivered.append(int(msg.topology_generation)), cb(msg))
            elif sub.topic_name == qos.FILM_TOPOLOGY:
                sub.callback = lambda msg, cb=sub.callback: self._topology(msg, cb)
        self.frame_ns = self.sim.driver.frame_ns
        tool = self.sim.driver.simulation.scene.tool
        self.left0, self.right0 = np.array(tool.left0), np.array(tool.right0)
        self.frames = 0

    def _topology(self, msg, callback) -> None:
        if self.drop_topologies:  # lost on the way
            return
        self.topologies_delivered += 1
        callback(msg)

    def spin_until(self, predicate, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            for executor in self.executors:
                executor.spin_once(timeout_sec=0.002)
        return bool(predicate())

    @property
    def generation(self) -> int:
        return int(self.sim.driver.simulation.model.generation)

    def step(self, thin: bool = False) -> None:
        """One wand message (one frame); its mesh delivered to the visualizer before the next."""
        from bubble_ros_msgs.msg import WandPair

        from bubble_ros.io import messages as conv

        if thin:
            self.sim.driver.simulation.state.water *= 1e-6   # below the burst threshold at the next frame
        self.frames += 1
        msg = WandPair()
        msg.header.stamp = conv.ns_to_stamp(T0 + self.frames * self.frame_ns)
        for wand, tip in ((msg.left, self.left0), (msg.right, self.right0)):
            wand.pose.position.x, wand.pose.position.y, wand.pose.position.z = (float(v) for v in tip)
            wand.tracked = True
        sent = len(self.published)
        self.sim.on_wands(msg, None)
        assert len(self.published) > sent or self.frames == 1, "the simulator did not step"
        assert self.spin_until(lambda: len(self.delivered) >= len(self.published)), "a mesh did not arrive"

    def settle(self, frames: int = 10) -> None:
        """Step until a film is on the tool and has kept its generation for `frames` frames."""
        same, last = 0, self.generation
        for _ in range(10 * CYCLE):
            self.step()
            same, last = (same + 1, last) if self.generation == last else (0, self.generation)
            if same >= frames and self.sim.driver.simulation.attached_film() is not None:
                return
        raise AssertionError("the film did not settle")

    def close(self) -> None:
        import rclpy

        for executor, node, context in zip(self.executors, self.nodes, self.contexts, strict=True):
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)


@pytest.fixture
def graph(ros_domain, tmp_path):
    g = Graph(ros_domain, tmp_path)
    yield g
    g.close()


def test_every_film_generation_is_shown_through_stale_and_lost_topologies(graph):
    from bubble_ros_msgs.msg import FilmTopology

    from bubble_ros.io import messages as conv

    assert graph.spin_until(lambda: graph.sim.topology_pub.get_subscription_count() >= 1
                            and graph.sim.mesh_pub.get_subscription_count() >= 1
                            and graph.stale_pub.get_subscription_count() >= 1), "the nodes did not match"
    # 1. Films burst and re-form: a new generation every few frames, each one's meshes shown.
    for k in range(12 * CYCLE):
        graph.step(thin=k % CYCLE == CYCLE - 1)
    generations = set(graph.published)
    assert len(generations) >= 20, sorted(generations)
    assert generations <= set(graph.shown), f"never shown: {sorted(generations - set(graph.shown))}"
    viz = graph.viz

    # 2. Another graph on the domain publishes its topology while this film keeps its generation.
    graph.settle()
    current = graph.generation
    stale = FilmTopology(topology_generation=current - 7, vertex_count=3, triangles=conv.uint32_field(np.arange(3)))
    delivered = graph.topologies_delivered
    graph.stale_pub.publish(stale)
    assert graph.spin_until(lambda: graph.topologies_delivered > delivered), "the stale topology did not arrive"
    before = graph.shown[current]
    for _ in range(20):
        graph.step()
    assert graph.generation == current and graph.shown[current] - before == 20, "a stale topology hid the film"
    assert viz.topology_waits <= len(generations)   # a mesh may beat its topology once per generation, no more

    # 3. The film bursts and a new one forms, and all their topologies are lost on the way.
    graph.drop_topologies = True
    waits, frames = viz.topology_waits, graph.frames
    graph.step(thin=True)
    for _ in range(CYCLE):
        graph.step()
    graph.settle()
    graph.drop_topologies = False
    lost = graph.generation
    assert lost != current
    # The film keeps its generation: only a topology sent again can show it.
    deadline = time.monotonic() + 10 * TOPOLOGY_PERIOD_S
    while graph.shown[lost] == 0 and time.monotonic() < deadline:
        graph.step()
        graph.spin_until(lambda: False, 0.05)
    assert graph.shown[lost] > 0, "a lost topology was never sent again"
    shown_lost = graph.shown[lost]
    for _ in range(10):
        graph.step()
    assert graph.generation == lost and graph.shown[lost] == shown_lost + 10, "not shown frame by frame again"
    # The waits are the meshes sent while their topology was missing, no more.
    assert 0 < viz.topology_waits - waits <= graph.frames - frames - 10

    # Waits and rejections are counted in the visualizer's diagnostics, not logged one by one.
    reports: list = []
    viz.diag_pub.publish = reports.append
    viz.on_health()
    values = conv.diagnostics_values(reports[-1])["bubble_ros/visualizer"]
    assert int(values["topology_waits"]) == viz.topology_waits and int(values["waits_shown"]) >= 1
    assert int(values["shown_generation"]) == lost and int(values["mesh_waiting"]) == 0
    assert viz.rejected == 0 and int(values["rejected"]) == 0
    assert int(reports[-1].status[0].level[0]) == 0, reports[-1].status[0].message
    assert graph.sim.topology_repeats > 0


def test_a_film_stuck_bursting_reads_as_lost(ros_domain, tmp_path):
    """A remnant that stays BURSTING (no crack front reaches it, so no new film forms) is no film for the visitor:
    the simulator's health says so instead of "simulating" for minutes."""
    import rclpy
    from bubble_ros_msgs.msg import WandPair
    from rclpy.parameter import Parameter

    from bubble_ros.core.model import FilmState
    from bubble_ros.io import messages as conv
    from bubble_ros.nodes.simulator import SimulatorNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = SimulatorNode(context=context, parameter_overrides=[
        Parameter("scene", value=str(_scene(tmp_path))), Parameter("film_lost_s", value=0.1),
        Parameter("warm_up", value=False)])
    reports: list = []
    node.diag_pub.publish = reports.append
    tool = node.driver.simulation.scene.tool

    def frames(first: int, count: int) -> None:
        for k in range(first, first + count):
            msg = WandPair()
            msg.header.stamp = conv.ns_to_stamp(T0 + k * node.driver.frame_ns)
            for wand, tip in ((msg.left, tool.left0), (msg.right, tool.right0)):
                wand.pose.position.x, wand.pose.position.y, wand.pose.position.z = (float(v) for v in tip)
                wand.tracked = True
            node.on_wands(msg, None)

    try:
        frames(0, 4)
        node.on_diagnostics()
        assert "film lost" not in reports[-1].status[0].message
        node.driver.simulation.state.film_state[:] = FilmState.BURSTING   # the stuck remnant
        time.sleep(0.2)
        frames(4, 4)
        assert node.driver.simulation.model.n_films >= 1                  # still there, still "bursting"
        node.on_diagnostics()
        assert "film lost" in reports[-1].status[0].message, reports[-1].status[0].message
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
