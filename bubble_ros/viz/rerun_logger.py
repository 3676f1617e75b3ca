"""Logs skeletons, wands, film, droplets and diagnostics to one Rerun recording on a "ros_time" timeline.

The scene (viz/scene.py): a z-up world; skeletons in camera coordinates under `world/camera`, whose
Transform3D is the stabilizer's camera pose, tracked and ground-truth bodies on separate entities;
every output carries the blueprint of viz/blueprint.py. Each finished file is compacted by
`rerun rrd optimize` in a child process (viz/compact.py), so `rerun rrd stats` finds it optimised.

Pure (no rclpy). The film's triangles are logged only when its topology generation changes; other
frames carry positions and vertex colours as a partial Mesh3D update. Film frames are decimated
(every n-th and at most one per `film_interval_s` of stamp time) to bound a day-long recording.

Memory: Rerun's FileSink keeps a manifest row per chunk for the .rrd footer until the file closes
(~18 MB per live minute of this logger's chunks), so a day-long session writes without a footer
(`write_footer=False`), cuts fewer chunks (`flush_tick_s`) and/or rotates files (`rotation`).
Entity paths from input (body ids, diagnostics names) are bounded, so absurd input cannot grow them.
"""

from __future__ import annotations

import os
import time
from collections import Counter, OrderedDict, deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import timedelta
from enum import Enum
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np
import rerun as rr

from bubble_ros.core.params import check_fields, ranged
from bubble_ros.io.shapes import FilmLike, SkeletonLike, WandLike
from bubble_ros.render.errors import RenderError
from bubble_ros.render.thinfilm import ColourMode, vertex_colours
from bubble_ros.viz import scene
from bubble_ros.viz.blueprint import scene_blueprint
from bubble_ros.viz.compact import Compaction, Compactor
from bubble_ros.viz.rrd_files import Rotation, SessionFiles
from bubble_ros.viz.scene import CameraPose, SkeletonSource

TIMELINE = scene.TIMELINE
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
FILM_ALPHA = 170  # interference films are translucent; false-colour films opaque

# Bones drawn between joints when both names are present (names of input.skeleton.JOINT_NAMES).
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "spine_navel"), ("spine_navel", "spine_chest"), ("spine_chest", "neck"), ("neck", "head"),
    ("head", "nose"), ("spine_chest", "clavicle_left"), ("clavicle_left", "shoulder_left"),
    ("shoulder_left", "elbow_left"), ("elbow_left", "wrist_left"), ("wrist_left", "hand_left"),
    ("hand_left", "handtip_left"), ("wrist_left", "thumb_left"), ("spine_chest", "clavicle_right"),
    ("clavicle_right", "shoulder_right"), ("shoulder_right", "elbow_right"), ("elbow_right", "wrist_right"),
    ("wrist_right", "hand_right"), ("hand_right", "handtip_right"), ("wrist_right", "thumb_right"),
    ("pelvis", "hip_left"), ("hip_left", "knee_left"), ("knee_left", "ankle_left"), ("ankle_left", "foot_left"),
    ("pelvis", "hip_right"), ("hip_right", "knee_right"), ("knee_right", "ankle_right"),
    ("ankle_right", "foot_right"),
)
TRACKING_COLOURS = np.array([[90, 90, 90], [230, 180, 40], [60, 220, 90]], dtype=np.uint8)  # not/inferred/tracked
TRUTH_JOINT_COLOUR = np.array([245, 245, 255], dtype=np.uint8)  # ground truth: one colour, thinner
BONE_STYLE = {SkeletonSource.TRACKED: (0.008, (180, 180, 190)), SkeletonSource.GROUND_TRUTH: (0.004, (150, 235, 150))}
JOINT_RADIUS = {SkeletonSource.TRACKED: 0.02, SkeletonSource.GROUND_TRUTH: 0.012}
RATE_WINDOW_NS = 1_000_000_000  # rates/<stream>_hz: messages per this much stamp time
MAX_BODIES = 16  # bodies drawn at once (a Kinect tracks 6); more are counted, not drawn
MAX_DIAGNOSTIC_SERIES = 512  # distinct diagnostics/<name> series; new names beyond are counted, not logged
MAX_COUNTED_ENTITIES = 256  # per-entity `logged:` counters; the rest count as `logged:other`


