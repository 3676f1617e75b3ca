"""Bag -> pictures and bag -> .rrd, on a bag written with the bubble_ros message types."""

from __future__ import annotations

import numpy as np

from bubble_ros.io.bags import BagWriter, default_typestore
from bubble_ros.render.demo import sphere_snapshot
from bubble_ros.viz.from_bag import bag_to_rerun, render_bag
from bubble_ros.viz.rerun_logger import RerunLogger, RerunOptions, rrd_component_rows

T = default_typestore().types
FRAME_NS = 20_000_000


def header(stamp: int):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                                    frame_id="world")


def write_film_bag(path, frames: int = 4):
    snap = sphere_snapshot(rings=8, segments=16)
    with BagWriter(path) as writer:
        for frame in range(frames):
            stamp = 10**9 + frame * FRAME_NS
            generation = frame // 2
            if frame % 2 == 0:
                writer.write("/film/topology", stamp, T["bubble_ros_msgs/msg/FilmTopology"](
                    header=header(stamp), topology_generation=generation, vertex_count=len(snap.positions),
                    triangles=snap.triangles.reshape(-1)))
            writer.write("/film/mesh", stamp, T["bubble_ros_msgs/msg/FilmMesh"](
                header=header(stamp), topology_generation=generation,
                positions=(snap.positions * (1 + 0.01 * frame)).reshape(-1), thickness=snap.thickness,
                air_flow=snap.air_flow, film_offsets=snap.film_offsets, film_states=snap.film_states,
                wire=snap.wire.reshape(-1), solution_level=0.9, film_volumes=snap.film_volumes))
            writer.write("/film/droplets", stamp, T["bubble_ros_msgs/msg/Droplets"](
                header=header(stamp), positions=np.zeros(6, np.float32), velocities=np.zeros(6, np.float32),
                radii=np.full(2, 0.01, np.float32)))
            writer.write("/wands", stamp, T["bubble_ros_msgs/msg/WandPair"](
                header=header(stamp), body_id=1, left=wand(frame), right=wand(-frame)))


def wand(k: int):
    point = T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=1.0)
    identity = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = T["geometry_msgs/msg/Pose"](position=point, orientation=identity)
    return T["bubble_ros_msgs/msg/Wand"](pose=pose, velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                         raw_position=point, smoothed_position=point, tracked=True)


def test_render_bag_writes_one_png_per_film_frame(tmp_path):
    write_film_bag(tmp_path / "bag")
    paths = render_bag(tmp_path / "bag", tmp_path / "frames", width=64, height=48, gif_fps=10)
    assert [p.name for p in paths] == [f"frame_{10**9 + k * FRAME_NS:020d}.png" for k in range(4)]
    assert (tmp_path / "frames" / "film.gif").stat().st_size > 0
    assert len(render_bag(tmp_path / "bag", tmp_path / "half", every=2, width=32, height=24)) == 2


def test_bag_to_rerun_logs_film_with_topology_per_generation(tmp_path):
    write_film_bag(tmp_path / "bag")
    rrd = tmp_path / "bag.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=rrd, film_interval_s=0.0))
    counters = bag_to_rerun(tmp_path / "bag", logger)
    logger.close()
    assert counters["mesh_without_topology"] == 0
    assert rrd_component_rows(rrd, "world/film", "vertex_positions") == 4
    assert rrd_component_rows(rrd, "world/film", "triangle_indices") == 2
    assert rrd_component_rows(rrd, "world/wands/left", "positions") == 4
