"""The visualiser's memory stays flat over thousands of frames; its recordings rotate and never overwrite;
its health on /diagnostics. RSS from /proc/self/status; bounds are per 1,000 frames, never per second."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from bubble_ros.viz.memory_bench import SyntheticFeed, measure
from bubble_ros.viz.rerun_logger import RerunLogger, RerunOptions, RrdNaming, rrd_component_rows
from bubble_ros.viz.rrd_files import Rotation, SessionFiles, session_files

# Before the fix (footer manifest kept in memory, 0.2 s batches) this feed grew ~10 MB per 1,000 frames.
GROWTH_MB_PER_1000 = 1.5


def _visualizer_options(rrd: Path) -> RerunOptions:
    """RerunOptions as the visualizer node builds them from its parameter defaults."""
    from bubble_ros.nodes.visualizer import PARAMS

    p = {param.name: param.default for param in PARAMS}
    return RerunOptions(rrd_path=rrd, naming=RrdNaming(p["rrd_naming"]), write_footer=p["rrd_footer"],
                        flush_tick_s=p["flush_tick_s"], film_interval_s=p["film_interval_s"],
                        rotation=Rotation(p["rotate_mb"], p["rotate_s"], p["keep_files"]))


def test_rerun_logger_rss_is_flat_over_thousands_of_frames(tmp_path):
    options = _visualizer_options(tmp_path / "mem.rrd")
    tick_every = round(30 * options.flush_tick_s)  # the batcher ticks a live 30 Hz node sees
    run = measure(options, frames=3000, tick_every=tick_every, samples=24,
                  feed=SyntheticFeed(seed=3, rings=20, segments=40))
    growth = run.quarter_growth_per_1000()
    assert growth < GROWTH_MB_PER_1000, f"{growth:.2f} MB per 1,000 frames; samples {run.samples}"
    files = session_files(tmp_path / "mem.rrd")
    assert files and sum(f.stat().st_size for f in files) > 100_000


def _feed_until_rotations(logger: RerunLogger, rotations: int, max_frames: int = 20000) -> int:
    feed = SyntheticFeed(seed=1, rings=8, segments=16)
    frame = 0
    while logger.counters["rotations"] < rotations and frame < max_frames:
        feed.frame(logger, frame)
        frame += 1
        if frame % 5 == 0:
            logger.flush()  # the file grows on disk, which is what rotate_mb looks at
    return frame


def _fingerprints(paths: list[Path]) -> dict[Path, tuple[int, str]]:
    return {p: (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest()) for p in paths}


def test_rotation_keeps_the_last_files_each_one_complete(tmp_path):
    base = tmp_path / "rec" / "bubble.rrd"
    options = RerunOptions(rrd_path=base, naming=RrdNaming.SESSION, write_footer=False, film_interval_s=0.0,
                           rotation=Rotation(rotate_mb=0.3, keep_files=3, size_check_s=0.0))  # > the blueprint
    logger = RerunLogger(options)
    frames = _feed_until_rotations(logger, 5)
    logger.close()
    assert logger.counters["rotations"] == 5, frames
    files = session_files(base)
    assert len(files) == 3 and logger.files.removed == 3
    assert [int(f.stem.rsplit("_", 1)[1]) for f in files] == [3, 4, 5]
    assert base.is_symlink() and base.resolve() == files[-1].resolve()
    for file in files[:-1]:  # each file stands alone: triangles and joint labels again after a rotation
        assert rrd_component_rows(file, "world/film", "triangle_indices") >= 1, file
        assert rrd_component_rows(file, "world/camera/skeleton/tracked/body_1/joints", "labels") >= 1, file


def test_a_restart_never_overwrites_a_recording(tmp_path):
    base = tmp_path / "rec" / "bubble.rrd"
    options = RerunOptions(rrd_path=base, naming=RrdNaming.SESSION, write_footer=False, film_interval_s=0.0,
                           rotation=Rotation(rotate_mb=0.3, size_check_s=0.0))
    first = RerunLogger(options)
    _feed_until_rotations(first, 2)
    first.close()
    before = _fingerprints(session_files(base))
    assert len(before) == 3
    for _ in range(2):  # two restarts, each logging a little
        again = RerunLogger(options)
        _feed_until_rotations(again, 1)
        again.close()
    after = _fingerprints(session_files(base))
    assert len(after) == 3 + 2 * 2
    assert {p: after[p] for p in before} == before, "an earlier recording changed"
    assert base.resolve() == max(after).resolve()
    (tmp_path / "rec" / "plain.rrd").write_bytes(b"not ours")  # a regular file at rrd_path is never replaced
    keeper = RerunLogger(RerunOptions(rrd_path=tmp_path / "rec" / "plain.rrd", naming=RrdNaming.SESSION))
    keeper.close()
    assert (tmp_path / "rec" / "plain.rrd").read_bytes() == b"not ours" and keeper.counters["latest_link_failed"] == 1


def test_rotation_by_duration_counts_clock_seconds(tmp_path):
    now = [100.0]
    files = SessionFiles(tmp_path / "a.rrd", Rotation(rotate_s=60.0), clock=lambda: now[0])
    first = files.open_next()
    assert not files.due()
    now[0] += 59.9
    assert not files.due()
    now[0] += 0.2
    assert files.due()
    second = files.open_next()
    assert second != first and not files.due() and first.exists() and second.exists()


def test_input_cannot_grow_the_entity_paths(tmp_path):
    """Thousands of body ids and diagnostics names (fuzz, a day of visitors) stay bounded."""
    import numpy as np

    from bubble_ros.viz.rerun_logger import MAX_BODIES, MAX_COUNTED_ENTITIES, MAX_DIAGNOSTIC_SERIES, BodySample

    logger = RerunLogger(RerunOptions(rrd_path=tmp_path / "ids.rrd"))
    names = ("pelvis", "spine_navel")
    for k in range(3000):
        stamp = k * 400_000_000  # each body is seen for 1.2 s, then leaves
        logger.log_skeleton(BodySample(stamp, k // 3, names, np.zeros((2, 3), np.float32), np.ones(2, np.float32),
                                       np.full(2, 2, np.uint8)))
        logger.log_diagnostics(stamp, {f"node_{k}/x": 1.0})
    logger.close()
    assert len(logger._bodies) <= MAX_BODIES and len(logger._joint_names) <= MAX_BODIES
    assert logger.counters["bodies_cleared"] >= 900  # each visitor who left is cleared from the view
    assert len(logger._series) == MAX_DIAGNOSTIC_SERIES and logger.counters["diagnostic_series_over_limit"] > 0
    assert len(logger.counters) <= MAX_COUNTED_ENTITIES + 16


@pytest.mark.ros
def test_visualizer_restarts_into_new_files_and_reports_its_health(ros_domain, tmp_path):
    import rclpy
    from bubble_ros_msgs.msg import Skeleton
    from rclpy.parameter import Parameter

    from bubble_ros.io import messages as conv
    from bubble_ros.nodes.health import Level
    from bubble_ros.nodes.visualizer import VisualizerNode

    rrd = tmp_path / "out" / "bubble.rrd"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    reports: list = []
    try:
        for start in range(2):
            node = VisualizerNode(context=context, parameter_overrides=[
                Parameter("rrd_path", value=str(rrd)), Parameter("no_mesh_warn_s", value=5.0)])
            node.diag_pub.publish = reports.append
            if start == 0:
                node.on_health()  # just started: OK
                node.on_skeleton(Skeleton(joint_names=["head"]))  # arrays disagree: rejected
                node.on_health()
                node._last_mesh_s -= 60.0  # a minute without a mesh
                node.on_health()
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    files = session_files(rrd)
    assert len(files) == 2 and rrd.resolve() == files[-1].resolve()
    statuses = [r.status[0] for r in reports]
    levels = [s.level[0] for s in statuses]
    assert levels == [Level.OK, Level.WARN, Level.ERROR], [
        (lv, s.message) for lv, s in zip(levels, statuses, strict=True)]
    assert "1 messages rejected" in statuses[1].message and "no film mesh shown" in statuses[2].message
    values = conv.diagnostics_values(reports[-1])["bubble_ros/visualizer"]
    assert values["rrd_file"] == str(files[0]) and int(values["rejected"]) == 1


def test_serve_mode_hosts_a_bounded_server_for_viewers(tmp_path):
    """output=serve: viewers connect to the node (none here); nothing is written, nothing blocks."""
    import socket

    from bubble_ros.viz.rerun_logger import OutputMode

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    logger = RerunLogger(RerunOptions(output=OutputMode.SERVE, url=f"rerun+http://127.0.0.1:{port}/proxy",
                                      server_memory_limit="8MB", film_interval_s=0.0))
    feed = SyntheticFeed(seed=2, rings=8, segments=16)
    for frame in range(300):
        feed.frame(logger, frame)
    assert logger.rrd_file is None and logger.counters["film_logged"] == 300
    logger.close()
    assert not list(tmp_path.iterdir())
