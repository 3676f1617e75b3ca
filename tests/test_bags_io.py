"""Bag I/O: typestore from msg/, round trips, crash safety of the writer, recovery and bad input."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bubble_ros.io.bags import (
    METADATA_FILE,
    BagMessage,
    BagReader,
    BagWriter,
    Compression,
    Skip,
    bubble_msgtypes,
    build_typestore,
    default_typestore,
    msg_directory,
    reindex,
)
from bubble_ros.io.errors import BagError

REPO = Path(__file__).resolve().parents[1]
STORE = default_typestore()
T = STORE.types


def header(stamp_ns: int, frame: str = "world"):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                                        nanosec=stamp_ns % 10**9), frame_id=frame)


def wand(rng: np.random.Generator, tracked: bool):
    def point():
        return T["geometry_msgs/msg/Point"](x=float(rng.normal()), y=float(rng.normal()), z=float(rng.normal()))

    identity = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = T["geometry_msgs/msg/Pose"](position=point(), orientation=identity)
    return T["bubble_ros_msgs/msg/Wand"](pose=pose, velocity=T["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=3.0),
                                         raw_position=point(), smoothed_position=point(), tracked=tracked)


def sample_messages(stamp_ns: int, seed: int = 0) -> dict[str, object]:
    """One message of every bubble_ros type, arrays filled with random numpy data."""
    rng = np.random.default_rng(seed)
    n, f, d = 50, 2, 7

    def f32(size: int) -> np.ndarray:
        return rng.normal(size=size).astype(np.float32)

    return {
        "bubble_ros_msgs/msg/Skeleton": T["bubble_ros_msgs/msg/Skeleton"](
            header=header(stamp_ns, "kinect"), body_id=3, joint_names=["wrist_left", "wrist_right", "head"],
            positions=f32(9), confidence=f32(3), tracking_state=np.array([2, 1, 0], dtype=np.uint8)),
        "bubble_ros_msgs/msg/WandPair": T["bubble_ros_msgs/msg/WandPair"](
            header=header(stamp_ns), body_id=3, left=wand(rng, True), right=wand(rng, False)),
        "bubble_ros_msgs/msg/FilmMesh": T["bubble_ros_msgs/msg/FilmMesh"](
            header=header(stamp_ns), topology_generation=4, positions=f32(3 * n), thickness=f32(n), air_flow=f32(n),
            film_offsets=np.array([0, 20, n], dtype=np.uint32), film_states=np.array([0, 1], dtype=np.uint8),
            wire=f32(30), solution_level=0.25, film_volumes=f32(f)),
        "bubble_ros_msgs/msg/FilmTopology": T["bubble_ros_msgs/msg/FilmTopology"](
            header=header(stamp_ns), topology_generation=4, vertex_count=n,
            triangles=rng.integers(0, n, size=90).astype(np.uint32)),
        "bubble_ros_msgs/msg/Droplets": T["bubble_ros_msgs/msg/Droplets"](
            header=header(stamp_ns), positions=f32(3 * d), velocities=f32(3 * d), radii=np.abs(f32(d))),
        "bubble_ros_msgs/msg/Wand": wand(rng, True),
    }


def assert_same(a: object, b: object) -> None:
    """Field-by-field equality of rosbags messages (numpy arrays compared exactly: a byte round trip)."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    elif hasattr(a, "__dataclass_fields__"):
        assert type(a).__name__ == type(b).__name__
        for name in a.__dataclass_fields__:
            assert_same(getattr(a, name), getattr(b, name))
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    else:
        assert a == b


def test_typestore_holds_every_msg_file_with_its_fields():
    names = sorted(p.stem for p in msg_directory().glob("*.msg"))
    assert msg_directory() == REPO / "msg"
    assert bubble_msgtypes() == [f"bubble_ros_msgs/msg/{n}" for n in names]
    for name in names:
        text = (REPO / "msg" / f"{name}.msg").read_text()
        fields = [m.group(1) for m in re.finditer(r"^\s*[\w/]+(?:\[\])?\s+(\w+)\s*$", text, re.MULTILINE)]
        assert list(STORE.get_msgdef(f"bubble_ros_msgs/msg/{name}").fields[i][0] for i in range(len(fields))) == fields


