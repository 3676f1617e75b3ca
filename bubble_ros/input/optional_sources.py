"""Optional live sources: NiTE2 (Kinect v1 / Xtion via OpenNI2, `primesense` bindings) and MediaPipe Pose.

Their SDKs are imported lazily inside the constructors; nothing else in the package imports them, so a
plain install works without them. A missing SDK or model file raises InputError saying what to install.
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_INDEX, JOINT_NAMES, SkeletonFrame, TrackingState

NITE2_INSTALL = ("source 'nite2' needs the OpenNI2 + NiTE2 Python bindings: `pip install primesense`, plus the "
                 "OpenNI2 and NiTE2 runtime libraries (libOpenNI2.so, libNiTE2.so with its NiTE2/ data folder); "
                 "pass their folder as redist_path (ROS parameter nite2_redist_path)")
MEDIAPIPE_INSTALL = ("source 'mediapipe' needs `pip install mediapipe opencv-python` "
                     "(the MediaPipe Tasks PoseLandmarker and OpenCV for the webcam)")
MEDIAPIPE_MODEL = ("source 'mediapipe' needs a pose landmarker model file (.task), e.g. pose_landmarker_full.task "
                   "from the MediaPipe models page; pass its path as model_path (ROS parameter mediapipe_model)")


def _import(module: str, message: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise InputError(f"{message} (import of {module!r} failed: {exc})") from None


def _empty_body() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = len(JOINT_NAMES)
    return np.zeros((n, 3), np.float32), np.zeros(n, np.float32), np.zeros(n, np.uint8)


# NiTE2 joint name → our joint names (NiTE has no wrist: its hand joint drives both).
_NITE_JOINTS = {
    "NITE_JOINT_HEAD": ("head",), "NITE_JOINT_NECK": ("neck",), "NITE_JOINT_TORSO": ("spine_chest",),
    "NITE_JOINT_LEFT_SHOULDER": ("shoulder_left",), "NITE_JOINT_RIGHT_SHOULDER": ("shoulder_right",),
    "NITE_JOINT_LEFT_ELBOW": ("elbow_left",), "NITE_JOINT_RIGHT_ELBOW": ("elbow_right",),
    "NITE_JOINT_LEFT_HAND": ("wrist_left", "hand_left"), "NITE_JOINT_RIGHT_HAND": ("wrist_right", "hand_right"),
    "NITE_JOINT_LEFT_HIP": ("hip_left",), "NITE_JOINT_RIGHT_HIP": ("hip_right",),
    "NITE_JOINT_LEFT_KNEE": ("knee_left",), "NITE_JOINT_RIGHT_KNEE": ("knee_right",),
    "NITE_JOINT_LEFT_FOOT": ("foot_left",), "NITE_JOINT_RIGHT_FOOT": ("foot_right",),
}


class OptionalSource(Protocol):
    """A live camera: `poll(stamp_ns)` reads the next camera frame and returns its bodies."""

    def poll(self, stamp_ns: int) -> list[SkeletonFrame]: ...


class Nite2Source:
    """Bodies from an OpenNI2 device through NiTE2 user tracking (blocks until the next depth frame)."""

    def __init__(self, redist_path: str | None = None, device_uri: str = "") -> None:
        _import("primesense", NITE2_INSTALL)
        self._openni2 = _import("primesense.openni2", NITE2_INSTALL)
        self._nite2 = _import("primesense.nite2", NITE2_INSTALL)
        try:
            self._openni2.initialize(redist_path)
            self._nite2.initialize(redist_path)
            dev = self._openni2.Device.open_file(device_uri) if device_uri else self._openni2.Device.open_any()
            self._tracker = self._nite2.UserTracker(dev)
        except Exception as exc:  # the bindings raise their own error types
            raise InputError(f"{NITE2_INSTALL}; initialisation failed: {exc}") from None

    def poll(self, stamp_ns: int) -> list[SkeletonFrame]:
        """Bodies of the next NiTE frame, stamped stamp_ns (the caller's clock)."""
        nite2 = self._nite2
        frame = self._tracker.read_frame()
        bodies = []
        for user in frame.users:
            if user.is_new():
                self._tracker.start_skeleton_tracking(user.id)
            if user.skeleton.state != nite2.SkeletonState.NITE_SKELETON_TRACKED:
                continue
            pos, conf, state = _empty_body()
            for nite_name, names in _NITE_JOINTS.items():
                j = user.skeleton.joints[getattr(nite2.JointType, nite_name)]
                c = float(j.positionConfidence)
                p = np.array([j.position.x, j.position.y, j.position.z], np.float32) / 1000.0
                for name in names:
                    i = JOINT_INDEX[name]
                    pos[i], conf[i] = p, c
                    state[i] = TrackingState.TRACKED if c >= 0.5 else (
                        TrackingState.INFERRED if c > 0.0 else TrackingState.NOT_TRACKED)
            hips = [JOINT_INDEX["hip_left"], JOINT_INDEX["hip_right"]]
            pos[JOINT_INDEX["pelvis"]] = pos[hips].mean(axis=0)
            state[JOINT_INDEX["pelvis"]] = state[hips].min()
            bodies.append(SkeletonFrame(int(stamp_ns), int(user.id), JOINT_NAMES, pos, conf, state))
        return bodies


# MediaPipe pose landmark index → our joint names.
_MP_JOINTS = {0: ("nose",), 11: ("shoulder_left",), 12: ("shoulder_right",), 13: ("elbow_left",),
              14: ("elbow_right",), 15: ("wrist_left",), 16: ("wrist_right",), 19: ("hand_left",),
              20: ("hand_right",), 23: ("hip_left",), 24: ("hip_right",), 25: ("knee_left",),
              26: ("knee_right",), 27: ("ankle_left",), 28: ("ankle_right",)}


class MediaPipeSource:
    """Webcam + MediaPipe PoseLandmarker world landmarks, placed at an assumed distance from the camera."""

    def __init__(self, model_path: str | Path | None, camera_index: int = 0, assumed_distance_m: float = 2.5) -> None:
        if model_path is None or not Path(model_path).is_file():
            raise InputError(f"{MEDIAPIPE_MODEL}; got {model_path!r}")
        mp = _import("mediapipe", MEDIAPIPE_INSTALL)
        self._cv2 = _import("cv2", MEDIAPIPE_INSTALL)
        vision = mp.tasks.vision
        options = vision.PoseLandmarkerOptions(
            base_options=mp.tasks.BaseOptions(model_asset_path=str(model_path)),
            running_mode=vision.RunningMode.VIDEO, num_poses=4)
        self._mp = mp
        self._landmarker = vision.PoseLandmarker.create_from_options(options)
        self._capture = self._cv2.VideoCapture(int(camera_index))
        if not self._capture.isOpened():
            raise InputError(f"source 'mediapipe' could not open webcam index {camera_index}")
        self._distance = float(assumed_distance_m)

    def poll(self, stamp_ns: int) -> list[SkeletonFrame]:
        """Bodies in the next webcam image, stamped stamp_ns (must increase between calls)."""
        ok, bgr = self._capture.read()
        if not ok:
            return []
        rgb = self._cv2.cvtColor(bgr, self._cv2.COLOR_BGR2RGB)
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB, data=rgb)
        result = self._landmarker.detect_for_video(image, stamp_ns // 1_000_000)
        bodies = []
        for body_id, landmarks in enumerate(result.pose_world_landmarks):
            pos, conf, state = _empty_body()
            for k, names in _MP_JOINTS.items():
                lm = landmarks[k]
                v = float(getattr(lm, "visibility", 1.0) or 0.0)
                p = np.array([-lm.x, -lm.y, self._distance + lm.z], np.float32)  # image x right, y down → Kinect space
                for name in names:
                    i = JOINT_INDEX[name]
                    pos[i], conf[i] = p, v
                    state[i] = TrackingState.TRACKED if v >= 0.5 else (
                        TrackingState.INFERRED if v >= 0.2 else TrackingState.NOT_TRACKED)
            hips = [JOINT_INDEX["hip_left"], JOINT_INDEX["hip_right"]]
            pos[JOINT_INDEX["pelvis"]] = pos[hips].mean(axis=0)
            state[JOINT_INDEX["pelvis"]] = state[hips].min()
            bodies.append(SkeletonFrame(int(stamp_ns), body_id, JOINT_NAMES, pos, conf, state))
        return bodies


def open_optional_source(kind: str, model_path: str = "", device: str = "") -> OptionalSource:
    """'nite2' (device = OpenNI URI or '' for the first) or 'mediapipe' (device = webcam index, '' = 0)."""
    if kind == "nite2":
        return Nite2Source(device_uri=device)
    if kind == "mediapipe":
        if device and not device.isdigit():
            raise InputError(f"source 'mediapipe' takes a webcam index as device, got {device!r}")
        return MediaPipeSource(model_path or None, camera_index=int(device or 0))
    raise InputError(f"unknown optional source {kind!r}; use 'nite2' or 'mediapipe'")
