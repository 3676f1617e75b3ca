"""numpy <-> ROS message conversion, the one place that knows both.

Array fields are filled through `array.array(typecode, ndarray.tobytes())` (one memcpy; assigning a
numpy array would iterate in Python) and read back with `np.frombuffer` (zero-copy).
"""
from __future__ import annotations

import array
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Vector3

from bubble_ros.core.model import Control
from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, Skeleton, Wand, WandPair

NS_PER_S = 1_000_000_000


def ns_to_stamp(stamp_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def float32_field(values: np.ndarray) -> array.array:
    """A float32[] message field from any array (copied once, flattened)."""
    return array.array("f", np.ascontiguousarray(values, dtype=np.float32).tobytes())


def uint32_field(values: np.ndarray) -> array.array:
    """A uint32[] message field from any integer array."""
    return array.array("I", np.ascontiguousarray(values, dtype=np.uint32).tobytes())


def uint8_field(values: np.ndarray) -> bytes:
    """A uint8[] message field (rclpy stores uint8[] as bytes)."""
    return np.ascontiguousarray(values, dtype=np.uint8).tobytes()


def read_float32(field: object, columns: int = 1) -> np.ndarray:
    """Zero-copy view of a float32[] field, reshaped to (-1, columns) when columns > 1."""
    data = np.frombuffer(field, dtype=np.float32)
    return data.reshape(-1, columns) if columns > 1 else data


def read_uint32(field: object, columns: int = 1) -> np.ndarray:
    data = np.frombuffer(field, dtype=np.uint32)
    return data.reshape(-1, columns) if columns > 1 else data


def read_uint8(field: object) -> np.ndarray:
    return np.frombuffer(bytes(field), dtype=np.uint8) if not isinstance(field, (bytes, bytearray)) \
        else np.frombuffer(field, dtype=np.uint8)


# --- skeleton -------------------------------------------------------------------------------------

def skeleton_to_msg(frame, frame_id: str) -> Skeleton:
    """SkeletonFrame -> Skeleton message."""
    msg = Skeleton()
    msg.header.stamp = ns_to_stamp(frame.stamp_ns)
    msg.header.frame_id = frame_id
    msg.body_id = int(frame.body_id)
    msg.joint_names = list(frame.joint_names)
    msg.positions = float32_field(frame.positions)
    msg.confidence = float32_field(frame.confidence)
    msg.tracking_state = uint8_field(frame.tracking_state)
    return msg


def msg_to_skeleton(msg: Skeleton):
    """Skeleton message -> SkeletonFrame; raises InputError when the arrays disagree in length."""
    from bubble_ros.input.errors import InputError
    from bubble_ros.input.skeleton import SkeletonFrame

    names = tuple(msg.joint_names)
    positions = read_float32(msg.positions)
    confidence = read_float32(msg.confidence)
    tracking = read_uint8(msg.tracking_state)
    n = len(names)
    if positions.size != 3 * n or confidence.size != n or tracking.size != n:
        raise InputError(
            f"skeleton arrays disagree: {n} joint names, {positions.size} position values (want {3 * n}), "
            f"{confidence.size} confidences, {tracking.size} tracking states"
        )
    return SkeletonFrame(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        body_id=int(msg.body_id),
        joint_names=names,
        positions=positions.reshape(n, 3).copy(),
        confidence=confidence.copy(),
        tracking_state=tracking.copy(),
    )


# --- wands ----------------------------------------------------------------------------------------

def _point(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _wand_msg(state) -> Wand:
    wand = Wand()
    wand.pose.position = _point(state.position)
    wand.pose.orientation.w = 1.0
    v = state.velocity
    wand.velocity = Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))
    wand.raw_position = _point(state.raw_position)
    wand.smoothed_position = _point(state.smoothed_position)
    wand.tracked = bool(state.tracked)
    return wand


def wands_to_msg(estimate, frame_id: str) -> WandPair:
    """WandEstimate -> WandPair message."""
    msg = WandPair()
    msg.header.stamp = ns_to_stamp(estimate.stamp_ns)
    msg.header.frame_id = frame_id
    msg.body_id = int(estimate.body_id)
    msg.left = _wand_msg(estimate.left)
    msg.right = _wand_msg(estimate.right)
    return msg


def _xyz(p) -> np.ndarray:
    return np.array([p.x, p.y, p.z], dtype=np.float64)


def msg_to_control(msg: WandPair) -> Control:
    """WandPair message -> the simulator's per-frame Control."""
    return Control(
        left=_xyz(msg.left.pose.position),
        right=_xyz(msg.right.pose.position),
        left_velocity=_xyz(msg.left.velocity),
        right_velocity=_xyz(msg.right.velocity),
        left_tracked=bool(msg.left.tracked),
        right_tracked=bool(msg.right.tracked),
    )


# --- film -----------------------------------------------------------------------------------------