def test_typestore_from_env_folder(tmp_path, monkeypatch):
    (tmp_path / "Ping.msg").write_text("uint32 count\n")
    monkeypatch.setenv("BUBBLE_ROS_MSG_DIR", str(tmp_path))
    assert msg_directory() == tmp_path
    assert bubble_msgtypes(build_typestore()) == ["bubble_ros_msgs/msg/Ping"]
    monkeypatch.setenv("BUBBLE_ROS_MSG_DIR", str(tmp_path / "missing"))
    with pytest.raises(BagError, match="BUBBLE_ROS_MSG_DIR"):
        msg_directory()


@pytest.mark.parametrize("compression", list(Compression))
def test_round_trip_every_message_type(tmp_path, compression):
    bag = tmp_path / "bag"
    written = []
    with BagWriter(bag, compression=compression) as writer:
        for frame in range(3):
            for k, (msgtype, msg) in enumerate(sample_messages(10**9 + frame * 20_000_000, seed=frame).items()):
                topic = "/" + msgtype.rsplit("/", 1)[1].lower()
                stamp = 10**9 + frame * 20_000_000 + k
                writer.add_topic(topic, msgtype)
                # alternate rosbags objects and raw CDR bytes (what a raw subscription hands over)
                writer.write(topic, stamp, msg if frame % 2 else STORE.serialize_cdr(msg, msgtype))
                written.append((topic, msgtype, stamp, msg))
    reader = BagReader(bag)
    got = list(reader.decoded())
    assert [(t, m, s) for t, m, s, _ in got] == [(t, m, s) for t, m, s, _ in written]
    for (_, _, _, a), (_, _, _, b) in zip(written, got, strict=True):
        assert_same(a, b)
    assert not reader.recovered and sum(reader.counters.values()) == 0
    assert sorted(reader.topics().values()) == sorted(bubble_msgtypes())


def test_closed_bag_opens_in_rosbags_reader(tmp_path):
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "bag"
    msgs = sample_messages(5)
    with BagWriter(bag) as writer:
        for i in range(10):
            writer.write("/film", 100 + i, msgs["bubble_ros_msgs/msg/FilmMesh"])
            writer.write("/drops", 100 + i, msgs["bubble_ros_msgs/msg/Droplets"])
    with Reader(bag) as ros_reader:
        assert ros_reader.message_count == 20
        assert {c.topic: c.msgtype for c in ros_reader.connections} == {
            "/film": "bubble_ros_msgs/msg/FilmMesh", "/drops": "bubble_ros_msgs/msg/Droplets"}
        # the embedded definition is enough to decode without our typestore
        conn = next(c for c in ros_reader.connections if c.topic == "/film")
        assert "float32[] thickness" in conn.msgdef.data
        _, stamp, raw = next(ros_reader.messages(connections=[conn]))
        assert STORE.deserialize_cdr(raw, conn.msgtype).topology_generation == 4 and stamp == 100


KILL_CHILD = r"""
import sys, time
from bubble_ros.io.bags import BagWriter, default_typestore
T = default_typestore().types
writer = BagWriter(sys.argv[1], flush_period_s=0.5)
progress = open(sys.argv[2], "a", buffering=1)
i = 0
while True:
    msg = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=i), frame_id=str(i))
    writer.write("/tick", 1_000_000 * i, msg)
    i += 1
    if i % 5 == 0:
        progress.write(f"{i} {time.monotonic()}\n")
    time.sleep(0.002)
"""


