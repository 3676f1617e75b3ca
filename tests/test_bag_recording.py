"""Bags readable by plain rosbags and mcap readers at every moment, split by size/duration, torn bags
reported as torn by every tool, and the recorder's health on /diagnostics."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from bubble_ros.io import mcap_live
from bubble_ros.io.bags import METADATA_FILE, BagReader, BagWriter, Skip, Split, default_typestore
from bubble_ros.io.errors import BagError
from conftest import BIN, REPO, wait_until

T = default_typestore().types
FLUSH_S = 0.5


def tick(i: int, pad: int = 40):
    """A small message whose frame_id numbers it."""
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=i),
                                    frame_id=f"{i:08d}" + "x" * pad)


def polled_counts(bag: Path, tries: int = 5) -> tuple[int, int]:
    """plain_counts of a bag being written: a read can overlap a pwrite still in progress (Linux does not make a
    concurrent read see a write whole), so a torn read is retried; the bytes on disk after any finished write
    (and after a SIGKILL, which never stops a write half-way) always read whole, as the rest of the test checks."""
    for attempt in range(tries):
        try:
            return plain_counts(bag)
        except ReaderError:
            if attempt == tries - 1:
                raise
            time.sleep(0.05)
    raise AssertionError("unreachable")


def plain_counts(bag: Path) -> tuple[int, int]:
    """(messages rosbags' Reader yields for the bag folder, messages mcap's make_reader yields over its files)."""
    with Reader(bag) as reader:
        by_rosbags = sum(1 for _ in reader.messages())
        files = [bag / p for p in yaml.safe_load((bag / METADATA_FILE).read_text())
                 ["rosbag2_bagfile_information"]["relative_file_paths"]]
    by_mcap = 0
    for file in files:
        with file.open("rb") as stream:
            by_mcap += sum(1 for _ in make_reader(stream).iter_messages())
    return by_rosbags, by_mcap


# --- every write of the live file leaves a readable MCAP -----------------------------------------------

class _Snapshots:
    """Wraps mcap_live's os: after each pwrite/ftruncate the file's bytes are kept, with the step's name."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.states: list[tuple[str, bytes]] = []
        self._os = os

    def __getattr__(self, name):
        return getattr(self._os, name)

    def pwrite(self, fd, data, offset):
        done = self._os.pwrite(fd, data, offset)
        self._keep("pwrite", len(data))
        return done

    def ftruncate(self, fd, length):
        self._os.ftruncate(fd, length)
        self._keep("ftruncate", length)

    def _keep(self, step: str, size: int) -> None:
        files = sorted(self.path.glob("*.mcap"))
        if files:
            self.states.append((f"{step}:{size}", files[-1].read_bytes()))


def _readable(data: bytes, tmp: Path) -> tuple[bool, bool]:
    """(rosbags reads it, mcap's make_reader reads it) for one file state."""
    file = tmp / "state.mcap"
    file.write_bytes(data)
    try:
        with Reader(file) as reader:
            list(reader.messages())
        by_rosbags = True
    except Exception:
        by_rosbags = False
    try:
        with file.open("rb") as stream:
            list(make_reader(stream).iter_messages())
        by_mcap = True
    except Exception:
        by_mcap = False
    return by_rosbags, by_mcap


