"""numpy <-> message conversion: the array.array fast path, zero-copy reads, round trips."""
from __future__ import annotations

import array
from types import SimpleNamespace

import numpy as np

import bubble_ros.io.messages as conv


class NoIter(np.ndarray):
    """An array that fails if anything iterates it element by element (the slow rclpy path)."""

    def __iter__(self):
        raise AssertionError("per-element copy of an array into a message field")


def _noiter(a) -> NoIter:
    return np.asarray(a).view(NoIter)


def _snapshot(n: int = 30000):
    rng = np.random.default_rng(0)
    return SimpleNamespace(
        positions=_noiter(rng.normal(size=(n, 3)).astype(np.float32)),
        thickness=_noiter(np.full(n, 1e-6, np.float32)),
        air_flow=_noiter(np.zeros(n, np.float32)),
        triangles=_noiter(rng.integers(0, n, size=(2 * n, 3)).astype(np.uint32)),
        topology_generation=3,
        film_offsets=_noiter(np.array([0, n], np.uint32)),
        film_states=_noiter(np.array([0], np.uint8)),
        film_volumes=_noiter(np.array([0.0], np.float32)),
        wire=_noiter(np.zeros((16, 3), np.float32)),
        solution_level=0.75,
        droplet_positions=_noiter(np.zeros((4, 3), np.float32)),
        droplet_velocities=_noiter(np.zeros((4, 3), np.float32)),
        droplet_radii=_noiter(np.full(4, 1e-3, np.float32)),
    )


def test_mesh_fields_use_the_bulk_copy_path():
    snap = _snapshot()
    mesh = conv.snapshot_to_mesh_msg(snap, 1_500_000_000, "world")
    topo = conv.snapshot_to_topology_msg(snap, 1_500_000_000, "world")
    drops = conv.snapshot_to_droplets_msg(snap, 1_500_000_000, "world")
    assert isinstance(mesh.positions, array.array) and mesh.positions.typecode == "f"
    assert isinstance(topo.triangles, array.array) and topo.triangles.typecode == "I"
    # exact: the messages copy the float32/uint32 buffers byte for byte
    np.testing.assert_array_equal(conv.read_float32(mesh.positions, 3), np.asarray(snap.positions))
    np.testing.assert_array_equal(conv.read_uint32(topo.triangles, 3), np.asarray(snap.triangles))
    np.testing.assert_array_equal(conv.read_float32(drops.radii), np.asarray(snap.droplet_radii))
    assert mesh.header.stamp.sec == 1 and mesh.header.stamp.nanosec == 500_000_000
    assert topo.vertex_count == 30000 and mesh.topology_generation == 3


def test_reads_are_zero_copy_views():
    snap = _snapshot(100)
    mesh = conv.snapshot_to_mesh_msg(snap, 0, "world")
    view = conv.read_float32(mesh.positions, 3)
    assert not view.flags.owndata
    assert view.shape == (100, 3)


def test_serialized_mesh_round_trip():
    from bubble_ros_msgs.msg import FilmMesh
    from rclpy.serialization import deserialize_message, serialize_message

    snap = _snapshot(500)
    raw = serialize_message(conv.snapshot_to_mesh_msg(snap, 42, "world"))
    back = deserialize_message(raw, FilmMesh)
    np.testing.assert_array_equal(conv.read_float32(back.positions, 3), np.asarray(snap.positions))   # bytes
    assert conv.stamp_to_ns(back.header.stamp) == 42


def test_stamp_conversion_round_trips():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_734_000_000_123_456_789):
        assert conv.stamp_to_ns(conv.ns_to_stamp(ns)) == ns


def test_diagnostics_carry_values():
    msg = conv.diagnostics_msg(5, "bubble_ros/simulator", {"particles": 10, "time_surface_tension_s": 0.00125})
    values = conv.diagnostics_values(msg)["bubble_ros/simulator"]
    assert values == {"particles": "10", "time_surface_tension_s": "0.00125"}
