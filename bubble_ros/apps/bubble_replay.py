"""bubble_replay: a bag's skeleton stream through stabilizer and simulator offline, as fast as the machine allows.

No transport: the same conversions and the same core classes as the nodes, in one loop, so the output
bag holds bit-identical wand and mesh messages to what the live graph publishes from the same input.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Iterator

from rclpy.serialization import deserialize_message, serialize_message

from bubble_ros.config import ConfigError, build_config, read_ros_params
from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.scene import load_scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.input.bodies import BodySelector, BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer
from bubble_ros.io import messages as conv
from bubble_ros.io.bag_needs import ExitCode, Need, fail, lacking
from bubble_ros.io.bags import BagReader, BagWriter, canonical_cdr
from bubble_ros.io.errors import BagError
from bubble_ros.nodes import qos
from bubble_ros.nodes.bag_recorder import TOPIC_QOS
from bubble_ros.paths import data_path
from bubble_ros_msgs.msg import Skeleton, WandPair

REPO = Path(__file__).resolve().parents[2]
OUTPUT_TYPES = {
    qos.WANDS: "bubble_ros_msgs/msg/WandPair",
    qos.FILM_MESH: "bubble_ros_msgs/msg/FilmMesh",
    qos.FILM_TOPOLOGY: "bubble_ros_msgs/msg/FilmTopology",
    qos.DROPLETS: "bubble_ros_msgs/msg/Droplets",
}


class ReplayPipeline:
    """Skeleton CDR bytes in, (topic, stamp_ns, CDR bytes) out: the stabilizer and simulator nodes' work."""

    def __init__(self, scene: str, stabilizer: StabilizerConfig, bodies: BodySelectorConfig,
                 frame_id: str = "world") -> None:
        self.selector = BodySelector(bodies)
        self.stabilizer = WandStabilizer(stabilizer)
        self.driver = SimulationDriver(Simulation(load_scene(scene)))
        self.frame_id = frame_id
        self.malformed = 0
        self.wand_messages = 0
        self.mesh_messages = 0

    def feed(self, skeleton_cdr: bytes) -> Iterator[tuple[str, int, bytes]]:
        try:
            frame = conv.msg_to_skeleton(deserialize_message(skeleton_cdr, Skeleton))
        except InputError:
            self.malformed += 1
            return
        if not self.selector.offer(frame):
            return
        estimate = self.stabilizer.update(frame)
        if estimate is None:
            return
        wand_cdr = serialize_message(conv.wands_to_msg(estimate, self.frame_id))
        self.wand_messages += 1
        yield qos.WANDS, estimate.stamp_ns, wand_cdr
        # The simulator node sees exactly the deserialised wand message.
        wands = deserialize_message(wand_cdr, WandPair)
        result = self.driver.on_control(conv.stamp_to_ns(wands.header.stamp), conv.msg_to_control(wands))
        if result is None:
            return
        snap, stamp = result.snapshot, result.stamp_ns
        if result.topology_changed:
            yield qos.FILM_TOPOLOGY, stamp, serialize_message(conv.snapshot_to_topology_msg(snap, stamp, self.frame_id))
        yield qos.FILM_MESH, stamp, serialize_message(conv.snapshot_to_mesh_msg(snap, stamp, self.frame_id))
        self.mesh_messages += 1
        if len(snap.droplet_radii):
            yield qos.DROPLETS, stamp, serialize_message(conv.snapshot_to_droplets_msg(snap, stamp, self.frame_id))


def _configs(params_dir: Path) -> tuple[StabilizerConfig, BodySelectorConfig]:
    """The stabilizer node's configs from its params file, so offline matches live."""
    values = read_ros_params(params_dir / "stabilizer.yaml", "stabilizer")
    bodies = values.pop("bodies", {})
    for key in ("frame_id", "hold_after_s", "hold_rate_hz", "diagnostics_period_s", "max_rate_hz", "input_timeout_s",
                "no_visitor_s"):
        values.pop(key, None)
    return build_config(StabilizerConfig, values), build_config(BodySelectorConfig, bodies)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="input bag (directory or .mcap) holding a skeleton topic")
    parser.add_argument("-o", "--output", help="output bag directory (default: out/<bag name>_replay)")
    parser.add_argument("--scene", default="default", help="scene name or YAML path (default: default)")
    parser.add_argument("--topic", default=qos.SKELETON, help=f"skeleton topic in the bag (default {qos.SKELETON})")
    parser.add_argument("--params-dir", default=str(data_path("config")),
                        help="folder with stabilizer.yaml (default: the package's config/)")
    parser.add_argument("--rrd", help="also write a Rerun recording here")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def replay(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    source = Path(args.bag)
    output = Path(args.output) if args.output else REPO / "out" / f"{source.stem}_replay"
    reader = BagReader(source, expected_types={args.topic: "bubble_ros_msgs/msg/Skeleton"})
    missing = lacking(reader, Need.SKELETONS, args.topic)  # checked before anything is written
    if missing:
        return fail(missing, ExitCode.LACKS)
    if output.exists():
        if not args.overwrite:
            return fail(f"{output} exists (use --overwrite)")
        import shutil
        shutil.rmtree(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    skeletons = [m for m in reader if m.topic == args.topic]  # BagError if a torn bag gives nothing
    torn = f" ({reader.truncation()})" if reader.truncated else ""
    if not skeletons:
        print(f"error: no {args.topic} messages in {source}{torn} (topics: {', '.join(reader.topics())})",
              file=sys.stderr)
        return 2
    if torn:
        print(f"warning: {source} is {reader.truncation()}; replaying what was recovered", file=sys.stderr)
    stabilizer, bodies = _configs(Path(args.params_dir))
    pipeline = ReplayPipeline(args.scene, stabilizer, bodies)
    logger = None
    if args.rrd:
        from bubble_ros.viz.rerun_logger import RerunLogger, RerunOptions
        logger = RerunLogger(RerunOptions(rrd_path=Path(args.rrd)))
    started = time.perf_counter()
    with BagWriter(output) as writer:
        for topic, msgtype in OUTPUT_TYPES.items():  # offered as the live stabilizer and simulator offer them
            writer.add_topic(topic, msgtype, [qos.bag_qos(TOPIC_QOS[topic])])
        for message in tqdm(skeletons, unit="skeleton", disable=args.no_progress, file=sys.stderr):
            for topic, stamp, data in pipeline.feed(message.data):
                writer.write(topic, stamp, canonical_cdr(data, OUTPUT_TYPES[topic]))
                if logger is not None and topic == qos.FILM_MESH:
                    logger.log_snapshot(stamp, pipeline.driver.simulation.snapshot())
    wall = time.perf_counter() - started
    if logger is not None:
        logger.close()
    span = (skeletons[-1].stamp_ns - skeletons[0].stamp_ns) * 1e-9
    sim_time = pipeline.driver.simulation.time
    skipped = {k: v for k, v in reader.counters.items() if v}
    print(f"bubble_replay: {len(skeletons)} skeletons ({span:.2f} s recorded) -> {pipeline.wand_messages} wand, "
          f"{pipeline.mesh_messages} mesh messages; {pipeline.driver.counters.frames} frames = {sim_time:.2f} "
          f"simulated s in {wall:.2f} s wall = {sim_time / wall if wall > 0 else float('inf'):.2f}x real time; "
          f"malformed {pipeline.malformed}, bag skips {skipped or 0}; wrote {output}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return replay(args)
    except (BagError, FilmError, InputError, ConfigError, OSError) as exc:
        return fail(str(exc))


if __name__ == "__main__":
    raise SystemExit(main())
