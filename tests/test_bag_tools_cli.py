"""The bag tools, run as their console scripts: a bag lacking what a tool needs gets a hint with the command
to run (exit 1); a missing path or a corrupted bag gets one clear line and exit 2, never a traceback."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from bubble_ros.io.bags import METADATA_FILE, BagWriter, default_typestore
from conftest import BIN, REPO

T = default_typestore().types
SKELETON_BAG = REPO / "bags" / "straight"  # skeletons and ground truth only, as bubble_make_bags writes them


def _run(tool: str, *args: str | Path, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / tool), *map(str, args)], capture_output=True, text=True, timeout=180, cwd=cwd)


def _error_line(proc: subprocess.CompletedProcess, code: int) -> str:
    """The single `error: ...` line of a failed run (asserting there is nothing else, in particular no traceback)."""
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


def _tools(bag: Path, tmp: Path) -> dict[str, tuple]:
    return {"bubble_render_bag": (bag, tmp / "frames", "--no-progress"),
            "bubble_bag_to_rrd": (bag, "--rrd", tmp / "x.rrd", "--no-progress"),
            "bubble_replay": (bag, "-o", tmp / "replayed", "--no-progress")}


def _raw_bag(path: Path, topics: dict[str, str]) -> Path:
    """A closed bag with one message of raw bytes per topic (enough for the tools' checks of what it holds)."""
    with BagWriter(path, background_flush=False) as writer:
        for topic, msgtype in topics.items():
            writer.add_topic(topic, msgtype)
            writer.write(topic, 1_000, b"\x00\x01\x00\x00")
    return path


def test_render_of_a_skeleton_only_bag_says_to_replay_it_first(tmp_path):
    line = _error_line(_run("bubble_render_bag", SKELETON_BAG, tmp_path / "frames", cwd=REPO), 1)
    assert "skeletons only" in line and f"bubble_replay {SKELETON_BAG} -o" in line and "bubble_render_bag" in line
    assert not (tmp_path / "frames").exists()


def test_render_of_meshes_without_topology_names_the_missing_topic(tmp_path):
    bag = _raw_bag(tmp_path / "meshes", {"/bubble/film/mesh": "bubble_ros_msgs/msg/FilmMesh"})
    line = _error_line(_run("bubble_render_bag", bag, tmp_path / "frames", cwd=tmp_path), 1)
    assert "bubble_ros_msgs/msg/FilmTopology" in line


def test_rrd_of_a_bag_without_drawable_topics_says_what_it_draws_and_writes_nothing(tmp_path):
    bag = _raw_bag(tmp_path / "ticks", {"/tick": "std_msgs/msg/Header"})
    line = _error_line(_run("bubble_bag_to_rrd", bag, "--rrd", tmp_path / "x.rrd", cwd=tmp_path), 1)
    assert "/tick (Header)" in line and "skeletons" in line
    assert not (tmp_path / "x.rrd").exists()


def test_replay_of_a_bag_without_skeletons_says_what_it_holds(tmp_path):
    film = _raw_bag(tmp_path / "film", {"/bubble/film/mesh": "bubble_ros_msgs/msg/FilmMesh"})
    line = _error_line(_run("bubble_replay", film, "-o", tmp_path / "out", "--no-progress", cwd=tmp_path), 1)
    assert "holds film already" in line and "bubble_render_bag" in line
    other = _raw_bag(tmp_path / "other", {"/people/0": "bubble_ros_msgs/msg/Skeleton"})
    line = _error_line(_run("bubble_replay", other, "-o", tmp_path / "out", "--no-progress", cwd=tmp_path), 1)
    assert "/people/0" in line and "--topic" in line
    assert not (tmp_path / "out").exists()


def _corrupt_bags(tmp: Path) -> dict[str, tuple[Path, str]]:
    """Name -> (path, what the error line says) for each kind of bad input."""
    garbage = tmp / "garbage.mcap"
    garbage.write_bytes(bytes(range(256)) * 20)
    bad_yaml = tmp / "bad_yaml"
    bad_yaml.mkdir()
    (bad_yaml / METADATA_FILE).write_text("rosbag2_bagfile_information: [\n", encoding="utf-8")
    binary_yaml = tmp / "binary_yaml"
    binary_yaml.mkdir()
    (binary_yaml / METADATA_FILE).write_bytes(b"\x96\xff\x00" * 50)
    wrong_shape = tmp / "wrong_shape"
    wrong_shape.mkdir()
    (wrong_shape / METADATA_FILE).write_text("rosbag2_bagfile_information: 5\n", encoding="utf-8")
    chunk = tmp / "bad_chunk"
    shutil.copytree(SKELETON_BAG, chunk)
    data = bytearray((chunk / "straight_0.mcap").read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(64)  # inside a zstd chunk: the decoder rejects it
    (chunk / "straight_0.mcap").write_bytes(bytes(data))
    return {"missing": (tmp / "no_such_bag", "no bag at"), "garbage": (garbage, "not an MCAP file"),
            "bad_yaml": (bad_yaml, "is not rosbag2 metadata"), "binary_yaml": (binary_yaml, "is not rosbag2 metadata"),
            "wrong_shape": (wrong_shape, "is not rosbag2 metadata"), "bad_chunk": (chunk, "corrupted data")}


@pytest.mark.parametrize("kind", ["missing", "garbage", "bad_yaml", "binary_yaml", "wrong_shape", "bad_chunk"])
def test_every_tool_says_one_line_and_exits_2_on_a_bad_path_or_corrupt_bag(tmp_path, kind):
    path, says = _corrupt_bags(tmp_path)[kind]
    for tool, args in _tools(path, tmp_path).items():
        if kind == "bad_chunk" and tool == "bubble_render_bag":
            continue  # its metadata says skeletons only: render answers with the replay hint before reading
        line = _error_line(_run(tool, *args, cwd=tmp_path), 2)
        assert says in line, (tool, line)
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "replayed").exists()


def test_make_bags_into_an_unusable_folder_says_one_line(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder", encoding="utf-8")
    _error_line(_run("bubble_make_bags", "--out", blocker, cwd=tmp_path), 2)


def test_rrd_conversion_shows_a_progress_bar_on_stderr_unless_told_not_to(tmp_path):
    shown = _run("bubble_bag_to_rrd", SKELETON_BAG, "--rrd", tmp_path / "a.rrd", cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    total = 706  # message_count in bags/straight/metadata.yaml
    assert f"{total}/{total}" in shown.stderr and "msg" in shown.stderr, shown.stderr
    quiet = _run("bubble_bag_to_rrd", SKELETON_BAG, "--rrd", tmp_path / "b.rrd", "--no-progress", cwd=tmp_path)
    assert quiet.returncode == 0 and quiet.stderr.strip() == "", quiet.stderr
    assert (tmp_path / "a.rrd").stat().st_size > 0 and (tmp_path / "b.rrd").stat().st_size > 0
