"""The Rerun scene read back from the .rrd: camera pose puts the wrists on the wands, z-up world, ground truth
on its own entities, a blueprint in every file, finished files compacted (issue 12)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation as SciRotation

from bubble_ros.input.filters import FilterMethod, GateParams
from bubble_ros.input.skeleton import JOINT_NAMES
from bubble_ros.input.stabilizer import RotationInput, StabilizerConfig, WandStabilizer
from bubble_ros.input.synthetic import Gesture, SyntheticSource
from bubble_ros.render.errors import RenderError
from bubble_ros.viz.compact import Compaction, Compactor, partial_path
from bubble_ros.viz.from_bag import bag_to_rerun
from bubble_ros.viz.rerun_logger import TRACKING_COLOURS, OutputMode, RerunLogger, RerunOptions, RrdNaming
from bubble_ros.viz.rrd_files import Rotation, session_files
from bubble_ros.viz.scene import CameraPose, SkeletonSource, body_entity

BAGS = Path(__file__).resolve().parents[1] / "bags"
TRACKED = body_entity(SkeletonSource.TRACKED, SyntheticSource.BODY_ID) + "/joints"
TRUTH = body_entity(SkeletonSource.GROUND_TRUTH, SyntheticSource.BODY_ID) + "/joints"
TRACKED_RGBA = int.from_bytes(bytes([*TRACKING_COLOURS[2], 255]), "big")  # Rerun packs colours as 0xRRGGBBAA


def _camera_config() -> StabilizerConfig:
    """A camera pose unlike the default (quaternion input, scale, yaw) and the raw wrist as the wand."""
    quaternion = SciRotation.from_euler("xyz", [np.pi / 2, 0.05, np.pi / 2 + 0.1]).as_quat()  # ROS fixed-axis rpy
    return StabilizerConfig(camera_translation_m=(-2.4, 0.15, 1.1), camera_rotation=RotationInput.QUATERNION,
                            camera_quaternion_xyzw=tuple(quaternion), scale=1.02, method=FilterMethod.NONE,
                            gate=GateParams(enabled=False))


def _rows(path: Path, entity: str, component: str) -> list[tuple[int | None, np.ndarray]]:
    """(ros_time or None if static, value) of every row of entity that carries the component."""
    rows = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.strip("/") != entity:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        times = ([int(v.value) for v in batch.column("ros_time")] if "ros_time" in batch.schema.names
                 else [None] * batch.num_rows)
        for time, value in zip(times, batch.column(component).to_pylist(), strict=True):
            if value is not None:
                rows.append((time, np.asarray(value, dtype=np.float64)))
    return rows


def _static(path: Path, entity: str, component: str) -> np.ndarray:
    rows = [value for time, value in _rows(path, entity, component) if time is None]
    assert len(rows) == 1, f"{entity} {component}: {len(rows)} static rows"
    return rows[0]


def _latest_static(path: Path, entity: str, component: str) -> np.ndarray:
    """The static value the viewer shows: the row with the greatest RowId (time-ordered, big-endian bytes)."""
    rows = []
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path.strip("/") == entity and chunk.is_static and component in batch.schema.names:
            rows += zip(batch.column("rerun.controls.RowId").to_pylist(), batch.column(component).to_pylist(),
                         strict=True)
    return np.asarray(max(rows, key=lambda row: row[0])[1], dtype=np.float64)


def _record(tmp_path: Path, config: StabilizerConfig, **options) -> tuple[Path, WandStabilizer, RerunLogger]:
    """A 3 s synthetic blow-and-close, tracked and truth skeletons and the stabilizer's wands, into an .rrd."""
    path = tmp_path / "scene.rrd"
    stabilizer = WandStabilizer(config)
    logger = RerunLogger(RerunOptions(rrd_path=path, camera=CameraPose.from_stabilizer(config), **options))
    for sample in SyntheticSource(Gesture.BLOW_AND_CLOSE, seed=5, duration_s=3.0):
        logger.log_skeleton(sample.truth, SkeletonSource.GROUND_TRUTH)
        for frame in sample.noisy:
            logger.log_skeleton(frame)
            estimate = stabilizer.update(frame)
            if estimate is not None:
                logger.log_wands(estimate.stamp_ns, estimate.left, estimate.right)
    assert logger.close()
    return path, stabilizer, logger


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return _record(tmp_path_factory.mktemp("scene"), _camera_config())