def test_sigkill_loses_at_most_the_last_second(tmp_path):
    bag, progress = tmp_path / "killed", tmp_path / "progress.txt"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    child = subprocess.Popen([sys.executable, "-c", KILL_CHILD, str(bag), str(progress)], env=env)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:  # wait for 2.5 s of writing (start-up time excluded)
            lines = progress.read_text().splitlines() if progress.exists() else []
            if len(lines) > 1 and float(lines[-1].split()[1]) - float(lines[0].split()[1]) > 2.5:
                break
            time.sleep(0.05)
        assert child.poll() is None, "writer died on its own"
        child.send_signal(signal.SIGKILL)
        killed_at = time.monotonic()
        child.wait()
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    lines = [line.split() for line in progress.read_text().splitlines() if " " in line]
    history = [(int(c), float(t)) for c, t in lines]
    safe = max(count for count, at in history if at <= killed_at - 1.0)
    assert (bag / METADATA_FILE).exists()  # rewritten with every flush (plain readers open a killed bag)

    reader = BagReader(bag)
    frames = [int(obj.frame_id) for _, _, _, obj in reader.decoded()]
    assert reader.recovered
    assert len(frames) >= safe > 0
    assert frames == list(range(len(frames)))  # nothing reordered, duplicated or skipped before the tear

    reindex(bag)
    from rosbags.rosbag2 import Reader

    with Reader(bag) as ros_reader:
        assert ros_reader.message_count == len(frames)
    again = BagReader(bag)
    assert [int(o.frame_id) for *_, o in again.decoded()] == frames and not again.recovered


def write_ticks(bag: Path, count: int, stamps: list[int] | None = None) -> None:
    with BagWriter(bag, background_flush=False) as writer:
        for i in range(count):
            writer.write("/tick", (stamps or list(range(count)))[i], header(i, str(i)))
            if i % 10 == 9:
                writer.flush()  # several chunks, so a cut can land between them


def test_truncated_file_recovers_prefix_and_counts_the_tear(tmp_path):
    bag = tmp_path / "bag"
    write_ticks(bag, 100)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    previous = -1
    for keep in (len(data) // 3, len(data) // 2, len(data) - 40):
        cut = tmp_path / f"cut{keep}.mcap"
        cut.write_bytes(data[:keep])
        reader = BagReader(cut)
        frames = [int(o.frame_id) for *_, o in reader.decoded()]
        assert frames == list(range(len(frames)))
        assert len(frames) >= previous
        previous = len(frames)
        assert reader.counters[Skip.TRUNCATED_TAIL.value] == 1 and reader.truncated_bytes > 0
        with pytest.raises(BagError, match="truncated_tail"):
            list(BagReader(cut, strict=True))
    assert 0 < previous <= 100
    # a bag whose metadata.yaml promises a complete file but whose file was cut is an error
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="metadata claims 100"):
        list(BagReader(bag))


def test_corrupted_files_raise(tmp_path):
    bag = tmp_path / "bag"
    write_ticks(bag, 30)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    flipped = data.find(b"frame_id") if b"frame_id" in data else len(data) // 2
    data[flipped + 2] ^= 0xFF  # inside the first chunk's payload: its CRC no longer matches
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupted"):
        list(BagReader(bad))
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(BagError, match="not an MCAP"):
        list(BagReader(garbage))
    with pytest.raises(BagError, match="no bag"):
        BagReader(tmp_path / "missing")
    sqlite = tmp_path / "x.db3"
    sqlite.write_bytes(b"SQLite format 3\x00")
    with pytest.raises(BagError, match="only MCAP"):
        BagReader(sqlite)
    (bag / METADATA_FILE).write_text(
        "rosbag2_bagfile_information: {storage_identifier: sqlite3, relative_file_paths: [a.db3]}")
    with pytest.raises(BagError, match="sqlite3"):
        BagReader(bag)


