"""Pictures and Rerun recordings from a bag: film frames to PNG/GIF, every bubble_ros topic to an .rrd.

Topics are found by type, so any recording of the graph works. Pure (rosbags + mcap, no rclpy).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from bubble_ros.io.bag_needs import ExitCode, Need, fail, lacking
from bubble_ros.io.bags import BagReader
from bubble_ros.io.errors import BagError
from bubble_ros.render.demo import DemoSnapshot
from bubble_ros.render.errors import RenderError
from bubble_ros.render.raster import Camera, orbit_camera, render_snapshot, write_gif, write_png
from bubble_ros.render.thinfilm import ColourMode
from bubble_ros.viz.rerun_logger import BodySample, OutputMode, RerunLogger, RerunOptions, WandSample
from bubble_ros.viz.scene import SkeletonSource

MESH = "bubble_ros_msgs/msg/FilmMesh"
TOPOLOGY = "bubble_ros_msgs/msg/FilmTopology"
DROPLETS = "bubble_ros_msgs/msg/Droplets"
SKELETON = "bubble_ros_msgs/msg/Skeleton"
WAND_PAIR = "bubble_ros_msgs/msg/WandPair"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"


def stamp_ns(header: Any) -> int:
    """Integer nanoseconds of a std_msgs/Header."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _xyz(p: Any) -> np.ndarray:
    return np.array([p.x, p.y, p.z], dtype=np.float32)


def _wand(msg: Any) -> WandSample:
    return WandSample(_xyz(msg.pose.position), _xyz(msg.raw_position), _xyz(msg.smoothed_position), bool(msg.tracked))


class SnapshotAssembler:
    """Joins FilmMesh with the FilmTopology of its generation (and the latest Droplets) into snapshots."""

    def __init__(self) -> None:
        self.triangles: dict[int, np.ndarray] = {}
        self.droplets: Any = None
        self.meshes_without_topology = 0

    def add(self, msgtype: str, msg: Any) -> DemoSnapshot | None:
        """Feed one message; returns a snapshot when a FilmMesh with known topology arrives."""
        if msgtype == TOPOLOGY:
            self.triangles[int(msg.topology_generation)] = np.asarray(msg.triangles, dtype=np.uint32).reshape(-1, 3)
        elif msgtype == DROPLETS:
            self.droplets = msg
        elif msgtype == MESH:
            triangles = self.triangles.get(int(msg.topology_generation))
            if triangles is None:
                self.meshes_without_topology += 1
                return None
            drops = self.droplets
            return DemoSnapshot(
                positions=np.asarray(msg.positions, dtype=np.float32).reshape(-1, 3),
                thickness=np.asarray(msg.thickness, dtype=np.float32),
                air_flow=np.asarray(msg.air_flow, dtype=np.float32),
                triangles=triangles, topology_generation=int(msg.topology_generation),
                film_offsets=np.asarray(msg.film_offsets, dtype=np.uint32),
                film_states=np.asarray(msg.film_states, dtype=np.uint8),
                film_volumes=np.asarray(msg.film_volumes, dtype=np.float32),
                wire=np.asarray(msg.wire, dtype=np.float32).reshape(-1, 3),
                solution_level=float(msg.solution_level),
                droplet_positions=np.zeros((0, 3), np.float32) if drops is None
                else np.asarray(drops.positions, dtype=np.float32).reshape(-1, 3),
                droplet_radii=np.zeros(0, np.float32) if drops is None else np.asarray(drops.radii, dtype=np.float32),
            )
        return None


def snapshots(reader: BagReader) -> Iterator[tuple[int, DemoSnapshot]]:
    """(stamp_ns, snapshot) for every film frame of the bag whose topology is in the bag."""
    assembler = SnapshotAssembler()
    for _, msgtype, _, msg in reader.decoded():
        snap = assembler.add(msgtype, msg)
        if snap is not None:
            yield stamp_ns(msg.header), snap
    reader.counters["mesh_without_topology"] += assembler.meshes_without_topology


