"""visualizer node: mirrors skeletons, wands, film, droplets and diagnostics to Rerun.

Recordings never overwrite one another (a file per start, rotated by size/duration, the last N kept)
and are written without the .rrd footer, whose per-chunk manifest would grow in memory all day.

A mesh is joined with the topology of its own generation. The newest few topologies are kept by generation,
so a stale one (another graph on the domain, a late duplicate) never evicts the current; a mesh whose
topology has not arrived yet waits (the newest one only) and is drawn when it comes. Such waits are counted
in diagnostics, not logged one by one. Droplets are drawn with the mesh of their header stamp, whichever
of the two arrives first (viz/pairing.py); unpaired ones are counted.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, Skeleton, WandPair
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from bubble_ros.input.errors import InputError
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.health import CounterDelta, Health, describe_counts
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.runner import run_node
from bubble_ros.nodes.tf_static import CameraTfListener
from bubble_ros.nodes.throttle import ThrottledLog
from bubble_ros.render.errors import RenderError
from bubble_ros.render.thinfilm import ColourMode
from bubble_ros.viz.pairing import Generations, StampPairing
from bubble_ros.viz.rerun_logger import OutputMode, RerunLogger, RerunOptions, RrdNaming
from bubble_ros.viz.rrd_files import Rotation
from bubble_ros.viz.scene import CameraPose, SkeletonSource

PARAMS = (
    Param("output", OutputMode.SAVE.value, "Where the recording goes. save: .rrd files (a viewer can follow the "
          "newest: rerun out/bubble.rrd); serve: a gRPC server at url's host:port that viewers connect to, keeping "
          "at most server_memory_limit; connect: a viewer that must stay up (while it is unreachable Rerun buffers, "
          "then blocks this node).", choices=[m.value for m in OutputMode]),
    Param("rrd_path", "out/bubble.rrd", "Recording for output=save or save_and_connect. With rrd_naming=session "
          "each start writes <stem>_<UTC start>_<k>.rrd (k counts rotations) and rrd_path becomes a symlink to "
          "the newest file: a restart never overwrites a recording."),
    Param("rrd_naming", RrdNaming.SESSION.value, "session: a new file per start and rotation; exact: rrd_path "
          "itself, overwritten on every start (one-off runs).", choices=[m.value for m in RrdNaming]),
    Param("rotate_mb", 1024.0, "Start the next recording file once the current one holds this many MB "
          "(0 = no size limit; needs rrd_naming=session).", low=0.0, high=1e6),
    Param("rotate_s", 600.0, "Start the next recording file after this many seconds of wall time (0 = no time "
          "limit; needs rrd_naming=session). Rerun's file writer also grows ~0.2 MB per minute until its file "
          "closes: rotation keeps that bounded.", low=0.0, high=1e7),
    Param("keep_files", 72, "Keep only the newest this many recording files of rrd_path (72 x 10 min = 12 h), "
          "deleting older ones at each rotation (0 = keep all).", low=0, high=100000),
    Param("rrd_footer", False, "Write the .rrd footer (chunk manifest, faster seeking) at each file's close. "
          "Rerun keeps that manifest in memory until the file closes (~18 MB per minute of this node's chunks at "
          "Rerun's 0.2 s tick), so it is off for day-long runs; rotation bounds it when on."),
    Param("flush_tick_s", 0.5, "Rerun batcher period: fewer, larger chunks (smaller files, less footer memory); "
          "a live viewer lags by up to this much.", low=0.01, high=60.0),
    Param("viewer_memory_limit", "25%", "output=spawn: the spawned viewer drops its oldest data beyond this "
          "(e.g. 2GB or 25%). A viewer you start yourself for output=connect: rerun --memory-limit 2GB."),
    Param("diagnostics_period_s", 1.0, "Period of this node's health on /diagnostics.", low=0.1, high=60.0),
    Param("no_mesh_warn_s", 5.0, "WARN when no film mesh was shown for this long (ERROR after 6x this).",
          low=0.1, high=3600.0, runtime=True),
    Param("url", "rerun+http://127.0.0.1:9876/proxy", "Viewer address for output=connect; served address for "
          "output=serve (0.0.0.0 to let other machines connect)."),
    Param("server_memory_limit", "256MB", "output=serve: data kept for viewers that connect late; the oldest is "
          "dropped beyond this (e.g. 256MB or 5%)."),
    Param("colour_mode", ColourMode.INTERFERENCE.value, "Film colouring.", choices=[m.value for m in ColourMode]),
    Param("film_every_n", 1, "Log every n-th film frame (decimation for day-long runs).", low=1, high=1000),
    Param("film_interval_s", 0.5, "And at most one film frame per this much stamp time (0 = every frame).", low=0.0,
          high=60.0),
    Param("log_skeleton", True, "Log the raw skeleton joints and bones."),
)
# Topologies kept by generation: the current one, the one before (meshes still queued) and a stale one or two.
_TOPOLOGIES_KEPT = 4


@dataclass(frozen=True)
class _Waiting:
    """The newest mesh whose topology generation has not arrived yet (its droplets wait by stamp)."""

    mesh: FilmMesh
    since_s: float  # time.monotonic() when it arrived


class VisualizerNode(Node):
    """Subscribes to every bubble_ros topic and hands the data to one RerunLogger."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("visualizer", **node_kwargs)
        self.config = declare(self, PARAMS)
        rrd = Path(self.config["rrd_path"])
        output = OutputMode(self.config["output"])
        naming = RrdNaming(self.config["rrd_naming"])
        session = naming is RrdNaming.SESSION
        rotation = Rotation(self.config["rotate_mb"] if session else 0.0, self.config["rotate_s"] if session else 0.0,
                            self.config["keep_files"] if session else 0)
        options = RerunOptions(output=output, rrd_path=rrd, url=self.config["url"],
                               colour_mode=ColourMode(self.config["colour_mode"]),
                               film_every_n=self.config["film_every_n"],
                               film_interval_s=self.config["film_interval_s"],
                               naming=naming, rotation=rotation, write_footer=self.config["rrd_footer"],
                               flush_tick_s=self.config["flush_tick_s"],
                               viewer_memory_limit=self.config["viewer_memory_limit"],
                               server_memory_limit=self.config["server_memory_limit"])
        try:
            self.logger = RerunLogger(options)
        except (RenderError, OSError) as exc:
            raise ParameterError(f"parameter 'output' = {output.value!r}: {exc}") from exc
        # The stabilizer's camera pose from /tf_static; StabilizerConfig's defaults until it arrives.
        self.camera_tf = CameraTfListener(self, self.on_camera_pose)
        self.topologies: Generations[FilmTopology] = Generations(_TOPOLOGIES_KEPT)
        self.droplets: StampPairing[Droplets] = StampPairing()  # droplets by header stamp, for their mesh
        self.meshes = 0
        self.rejected = 0
        self._waiting: _Waiting | None = None
        self.topology_waits = 0    # meshes that arrived before their topology (kept, the newest one)
        self.waits_shown = 0       # of those, drawn when their topology arrived
        self.waits_replaced = 0    # of those, replaced by a newer mesh before it did (never drawn)
        self.shown_generation = -1  # topology generation of the last mesh drawn
        self.health = Health("bubble_ros/visualizer")
        self._events = CounterDelta()
        self._last_mesh_s = time.monotonic()
        self.diag_pub = self.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.create_timer(self.config["diagnostics_period_s"], self.on_health)
        self._rejected_log = ThrottledLog(self.get_logger())  # cheap under a flood of bad input
        self.create_subscription(Skeleton, qos.SKELETON, self.on_skeleton, qos.SKELETON_QOS)
        self.create_subscription(Skeleton, qos.SKELETON_TRUTH, self.on_truth, qos.SKELETON_QOS)
        self.create_subscription(WandPair, qos.WANDS, self.on_wands, qos.WANDS_QOS)
        self.create_subscription(FilmTopology, qos.FILM_TOPOLOGY, self.on_topology, qos.LATCHED_QOS)
        self.create_subscription(FilmMesh, qos.FILM_MESH, self.on_mesh, qos.MESH_QOS)
        self.create_subscription(Droplets, qos.DROPLETS, self.on_droplets, qos.MESH_QOS)
        self.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self.on_diagnostics, qos.DIAGNOSTICS_QOS)
        self.get_logger().info(f"Rerun output: {output.value} "
                               f"{self.logger.rrd_file if self.logger.rrd_file is not None else self.config['url']}")

    def on_skeleton(self, msg: Skeleton, source: SkeletonSource = SkeletonSource.TRACKED) -> None:
        self.camera_tf.follow(msg.header.frame_id)  # the frame /tf_static must place (a driver's own)
        if not self.config["log_skeleton"]:
            return
        try:
            self.logger.log_skeleton(conv.msg_to_skeleton(msg, require_finite=True), source)
        except (InputError, RenderError):
            self.rejected += 1

    def on_truth(self, msg: Skeleton) -> None:
        """The synthetic source's noiseless body: its own entity, never mixed with the tracked one."""
        self.on_skeleton(msg, SkeletonSource.GROUND_TRUTH)

    def on_camera_pose(self, translation: np.ndarray, rotation: np.ndarray) -> None:
        """Place world/camera (and so the skeletons) with the pose from /tf_static (RenderError if unusable)."""
        self.logger.set_camera_pose(CameraPose.of(translation, rotation))

    def on_wands(self, msg: WandPair) -> None:
        try:
            left, right = conv.msg_to_wand_views(msg)
        except InputError:  # a non-finite wand is not drawn
            self.rejected += 1
            return
        self.logger.log_wands(conv.stamp_to_ns(msg.header.stamp), left, right)

    @property
    def topology(self) -> FilmTopology | None:
        """The newest topology received (None before the first)."""
        return self.topologies.newest()

    def on_topology(self, msg: FilmTopology) -> None:
        """Keep it under its generation (a repeat replaces it); draw the mesh that waited for it."""
        generation = int(msg.topology_generation)
        self.topologies.put(generation, msg)
        waiting = self._waiting
        if waiting is not None and int(waiting.mesh.topology_generation) == generation:
            self._waiting = None
            if self._show(waiting.mesh, msg):
                self.waits_shown += 1

    def on_droplets(self, msg: Droplets) -> None:
        """Kept for the mesh of the same stamp; drawn at once (at that stamp) when that mesh came first."""
        stamp_ns = conv.stamp_to_ns(msg.header.stamp)
        if not self.droplets.offer(stamp_ns, msg):
            return
        try:
            positions, _, radii = conv.msg_to_droplets(msg)
            self.logger.log_droplets(stamp_ns, positions, radii)
        except (ValueError, RenderError) as exc:
            self.rejected += 1
            self._rejected_log.warning(f"droplets not shown: {exc}")

    def on_mesh(self, msg: FilmMesh) -> None:
        """Draw the mesh with its generation's topology; without one yet, keep it (newest wins) until it comes."""
        topology = self.topologies.get(int(msg.topology_generation))
        if topology is None:
            self.topology_waits += 1
            if self._waiting is not None:
                self.waits_replaced += 1
            self._waiting = _Waiting(msg, time.monotonic())
            return
        if self._waiting is not None:  # a newer mesh is drawn: the waiting one is out of date
            self.waits_replaced += 1
            self._waiting = None
        self._show(msg, topology)

    def _show(self, msg: FilmMesh, topology: FilmTopology) -> bool:
        """Join, check and log one mesh with the droplets of its stamp; False (counted, throttled warning) when
        it does not fit its topology."""
        stamp_ns = conv.stamp_to_ns(msg.header.stamp)
        try:
            view = conv.mesh_msgs_to_view(msg, topology, self.droplets.take(stamp_ns))
            self.logger.log_snapshot(stamp_ns, view)
        except (ValueError, RenderError) as exc:
            self.rejected += 1
            self._rejected_log.warning(f"mesh not shown: {exc}")
            return False
        self.meshes += 1
        self.shown_generation = int(msg.topology_generation)
        self._last_mesh_s = time.monotonic()
        return True

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        if any(s.name == self.health.name for s in msg.status):
            return  # our own health: not a figure of the graph
        self.logger.log_diagnostics(conv.stamp_to_ns(msg.header.stamp), conv.diagnostics_figures(msg))

    def on_health(self) -> None:
        """OK while meshes are shown; WARN on rejected input or no mesh for no_mesh_warn_s, ERROR after 6x."""
        now_s = time.monotonic()
        counts = {"rejected": self.rejected, **{k: v for k, v in self.logger.counters.items()
                                                if not k.startswith("logged:")}}
        grown = self._events.since_last(counts)
        if grown.get("rejected"):
            self.health.warn(f"{grown['rejected']} messages rejected (not shown) in the last period")
        limits = {k: v for k, v in grown.items()
                  if k.endswith("over_limit") or k in ("flush_failed", "latest_link_failed")}
        if limits:
            self.health.warn(describe_counts(limits))
        quiet_s = now_s - self._last_mesh_s
        warn_s = self.config["no_mesh_warn_s"]
        waiting = self._waiting
        why = "is the simulator running?" if waiting is None else (
            f"the newest mesh, generation {int(waiting.mesh.topology_generation)}, has waited "
            f"{now_s - waiting.since_s:.0f} s for its topology")
        if quiet_s >= 6.0 * warn_s:
            self.health.error(f"no film mesh shown for {quiet_s:.0f} s ({why})")
        elif quiet_s >= warn_s:
            self.health.warn(f"no film mesh shown for {quiet_s:.0f} s" + ("" if waiting is None else f" ({why})"))
        rrd = self.logger.rrd_file
        newest = self.topology
        values: dict[str, float | int | str] = {
            "meshes": self.meshes, "rejected": self.rejected, "seconds_since_mesh": round(quiet_s, 3),
            "topology_waits": self.topology_waits, "waits_shown": self.waits_shown,
            "waits_replaced": self.waits_replaced, "mesh_waiting": int(waiting is not None),
            "topology_generation": int(newest.topology_generation) if newest is not None else -1,
            "shown_generation": self.shown_generation,
            **{f"droplets_{k}": v for k, v in self.droplets.counters.items()},
            "film_logged": self.logger.counters["film_logged"], "rotations": self.logger.counters["rotations"],
            "rrd_file": str(rrd) if rrd is not None else "", "rrd_bytes": _size(rrd), **self.camera_tf.values()}
        self.diag_pub.publish(self.health.report(self.get_clock().now().nanoseconds, values,
                                                 ok_text="showing the film"))

    def destroy_node(self) -> None:
        self.logger.close()
        super().destroy_node()


def _size(path: Path | None) -> int:
    try:
        return path.stat().st_size if path is not None else 0
    except OSError:
        return 0


def main(args: list[str] | None = None) -> int:
    return run_node(VisualizerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
