"""numpy <-> ROS message conversion, the one place that knows both.

Array fields are filled through `array.array(typecode, ndarray.tobytes())` (one memcpy; assigning a
numpy array would iterate in Python) and read back with `np.frombuffer` (zero-copy).
"""
from __future__ import annotations

import array
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, SupportsIndex

import numpy as np
from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, Skeleton, Wand, WandPair
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Vector3

from bubble_ros.core.model import Control
from bubble_ros.io.shapes import (
    ArrayField,
    DropletsMsgLike,
    FilmLike,
    FilmMeshMsgLike,
    FilmTopologyMsgLike,
    SkeletonLike,
    SkeletonMsgLike,
    StampLike,
    XyzLike,
)

if TYPE_CHECKING:  # for the annotations only: msg_to_skeleton imports SkeletonFrame where it builds one
    from bubble_ros.input.skeleton import SkeletonFrame
    from bubble_ros.input.stabilizer import WandEstimate, WandState

NS_PER_S = 1_000_000_000


STAMP_MIN_NS = -(2**31) * NS_PER_S                  # the range builtin_interfaces/Time (int32 sec) can hold
STAMP_MAX_NS = (2**31 - 1) * NS_PER_S + NS_PER_S - 1


def ns_to_stamp(stamp_ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time, saturated to the int32-seconds range (rclpy would
    otherwise wrap a far-future stamp into 1901 when it serialises)."""
    sec, nanosec = divmod(min(max(int(stamp_ns), STAMP_MIN_NS), STAMP_MAX_NS), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: StampLike) -> int:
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


def read_float32(field: ArrayField, columns: int = 1) -> np.ndarray:
    """Zero-copy view of a float32[] field, reshaped to (-1, columns) when columns > 1."""
    data = np.frombuffer(field, dtype=np.float32)
    return data.reshape(-1, columns) if columns > 1 else data


def read_uint32(field: ArrayField, columns: int = 1) -> np.ndarray:
    data = np.frombuffer(field, dtype=np.uint32)
    return data.reshape(-1, columns) if columns > 1 else data


def read_uint8(field: ArrayField | Iterable[SupportsIndex]) -> np.ndarray:
    return np.frombuffer(bytes(field), dtype=np.uint8) if not isinstance(field, (bytes, bytearray)) \
        else np.frombuffer(field, dtype=np.uint8)


# --- skeleton -------------------------------------------------------------------------------------

def skeleton_to_msg(frame: SkeletonLike, frame_id: str) -> Skeleton:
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


def msg_to_skeleton(msg: SkeletonMsgLike, require_finite: bool = False) -> SkeletonFrame:
    """Skeleton message -> SkeletonFrame; raises InputError when the arrays disagree in length, or with
    `require_finite` (a viewer) when a joint position is NaN or inf (the stabilizer judges joints one by one)."""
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
    if require_finite and not np.all(np.isfinite(positions)):
        raise InputError(f"skeleton has {int(np.count_nonzero(~np.isfinite(positions)))} non-finite position value(s)")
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


def _wand_msg(state: WandState) -> Wand:
    wand = Wand()
    wand.pose.position = _point(state.position)
    wand.pose.orientation.w = 1.0
    v = state.velocity
    wand.velocity = Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))
    wand.raw_position = _point(state.raw_position)
    wand.smoothed_position = _point(state.smoothed_position)
    wand.tracked = bool(state.tracked)
    return wand


def wands_to_msg(estimate: WandEstimate, frame_id: str) -> WandPair:
    """WandEstimate -> WandPair message."""
    msg = WandPair()
    msg.header.stamp = ns_to_stamp(estimate.stamp_ns)
    msg.header.frame_id = frame_id
    msg.body_id = int(estimate.body_id)
    msg.left = _wand_msg(estimate.left)
    msg.right = _wand_msg(estimate.right)
    return msg


def _xyz(p: XyzLike) -> np.ndarray:
    return np.array([p.x, p.y, p.z], dtype=np.float64)


def _finite_xyz(p: XyzLike, what: str, dtype: type = np.float64) -> np.ndarray:
    """(x, y, z) of a Point/Vector3 field; InputError naming the field when one is NaN or inf (as `dtype`:
    float32 for a viewer, where 1e300 is inf)."""
    from bubble_ros.input.errors import InputError

    v = _xyz(p)
    with np.errstate(over="ignore"):
        if not np.all(np.isfinite(v.astype(dtype))):
            raise InputError(f"{what} is not finite (as {np.dtype(dtype).name}): {v.tolist()}")
    return v


def msg_to_control(msg: WandPair) -> Control:
    """WandPair message -> the simulator's per-frame Control; InputError for a non-finite pose or velocity
    (finite but absurd values are the simulator's to judge)."""
    return Control(
        left=_finite_xyz(msg.left.pose.position, "left wand position"),
        right=_finite_xyz(msg.right.pose.position, "right wand position"),
        left_velocity=_finite_xyz(msg.left.velocity, "left wand velocity"),
        right_velocity=_finite_xyz(msg.right.velocity, "right wand velocity"),
        left_tracked=bool(msg.left.tracked),
        right_tracked=bool(msg.right.tracked),
    )


# --- film -----------------------------------------------------------------------------------------

def snapshot_to_mesh_msg(snap: FilmLike, stamp_ns: int, frame_id: str) -> FilmMesh:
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


def snapshot_to_topology_msg(snap: FilmLike, stamp_ns: int, frame_id: str) -> FilmTopology:
    msg = FilmTopology()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.topology_generation = int(snap.topology_generation)
    msg.vertex_count = int(len(snap.positions))
    msg.triangles = uint32_field(snap.triangles)
    return msg


def snapshot_to_droplets_msg(snap: FilmLike, stamp_ns: int, frame_id: str) -> Droplets:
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


def diagnostics_figures(msg: DiagnosticArray) -> dict[str, float]:
    """The numeric values of a DiagnosticArray as {status/key: value} (text values are not series)."""
    figures = {}
    for status_name, values in diagnostics_values(msg).items():
        for key, text in values.items():
            try:
                figures[f"{status_name}/{key}"] = float(text)
            except ValueError:
                continue
    return figures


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
    """Both wands of a WandPair for a viewer; InputError when any position or velocity is not a finite float32."""
    def view(w: Wand, side: str) -> WandView:
        f32 = np.float32
        return WandView(_finite_xyz(w.pose.position, f"{side} wand position", f32),
                        _finite_xyz(w.velocity, f"{side} wand velocity", f32),
                        _finite_xyz(w.raw_position, f"{side} raw hand position", f32),
                        _finite_xyz(w.smoothed_position, f"{side} smoothed hand position", f32), bool(w.tracked))
    return view(msg.left, "left"), view(msg.right, "right")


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
_NONE = (_NO_DROPLETS, _NO_DROPLETS, np.zeros(0, np.float32))


def _rows(field: ArrayField, columns: int, what: str) -> np.ndarray:
    """A float32[] field as (-1, columns); ValueError when its length is not a multiple of columns."""
    data = read_float32(field)
    if data.size % columns:
        raise ValueError(f"{what} has {data.size} values, not a multiple of {columns}")
    return data.reshape(-1, columns)


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{what}: {int(np.count_nonzero(~np.isfinite(values)))} non-finite value(s)")
    return values


def _sized(values: np.ndarray, count: int, what: str) -> np.ndarray:
    if len(values) != count:
        raise ValueError(f"{what} has {len(values)} entries, want {count}")
    return values


def msg_to_droplets(droplets: DropletsMsgLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (D,3), velocities (D,3), radii (D,) of a Droplets message; ValueError if they disagree in
    length, are not finite or a radius is negative."""
    positions = _finite(_rows(droplets.positions, 3, "droplet positions"), "droplet positions")
    n = len(positions)
    velocities = _finite(_sized(_rows(droplets.velocities, 3, "droplet velocities"), n, "droplet velocities"),
                         "droplet velocities")
    radii = _finite(_sized(read_float32(droplets.radii), n, "droplet radii"), "droplet radii")
    if np.any(radii < 0.0):
        raise ValueError("droplet radii must be >= 0")
    return positions, velocities, radii


def mesh_msgs_to_view(mesh: FilmMeshMsgLike, topology: FilmTopologyMsgLike,
                      droplets: DropletsMsgLike | None = None) -> MeshView:
    """Join a mesh with its topology (and droplets), checked: ValueError naming the first field whose
    generation, length, index range or finiteness is wrong, so a viewer never indexes out of range or
    draws NaN."""
    if mesh.topology_generation != topology.topology_generation:
        raise ValueError(f"mesh generation {mesh.topology_generation} != topology {topology.topology_generation}")
    positions = _finite(_rows(mesh.positions, 3, "mesh positions"), "mesh positions")
    n = positions.shape[0]
    if n != topology.vertex_count:
        raise ValueError(f"mesh has {n} vertices, topology says {topology.vertex_count}")
    triangles = read_uint32(topology.triangles)
    if triangles.size % 3:
        raise ValueError(f"topology has {triangles.size} triangle indices, not a multiple of 3")
    if triangles.size and int(triangles.max()) >= n:
        raise ValueError(f"triangle index {int(triangles.max())} outside the {n} vertices")
    thickness = _finite(_sized(read_float32(mesh.thickness), n, "thickness"), "thickness")
    air_flow = _finite(_sized(read_float32(mesh.air_flow), n, "air_flow"), "air_flow")
    offsets = read_uint32(mesh.film_offsets)
    if offsets.size and (offsets[0] != 0 or int(offsets[-1]) != n or np.any(np.diff(offsets.astype(np.int64)) < 0)):
        raise ValueError(f"film offsets {offsets[:8].tolist()}... must rise from 0 to the {n} vertices")
    films = max(int(offsets.size) - 1, 0)
    states = _sized(read_uint8(mesh.film_states), films, "film_states")
    volumes = _finite(_sized(read_float32(mesh.film_volumes), films, "film_volumes"), "film_volumes")
    wire = _finite(_rows(mesh.wire, 3, "wire"), "wire")
    solution = float(mesh.solution_level)
    if not math.isfinite(solution):
        raise ValueError(f"solution_level {solution} is not finite")
    # Droplets that do not parse are left out: the film is still shown (they are decoration).
    try:
        drop_positions, drop_velocities, drop_radii = msg_to_droplets(droplets) if droplets is not None else _NONE
    except ValueError:
        drop_positions, drop_velocities, drop_radii = _NONE
    return MeshView(
        positions=positions, thickness=thickness, air_flow=air_flow, triangles=triangles.reshape(-1, 3),
        topology_generation=int(mesh.topology_generation), film_offsets=offsets, film_states=states,
        film_volumes=volumes, wire=wire, solution_level=solution, droplet_positions=drop_positions,
        droplet_velocities=drop_velocities, droplet_radii=drop_radii,
    )
