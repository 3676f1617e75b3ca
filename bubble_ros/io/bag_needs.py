"""What each bag tool needs from a bag, and the one-line hint (with the command to run) when a bag lacks it.

ROS-free: types are compared by name, topics come from metadata.yaml (or the files' channels).
"""

from __future__ import annotations

import sys
from enum import Enum, IntEnum
from pathlib import Path

from bubble_ros.io.bags import BagReader

SKELETON = "bubble_ros_msgs/msg/Skeleton"
WAND_PAIR = "bubble_ros_msgs/msg/WandPair"
MESH = "bubble_ros_msgs/msg/FilmMesh"
TOPOLOGY = "bubble_ros_msgs/msg/FilmTopology"
DROPLETS = "bubble_ros_msgs/msg/Droplets"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
DRAWN_TYPES = (SKELETON, WAND_PAIR, MESH, TOPOLOGY, DROPLETS, DIAGNOSTICS)


class Need(Enum):
    """What a tool reads from a bag."""

    FILM = "film"            # bubble_render_bag: film meshes and their topology
    DRAWABLE = "drawable"    # bubble_bag_to_rrd: any topic it draws
    SKELETONS = "skeletons"  # bubble_replay: skeletons on one topic


class ExitCode(IntEnum):
    """Exit codes shared by the bag tools."""

    OK = 0
    LACKS = 1      # the bag opens but does not hold what the tool needs (the message says how to get it)
    BAD_INPUT = 2  # no bag at the path, not a bag, corrupted, or unusable arguments


def fail(message: str, code: ExitCode = ExitCode.BAD_INPUT) -> int:
    """Print `error: message` on one line to stderr; returns the exit code."""
    print(f"error: {' '.join(message.split())}", file=sys.stderr)
    return int(code)


def _listing(types: dict[str, str]) -> str:
    return ", ".join(f"{topic} ({msgtype.rsplit('/', 1)[-1]})" for topic, msgtype in types.items()) or "no messages"


def lacking(reader: BagReader, need: Need, skeleton_topic: str = "/bubble/skeleton") -> str | None:
    """None if the bag holds what `need` asks for, else what is missing and the command that makes it."""
    types = reader.topic_types()
    if not types and reader.metadata is None:  # torn before its first channel: reading the bag says what is left
        return None
    present = set(types.values())
    bag = reader.path
    replayed = Path("out") / f"{bag.stem}_replay"
    if need is Need.FILM:
        if MESH in present and TOPOLOGY in present:
            return None
        if MESH in present:
            return (f"{bag} holds film meshes but no {TOPOLOGY} (latched: record /bubble/film/topology from the "
                    "start), so no frame can be drawn")
        if SKELETON in present:
            return (f"{bag} holds skeletons only ({_listing(types)}): replay it into film first: "
                    f"`bubble_replay {bag} -o {replayed}`, then `bubble_render_bag {replayed} <out_dir>`")
        return (f"{bag} holds no film ({_listing(types)}): bubble_render_bag needs {MESH} and {TOPOLOGY}, "
                "as bag_recorder (of the running graph) or bubble_replay write them")
    if need is Need.DRAWABLE:
        if present & set(DRAWN_TYPES):
            return None
        return (f"{bag} holds nothing bubble_bag_to_rrd draws ({_listing(types)}): it logs skeletons, wands, "
                "film, droplets and /diagnostics")
    if types.get(skeleton_topic) == SKELETON:
        return None
    others = [topic for topic, msgtype in types.items() if msgtype == SKELETON]
    if others:
        return f"{bag} has no skeletons on {skeleton_topic}; its skeleton topics: {', '.join(others)} (use --topic)"
    if MESH in present:
        return (f"{bag} holds film already, no skeletons ({_listing(types)}): draw it with "
                f"`bubble_render_bag {bag} <out_dir>` or `bubble_bag_to_rrd {bag}`")
    return (f"{bag} holds no skeletons ({_listing(types)}): record {skeleton_topic} with bag_recorder, or write "
            "the synthetic gestures with bubble_make_bags")
