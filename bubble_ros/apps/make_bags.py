"""bubble_make_bags: record every synthetic gesture (noisy skeletons + ground truth) into bags/<gesture>/."""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from rclpy.serialization import serialize_message

from bubble_ros.input.synthetic import Gesture, SyntheticSource
from bubble_ros.io import messages as conv
from bubble_ros.io.bag_needs import fail
from bubble_ros.io.bags import BagWriter, Compression
from bubble_ros.io.errors import BagError
from bubble_ros.nodes import qos

REPO = Path(__file__).resolve().parents[2]
SKELETON_TYPE = "bubble_ros_msgs/msg/Skeleton"


def write_gesture_bag(gesture: Gesture, path: Path, seed: int = 1, duration_s: float | None = None,
                      second_visitor: bool = False) -> int:
    """One bag of a synthetic gesture; returns the number of skeleton messages."""
    if path.exists():
        shutil.rmtree(path)
    count = 0
    source = SyntheticSource(gesture, seed=seed, duration_s=duration_s, second_visitor=second_visitor)
    offered = [qos.bag_qos(qos.SKELETON_PUB_QOS)]  # what skeleton_publisher offers
    with BagWriter(path, compression=Compression.ZSTD) as writer:
        writer.add_topic(qos.SKELETON, SKELETON_TYPE, offered)
        writer.add_topic(qos.SKELETON_TRUTH, SKELETON_TYPE, offered)
        for sample in source:
            for frame in sample.noisy:
                writer.write(qos.SKELETON, frame.stamp_ns, serialize_message(conv.skeleton_to_msg(frame, "camera")))
                count += 1
            truth = sample.truth
            writer.write(qos.SKELETON_TRUTH, truth.stamp_ns, serialize_message(conv.skeleton_to_msg(truth, "camera")))
    return count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(REPO / "bags"), help="folder for the bags (default: bags/)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    try:
        return _write_all(Path(args.out), args.seed)
    except (BagError, OSError) as exc:  # e.g. --out is a file or not writable
        return fail(str(exc))


def _write_all(out: Path, seed: int) -> int:
    """Every gesture, then two visitors, into out/<name>/."""
    out.mkdir(parents=True, exist_ok=True)
    for gesture in Gesture:
        n = write_gesture_bag(gesture, out / gesture.value, seed=seed)
        print(f"{gesture.value:24s} {n:5d} skeletons -> {out / gesture.value}")
    n = write_gesture_bag(Gesture.STRAIGHT, out / "two_visitors", seed=seed, second_visitor=True)
    print(f"{'two_visitors':24s} {n:5d} skeletons -> {out / 'two_visitors'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
