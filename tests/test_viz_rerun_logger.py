"""Rerun logger: .rrd output read back, triangles once per topology generation, decimation, stamps."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from bubble_ros.render.demo import sphere_snapshot
from bubble_ros.render.errors import RenderError
from bubble_ros.render.thinfilm import ColourMode
from bubble_ros.viz.rerun_logger import (
    BodySample as Body,
    OutputMode,
    RerunLogger,
    RerunOptions,
    WandSample as Wand,
    rrd_component_rows,
)

FRAME_NS = 20_000_000
T0 = 1_700_000_000_000_000_000  # a ROS wall-clock stamp


def film_rows(path, component: str) -> int:
    return rrd_component_rows(path, "world/film", component)


def logged_stamps(path, entity: str) -> list[int]:
    stamps = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.strip("/") == entity:
            stamps.extend(int(v.value) for v in chunk.to_record_batch().column("ros_time"))
    return sorted(stamps)


def test_short_recording_holds_every_stream(tmp_path):
    path = tmp_path / "run.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=path, film_interval_s=0.0, trail_interval_s=0.0))
    snap = sphere_snapshot(rings=10, segments=20)
    names = ("pelvis", "spine_navel", "spine_chest", "neck", "head", "wrist_left")
    for frame in range(5):
        stamp = T0 + frame * FRAME_NS
        hand = np.array([0.1 * frame, 0.0, 1.0], np.float32)
        logger.log_skeleton(Body(stamp, 7, names, np.random.default_rng(frame).normal(size=(6, 3)).astype(np.float32),
                                 np.ones(6, np.float32), np.array([2, 2, 1, 0, 2, 2], np.uint8)))
        logger.log_wands(stamp, Wand(hand, hand + 0.01, hand), Wand(-hand, -hand, -hand, tracked=False))
        logger.log_snapshot(stamp, snap)
        logger.log_diagnostics(stamp, {"timing/surface_tension_s": 0.001 * frame, "particles": 100.0})
    assert logger.close()
    assert path.stat().st_size > 10_000
    entities = {chunk.entity_path.strip("/") for chunk in RrdReader(str(path)).stream()}
    for expected in ("world/film", "world/wire", "world/droplets", "world/wands/left", "world/wands/right",
                     "world/camera/skeleton/tracked/body_7/joints", "world/camera/skeleton/tracked/body_7/bones",
                     "world/trajectories/left/raw", "world/trajectories/right/smoothed",
                     "diagnostics/timing/surface_tension_s", "diagnostics/particles",
                     "diagnostics/film/solution_level"):
        assert expected in entities, expected
    # one timeline, from the message stamps
    assert logged_stamps(path, "world/film") == [T0 + k * FRAME_NS for k in range(5)]
    assert rrd_component_rows(path, "world/trajectories/left/raw", "strips") == 5
    assert rrd_component_rows(path, "world/camera/skeleton/tracked/body_7/joints", "positions") == 5
    assert rrd_component_rows(path, "world/camera/skeleton/tracked/body_7/joints", "labels") == 1  # names once


def test_triangles_only_when_topology_generation_changes(tmp_path):
    path = tmp_path / "film.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=path, film_interval_s=0.0))
    snap = sphere_snapshot(rings=8, segments=16)
    generations = [0, 0, 0, 1, 1, 2, 2, 2, 2, 5]
    for frame, generation in enumerate(generations):
        snap.topology_generation = generation
        assert logger.log_film(T0 + frame * FRAME_NS, snap)
    logger.close()
    assert film_rows(path, "triangle_indices") == len(set(generations)) == logger.counters["film_topology"]
    assert film_rows(path, "vertex_positions") == len(generations)
    assert film_rows(path, "vertex_colors") == len(generations)


def test_decimation_bounds_film_frames_but_never_loses_a_topology(tmp_path):
    path = tmp_path / "dec.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=path, film_interval_s=0.1))  # 50 Hz in, at most 10 Hz out
    snap = sphere_snapshot(rings=6, segments=8)
    logged = []
    for frame in range(50):
        snap.topology_generation = 0 if frame < 7 else 1  # changes on a frame that decimation drops
        logged.append(logger.log_film(T0 + frame * FRAME_NS, snap))
    logger.close()
    assert sum(logged) == 10 and logger.counters["film_decimated"] == 40
    assert logged[:6] == [True, False, False, False, False, True]
    assert film_rows(path, "vertex_positions") == 10
    assert film_rows(path, "triangle_indices") == 2  # generation 1 arrives with the next logged frame
    every_third = RerunLogger(RerunOptions(rrd_path=tmp_path / "n.rrd", film_every_n=3, film_interval_s=0.0))
    assert [every_third.log_film(T0 + k * FRAME_NS, snap) for k in range(7)] == [True, False, False, True, False,
                                                                                  False, True]
    every_third.close()


def test_colour_modes_give_different_vertex_colours(tmp_path):
    snap = sphere_snapshot(rings=6, segments=8)
    colours = {}
    for mode in ColourMode:
        logger = RerunLogger(RerunOptions(rrd_path=tmp_path / f"{mode.value}.rrd", colour_mode=mode,
                                          view_point=(0.0, -3.0, 1.5)))
        colours[mode] = logger._film_colours(snap.positions, snap)
        logger.close()
    assert colours[ColourMode.INTERFERENCE][:, 3].max() < 255  # translucent film
    assert (colours[ColourMode.THICKNESS][:, 3] == 255).all()
    assert not np.array_equal(colours[ColourMode.THICKNESS], colours[ColourMode.AIR_FLOW])


def test_bad_input_is_an_error_or_a_count(tmp_path):
    with pytest.raises(RenderError, match="rrd_path"):
        RerunLogger(RerunOptions(output=OutputMode.SAVE))
    with pytest.raises(RenderError, match="film_every_n"):
        RerunLogger(RerunOptions(rrd_path=tmp_path / "x.rrd", film_every_n=0))
    logger = RerunLogger(RerunOptions(rrd_path=tmp_path / "y.rrd"))
    logger.log_diagnostics(T0, {"ok": 1.0, "bad": float("nan")})
    assert logger.counters["diagnostic_not_finite"] == 1 and logger.counters["logged:diagnostics/bad"] == 0
    snap = sphere_snapshot(rings=6, segments=8)
    snap.triangles = snap.triangles + 10_000
    with pytest.raises(RenderError, match="outside"):
        logger.log_film(T0, snap)
    with pytest.raises(RenderError, match="radii"):
        logger.log_droplets(T0, np.zeros((3, 3)), np.zeros(2))
    with pytest.raises(RenderError, match="names"):
        logger.log_skeleton(Body(T0, 1, ("a",), np.zeros((2, 3), np.float32), np.ones(2), np.zeros(2, np.uint8)))
    logger.close()