def test_every_state_of_a_live_file_opens_in_plain_readers(tmp_path, monkeypatch):
    """The file after each single write the writer makes (what a SIGKILL between two writes leaves)."""
    bag = tmp_path / "live"
    snapshots = _Snapshots(tmp_path / ".live.partial")
    monkeypatch.setattr(mcap_live, "os", snapshots)
    monkeypatch.setattr(mcap_live, "GROW_MIN", 64 << 10)  # grow often: its two writes are covered too
    writer = BagWriter(bag, background_flush=False)
    snapshots.path = bag
    for i in range(1200):
        writer.write("/tick", 1_000 + i, tick(i, pad=40 + i % 300))
        if i % 40 == 39:
            writer.flush()
    writer.close()
    grows = commits = 0
    for k, (step, data) in enumerate(snapshots.states):
        by_rosbags, by_mcap = _readable(data, tmp_path)
        if step == "pwrite:37":  # the Footer moved out (first of the two grow writes)
            grows += 1
            assert by_mcap, f"state {k} ({step})"
            continue  # documented: rosbags sees the old Footer mid-file until the next write
        commits += step == "pwrite:9"
        assert by_rosbags and by_mcap, f"state {k} ({step}) after {snapshots.states[k - 1][0] if k else '-'}"
    assert grows >= 3 and commits >= 30, (grows, commits)
    assert len(list(BagReader(bag))) == 1200


# --- a SIGKILLed recorder ---------------------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.slow
def test_killed_recorder_bag_opens_in_plain_readers_at_every_moment(node_procs, ros_domain, tmp_path):
    """bag_recorder recording a synthetic skeleton stream, split by size; polled while it runs, then SIGKILLed."""
    bag = tmp_path / "killed"
    rec = node_procs("bag_recorder", output=str(bag), flush_period_s=FLUSH_S, max_bag_size_mb=0.2,
                     topics="['/bubble/skeleton', '/bubble/skeleton/ground_truth']")
    node_procs("skeleton_publisher", source="synthetic", loop=True, wait_for_subscribers_s=0.0)
    assert wait_until(lambda: bag.is_dir(), 60), rec.log()
    polls, previous = 0, 0
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:  # the folder never lacks metadata.yaml and always opens; counts only grow
        assert (bag / METADATA_FILE).is_file()
        by_rosbags, by_mcap = polled_counts(bag)
        assert by_rosbags >= previous and by_mcap >= by_rosbags, (polls, previous, by_rosbags, by_mcap)
        previous = by_rosbags
        polls += 1
        files = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]["files"]
        if len(files) >= 3 and previous > 300 and polls >= 20:
            break
        time.sleep(0.02)
    assert rec.proc.poll() is None, rec.log()
    killed_at_ns = time.time_ns()
    rec.proc.send_signal(signal.SIGKILL)
    rec.proc.wait(10)

    ours = BagReader(bag)
    messages = list(ours)
    assert ours.recovered and not ours.truncated  # never closed, but nothing torn
    by_rosbags, by_mcap = plain_counts(bag)
    meta = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f"killed_{k}.mcap" for k in range(len(meta["relative_file_paths"]))]
    assert len(meta["relative_file_paths"]) >= 3, "split by max_bag_size_mb"
    assert by_mcap == len(messages) >= by_rosbags == meta["message_count"] > 300
    # all but the last flush period: the newest message is at most a flush (and a flush's lateness) old
    newest = max(m.stamp_ns for m in messages)
    assert killed_at_ns - newest <= 3 * FLUSH_S * 1e9, f"lost {(killed_at_ns - newest) / 1e9:.2f} s"
    stamps = [m.stamp_ns for m in messages]
    assert stamps == sorted(stamps)  # log times in order across the split files


# --- splitting ------------------------------------------------------------------------------------

def test_split_by_size_lists_every_file_and_each_closes_with_a_summary(tmp_path):
    bag = tmp_path / "sized"
    with BagWriter(bag, background_flush=False, split=Split(max_bytes=40_000)) as writer:
        for i in range(3000):
            writer.write("/tick", 1_000 + i, tick(i))
            if i % 100 == 99:
                writer.flush()
    meta = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    names = meta["relative_file_paths"]
    assert names == [f"sized_{k}.mcap" for k in range(len(names))] and len(names) >= 4
    assert sorted(p.name for p in bag.glob("*.mcap")) == sorted(names)
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"] == 3000
    for name in names[:-1]:  # by size, a chunk at most over
        assert (bag / name).stat().st_size < 40_000 + 20_000
    for name in names:
        with (bag / name).open("rb") as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None and summary.statistics.message_count > 0
    assert plain_counts(bag) == (3000, 3000)
    frames = [int(o.frame_id[:8]) for *_, o in BagReader(bag).decoded()]
    assert frames == list(range(3000))