def render_bag(bag: str | Path | BagReader, out_dir: str | Path, every: int = 1, width: int = 640, height: int = 480,
               mode: ColourMode = ColourMode.INTERFERENCE, camera: Camera | None = None,
               gif_fps: float | None = None) -> list[Path]:
    """Write frame_<stamp>.png for every `every`-th film frame of a bag (and film.gif); returns the PNGs."""
    if every < 1:
        raise RenderError(f"every must be >= 1, got {every}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, frames = [], []
    reader = bag if isinstance(bag, BagReader) else BagReader(bag)
    for index, (stamp, snap) in enumerate(snapshots(reader)):
        if index % every:
            continue
        view = camera or orbit_camera(snap.positions.mean(axis=0) if len(snap.positions) else (0, 0, 1), 2.5)
        image = render_snapshot(snap, view, width, height, mode)
        written.append(write_png(out / f"frame_{stamp:020d}.png", image))
        if gif_fps:
            frames.append(image)
    if gif_fps and frames:
        write_gif(out / "film.gif", frames, gif_fps)
    return written


def bag_to_rerun(bag: str | Path | BagReader, logger: RerunLogger) -> dict[str, int]:
    """Log every bubble_ros topic of a bag through logger; returns the reader's skip counters."""
    reader = bag if isinstance(bag, BagReader) else BagReader(bag)
    assembler = SnapshotAssembler()
    for topic, msgtype, _, msg in reader.decoded():
        if msgtype == SKELETON:  # tracked and ground-truth bodies go to their own entities
            names = tuple(msg.joint_names)
            logger.log_skeleton(BodySample(stamp_ns(msg.header), int(msg.body_id), names,
                                      np.asarray(msg.positions, np.float32).reshape(-1, 3),
                                      np.asarray(msg.confidence, np.float32), np.asarray(msg.tracking_state)),
                                SkeletonSource.of_topic(topic))
        elif msgtype == WAND_PAIR:
            logger.log_wands(stamp_ns(msg.header), _wand(msg.left), _wand(msg.right))
        elif msgtype == DIAGNOSTICS:
            figures = {}
            for status in msg.status:
                for pair in status.values:
                    try:
                        figures[f"{status.name}/{pair.key}"] = float(pair.value)
                    except ValueError:
                        continue  # text values are not series
            logger.log_diagnostics(stamp_ns(msg.header), figures)
        elif msgtype in (MESH, TOPOLOGY, DROPLETS):
            snap = assembler.add(msgtype, msg)
            if snap is not None:
                logger.log_snapshot(stamp_ns(msg.header), snap)
    counters = dict(reader.counters)
    counters["mesh_without_topology"] = assembler.meshes_without_topology
    if reader.truncated:
        counters["truncated_bytes"] = reader.truncated_bytes
        counters["recovered_messages"] = reader.yielded
    return counters


def _torn(reader_counters: dict[str, int]) -> str:
    return (f"truncated: {reader_counters['recovered_messages']} messages recovered, "
            f"{reader_counters['truncated_bytes']} bytes unreadable")


def main_render(argv: list[str] | None = None) -> int:
    """Console entry point: bag -> PNG frames (and optionally a GIF)."""
    parser = argparse.ArgumentParser(description="Render a bag's film frames to PNG without a display.")
    parser.add_argument("bag")
    parser.add_argument("out_dir")
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    parser.add_argument("--mode", choices=[m.value for m in ColourMode], default=ColourMode.INTERFERENCE.value)
    parser.add_argument("--gif-fps", type=float, default=None)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (on stderr)")
    args = parser.parse_args(argv)
    try:
        reader = BagReader(args.bag, progress=not args.no_progress)
        missing = lacking(reader, Need.FILM)  # e.g. a skeleton-only bag: says to replay it first
        if missing:
            return fail(missing, ExitCode.LACKS)
        paths = render_bag(reader, args.out_dir, args.every, *args.size, ColourMode(args.mode), gif_fps=args.gif_fps)
    except (BagError, RenderError, OSError) as exc:  # a torn bag that gave nothing says so here
        return fail(str(exc))
    if reader.truncated:
        print(f"warning: {args.bag} is {reader.truncation()}", file=sys.stderr)
    if not paths:
        skipped = {k: v for k, v in reader.counters.items() if v}
        return fail(f"no film frame of {args.bag} could be drawn (skipped: {skipped or 'none'})", ExitCode.LACKS)
    print(f"wrote {len(paths)} frames to {args.out_dir}")
    return 0


def main_rrd(argv: list[str] | None = None) -> int:
    """Console entry point: bag -> .rrd (open with `rerun file.rrd`), or stream it to a viewer."""
    parser = argparse.ArgumentParser(description="Convert a bubble_ros bag to a Rerun recording.")
    parser.add_argument("bag")
    parser.add_argument("--rrd", type=Path, default=None, help="write this .rrd")
    parser.add_argument("--connect", default=None, help="also stream to a viewer at this gRPC URL")
    parser.add_argument("--spawn", action="store_true", help="spawn a viewer instead")
    parser.add_argument("--film-interval", type=float, default=0.0, help="seconds between film frames (0: all)")
    parser.add_argument("--mode", choices=[m.value for m in ColourMode], default=ColourMode.INTERFERENCE.value)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (on stderr)")
    args = parser.parse_args(argv)
    if args.spawn:
        output = OutputMode.SPAWN
    elif args.connect and args.rrd:
        output = OutputMode.SAVE_AND_CONNECT
    elif args.connect:
        output = OutputMode.CONNECT
    else:
        output = OutputMode.SAVE
    try:  # the bag is checked before the recording is opened: a bad path leaves no empty .rrd behind
        reader = BagReader(args.bag, progress=not args.no_progress)
        missing = lacking(reader, Need.DRAWABLE)
    except BagError as exc:
        return fail(str(exc))
    if missing:
        return fail(missing, ExitCode.LACKS)
    rrd = args.rrd or reader.path.with_suffix(".rrd")
    saves = output in (OutputMode.SAVE, OutputMode.SAVE_AND_CONNECT)
    fresh = saves and not rrd.exists()
    options = RerunOptions(output=output, rrd_path=rrd, url=args.connect or RerunOptions().url,
                           film_interval_s=args.film_interval, colour_mode=ColourMode(args.mode))
    try:
        logger = RerunLogger(options)
    except (OSError, RuntimeError, ValueError) as exc:
        return fail(f"cannot open the Rerun output: {exc}")
    try:
        counters = bag_to_rerun(reader, logger)
    except (BagError, OSError) as exc:
        logger.close()
        if fresh:  # a recording cut by a corrupted bag is not left behind as if whole
            rrd.unlink(missing_ok=True)
        return fail(str(exc))
    logger.close()
    if "truncated_bytes" in counters:
        print(f"warning: {args.bag} is {_torn(counters)}", file=sys.stderr)
    print(f"logged {args.bag} -> {output.value} {rrd if saves else ''}"
          f" skipped: {counters}")
    return 0