class OutputMode(Enum):
    """Where the recording goes."""

    SPAWN = "spawn"  # start a local viewer and stream to it
    CONNECT = "connect"  # stream to a running viewer at url (Rerun buffers, then blocks, while it is gone)
    SAVE = "save"  # write an .rrd file
    SAVE_AND_CONNECT = "save_and_connect"  # both
    SERVE = "serve"  # host a gRPC server at url's host:port; viewers connect and leave at will, memory bounded


class RrdNaming(Enum):
    """How rrd_path names the recording file(s)."""

    EXACT = "exact"  # rrd_path itself, overwritten (one-off tools, tests)
    SESSION = "session"  # <stem>_<UTC start>_<k>.rrd per start and rotation, never overwritten; rrd_path
    #                      becomes a symlink to the newest file


@dataclass(frozen=True)
class RerunOptions:
    """Output and decimation settings of a RerunLogger."""

    output: OutputMode = OutputMode.SAVE
    rrd_path: Path | None = None
    url: str = DEFAULT_URL
    application_id: str = "bubble_ros"
    film_every_n: int = ranged(1, 1, None, "Log every n-th film frame offered")
    film_interval_s: float = ranged(0.5, 0.0, None, "... and at most one per this much stamp time, s")
    trail_points: int = ranged(150, 2, None, "Points kept per hand trajectory")
    trail_interval_s: float = ranged(0.25, 0.0, None, "Trajectory strips re-logged at most this often, s")
    colour_mode: ColourMode = ColourMode.INTERFERENCE
    value_range: tuple[float, float] | None = None  # false-colour range (None: min..max per frame)
    view_point: tuple[float, float, float] | None = None  # eye for Fresnel colour (None: normal incidence)
    naming: RrdNaming = RrdNaming.EXACT
    rotation: Rotation = field(default_factory=Rotation)  # needs naming=SESSION when it rotates
    write_footer: bool = True  # the .rrd footer's manifest grows in memory with every chunk until close
    flush_tick_s: float | None = ranged(None, 0.0, 60.0, "Rerun batcher tick, s (None: Rerun's 0.2 s); longer = fewer "
                                                       "chunks", lo_open=True)
    viewer_memory_limit: str = "25%"  # output=spawn: the viewer drops its oldest data beyond this
    server_memory_limit: str = "256MB"  # output=serve: what the server keeps for late viewers (oldest dropped)
    body_timeout_s: float = ranged(2.0, 0.0, None, "A body unseen this long (stamp time) is cleared from the view, s",
                                   lo_open=True)
    camera: CameraPose = field(default_factory=CameraPose.from_stabilizer)  # the stabilizer's camera→world
    blueprint: bool = True  # send viz/blueprint.py's layout with the recording (a created stream only)
    compaction: Compaction = Compaction.OBJECT_STORE  # each finished file, by a child process
    compact_max_mb: float = ranged(512.0, 0.0, None, "Larger files are left as written (the optimiser holds a file in "
                                                     "memory), MB")
    compact_timeout_s: float = ranged(5.0, 0.0, None, "close() waits this long for compaction, then leaves the file "
                                                      "as written, s")

    @property
    def saves(self) -> bool:
        return self.output in (OutputMode.SAVE, OutputMode.SAVE_AND_CONNECT)

    def save_path(self) -> Path:
        """rrd_path of a save mode, which must be set (validate() says so first)."""
        if self.rrd_path is None:
            raise RenderError(f"output {self.output.value} needs rrd_path")
        return Path(self.rrd_path)

    def validate(self) -> None:
        """Raise RenderError for settings that cannot work."""
        if self.saves and self.rrd_path is None:
            raise RenderError(f"output {self.output.value} needs rrd_path")
        check_fields(self, "rerun", RenderError)
        self.rotation.validate()
        rotates = self.rotation.rotate_mb > 0 or self.rotation.rotate_s > 0 or self.rotation.keep_files > 0
        if rotates and self.naming is not RrdNaming.SESSION:
            raise RenderError("rotate_mb/rotate_s/keep_files need naming=session (an exact file cannot rotate)")
        self.camera.validate()


@dataclass
class WandSample:
    """A plain WandLike, for callers that hold messages rather than stabilizer output."""

    position: np.ndarray
    raw_position: np.ndarray
    smoothed_position: np.ndarray
    tracked: bool = True