def snapshot_to_mesh_msg(snap, stamp_ns: int, frame_id: str) -> FilmMesh:
    """FilmSnapshot -> FilmMesh (per-frame vertex data; triangles go on the topology topic)."""
    msg = FilmMesh()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.topology_generation = int(snap.topology_generation)
    msg.positions = float32_field(snap.positions)
    msg.thickness = float32_field(snap.thickness)
    msg.air_flow = float32_field(snap.air_flow)
    msg.film_offsets = uint32_field(snap.film_offsets)
    msg.film_states = uint8_field(snap.film_states)
    msg.wire = float32_field(snap.wire)
    msg.solution_level = float(snap.solution_level)
    msg.film_volumes = float32_field(snap.film_volumes)
    return msg


def snapshot_to_topology_msg(snap, stamp_ns: int, frame_id: str) -> FilmTopology:
    msg = FilmTopology()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.topology_generation = int(snap.topology_generation)
    msg.vertex_count = int(len(snap.positions))
    msg.triangles = uint32_field(snap.triangles)
    return msg


def snapshot_to_droplets_msg(snap, stamp_ns: int, frame_id: str) -> Droplets:
    msg = Droplets()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.positions = float32_field(snap.droplet_positions)
    msg.velocities = float32_field(snap.droplet_velocities)
    msg.radii = float32_field(snap.droplet_radii)
    return msg


def diagnostics_msg(stamp_ns: int, name: str, values: Mapping[str, float | int | str],
                    level: int = 0, message: str = "") -> DiagnosticArray:
    """One DiagnosticStatus named `name` carrying key/value figures (timings, counters)."""
    arr = DiagnosticArray()
    arr.header.stamp = ns_to_stamp(stamp_ns)
    status = DiagnosticStatus()
    status.level = bytes([level])
    status.name = name
    status.hardware_id = "bubble_ros"
    status.message = message
    status.values = [KeyValue(key=str(k), value=f"{v:.6g}" if isinstance(v, float) else str(v))
                     for k, v in values.items()]
    arr.status = [status]
    return arr


def diagnostics_values(msg: DiagnosticArray) -> dict[str, dict[str, str]]:
    """DiagnosticArray -> {status name: {key: value}}."""
    return {s.name: {kv.key: kv.value for kv in s.values} for s in msg.status}


# --- receive side (visualiser) ---------------------------------------------------------------------

@dataclass(frozen=True)
class WandView:
    """One wand as read from a WandPair message (the shape RerunLogger.log_wands takes)."""

    position: np.ndarray
    velocity: np.ndarray
    raw_position: np.ndarray
    smoothed_position: np.ndarray
    tracked: bool


def msg_to_wand_views(msg: WandPair) -> tuple[WandView, WandView]:
    def view(w: Wand) -> WandView:
        v = w.velocity
        return WandView(_xyz(w.pose.position), np.array([v.x, v.y, v.z]), _xyz(w.raw_position),
                        _xyz(w.smoothed_position), bool(w.tracked))
    return view(msg.left), view(msg.right)


@dataclass(frozen=True)
class MeshView:
    """A FilmMesh plus the triangles of its topology generation, as zero-copy views (FilmSnapshot shape)."""

    positions: np.ndarray
    thickness: np.ndarray
    air_flow: np.ndarray
    triangles: np.ndarray
    topology_generation: int
    film_offsets: np.ndarray
    film_states: np.ndarray
    film_volumes: np.ndarray
    wire: np.ndarray
    solution_level: float
    droplet_positions: np.ndarray
    droplet_velocities: np.ndarray
    droplet_radii: np.ndarray


_NO_DROPLETS = np.zeros((0, 3), np.float32)


def mesh_msgs_to_view(mesh: FilmMesh, topology: FilmTopology, droplets: Droplets | None = None) -> MeshView:
    """Join a mesh with its topology; raises ValueError if the generations or sizes disagree."""
    if mesh.topology_generation != topology.topology_generation:
        raise ValueError(f"mesh generation {mesh.topology_generation} != topology {topology.topology_generation}")
    positions = read_float32(mesh.positions, 3)
    if positions.shape[0] != topology.vertex_count:
        raise ValueError(f"mesh has {positions.shape[0]} vertices, topology says {topology.vertex_count}")
    return MeshView(
        positions=positions, thickness=read_float32(mesh.thickness), air_flow=read_float32(mesh.air_flow),
        triangles=read_uint32(topology.triangles, 3), topology_generation=int(mesh.topology_generation),
        film_offsets=read_uint32(mesh.film_offsets), film_states=read_uint8(mesh.film_states),
        film_volumes=read_float32(mesh.film_volumes), wire=read_float32(mesh.wire, 3),
        solution_level=float(mesh.solution_level),
        droplet_positions=read_float32(droplets.positions, 3) if droplets else _NO_DROPLETS,
        droplet_velocities=read_float32(droplets.velocities, 3) if droplets else _NO_DROPLETS,
        droplet_radii=read_float32(droplets.radii) if droplets else np.zeros(0, np.float32),
    )
