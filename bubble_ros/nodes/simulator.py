"""simulator node: wand poses in, soap-film meshes out, stepped by the wand messages' stamps."""
from __future__ import annotations

import time

from rclpy.node import Node

from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.scene import load_scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.runner import run_node
from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, WandPair
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String

PARAMS = (
    Param("scene", "default", "Scene name (config/scenes/<name>.yaml) or path to a scene YAML."),
    Param("frame_id", "world", "Frame of the published meshes."),
    Param("max_catchup_frames", 25, "Most frames stepped for one wand message; a longer gap jumps the clock.",
          low=1, high=500),
    Param("threads", 1, "numba threads for the film kernels; 1 avoids oversubscribing a machine shared with the "
          "other nodes (results are bit-identical for any count).", low=1, high=256),
    Param("diagnostics_every", 10, "Publish per-effect timings every this many wand messages.", low=1, high=10000),
)


class SimulatorNode(Node):
    """Steps the film for every wand message and publishes mesh, topology, droplets and timings."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("simulator", **node_kwargs)
        self.config = declare(self, PARAMS)
        import numba
        numba.set_num_threads(min(self.config["threads"], numba.config.NUMBA_NUM_THREADS))
        try:
            scene = load_scene(self.config["scene"])
            self.driver = SimulationDriver(Simulation(scene), self.config["max_catchup_frames"])
        except FilmError as exc:
            raise ParameterError(f"parameter 'scene' = {self.config['scene']!r}: {exc}") from exc
        self.scene_name = scene.name
        self.mesh_pub = self.create_publisher(FilmMesh, qos.FILM_MESH, qos.MESH_QOS)
        self.topology_pub = self.create_publisher(FilmTopology, qos.FILM_TOPOLOGY, qos.LATCHED_QOS)
        self.droplets_pub = self.create_publisher(Droplets, qos.DROPLETS, qos.MESH_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.scene_pub = self.create_publisher(String, qos.SCENE, qos.LATCHED_QOS)
        self.scene_pub.publish(String(data=scene.to_yaml()))
        self.create_subscription(WandPair, qos.WANDS, self.on_wands, qos.WANDS_QOS)
        self.failures = 0
        self.get_logger().info(f"scene '{self.scene_name}' ready: {self.driver.simulation.snapshot().positions.shape[0]}"
                               " particles")

    def on_wands(self, msg: WandPair) -> None:
        started = time.perf_counter()
        try:
            result = self.driver.on_control(conv.stamp_to_ns(msg.header.stamp), conv.msg_to_control(msg))
        except FilmError as exc:
            self.failures += 1
            self.get_logger().error(f"frame rejected: {exc}", throttle_duration_sec=5.0)
            return
        if result is None:
            return
        frame_id = self.config["frame_id"]
        if result.topology_changed:
            self.topology_pub.publish(conv.snapshot_to_topology_msg(result.snapshot, result.stamp_ns, frame_id))
        self.mesh_pub.publish(conv.snapshot_to_mesh_msg(result.snapshot, result.stamp_ns, frame_id))
        if len(result.snapshot.droplet_radii):
            self.droplets_pub.publish(conv.snapshot_to_droplets_msg(result.snapshot, result.stamp_ns, frame_id))
        if self.driver.counters.messages % self.config["diagnostics_every"] == 0:
            self.diag_pub.publish(self._diagnostics(result, time.perf_counter() - started))

    def _diagnostics(self, result, wall_s: float) -> DiagnosticArray:
        snap = result.snapshot
        counters = self.driver.counters
        values: dict[str, float | int | str] = {f"time_{k}_s": v for k, v in result.timings.items()}
        values.update(
            scene=self.scene_name, particles=int(snap.positions.shape[0]), triangles=int(snap.triangles.shape[0]),
            films=int(len(snap.film_states)), topology_generation=int(snap.topology_generation),
            simulated_s=float(self.driver.simulation.time), frames=counters.frames,
            frames_stepped=result.frames_stepped, callback_s=float(wall_s),
            skipped_frames=counters.skipped_frames, rejected_backwards=counters.rejected_backwards,
            failures=self.failures, solution_level=float(snap.solution_level),
            volume_m3=float(snap.film_volumes.sum()) if len(snap.film_volumes) else 0.0,
            substeps=int(self.driver.simulation.substeps),
        )
        values.update(self.driver.simulation.counters)
        return conv.diagnostics_msg(result.stamp_ns, "bubble_ros/simulator", values)


def main(args: list[str] | None = None) -> int:
    return run_node(SimulatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
