"""visualizer node: mirrors skeletons, wands, film, droplets and diagnostics to Rerun."""
from __future__ import annotations

from pathlib import Path

from rclpy.node import Node

from bubble_ros.input.errors import InputError
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.runner import run_node
from bubble_ros.render.errors import RenderError
from bubble_ros.render.thinfilm import ColourMode
from bubble_ros.viz.rerun_logger import OutputMode, RerunLogger, RerunOptions
from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, Skeleton, WandPair
from diagnostic_msgs.msg import DiagnosticArray

PARAMS = (
    Param("output", OutputMode.SAVE.value, "Where the recording goes.", choices=[m.value for m in OutputMode]),
    Param("rrd_path", "out/bubble.rrd", "Recording file for output=save or save_and_connect."),
    Param("url", "rerun+http://127.0.0.1:9876/proxy", "Viewer address for output=connect."),
    Param("colour_mode", ColourMode.INTERFERENCE.value, "Film colouring.", choices=[m.value for m in ColourMode]),
    Param("film_every_n", 1, "Log every n-th film frame (decimation for day-long runs).", low=1, high=1000),
    Param("film_interval_s", 0.5, "And at most one film frame per this much stamp time (0 = every frame).", low=0.0, high=60.0),
    Param("log_skeleton", True, "Log the raw skeleton joints and bones."),
)


class VisualizerNode(Node):
    """Subscribes to every bubble_ros topic and hands the data to one RerunLogger."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("visualizer", **node_kwargs)
        self.config = declare(self, PARAMS)
        rrd = Path(self.config["rrd_path"])
        output = OutputMode(self.config["output"])
        if output in (OutputMode.SAVE, OutputMode.SAVE_AND_CONNECT):
            rrd.parent.mkdir(parents=True, exist_ok=True)
        options = RerunOptions(output=output, rrd_path=rrd, url=self.config["url"],
                               colour_mode=ColourMode(self.config["colour_mode"]),
                               film_every_n=self.config["film_every_n"],
                               film_interval_s=self.config["film_interval_s"])
        try:
            self.logger = RerunLogger(options)
        except RenderError as exc:
            raise ParameterError(f"parameter 'output' = {output.value!r}: {exc}") from exc
        self.topology: FilmTopology | None = None
        self.droplets: Droplets | None = None
        self.wire = None
        self.meshes = 0
        self.rejected = 0
        self.create_subscription(Skeleton, qos.SKELETON, self.on_skeleton, qos.SKELETON_QOS)
        self.create_subscription(WandPair, qos.WANDS, self.on_wands, qos.WANDS_QOS)
        self.create_subscription(FilmTopology, qos.FILM_TOPOLOGY, self.on_topology, qos.LATCHED_QOS)
        self.create_subscription(FilmMesh, qos.FILM_MESH, self.on_mesh, qos.MESH_QOS)
        self.create_subscription(Droplets, qos.DROPLETS, self.on_droplets, qos.MESH_QOS)
        self.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self.on_diagnostics, qos.DIAGNOSTICS_QOS)
        self.get_logger().info(f"Rerun output: {output.value} {rrd if output is not OutputMode.CONNECT else ''}")

    def on_skeleton(self, msg: Skeleton) -> None:
        if not self.config["log_skeleton"]:
            return
        try:
            self.logger.log_skeleton(conv.msg_to_skeleton(msg))
        except (InputError, RenderError):
            self.rejected += 1

    def on_wands(self, msg: WandPair) -> None:
        left, right = conv.msg_to_wand_views(msg)
        self.logger.log_wands(conv.stamp_to_ns(msg.header.stamp), left, right)

    def on_topology(self, msg: FilmTopology) -> None:
        self.topology = msg

    def on_droplets(self, msg: Droplets) -> None:
        self.droplets = msg

    def on_mesh(self, msg: FilmMesh) -> None:
        if self.topology is None:
            self.rejected += 1
            return
        try:
            view = conv.mesh_msgs_to_view(msg, self.topology, self.droplets)
            self.logger.log_snapshot(conv.stamp_to_ns(msg.header.stamp), view)
        except (ValueError, RenderError) as exc:
            self.rejected += 1
            self.get_logger().warning(f"mesh not shown: {exc}", throttle_duration_sec=5.0)
            return
        self.droplets = None
        self.meshes += 1

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        stamp = conv.stamp_to_ns(msg.header.stamp)
        figures: dict[str, float] = {}
        for status_name, values in conv.diagnostics_values(msg).items():
            for key, text in values.items():
                try:
                    figures[f"{status_name}/{key}"] = float(text)
                except ValueError:
                    continue
        self.logger.log_diagnostics(stamp, figures)

    def destroy_node(self) -> None:
        self.logger.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(VisualizerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