def test_camera_transform_puts_each_wrist_on_its_wand(recording):
    path, stabilizer, _ = recording
    translation = _static(path, "world/camera", "Transform3D:translation").reshape(3)
    matrix = _static(path, "world/camera", "Transform3D:mat3x3").reshape(3, 3, order="F")  # stored column-major
    scale = _static(path, "world/camera", "Transform3D:scale").reshape(3)
    joints = dict(_rows(path, TRACKED, "Points3D:positions"))
    states = dict(_rows(path, TRACKED, "Points3D:colors"))
    assert len(joints) > 60
    for side in ("left", "right"):
        wrist = JOINT_NAMES.index(f"wrist_{side}")
        errors, untransformed, checked = [], [], 0
        for stamp, wand in _rows(path, f"world/wands/{side}", "Points3D:positions"):
            if stamp not in joints:
                continue
            p_camera = joints[stamp].reshape(-1, 3)[wrist]
            p_world = matrix @ (scale * p_camera) + translation  # what the viewer draws
            np.testing.assert_allclose(p_world, stabilizer.camera_to_world(p_camera), atol=2e-5)
            checked += 1
            if int(states[stamp][wrist]) == TRACKED_RGBA:  # a tracked joint: the wand follows it
                errors.append(float(np.linalg.norm(p_world - wand.reshape(3))))
                untransformed.append(float(np.linalg.norm(p_camera - wand.reshape(3))))
        assert checked > 60 and len(errors) > 30, side
        assert np.median(errors) < 0.01 and np.percentile(errors, 90) < 0.03, (side, np.percentile(errors, [50, 90]))
        assert np.median(untransformed) > 0.5  # camera coordinates drawn as world (the bug) are far away


def test_world_is_z_up_right_handed(recording):
    path, _, _ = recording
    xyz = _static(path, "world", "ViewCoordinates:xyz").reshape(3)
    assert xyz.tolist() == [d.value for d in rr.components.ViewCoordinates.RIGHT_HAND_Z_UP.coordinates]
    up = type(rr.components.ViewCoordinates.RIGHT_HAND_Z_UP.coordinates[0]).Up  # rerun's ViewDir enum
    assert xyz[2] == up.value  # the third axis, z, points up


def test_ground_truth_and_tracked_skeletons_are_separate_entities(recording):
    path, _, logger = recording
    tracked = _rows(path, TRACKED, "Points3D:positions")
    truth = _rows(path, TRUTH, "Points3D:positions")
    assert len(tracked) == logger.counters[f"logged:{TRACKED}"] and len(truth) == logger.counters[f"logged:{TRUTH}"]
    assert len(truth) == len(SyntheticSource(Gesture.BLOW_AND_CLOSE, seed=5, duration_s=3.0)) >= len(tracked) > 60
    truth_at = dict(truth)
    differences = [np.abs(value - truth_at[stamp]).max() for stamp, value in tracked if stamp in truth_at]
    assert len(differences) == len(tracked) and np.median(differences) > 1e-3  # the tracked body is noisy
    assert len({int(c) for _, value in _rows(path, TRUTH, "Points3D:colors") for c in value}) == 1  # no states


def test_rates_are_the_camera_rate(recording):
    path, _, _ = recording
    rates = [value.item() for _, value in _rows(path, "diagnostics/rates/skeletons_hz", "Scalars:scalars")]
    # The tracker acquires the body during the first second; then every 30 Hz frame arrives.
    assert len(rates) >= 2 and abs(np.median(rates) - 30.0) < 2.0 and max(rates) < 31.0, rates