@dataclass
class BodySample:
    """A plain SkeletonFrame-like body for log_skeleton."""

    stamp_ns: int
    body_id: int
    joint_names: tuple[str, ...]
    positions: np.ndarray
    confidence: np.ndarray
    tracking_state: np.ndarray


def _blueprint(options: RerunOptions) -> Any:
    return scene_blueprint() if options.blueprint else None


def _stream(options: RerunOptions, path: Path | None) -> rr.RecordingStream:
    """A recording stream with the sinks the options ask for (path: the file for the save modes)."""
    batcher = None
    if options.flush_tick_s is not None:
        batcher = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=options.flush_tick_s))
    stream = rr.RecordingStream(options.application_id, batcher_config=batcher)
    if options.output is OutputMode.SPAWN:
        stream.spawn(memory_limit=options.viewer_memory_limit, default_blueprint=_blueprint(options))
    else:
        stream.set_sinks(*_sinks(options, path), default_blueprint=_blueprint(options))
    return stream


def _sinks(options: RerunOptions, path: Path | None) -> list[Any]:
    sinks: list[Any] = []
    if options.saves:
        sinks.append(rr.FileSink(str(path), write_footer=options.write_footer))
    if options.output in (OutputMode.CONNECT, OutputMode.SAVE_AND_CONNECT):
        sinks.append(rr.GrpcSink(options.url))
    if options.output is OutputMode.SERVE:
        address = urlparse(options.url.replace("rerun+", "", 1))
        sinks.append(rr.GrpcServerSink(bind_ip=address.hostname or "127.0.0.1", port=address.port or 9876,
                                       server_memory_limit=options.server_memory_limit))
    return sinks


def _link_latest(base: Path, target: Path) -> bool:
    """Point base at target (a relative symlink, replaced atomically); never replaces a regular file."""
    if base.exists() and not base.is_symlink():
        return False
    partial = base.with_name(f".{base.name}.{os.getpid()}.link")
    try:
        partial.unlink(missing_ok=True)
        partial.symlink_to(target.name)
        os.replace(partial, base)
    except OSError:
        return False
    return True


