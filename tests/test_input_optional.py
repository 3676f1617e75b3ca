"""Optional sources fail with a message saying what to install or supply; nothing imports their SDKs."""
import subprocess
import sys

import pytest

from bubble_ros.input.errors import InputError
from bubble_ros.input.optional_sources import MediaPipeSource, Nite2Source


def test_nite2_without_bindings_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "primesense", None)
    with pytest.raises(InputError, match=r"pip install primesense.*NiTE2"):
        Nite2Source()


def test_mediapipe_without_model_file_says_to_supply_one(tmp_path):
    with pytest.raises(InputError, match=r"pose landmarker model file \(\.task\)"):
        MediaPipeSource(tmp_path / "missing.task")
    with pytest.raises(InputError, match="model_path"):
        MediaPipeSource(None)


def test_mediapipe_without_sdk_says_what_to_install(tmp_path, monkeypatch):
    model = tmp_path / "pose_landmarker_full.task"
    model.write_bytes(b"not a real model")
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    with pytest.raises(InputError, match=r"pip install mediapipe opencv-python"):
        MediaPipeSource(model)


def test_input_package_imports_no_optional_sdk_and_no_rclpy():
    code = ("import sys, bubble_ros.input.skeleton, bubble_ros.input.synthetic, bubble_ros.input.filters, "
            "bubble_ros.input.stabilizer, bubble_ros.input.bodies, bubble_ros.input.markers, "
            "bubble_ros.input.optional_sources; "
            "print(sorted(m for m in ('primesense', 'mediapipe', 'cv2', 'rclpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