def _blueprint_views(path: Path) -> dict[str, list[str]]:
    """Each view of the file's blueprint: class identifier -> the queries of its contents."""
    reader = RrdReader(str(path))
    assert reader.blueprints(), "no blueprint in the recording"
    classes, queries = {}, {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.strip("/")
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            classes[entity] = batch.column("ViewBlueprint:class_identifier").to_pylist()[-1][0]
        if "ViewContents:query" in batch.schema.names:
            queries[entity.removesuffix("/ViewContents")] = batch.column("ViewContents:query").to_pylist()[-1]
    views: dict[str, list[str]] = {}
    for entity, kind in classes.items():
        views.setdefault(kind, []).extend(queries.get(entity, []))
    return views


def test_blueprint_has_the_scene_and_the_diagnostics(recording):
    views = _blueprint_views(recording[0])
    assert "+ $origin/**" in views["3D"] and "+ world/trajectories/**" in views["3D"]
    assert "+ diagnostics/bubble_ros/simulator/real_time_factor" in views["TimeSeries"]
    assert "+ diagnostics/film/solution_level" in views["TimeSeries"]


def _temporal_chunks(path: Path) -> Counter[str]:
    return Counter(c.entity_path for c in RrdReader(str(path)).stream() if not c.is_static)


def test_a_finished_file_is_compacted_and_indexed(tmp_path):
    counts = {}
    for compaction in (Compaction.OFF, Compaction.OBJECT_STORE):
        path = tmp_path / f"{compaction.value}.rrd"
        logger = RerunLogger(RerunOptions(rrd_path=path, write_footer=False, compaction=compaction))
        for k in range(60):  # a flush per frame: as many chunks as a live node cuts in 60 ticks
            stamp = 1_700_000_000_000_000_000 + k * 33_333_333
            logger.log_diagnostics(stamp, {"simulator/real_time_factor": 1.0 + 0.01 * k})
            logger.flush()
        logger.close()
        counts[compaction] = _temporal_chunks(path)["/diagnostics/simulator/real_time_factor"]
        assert len(_rows(path, "diagnostics/simulator/real_time_factor", "Scalars:scalars")) == 60
        assert RrdReader(str(path)).blueprints()
        assert logger.counters["compacted"] == (compaction is not Compaction.OFF)
    assert counts[Compaction.OFF] >= 30 and counts[Compaction.OBJECT_STORE] == 1
    RrdReader(str(tmp_path / "object-store.rrd")).store()  # the compacted copy has the chunk index (footer)
    with pytest.raises(RuntimeError, match="without footer"):
        RrdReader(str(tmp_path / "off.rrd")).store()


def test_compactor_never_brings_back_a_removed_file_and_refuses_non_rrd(tmp_path):
    recorded = tmp_path / "a.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=recorded, compaction=Compaction.OFF))
    logger.log_diagnostics(1, {"x": 1.0})
    logger.close()
    compactor = Compactor(Compaction.LIVE)
    assert compactor.start(recorded) and not compactor.start(recorded)  # one at a time
    compactor._child.wait(60.0)  # the optimised copy is written ...
    recorded.unlink()  # ... and the file pruned (keep_files) before the compactor looks again
    compactor.wait(60.0)
    assert not recorded.exists() and not partial_path(recorded).exists()
    assert compactor.counters["compaction_file_gone"] == 1 and compactor.counters["compaction_skipped"] == 1
    text = tmp_path / "notes.rrd"
    text.write_text("x\n")
    assert not compactor.start(text) and text.read_text() == "x\n"
    assert compactor.counters["compaction_not_suitable"] == 1


def test_every_rotated_file_stands_alone_with_world_camera_and_blueprint(tmp_path):
    base = tmp_path / "rec" / "bubble.rrd"
    config = _camera_config()
    logger = RerunLogger(RerunOptions(rrd_path=base, naming=RrdNaming.SESSION, write_footer=False,
                                      camera=CameraPose.from_stabilizer(config),
                                      rotation=Rotation(rotate_mb=0.3, size_check_s=0.0)))
    for sample in SyntheticSource(Gesture.STRAIGHT, seed=1, duration_s=20.0):
        for frame in sample.noisy:
            logger.log_skeleton(frame)
        logger.flush()
        if logger.counters["rotations"] >= 2:
            break
    logger.close()
    files = session_files(base)
    assert len(files) == 3 and logger.counters["rotations"] == 2
    for file in files:
        assert _static(file, "world", "ViewCoordinates:xyz").reshape(3).tolist() == [3, 5, 1]  # right, forward, up
        translation = _static(file, "world/camera", "Transform3D:translation").reshape(3)
        np.testing.assert_allclose(translation, [-2.4, 0.15, 1.1], atol=1e-6)
        assert "3D" in _blueprint_views(file)


@pytest.mark.skipif(not (BAGS / "straight").is_dir(), reason="bags/ not generated")
def test_bag_ground_truth_topic_goes_to_its_own_entity(tmp_path):
    rrd = tmp_path / "straight.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=rrd, compaction=Compaction.OFF))
    bag_to_rerun(BAGS / "straight", logger)
    logger.close()
    tracked = logger.counters[f"logged:{TRACKED}"]
    truth = logger.counters[f"logged:{TRUTH}"]
    assert tracked > 100 and truth > 100
    assert len(_rows(rrd, TRACKED, "Points3D:positions")) == tracked
    assert len(_rows(rrd, TRUTH, "Points3D:positions")) == truth


def test_bad_camera_pose_is_refused():
    with pytest.raises(RenderError, match="orthonormal"):
        RerunOptions(output=OutputMode.SPAWN, camera=CameraPose((0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                                                  (0.0, 0.0, -1.0)))).validate()  # a mirror
    with pytest.raises(RenderError, match="finite"):
        CameraPose((np.nan, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))).validate()
    with pytest.raises(RenderError, match="scale"):
        CameraPose((0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), scale=0.0).validate()
    assert SkeletonSource.of_topic("/bubble/skeleton/ground_truth") is SkeletonSource.GROUND_TRUTH
    assert SkeletonSource.of_topic("/bubble/skeleton") is SkeletonSource.TRACKED


def test_a_new_camera_pose_replaces_the_old_one(tmp_path):
    path = tmp_path / "moved.rrd"
    logger = RerunLogger(RerunOptions(rrd_path=path))
    moved = CameraPose.from_stabilizer(_camera_config())
    logger.set_camera_pose(moved)
    logger.log_diagnostics(1, {"x": 1.0})
    logger.close()
    translation = _latest_static(path, "world/camera", "Transform3D:translation").reshape(3)
    np.testing.assert_allclose(translation, moved.translation, atol=1e-6)
    assert np.linalg.norm(translation - CameraPose.from_stabilizer().translation) > 0.1
