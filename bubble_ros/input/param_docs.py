"""What each field of the stabiliser's configs means, and the range a ROS parameter of it may take.

The stabilizer node declares one ROS parameter per config field (nodes/params.py declare_config); these
texts and bounds become their descriptors, so `ros2 param describe /stabilizer <name>` explains them.
Each range lies inside what the dataclass's own validation accepts (an open bound becomes a small positive
one); tests/test_node_parameters.py checks that and that no field lacks an entry.
"""
from __future__ import annotations

from dataclasses import dataclass

from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.filters import BSplineFoawParams, GateParams, HoltParams, OneEuroParams
from bubble_ros.input.stabilizer import StabilizerConfig


@dataclass(frozen=True)
class FieldDoc:
    """Description of one config field and, for a number, its inclusive allowed range."""

    description: str
    low: float | int | None = None
    high: float | int | None = None


_VEC3 = "3 numbers"

FIELD_DOCS: dict[type, dict[str, FieldDoc]] = {
    StabilizerConfig: {
        "camera_translation_m": FieldDoc(f"Camera position in the world (x, y, z) in m; world is REP-103 (x forward, "
                                         f"y left, z up). {_VEC3}."),
        "camera_rotation": FieldDoc("Which field gives the camera rotation: rpy (camera_rpy_rad) or quaternion "
                                    "(camera_quaternion_xyzw)."),
        "camera_rpy_rad": FieldDoc("Camera-to-world rotation as roll, pitch, yaw in rad (fixed axes x, y, z, as ROS); "
                                   f"used with camera_rotation=rpy. {_VEC3}."),
        "camera_quaternion_xyzw": FieldDoc("Camera-to-world rotation as a quaternion (x, y, z, w), normalised here; "
                                           "used with camera_rotation=quaternion. 4 numbers, nonzero norm."),
        "scale": FieldDoc("World metres per camera unit (world = scale * R * camera + translation).", 0.01, 100.0),
        "volume_min_m": FieldDoc(f"Lower corner of the installation volume in the world, m; wrists outside are "
                                 f"rejected (out_of_volume). {_VEC3}, each below volume_max_m."),
        "volume_max_m": FieldDoc(f"Upper corner of the installation volume in the world, m. {_VEC3}."),
        "max_speed_mps": FieldDoc("Fastest plausible wand speed, m/s; a faster step is clamped (speed_clamped).",
                                  0.01, 100.0),
        "max_accel_mps2": FieldDoc("Largest plausible wand acceleration, m/s^2; more is clamped (accel_clamped).",
                                   0.01, 1e5),
        "max_gap_s": FieldDoc("A hand unseen for longer than this restarts its filter (gap_reset), s.", 0.001, 3600.0),
        "future_margin_s": FieldDoc("A skeleton stamped further ahead of this node's clock is rejected "
                                    "(stamp_future), s.", 0.001, 86400.0),
        "reset_gap_s": FieldDoc("A stamp jump back longer than this (restarted camera, clock step) re-synchronises: "
                                "filters reset (stamp_resync) instead of rejecting every skeleton, s.", 0.001, 3600.0),
        "inferred_weight": FieldDoc("Weight of an INFERRED wrist sample without the gate (tracked = 1); lost "
                                    "joints hold the wand.", 0.001, 1.0),
        "method": FieldDoc("Wrist filter: one_euro (default), bspline_foaw (the paper's, sec. 4), holt (Kinect SDK) "
                           "or none."),
        "left_joint": FieldDoc("Skeleton joint that drives the left wand (a name of input/skeleton.py JOINT_NAMES)."),
        "right_joint": FieldDoc("Skeleton joint that drives the right wand."),
        "left_elbow_joint": FieldDoc("Elbow for the gate's forearm-length check of the left hand (skipped if the "
                                     "skeleton lacks it)."),
        "right_elbow_joint": FieldDoc("Elbow for the gate's forearm-length check of the right hand."),
        "rest_left_m": FieldDoc(f"Left wand position in the world before anyone is tracked, m. {_VEC3}."),
        "rest_right_m": FieldDoc(f"Right wand position in the world before anyone is tracked, m. {_VEC3}."),
    },
    BSplineFoawParams: {
        "foaw_noise_m": FieldDoc("FOAW noise bound d: largest distance (m) of an inner sample from the window's "
                                 "line before the window stops growing.", 1e-4, 1.0),
        "foaw_max_window": FieldDoc("Longest FOAW window, samples.", 1, 64),
        "spline_u": FieldDoc("Evaluation point in the newest B-spline segment (1 = its end, least lag).", 0.0, 1.0),
        "velocity_time_s": FieldDoc("Time constant of an optional low-pass of the FOAW velocity, s (0 = off).",
                                    0.0, 5.0),
        "pull_time_s": FieldDoc("Time constant pulling the integrated wand back to the spline point, s.", 0.0, 10.0),
    },
    OneEuroParams: {
        "min_cutoff_hz": FieldDoc("One Euro minimum cutoff f_cmin, Hz: lower = smoother at rest, more lag.",
                                  0.001, 1000.0),
        "beta": FieldDoc("One Euro speed coefficient beta, s/m: higher = less lag in fast strokes.", 0.0, 1000.0),
        "d_cutoff_hz": FieldDoc("Cutoff of the One Euro derivative low-pass, Hz.", 0.001, 1000.0),
    },
    HoltParams: {
        "smoothing": FieldDoc("Kinect SDK smoothing (0 = raw, towards 1 = smoother, more lag).", 0.0, 0.99),
        "correction": FieldDoc("Kinect SDK correction: how fast the estimate follows the raw data.", 0.0, 1.0),
        "prediction": FieldDoc("Kinect SDK prediction, frames ahead.", 0.0, 10.0),
        "jitter_radius_m": FieldDoc("Kinect SDK jitter radius, m: smaller moves are damped.", 1e-4, 1.0),
        "max_deviation_m": FieldDoc("Kinect SDK largest deviation of the estimate from the raw data, m.", 1e-4, 1.0),
    },
    GateParams: {
        "enabled": FieldDoc("Outlier gate (constant-velocity Kalman prediction per camera axis) in front of every "
                            "filter."),
        "accel_sigma_mps2": FieldDoc("Gate process noise: white-noise acceleration of the hand, m/s^2.", 0.001, 1e4),
        "axial_sigma_m": FieldDoc("Gate measurement noise: depth sigma at zero range, m.", 1e-5, 1.0),
        "axial_sigma_per_m2": FieldDoc("Gate measurement noise: growth of the depth sigma with range^2, 1/m.",
                                       0.0, 1.0),
        "lateral_ratio": FieldDoc("Gate measurement noise: lateral sigma / axial sigma.", 0.001, 10.0),
        "suspect_sigma_m": FieldDoc("Extra sigma per axis of a suspect sample (INFERRED, forearm off), m.", 0.0, 1.0),
        "reject_at": FieldDoc("Mahalanobis distance beyond which a trusted sample is replaced by the prediction "
                              "(teleports only).", 0.01, 1000.0),
        "suspect_reject_at": FieldDoc("Mahalanobis distance beyond which a suspect sample is replaced by the "
                                      "prediction.", 0.01, 1000.0),
        "max_rejected": FieldDoc("Rejections in a row after which the predictor restarts at the measurement.",
                                 0, 1000),
        "forearm_tolerance_m": FieldDoc("A TRACKED wrist whose |wrist - elbow| is off the learned forearm length by "
                                        "more is suspect, m (0 = check off).", 0.0, 1.0),
    },
    BodySelectorConfig: {
        "sweet_spot_m": FieldDoc(f"Camera-frame point (x and z used: floor distance): the visitor nearest it drives "
                                 f"the wands, m. {_VEC3}."),
        "switch_margin_m": FieldDoc("A challenger must be this much nearer the sweet spot than the driver, m.",
                                    0.0, 10.0),
        "switch_time_s": FieldDoc("A challenger must stay nearer by switch_margin_m this long to take over, s.",
                                  0.0, 60.0),
        "timeout_s": FieldDoc("A body unseen this long is forgotten, s.", 0.001, 3600.0),
        "anchor_joint": FieldDoc("Joint whose position places a body (for the sweet-spot distance)."),
    },
}
