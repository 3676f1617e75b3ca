"""Pictures and Rerun recordings from a bag: film frames to PNG/GIF, every bubble_ros topic to an .rrd.

Topics are found by type, so any recording of the graph works. No rclpy: the messages rosbags decodes go
through the converters the nodes use (io/messages.py), so a bag is read exactly as the live visualizer reads.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bubble_ros.input.errors import InputError
from bubble_ros.io import messages as conv
from bubble_ros.io.bag_needs import (
    DIAGNOSTICS,
    DROPLETS,
    MESH,
    SKELETON,
    TOPOLOGY,
    WAND_PAIR,
    ExitCode,
    Need,
    fail,
    lacking,
)
from bubble_ros.io.bags import BagReader
from bubble_ros.io.errors import BagError
from bubble_ros.io.frames import CameraFrames
from bubble_ros.io.messages import MeshView
from bubble_ros.io.shapes import DropletsMsgLike, FilmMeshMsgLike, FilmTopologyMsgLike
from bubble_ros.render.errors import RenderError
from bubble_ros.render.raster import Camera, orbit_camera, render_snapshot, write_gif, write_png
from bubble_ros.render.thinfilm import ColourMode
from bubble_ros.viz.pairing import Generations, StampPairing
from bubble_ros.viz.rerun_logger import OutputMode, RerunLogger, RerunOptions
from bubble_ros.viz.scene import CameraPose, SkeletonSource

TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_STATIC = "/tf_static"
TOPOLOGIES_KEPT = 8   # generations whose triangles are kept for meshes still to come
SKIPS = ("mesh_without_topology", "mesh_rejected", "droplets_rejected", "droplets_unmatched")


@dataclass(frozen=True)
class LateDroplets:
    """Droplets recorded after their mesh was given out: drawn on their own at the mesh's stamp."""

    stamp_ns: int
    positions: np.ndarray
    radii: np.ndarray


class SnapshotAssembler:
    """Joins each FilmMesh with the FilmTopology of its generation and the Droplets of its header stamp
    (conv.mesh_msgs_to_view, the visualizer's join). A mesh is given out when the next one arrives (or at
    `finish`), so droplets recorded just after their mesh still join it; later ones come out as LateDroplets.
    Meshes without their topology or that fail the checks are counted, not drawn."""

    def __init__(self) -> None:
        self.topologies: Generations[FilmTopologyMsgLike] = Generations(TOPOLOGIES_KEPT)
        self.droplets: StampPairing[DropletsMsgLike] = StampPairing()
        self._pending: tuple[FilmMeshMsgLike, FilmTopologyMsgLike] | None = None  # waiting for its droplets
        self.counters: dict[str, int] = {"mesh_without_topology": 0, "mesh_rejected": 0, "droplets_rejected": 0}

    @property
    def meshes_without_topology(self) -> int:
        return self.counters["mesh_without_topology"]

    def add(self, msgtype: str, msg: Any) -> Iterator[tuple[int, MeshView] | LateDroplets]:
        """Feed one message; yields the (stamp_ns, snapshot) of the previous mesh when a mesh arrives, and
        LateDroplets for droplets whose mesh was already given out."""
        if msgtype == TOPOLOGY:
            self.topologies.put(msg.topology_generation, msg)
        elif msgtype == DROPLETS:
            stamp = conv.stamp_to_ns(msg.header.stamp)
            if self.droplets.offer(stamp, msg):
                try:
                    positions, _, radii = conv.msg_to_droplets(msg)
                except ValueError:
                    self.counters["droplets_rejected"] += 1
                    return
                yield LateDroplets(stamp, positions, radii)
        elif msgtype == MESH:
            topology = self.topologies.get(int(msg.topology_generation))
            if topology is None:
                self.counters["mesh_without_topology"] += 1
                return
            yield from self.finish()
            self._pending = (msg, topology)

    def finish(self) -> Iterator[tuple[int, MeshView]]:
        """The mesh still waiting for droplets (at the end of the bag)."""
        if self._pending is None:
            return
        (mesh, topology), self._pending = self._pending, None
        stamp = conv.stamp_to_ns(mesh.header.stamp)
        try:
            view = conv.mesh_msgs_to_view(mesh, topology, self.droplets.take(stamp))
        except ValueError:
            self.counters["mesh_rejected"] += 1
            return
        yield stamp, view

    def all_counters(self) -> dict[str, int]:
        """Own counters and the droplet pairing's (prefixed droplets_)."""
        return {**self.counters, **{f"droplets_{k}": v for k, v in self.droplets.counters.items()}}


