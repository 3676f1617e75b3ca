"""RSS of a RerunLogger fed a visualiser's day quickly: synthetic 30 Hz skeletons, wands, films, diagnostics.

No ROS, or (--node) the visualizer node itself, its callbacks called with real messages (no transport).
Rerun's batcher cuts chunks by wall time (its flush tick); fed faster than real time it would cut
far fewer chunks per frame than a live node does, so `tick_every` flushes every that many frames to
cut as many chunks as a live run does (30 Hz x tick). RSS is read from /proc/self/status.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bubble_ros.render.demo import sphere_snapshot
from bubble_ros.viz.rerun_logger import BodySample, RerunLogger, RerunOptions, WandSample

FRAME_NS = 33_333_333  # 30 Hz camera
T0 = 1_700_000_000_000_000_000


def rss_mb() -> float:
    """Resident set size of this process in MB (VmRSS of /proc/self/status)."""
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


@dataclass
class MemoryRun:
    """RSS samples (MB) at each sampled frame, and the growth between the first and last quarter."""

    frames: int
    samples: list[tuple[int, float]] = field(default_factory=list)
    closed_mb: float = 0.0  # after the logger closed its files

    def quarter_growth_per_1000(self) -> float:
        """Mean RSS of the last quarter minus that of the first, per 1,000 frames between them."""
        q = max(1, len(self.samples) // 4)
        first, last = self.samples[:q], self.samples[-q:]
        span = np.mean([f for f, _ in last]) - np.mean([f for f, _ in first])
        growth = np.mean([r for _, r in last]) - np.mean([r for _, r in first])
        return float(growth / span * 1000.0) if span > 0 else 0.0


class SyntheticFeed:
    """A seeded stand-in for the visualiser's topics: one body, two wands, a wobbling film, 4 nodes' figures."""

    def __init__(self, seed: int = 0, rings: int = 40, segments: int = 80, bodies: int = 1) -> None:
        self.rng = np.random.default_rng(seed)
        self.snap = sphere_snapshot(rings=rings, segments=segments)
        self.rest = self.snap.positions.copy()
        self.joints = tuple(f"joint_{i}" for i in range(32))
        self.bodies = bodies

    def frame(self, logger: RerunLogger, k: int) -> None:
        stamp = T0 + k * FRAME_NS
        phase = 2.0 * np.pi * k / 90.0
        for body in range(self.bodies):
            logger.log_skeleton(BodySample(stamp, body + 1, self.joints,
                                           self.rng.normal(size=(32, 3)).astype(np.float32),
                                           np.ones(32, np.float32), np.full(32, 2, np.uint8)))
        hand = np.array([0.4 * np.cos(phase), 0.0, 1.2 + 0.2 * np.sin(phase)], np.float32)
        noisy = hand + self.rng.normal(0.0, 0.01, 3).astype(np.float32)
        logger.log_wands(stamp, WandSample(hand, noisy, hand), WandSample(-hand, -noisy, -hand))
        self.snap.positions = (self.rest * (1.0 + 0.02 * np.sin(phase))).astype(np.float32)
        self.snap.topology_generation = k // 900  # a new film every 30 s
        logger.log_snapshot(stamp, self.snap)
        if k % 3 == 0:  # the simulator's and stabilizer's figures at 10 Hz
            logger.log_diagnostics(stamp, {f"node_{n}/figure_{j}": 1e-3 * k for n in range(4) for j in range(8)})


def measure(options: RerunOptions, frames: int, tick_every: int = 6, samples: int = 40, seed: int = 0,
            feed: SyntheticFeed | None = None) -> MemoryRun:
    """Feed `frames` synthetic frames to a logger made from options; RSS sampled `samples` times."""
    logger = RerunLogger(options)
    feed = feed or SyntheticFeed(seed)
    feed.frame(logger, 0)  # compile (numba colours) and warm up before the first sample
    run = MemoryRun(frames)
    every = max(1, frames // samples)
    for k in range(1, frames + 1):
        feed.frame(logger, k)
        if tick_every and k % tick_every == 0:
            logger.stream.flush(timeout_sec=0.0)  # one batcher tick (starts the flush, does not wait)
        if k % every == 0:
            run.samples.append((k, rss_mb()))
    logger.close()
    run.closed_mb = rss_mb()
    return run


def measure_node(frames: int, rrd: Path, legacy: bool, tick_every: int, samples: int = 40,
                 seed: int = 0) -> MemoryRun:
    """The VisualizerNode fed the SyntheticFeed's data as messages through its subscription callbacks."""
    import rclpy
    from bubble_ros_msgs.msg import WandPair
    from rclpy.parameter import Parameter

    from bubble_ros.io import messages as conv
    from bubble_ros.nodes.visualizer import VisualizerNode

    overrides = [Parameter("rrd_path", value=str(rrd))]
    if legacy:  # what the node did before: one exact file with the footer, Rerun's 0.2 s batches
        overrides += [Parameter("rrd_naming", value="exact"), Parameter("rrd_footer", value=True),
                      Parameter("flush_tick_s", value=0.2), Parameter("rotate_mb", value=0.0),
                      Parameter("rotate_s", value=0.0), Parameter("keep_files", value=0)]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = VisualizerNode(context=context, parameter_overrides=overrides)
    feed = SyntheticFeed(seed)
    run = MemoryRun(frames)
    every = max(1, frames // samples)
    try:
        node.on_topology(conv.snapshot_to_topology_msg(feed.snap, T0, "world"))
        for k in range(frames + 1):
            stamp = T0 + k * FRAME_NS
            phase = 2.0 * np.pi * k / 90.0
            node.on_skeleton(conv.skeleton_to_msg(BodySample(
                stamp, 1, feed.joints, feed.rng.normal(size=(32, 3)).astype(np.float32), np.ones(32, np.float32),
                np.full(32, 2, np.uint8)), "camera"))
            hand = np.array([0.4 * np.cos(phase), 0.0, 1.2 + 0.2 * np.sin(phase)])
            wands = WandPair()
            wands.header.stamp = conv.ns_to_stamp(stamp)
            for wand, sign in ((wands.left, 1.0), (wands.right, -1.0)):
                for point in (wand.pose.position, wand.raw_position, wand.smoothed_position):
                    point.x, point.y, point.z = (float(v) for v in sign * hand)
                wand.pose.orientation.w, wand.tracked = 1.0, True
            node.on_wands(wands)
            feed.snap.positions = (feed.rest * (1.0 + 0.02 * np.sin(phase))).astype(np.float32)
            node.on_mesh(conv.snapshot_to_mesh_msg(feed.snap, stamp, "world"))
            if k % 3 == 0:
                node.on_diagnostics(conv.diagnostics_msg(stamp, f"bubble_ros/node_{k % 4}",
                                                         {f"figure_{j}": 1e-3 * k for j in range(8)}))
            if k % 30 == 0:
                node.on_health()
            if tick_every and k % tick_every == 0:
                node.logger.stream.flush(timeout_sec=0.0)
            if k and k % every == 0:
                run.samples.append((k, rss_mb()))
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    run.closed_mb = rss_mb()
    return run


def main(argv: list[str] | None = None) -> None:
    """Print RSS at each quarter and the growth per 1,000 frames (and per live minute at 30 Hz)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20000, help="frames at 30 Hz (20,000 = 11 live minutes)")
    parser.add_argument("--tick-every", type=int, default=None,
                        help="flush every this many frames (default: 30 Hz x the logger's flush tick)")
    parser.add_argument("--out", type=Path, default=None, help="recording base path (default: a temp folder)")
    parser.add_argument("--legacy", action="store_true",
                        help="the options of before the fix: exact file, footer, Rerun's 0.2 s tick")
    parser.add_argument("--node", action="store_true", help="measure the visualizer node fed real messages")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        base = args.out or Path(folder) / "bench.rrd"
        kwargs: dict[str, Any] = {"rrd_path": base}
        if not args.legacy:
            from bubble_ros.viz.rerun_logger import RrdNaming
            kwargs.update(naming=RrdNaming.SESSION, write_footer=False, flush_tick_s=0.5)
        options = RerunOptions(**kwargs)
        tick = getattr(options, "flush_tick_s", None) or 0.2
        tick_every = args.tick_every if args.tick_every is not None else max(1, round(30 * tick))
        if args.node:
            run = measure_node(args.frames, base, args.legacy, tick_every)
        else:
            run = measure(options, args.frames, tick_every)
    quarter = max(1, len(run.samples) // 4)
    marks = ", ".join(f"{f}: {r:.1f}" for f, r in run.samples[::quarter])
    per_1000 = run.quarter_growth_per_1000()
    print(f"{'visualizer node, ' if args.node else ''}{'legacy' if args.legacy else 'fixed'} options, "
          f"flush every {tick_every} frames; RSS MB at frame {marks}; last {run.samples[-1][1]:.1f}; "
          f"after close {run.closed_mb:.1f}")
    print(f"growth first->last quarter: {per_1000:.2f} MB per 1,000 frames = {per_1000 * 1.8:.2f} MB per live "
          f"minute at 30 Hz")


if __name__ == "__main__":
    main()