def test_wrong_type_topic_is_counted_and_skipped(tmp_path):
    bag = tmp_path / "bag"
    msgs = sample_messages(1)
    with BagWriter(bag) as writer:
        writer.write("/skeleton", 1, msgs["bubble_ros_msgs/msg/FilmMesh"])  # wrong type on a known topic
        writer.write("/skeleton2", 2, msgs["bubble_ros_msgs/msg/Skeleton"])
    reader = BagReader(bag, expected_types={"/skeleton": "bubble_ros_msgs/msg/Skeleton",
                                            "/skeleton2": "bubble_ros_msgs/msg/Skeleton"})
    assert [m.topic for m in reader] == ["/skeleton2"]
    assert reader.counters[Skip.WRONG_TYPE.value] == 1
    with pytest.raises(BagError, match="wrong_type"):
        list(BagReader(bag, expected_types={"/skeleton": "bubble_ros_msgs/msg/Skeleton"}, strict=True))


def test_backwards_stamps_are_counted_and_skipped(tmp_path):
    bag = tmp_path / "bag"
    write_ticks(bag, 6, stamps=[10, 20, 15, 30, 30, 5])
    reader = BagReader(bag)
    assert [m.stamp_ns for m in reader] == [10, 20, 30, 30]
    assert reader.counters[Skip.STAMP_BACKWARDS.value] == 2


def test_undecodable_and_unknown_types_are_counted(tmp_path):
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        writer.add_topic("/film", "bubble_ros_msgs/msg/FilmMesh")
        writer.write("/film", 1, b"\x00\x01\x00\x00\x05")  # CDR header, then far too short
        writer.write("/film", 2, sample_messages(1)["bubble_ros_msgs/msg/FilmMesh"])
    reader = BagReader(bag)
    assert [s for _, _, s, _ in reader.decoded()] == [2]
    assert reader.counters[Skip.UNDECODABLE.value] == 1
    bare = BagReader(bag, typestore=build_typestore(msg_directory()))
    bare.typestore.types.pop("bubble_ros_msgs/msg/FilmMesh")
    assert list(bare.decoded()) == [] and bare.counters[Skip.UNKNOWN_TYPE.value] == 2
    with pytest.raises(BagError, match="not in the typestore"):
        bare.deserialize(BagMessage("/film", "bubble_ros_msgs/msg/FilmMesh", 1, b""))


def test_writer_rejects_bad_calls(tmp_path):
    with pytest.raises(BagError, match="flush_period_s"):
        BagWriter(tmp_path / "a", flush_period_s=2.0)
    with BagWriter(tmp_path / "b") as writer:
        with pytest.raises(BagError, match="not declared"):
            writer.write("/raw", 1, b"\x00\x01\x00\x00")
        with pytest.raises(BagError, match="not in the typestore"):
            writer.add_topic("/x", "nope_msgs/msg/Nope")
        writer.add_topic("/film", "bubble_ros_msgs/msg/FilmMesh")
        with pytest.raises(BagError, match="carries"):
            writer.write("/film", 1, sample_messages(1)["bubble_ros_msgs/msg/Droplets"])
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "b")
    with pytest.raises(BagError, match="closed"):
        writer.flush()


def test_rclpy_cdr_matches_rosbags():
    import diagnostic_msgs.msg as diagnostic_msgs
    import rclpy.serialization as serialization
    msg = diagnostic_msgs.DiagnosticArray()
    msg.header.frame_id = "sim"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    status = diagnostic_msgs.DiagnosticStatus(level=b"\x01", name="film", message="ok", hardware_id="cpu")
    status.values = [diagnostic_msgs.KeyValue(key="vertices", value="10000")]
    msg.status = [status]
    raw = serialization.serialize_message(msg)
    decoded = STORE.deserialize_cdr(raw, "diagnostic_msgs/msg/DiagnosticArray")
    assert decoded.header.frame_id == "sim" and decoded.header.stamp.nanosec == 345
    assert decoded.status[0].level == 1 and decoded.status[0].values[0].value == "10000"
    # and back: rosbags bytes decode in rclpy to the same message (padding bytes may differ, so not bytes)
    ours = bytes(STORE.serialize_cdr(decoded, "diagnostic_msgs/msg/DiagnosticArray"))
    assert len(ours) == len(raw)
    assert serialization.deserialize_message(ours, diagnostic_msgs.DiagnosticArray) == msg