class RerunLogger:
    """One recording for the whole installation; every method takes or reads an int-ns stamp."""

    def __init__(self, options: RerunOptions = RerunOptions(), stream: rr.RecordingStream | None = None):
        options.validate()
        self.options = options
        self.counters: Counter[str] = Counter()
        self.files: SessionFiles | None = None  # session naming: the files of this start
        path = options.rrd_path
        if stream is None and options.saves and options.naming is RrdNaming.SESSION:
            self.files = SessionFiles(options.save_path(), options.rotation)
            path = self._open_file()
        elif options.saves:
            options.save_path().parent.mkdir(parents=True, exist_ok=True)
        self.stream = stream if stream is not None else _stream(options, path)
        self._owns_stream = stream is None
        self.camera = options.camera
        # Finished files are optimised by a child process, one at a time (counted in self.counters).
        self.compactor = Compactor(options.compaction if options.saves else Compaction.OFF, options.compact_max_mb,
                                   self.counters)
        self._rate_start: dict[str, int] = {}
        self._rate_count: Counter[str] = Counter()
        self._log_static_scene()
        self._film_generation: int | None = None
        self._film_frames = 0
        self._last_film_ns: int | None = None
        self._trails: dict[str, deque[np.ndarray]] = {}
        self._last_trail_ns: int | None = None
        self._joint_names: dict[str, list[str]] = {}
        self._bodies: OrderedDict[str, int] = OrderedDict()  # entity base -> last stamp, oldest first
        self._series: set[str] = set()

    @property
    def rrd_file(self) -> Path | None:
        """The file being written now (None when not saving)."""
        if self.files is not None:
            return self.files.current
        return self.options.save_path() if self.options.saves else None

    def rotate(self) -> Path:
        """Finish the current file and go on in the next one (same recording id: a viewer joins them)."""
        if self.files is None:
            raise RenderError("only naming=session recordings rotate")
        finished = self.files.current
        path = self._open_file()
        self.stream.set_sinks(*_sinks(self.options, path), default_blueprint=_blueprint(self.options) if
                              self._owns_stream else None)  # flushes and closes the previous file
        # Every file stands alone: world, camera, triangles, joint labels and trails again in the first frames.
        self._log_static_scene()
        self._film_generation = None
        self._joint_names.clear()
        self._last_trail_ns = None
        self.counters["rotations"] += 1
        if finished is not None:
            self.compactor.start(finished)  # skipped (counted) while the previous one still runs
        return path

    def set_camera_pose(self, pose: CameraPose) -> None:
        """Place the camera (and so every skeleton) anew, e.g. when the stabilizer's pose is known."""
        pose.validate()
        self.camera = pose
        self._log(0, scene.CAMERA, pose.transform(), static=True)

    def _log_static_scene(self) -> None:
        """The z-up world and the camera frame, static, at the start of every file."""
        for entity, archetype in scene.static_scene(self.camera):
            self._log(0, entity, archetype, static=True)

    def _open_file(self) -> Path:
        assert self.files is not None
        path = self.files.open_next()
        if not _link_latest(self.files.base, path):
            self.counters["latest_link_failed"] += 1
        return path

    # the one seam every record goes through (tests count calls here)
    def _log(self, stamp_ns: int, entity: str, archetype: Any, static: bool = False) -> None:
        # Only data rotates a file: static records (and the blueprint, ~90 kB) start every file.
        if not static and self.files is not None and self.files.due():
            self.rotate()
        if not static:
            self.stream.set_time(TIMELINE, timestamp=np.datetime64(int(stamp_ns), "ns"))
        self.stream.log(entity, archetype, static=static)
        key = f"logged:{entity}"
        if key in self.counters or len(self.counters) < MAX_COUNTED_ENTITIES:
            self.counters[key] += 1
        else:
            self.counters["logged:other"] += 1

    def log_skeleton(self, frame: SkeletonLike, source: SkeletonSource = SkeletonSource.TRACKED) -> None:
        """Joints and bones of one body, in camera coordinates under world/camera.

        Tracked joints are coloured by tracking state; the ground truth is one colour on its own entity.
        """
        positions = np.asarray(frame.positions, dtype=np.float32).reshape(-1, 3)
        states = np.clip(np.asarray(frame.tracking_state, dtype=np.int64), 0, 2)
        names = list(frame.joint_names)
        if len(names) != len(positions) or len(states) != len(positions):
            raise RenderError(f"skeleton has {len(names)} names, {len(positions)} positions, {len(states)} states")
        base = scene.body_entity(source, int(frame.body_id))
        if not self._track_body(base, int(frame.stamp_ns)):
            self.counters["bodies_over_limit"] += 1
            return
        if source is SkeletonSource.TRACKED:
            self._count_rate("skeletons", int(frame.stamp_ns))
            colours = TRACKING_COLOURS[states]
        else:
            colours = np.broadcast_to(TRUTH_JOINT_COLOUR, (len(positions), 3))
        if self._joint_names.get(base) != names:  # labels and radii only when the joint set changes
            self._joint_names[base] = names
            joints = rr.Points3D.from_fields(positions=positions, colors=colours, radii=JOINT_RADIUS[source],
                                             labels=names, show_labels=False)
        else:
            joints = rr.Points3D.from_fields(positions=positions, colors=colours)
        self._log(frame.stamp_ns, f"{base}/joints", joints)
        index = {name: i for i, name in enumerate(names)}
        bones = [positions[[index[a], index[b]]] for a, b in BONES if a in index and b in index]
        if bones:
            radius, colour = BONE_STYLE[source]
            self._log(frame.stamp_ns, f"{base}/bones", rr.LineStrips3D(bones, radii=radius, colors=[colour]))

    def _count_rate(self, stream: str, stamp_ns: int) -> None:
        """Count one message of a stream; once per RATE_WINDOW_NS of stamps, log rates/<stream>_hz."""
        start = self._rate_start.get(stream)
        if start is None or stamp_ns < start:  # first message, or the stamps went back: a new window
            self._rate_start[stream], self._rate_count[stream] = stamp_ns, 1
            return
        if stamp_ns - start < RATE_WINDOW_NS:
            self._rate_count[stream] += 1
            return
        rate = self._rate_count[stream] * 1e9 / (stamp_ns - start)
        self._rate_start[stream], self._rate_count[stream] = stamp_ns, 1
        self.log_diagnostics(stamp_ns, {f"rates/{stream}_hz": rate})  # diagnostics/rates/…, scene.RATES

    def _track_body(self, base: str, stamp_ns: int) -> bool:
        """Note the body seen now; clear bodies unseen for body_timeout_s; False if too many are in view."""
        timeout_ns = int(self.options.body_timeout_s * 1e9)
        for old, seen in list(self._bodies.items()):
            if old != base and (stamp_ns - seen > timeout_ns or seen - stamp_ns > timeout_ns):
                self._forget_body(old, stamp_ns)
        if base not in self._bodies and len(self._bodies) >= MAX_BODIES:
            return False
        self._bodies[base] = stamp_ns
        self._bodies.move_to_end(base)
        return True

    def _forget_body(self, base: str, stamp_ns: int) -> None:
        del self._bodies[base]
        self._joint_names.pop(base, None)
        self._log(stamp_ns, base, rr.Clear(recursive=True))
        self.counters["bodies_cleared"] += 1

    def log_wands(self, stamp_ns: int, left: WandLike, right: WandLike, wire: np.ndarray | None = None) -> None:
        """Both wands now, and the raw and smoothed hand paths as line strips (paper Fig. 4/10)."""
        self._count_rate("wands", int(stamp_ns))
        for side, wand in (("left", left), ("right", right)):
            colour = [255, 120, 40] if wand.tracked else [120, 120, 120]
            self._log(stamp_ns, f"world/wands/{side}", rr.Points3D([np.asarray(wand.position, dtype=np.float32)],
                                                                   colors=[colour], radii=0.03))
            for kind in ("raw", "smoothed"):
                trail = self._trails.setdefault(f"{side}/{kind}", deque(maxlen=self.options.trail_points))
                trail.append(np.asarray(getattr(wand, f"{kind}_position"), dtype=np.float32))
        if self._last_trail_ns is None or stamp_ns - self._last_trail_ns >= self.options.trail_interval_s * 1e9:
            self._last_trail_ns = stamp_ns
            for key, trail in self._trails.items():
                raw = key.endswith("raw")
                self._log(stamp_ns, f"world/trajectories/{key}",
                          rr.LineStrips3D([np.array(trail)], radii=0.003 if raw else 0.006,
                                          colors=[[240, 80, 80]] if raw else [[80, 200, 255]]))
        if wire is not None:
            self._log_wire(stamp_ns, wire)

    def log_film(self, stamp_ns: int, snapshot: FilmLike) -> bool:
        """Film mesh of one frame; returns False when decimation skipped this frame."""
        self._film_frames += 1
        self._count_rate("film_frames", int(stamp_ns))
        due = (self._film_frames - 1) % self.options.film_every_n == 0 and (
            self._last_film_ns is None or stamp_ns - self._last_film_ns >= self.options.film_interval_s * 1e9)
        new_topology = snapshot.topology_generation != self._film_generation
        if not due:
            self.counters["film_decimated"] += 1
            return False
        positions = np.asarray(snapshot.positions, dtype=np.float32).reshape(-1, 3)
        colours = self._film_colours(positions, snapshot)
        if new_topology:
            triangles = np.asarray(snapshot.triangles, dtype=np.uint32).reshape(-1, 3)
            if triangles.size and int(triangles.max()) >= len(positions):
                raise RenderError(f"triangle index {int(triangles.max())} outside {len(positions)} vertices")
            mesh = rr.Mesh3D.from_fields(vertex_positions=positions, triangle_indices=triangles, vertex_colors=colours)
            self._film_generation = snapshot.topology_generation
            self.counters["film_topology"] += 1
        else:
            mesh = rr.Mesh3D.from_fields(vertex_positions=positions, vertex_colors=colours)
        self._log(stamp_ns, "world/film", mesh)
        self._last_film_ns = stamp_ns
        self.counters["film_logged"] += 1
        self._log_wire(stamp_ns, np.asarray(snapshot.wire))
        return True

    def log_droplets(self, stamp_ns: int, positions: np.ndarray, radii: np.ndarray) -> None:
        """Aerosol droplets as points of their radius."""
        points = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
        sizes = np.asarray(radii, dtype=np.float32).reshape(-1)
        if len(sizes) != len(points):
            raise RenderError(f"{len(points)} droplets but {len(sizes)} radii")
        self._log(stamp_ns, "world/droplets", rr.Points3D(points, radii=sizes, colors=[170, 200, 255]))

    def log_diagnostics(self, stamp_ns: int, figures: Mapping[str, float]) -> None:
        """Each figure as a scalar series under diagnostics/<name>; non-finite values are counted, not logged."""
        for name, value in figures.items():
            number = float(value)
            if not np.isfinite(number):
                self.counters["diagnostic_not_finite"] += 1
                continue
            entity = f"diagnostics/{name.strip('/')}"
            if entity not in self._series:
                if len(self._series) >= MAX_DIAGNOSTIC_SERIES:
                    self.counters["diagnostic_series_over_limit"] += 1
                    continue
                self._series.add(entity)
            self._log(stamp_ns, entity, rr.Scalars(number))

    def log_snapshot(self, stamp_ns: int, snapshot: FilmLike) -> None:
        """Film, droplets and the film's own figures (solution level, volumes) of one snapshot."""
        self.log_film(stamp_ns, snapshot)
        self.log_droplets(stamp_ns, snapshot.droplet_positions, snapshot.droplet_radii)
        volumes = np.asarray(snapshot.film_volumes, dtype=np.float64)
        self.log_diagnostics(stamp_ns, {"film/solution_level": float(snapshot.solution_level),
                                        "film/volume_m3": float(volumes.sum()),
                                        "film/vertices": float(len(snapshot.positions)),
                                        "film/droplets": float(len(snapshot.droplet_radii))})

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Push everything logged so far to the sinks; False (and counted) when a viewer is unreachable."""
        try:
            self.stream.flush(timeout_sec=timeout_s)
        except RuntimeError:  # raised by rerun when a gRPC sink never connected
            self.counters["flush_failed"] += 1
            return False
        return True

    def close(self, timeout_s: float = 5.0) -> bool:
        """Flush and disconnect the sinks (the .rrd is complete afterwards), then compact the last file (after an
        earlier one still running), within compact_timeout_s in all; False if a flush failed."""
        flushed = self.flush(timeout_s)
        self.stream.disconnect()
        deadline = time.monotonic() + self.options.compact_timeout_s
        self.compactor.wait(self.options.compact_timeout_s)
        if self.rrd_file is not None and self.compactor.start(self.rrd_file):
            self.compactor.wait(max(0.0, deadline - time.monotonic()))
        return flushed

    def _film_colours(self, positions: np.ndarray, snapshot: FilmLike) -> np.ndarray:
        mode = self.options.colour_mode
        cos_view = None
        if mode is ColourMode.INTERFERENCE and self.options.view_point is not None and len(snapshot.triangles):
            from bubble_ros.render.raster import vertex_normals

            to_eye = np.asarray(self.options.view_point) - positions
            to_eye /= np.maximum(np.linalg.norm(to_eye, axis=1, keepdims=True), 1e-12)
            normals = vertex_normals(positions, np.asarray(snapshot.triangles).reshape(-1, 3))
            cos_view = np.abs(np.sum(normals * to_eye, axis=1))
        rgb = vertex_colours(mode, snapshot.thickness, snapshot.air_flow, cos_view, self.options.value_range)
        alpha = FILM_ALPHA if mode is ColourMode.INTERFERENCE else 255
        return np.concatenate([rgb, np.full((len(rgb), 1), alpha, dtype=np.uint8)], axis=1)

    def _log_wire(self, stamp_ns: int, wire: np.ndarray) -> None:
        points = np.asarray(wire, dtype=np.float32).reshape(-1, 3)
        if len(points) >= 2:
            self._log(stamp_ns, "world/wire", rr.LineStrips3D([np.vstack([points, points[:1]])], radii=0.004,
                                                             colors=[[200, 200, 210]]))


def rrd_component_rows(path: str | Path, entity: str, component: str) -> int:
    """How many logged rows of an .rrd carry the component (e.g. 'triangle_indices') on entity."""
    from rerun.chunk import RrdReader

    rows = 0
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.strip("/") != entity.strip("/"):
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.rsplit(":", 1)[-1] == component:
                rows += len(batch.column(name)) - batch.column(name).null_count
    return rows
