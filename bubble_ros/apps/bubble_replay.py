"""bubble_replay: a bag's skeleton stream through stabilizer and simulator offline, as fast as the machine allows.

No transport: the same conversions and the same core classes as the nodes, in one loop, so the output
bag holds bit-identical wand and mesh messages to what the live graph publishes from the same input. The
bag's log times are the node clock: the stabilizer's hold and rate timers fire on it as they would live (a
node started on sim time; see input.pipeline.HandInput.timer_firings), so a visitor lost for longer than
hold_after_s gets the same held wands as live, and a camera faster than max_rate_hz the same coalescing.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import deque
from collections.abc import Iterable, Iterator
from pathlib import Path

from bubble_ros_msgs.msg import Skeleton, WandPair
from rclpy.serialization import deserialize_message, serialize_message

from bubble_ros.config import ConfigError, build_config, read_ros_params
from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.scene import load_scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.pipeline import HandInput, HoldConfig, timer_period_ns
from bubble_ros.input.stabilizer import StabilizerConfig, WandEstimate
from bubble_ros.io import messages as conv
from bubble_ros.io.bag_needs import ExitCode, Need, fail, lacking
from bubble_ros.io.bags import BagMessage, BagReader, BagWriter, canonical_cdr
from bubble_ros.io.errors import BagError
from bubble_ros.nodes import qos
from bubble_ros.nodes.bag_recorder import TOPIC_QOS
from bubble_ros.nodes.rates import RateLimiter
from bubble_ros.nodes.stabilizer import PARAMS as STABILIZER_PARAMS
from bubble_ros.nodes.tf_static import BROADCASTER_PARAMS
from bubble_ros.paths import data_path

REPO = Path(__file__).resolve().parents[2]
OUTPUT_TYPES = {
    qos.WANDS: "bubble_ros_msgs/msg/WandPair",
    qos.FILM_MESH: "bubble_ros_msgs/msg/FilmMesh",
    qos.FILM_TOPOLOGY: "bubble_ros_msgs/msg/FilmTopology",
    qos.DROPLETS: "bubble_ros_msgs/msg/Droplets",
}


class ReplayPipeline:
    """Skeleton CDR bytes and their arrival time in, (topic, stamp_ns, CDR bytes) out: the stabilizer node's
    work (one HandInput; its hold timer, rate limiter and rate timer run on the arrival clock as the node's
    do) and the simulator node's (skipped when scene is None: wands only)."""

    def __init__(self, scene: str | None, stabilizer: StabilizerConfig, bodies: BodySelectorConfig,
                 hold: HoldConfig | None = None, max_rate_hz: float = 60.0, frame_id: str = "world") -> None:
        self.hands = HandInput(stabilizer, bodies, hold)
        self.limiter: RateLimiter[WandEstimate] = RateLimiter(max_rate_hz)
        self._rate_period_ns = timer_period_ns(1.0 / max_rate_hz)  # StabilizerNode's rate timer
        self._rate_due_ns: int | None = None   # its next firing; None while it is cancelled
        self.driver = SimulationDriver(Simulation(load_scene(scene))) if scene is not None else None
        self.frame_id = frame_id
        self.malformed = 0
        self.wand_messages = 0
        self.mesh_messages = 0

    def feed(self, skeleton_cdr: bytes, clock_ns: int) -> Iterator[tuple[str, int, bytes]]:
        """One skeleton message received at clock_ns (its bag log time): first the node's timers firing
        since the previous message, then the message itself, in the order the node publishes them."""
        yield from self._timers(clock_ns)
        try:
            frame = conv.msg_to_skeleton(deserialize_message(skeleton_cdr, Skeleton))
        except InputError:
            self.malformed += 1
            return
        estimate = self.hands.offer(frame, clock_ns)
        if estimate is not None:
            yield from self._publish(estimate, clock_ns)

    def _timers(self, until_ns: int) -> Iterator[tuple[str, int, bytes]]:
        """The hold timer (HandInput.tick) and the rate timer firing up to until_ns in time order; at a tie
        the hold timer first (the older timer: the executor's order)."""
        holds = deque(self.hands.timer_firings(until_ns))
        while True:
            rate_ns = self._rate_due_ns if self._rate_due_ns is not None and self._rate_due_ns <= until_ns else None
            if holds and (rate_ns is None or holds[0] <= rate_ns):
                fired_ns = holds.popleft()
                held = self.hands.tick(fired_ns)
                if held is not None:
                    yield from self._publish(held, fired_ns)
            elif rate_ns is not None:
                yield from self._rate_tick(rate_ns)
            else:
                return

    def _publish(self, estimate: WandEstimate, now_ns: int) -> Iterator[tuple[str, int, bytes]]:
        """StabilizerNode._publish: sent now, or pending for the rate timer (started if it was cancelled)."""
        ready = self.limiter.offer(estimate, estimate.stamp_ns, now_ns)
        if ready is not None:
            yield from self._send(ready, now_ns)
        elif self._rate_due_ns is None:
            self._rate_due_ns = now_ns + self._rate_period_ns

    def _rate_tick(self, fired_ns: int) -> Iterator[tuple[str, int, bytes]]:
        """StabilizerNode.on_rate_tick: the pending estimate if due; the timer stops when nothing waits."""
        ready = self.limiter.due(fired_ns)
        if ready is not None:
            yield from self._send(ready, fired_ns)
        elif not self.limiter.pending:
            self._rate_due_ns = None
        else:
            self._rate_due_ns = fired_ns + self._rate_period_ns

    def _send(self, estimate: WandEstimate, now_ns: int) -> Iterator[tuple[str, int, bytes]]:
        """StabilizerNode._send: the rate timer restarts one period from now."""
        self._rate_due_ns = now_ns + self._rate_period_ns
        yield from self._wands(estimate, now_ns)

    def _wands(self, estimate: WandEstimate, clock_ns: int) -> Iterator[tuple[str, int, bytes]]:
        """The wand message, and what the simulator node makes of it at clock_ns."""
        wand_cdr = serialize_message(conv.wands_to_msg(estimate, self.frame_id))
        self.wand_messages += 1
        yield qos.WANDS, estimate.stamp_ns, wand_cdr
        if self.driver is None:
            return
        # The simulator node sees exactly the deserialised wand message.
        wands = deserialize_message(wand_cdr, WandPair)
        result = self.driver.on_control(conv.stamp_to_ns(wands.header.stamp), conv.msg_to_control(wands),
                                        now_ns=clock_ns)
        if result is None:
            return
        snap, stamp = result.snapshot, result.stamp_ns
        if result.topology_changed:
            yield qos.FILM_TOPOLOGY, stamp, serialize_message(conv.snapshot_to_topology_msg(snap, stamp, self.frame_id))
        yield qos.FILM_MESH, stamp, serialize_message(conv.snapshot_to_mesh_msg(snap, stamp, self.frame_id))
        self.mesh_messages += 1
        if len(snap.droplet_radii):
            yield qos.DROPLETS, stamp, serialize_message(conv.snapshot_to_droplets_msg(snap, stamp, self.frame_id))