def snapshots(reader: BagReader) -> Iterator[tuple[int, MeshView]]:
    """(stamp_ns, snapshot) for every film frame of the bag whose topology is in the bag."""
    assembler = SnapshotAssembler()
    for _, msgtype, _, msg in reader.decoded():
        for out in assembler.add(msgtype, msg):
            if not isinstance(out, LateDroplets):
                yield out
    yield from assembler.finish()
    for key, value in assembler.all_counters().items():
        if key in SKIPS:  # what was not drawn (not the droplets that joined their mesh)
            reader.counters[key] += value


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


def bag_to_rerun(bag: str | Path | BagReader, logger: RerunLogger, world: str = "world",
                 camera_frame: str = "camera") -> dict[str, int]:
    """Log every bubble_ros topic of a bag through logger, the skeletons placed by the bag's /tf_static (the
    chain from `world` to their frame_id; the logger's camera pose until it links them); returns the reader's
    skip counters, the messages rejected by the converters (never drawn) and the camera poses applied."""
    reader = bag if isinstance(bag, BagReader) else BagReader(bag)
    assembler = SnapshotAssembler()
    counts = {"skeleton_rejected": 0, "wands_rejected": 0, "tf_rejected": 0, "tf_applied": 0}
    camera = CameraFrames(world, camera_frame)

    def place_camera() -> None:
        """The skeletons' frame where /tf_static puts it, as the visualizer node does (CameraTfListener)."""
        pose = camera.new_pose()
        if pose is None:
            return
        camera.given(pose)
        try:
            logger.set_camera_pose(CameraPose.of(pose.translation, pose.rotation))
            counts["tf_applied"] += 1
        except RenderError:
            counts["tf_rejected"] += 1

    def log_film(outputs: Iterator[tuple[int, MeshView] | LateDroplets]) -> None:
        for out in outputs:
            if isinstance(out, LateDroplets):
                logger.log_droplets(out.stamp_ns, out.positions, out.radii)
            else:
                logger.log_snapshot(*out)

    for topic, msgtype, _, msg in reader.decoded():
        if msgtype == TF_MESSAGE and topic == TF_STATIC:
            counts["tf_rejected"] += len(camera.add(msg.transforms))
            place_camera()
        elif msgtype == SKELETON:  # tracked and ground-truth bodies go to their own entities
            if camera.follow(msg.header.frame_id):
                place_camera()
            try:
                logger.log_skeleton(conv.msg_to_skeleton(msg, require_finite=True), SkeletonSource.of_topic(topic))
            except (InputError, RenderError):
                counts["skeleton_rejected"] += 1
        elif msgtype == WAND_PAIR:
            try:
                logger.log_wands(conv.stamp_to_ns(msg.header.stamp), *conv.msg_to_wand_views(msg))
            except InputError:
                counts["wands_rejected"] += 1
        elif msgtype == DIAGNOSTICS:
            logger.log_diagnostics(conv.stamp_to_ns(msg.header.stamp), conv.diagnostics_figures(msg))
        elif msgtype in (MESH, TOPOLOGY, DROPLETS):
            log_film(assembler.add(msgtype, msg))
    log_film(assembler.finish())
    counters = dict(reader.counters)
    counters.update(assembler.all_counters())
    counters.update(counts)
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
        width, height = args.size
        paths = render_bag(reader, args.out_dir, args.every, width, height, ColourMode(args.mode), gif_fps=args.gif_fps)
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
    poses = counters.pop("tf_applied")
    placed = (f"skeletons placed by /tf_static ({poses} poses)" if poses
              else "camera pose: the default (no /tf_static links the skeletons' frame)")
    print(f"logged {args.bag} -> {output.value} {rrd if saves else ''}; {placed};"
          f" skipped: {counters}")
    return 0