def test_split_by_duration_and_on_a_clock_step_back(tmp_path):
    bag = tmp_path / "timed"
    second = 1_000_000_000
    stamps = [k * second // 10 for k in range(60)]  # 6 s at 10 Hz
    stamps += [stamps[-1] - second // 2]  # a small step back: clamped, same file
    stamps += [stamps[-1] - 5 * second + k for k in range(3)]  # a long step back: a new file
    with BagWriter(bag, background_flush=False, split=Split(max_duration_ns=2 * second),
                   ordered_log_time=True) as writer:
        for i, stamp in enumerate(stamps):
            writer.write("/tick", stamp, tick(i))
    meta = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    counts = [f["message_count"] for f in meta["files"]]
    assert counts == [20, 20, 21, 3], counts
    assert all(f["duration"]["nanoseconds"] < 2 * second for f in meta["files"])
    assert writer.clamped_stamps == 1
    assert plain_counts(bag) == (len(stamps), len(stamps))


# --- torn bags are reported as torn by every tool ----------------------------------------------------

def _closed_bag(path: Path, count: int = 200) -> Path:
    with BagWriter(path, background_flush=False) as writer:
        for i in range(count):
            writer.write("/tick", 1_000 + i, tick(i))
            if i % 50 == 49:
                writer.flush()
    return path


def _torn_copy(source: Path, target: Path, keep: float) -> Path:
    """A bag folder with no metadata.yaml whose only file is the source's cut at `keep` of its length."""
    data = (source / f"{source.name}_0.mcap").read_bytes()
    target.mkdir()
    (target / f"{target.name}_0.mcap").write_bytes(data[:int(len(data) * keep)])
    return target


def _first_chunk_middle(bag: Path) -> float:
    data = (bag / f"{bag.name}_0.mcap").read_bytes()
    with (bag / f"{bag.name}_0.mcap").open("rb") as stream:
        first = make_reader(stream).get_summary().chunk_indexes[0]
    return (first.chunk_start_offset + first.chunk_length / 2) / len(data)


def test_bag_reader_reports_a_torn_bag_and_raises_when_nothing_is_left(tmp_path):
    whole = _closed_bag(tmp_path / "whole")
    partial = _torn_copy(whole, tmp_path / "partial", 0.6)
    reader = BagReader(partial)
    got = list(reader)
    assert 0 < len(got) < 200 and reader.truncated and reader.recovered
    assert reader.truncation() == f"truncated: {len(got)} messages recovered, {reader.truncated_bytes} bytes unreadable"
    assert reader.truncated_bytes > 0 and reader.counters[Skip.TRUNCATED_TAIL.value] == 1

    nothing = _torn_copy(whole, tmp_path / "nothing", _first_chunk_middle(whole))
    with pytest.raises(BagError, match=r"truncated: 0 messages recovered, \d+ bytes unreadable"):
        list(BagReader(nothing))
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "empty_0.mcap").write_bytes(b"")  # killed before its first byte
    with pytest.raises(BagError, match="truncated: 0 messages recovered, 0 bytes unreadable"):
        list(BagReader(empty))


def _run(exe: str, *args: str, domain: int, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.run([str(BIN / exe), *args], capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)


@pytest.mark.ros
def test_tools_exit_nonzero_on_a_torn_bag_with_nothing_recovered(tmp_path, ros_domain):
    whole = _closed_bag(tmp_path / "whole")
    nothing = _torn_copy(whole, tmp_path / "nothing", _first_chunk_middle(whole))
    expected = "truncated: 0 messages recovered"
    player = _run("bag_player", "--ros-args", "-p", f"bag:={nothing}", domain=ros_domain)
    assert player.returncode == 2 and expected in player.stderr, player.stderr + player.stdout
    replay = _run("bubble_replay", str(nothing), "-o", str(tmp_path / "out"), "--no-progress", domain=ros_domain)
    assert replay.returncode == 2 and expected in replay.stderr, replay.stderr + replay.stdout
    skeletons = _run("skeleton_publisher", "--ros-args", "-p", "source:=bag", "-p", f"bag_path:={nothing}",
                     domain=ros_domain)
    assert skeletons.returncode == 2 and expected in skeletons.stderr, skeletons.stderr + skeletons.stdout

    from bubble_ros.viz.from_bag import main_render, main_rrd

    assert main_render([str(nothing), str(tmp_path / "frames")]) == 2
    assert main_rrd([str(nothing), "--rrd", str(tmp_path / "x.rrd")]) == 2


@pytest.mark.ros
def test_bag_player_warns_and_plays_what_a_torn_bag_holds(tmp_path, ros_domain):
    partial = _torn_copy(_closed_bag(tmp_path / "whole"), tmp_path / "partial", 0.6)
    recovered = len(list(BagReader(partial)))
    player = _run("bag_player", "--ros-args", "-p", f"bag:={partial}", "-p", "pacing:=recorded",
                  "-p", "rate:=1000.0", "-p", "wait_for_subscribers_s:=0.0", domain=ros_domain)
    out = player.stdout + player.stderr
    assert player.returncode == 0, out
    assert f"truncated: {recovered} messages recovered" in out and f"{recovered} messages published" in out, out


# --- the recorder's health --------------------------------------------------------------------------

class _FakeSubscription:
    def __init__(self, publishers: int) -> None:
        self.publishers = publishers

    def get_publisher_count(self) -> int:
        return self.publishers


@pytest.mark.ros
def test_recorder_diagnostics_say_stalled_and_write_errors(ros_domain, tmp_path, monkeypatch):
    import rclpy
    from rclpy.parameter import Parameter

    from bubble_ros.io import messages as conv
    from bubble_ros.nodes.bag_recorder import BagRecorderNode
    from bubble_ros.nodes.health import Level

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = BagRecorderNode(context=context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "rec")),
        Parameter("topics", value=["/x"]),
        Parameter("stall_warn_s", value=2.0)])
    reports: list = []
    node.diag_pub.publish = reports.append
    try:
        node.writer.add_topic("/x", "std_msgs/msg/Header")
        node._subscribed["/x"] = _FakeSubscription(publishers=1)
        data = bytes(default_typestore().serialize_cdr(tick(1), "std_msgs/msg/Header"))
        for _ in range(5):
            node.on_message("/x", data)
        node.on_health()
        node._last_data_s -= 10.0  # ten seconds without a message
        node.on_health()

        def disk_full(*_args):
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(mcap_live.os, "pwrite", disk_full)
        node.on_message("/x", data)
        with pytest.raises(BagError):
            node.writer.flush()
        node.on_health()
        monkeypatch.undo()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    statuses = [r.status[0] for r in reports]
    levels = [s.level[0] if isinstance(s.level, bytes) else int(s.level) for s in statuses]
    assert levels == [Level.OK, Level.WARN, Level.ERROR], [
        (lv, s.message) for lv, s in zip(levels, statuses, strict=True)]
    assert "recording stalled" in statuses[1].message and "write errors" in statuses[2].message
    values = conv.diagnostics_values(reports[-1])["bubble_ros/bag_recorder"]
    assert values["file"] == "rec_0.mcap" and float(values["file_mb"]) > 0 and int(values["write_errors"]) >= 1
    assert int(values["messages"]) == 6
    assert len(list(BagReader(tmp_path / "rec"))) >= 5  # what was flushed before the disk filled