def replay_messages(pipeline: ReplayPipeline, skeletons: Iterable[BagMessage]) -> Iterator[tuple[str, int, bytes]]:
    """Every output of a bag's skeleton messages, each fed at its log time (the node clock it arrived at)."""
    for message in skeletons:
        yield from pipeline.feed(message.data, message.stamp_ns)


# The stabilizer node's own parameters (the rest of stabilizer.yaml is StabilizerConfig / BodySelectorConfig).
_NODE_ONLY = tuple(p.name for p in (*STABILIZER_PARAMS, *BROADCASTER_PARAMS))


def _configs(params_dir: Path) -> tuple[StabilizerConfig, BodySelectorConfig, HoldConfig, float, str]:
    """The stabilizer node's configs (and max_rate_hz, frame_id) from its params file, so offline matches live."""
    values = read_ros_params(params_dir / "stabilizer.yaml", "stabilizer")
    bodies = values.pop("bodies", {})
    node = {key: values.pop(key) for key in _NODE_ONLY if key in values}
    hold = HoldConfig(**{k: float(node[k]) for k in ("hold_after_s", "hold_rate_hz") if k in node})
    max_rate_hz = float(node.get("max_rate_hz", 60.0))
    if not 1.0 <= max_rate_hz <= 240.0:
        raise InputError(f"max_rate_hz must be in [1.0, 240.0], got {max_rate_hz}")
    frame_id = str(node.get("frame_id", "world"))  # the wands' (and so the film's) frame, as live
    return (build_config(StabilizerConfig, values), build_config(BodySelectorConfig, bodies), hold, max_rate_hz,
            frame_id)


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
    stabilizer, bodies, hold, max_rate_hz, frame_id = _configs(Path(args.params_dir))
    pipeline = ReplayPipeline(args.scene, stabilizer, bodies, hold, max_rate_hz, frame_id)
    driver = pipeline.driver
    assert driver is not None  # a scene was given
    logger = None
    if args.rrd:
        from bubble_ros.viz.rerun_logger import RerunLogger, RerunOptions
        logger = RerunLogger(RerunOptions(rrd_path=Path(args.rrd)))
    started = time.perf_counter()
    with BagWriter(output) as writer:
        for topic, msgtype in OUTPUT_TYPES.items():  # offered as the live stabilizer and simulator offer them
            writer.add_topic(topic, msgtype, [qos.bag_qos(TOPIC_QOS[topic])])
        progress = tqdm(skeletons, unit="skeleton", disable=args.no_progress, file=sys.stderr)
        for topic, stamp, data in replay_messages(pipeline, progress):
            writer.write(topic, stamp, canonical_cdr(data, OUTPUT_TYPES[topic]))
            if logger is not None and topic == qos.FILM_MESH:
                logger.log_snapshot(stamp, driver.simulation.snapshot())
    wall = time.perf_counter() - started
    if logger is not None:
        logger.close()
    span = (skeletons[-1].stamp_ns - skeletons[0].stamp_ns) * 1e-9
    sim_time = driver.simulation.time
    skipped = {k: v for k, v in reader.counters.items() if v}
    print(f"bubble_replay: {len(skeletons)} skeletons ({span:.2f} s recorded) -> {pipeline.wand_messages} wand, "
          f"{pipeline.mesh_messages} mesh messages; {driver.counters.frames} frames = {sim_time:.2f} "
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
