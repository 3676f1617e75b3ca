"""What each field of the stabiliser's configs means, and the range a ROS parameter of it may take.

The stabilizer node declares one ROS parameter per config field (nodes/params.py declare_config); these
texts and bounds become their descriptors, so `ros2 param describe /stabilizer <name>` explains them.
A field declared with core/params.py `ranged` carries its own description and closed range: the one
declaration the config validates with and the descriptor shows. The texts here describe the other fields
(vectors, joints, enums); tests/test_node_parameters.py checks that no field lacks one and that each range
is what the config accepts.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from bubble_ros.core.params import describe
from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.filters import BSplineFoawParams, GateParams, HoltParams, OneEuroParams
from bubble_ros.input.stabilizer import StabilizerConfig


@dataclass(frozen=True)
class FieldDoc:
    """Description of one config field and, for a number, its inclusive allowed range."""

    description: str
    low: float | int | None = None
    high: float | int | None = None


def schema_docs(config_type: type, **texts: str) -> dict[str, FieldDoc]:
    """A FieldDoc per field of `config_type`: from its `ranged` declaration, else from `texts` (field order)."""
    out: dict[str, FieldDoc] = {}
    for f in dataclasses.fields(config_type):
        description, low, high, lo_open = describe(config_type, f.name)
        if lo_open:
            raise ValueError(f"{config_type.__name__}.{f.name}: a ROS parameter needs a closed range")
        if description and f.name in texts:
            raise ValueError(f"{config_type.__name__}.{f.name} is described by its declaration; drop the text")
        if description:
            out[f.name] = FieldDoc(f"{description}.", low, high)
        elif f.name in texts:
            out[f.name] = FieldDoc(texts[f.name])
    stale = set(texts) - set(out)
    if stale:
        raise ValueError(f"{config_type.__name__} has no field(s) {', '.join(sorted(stale))}")
    return out


FIELD_DOCS: dict[type, dict[str, FieldDoc]] = {
    StabilizerConfig: schema_docs(
        StabilizerConfig,
        camera_translation_m="Camera position in the world (x, y, z) in m; world is REP-103 (x forward, y left, z "
                             "up). 3 numbers.",
        camera_rotation="Which field gives the camera rotation: rpy (camera_rpy_rad) or quaternion "
                        "(camera_quaternion_xyzw).",
        camera_rpy_rad="Camera-to-world rotation as roll, pitch, yaw in rad (fixed axes x, y, z, as ROS); used with "
                       "camera_rotation=rpy. 3 numbers.",
        camera_quaternion_xyzw="Camera-to-world rotation as a quaternion (x, y, z, w), normalised here; used with "
                               "camera_rotation=quaternion. 4 numbers, nonzero norm.",
        volume_min_m="Lower corner of the installation volume in the world, m; wrists outside are rejected "
                     "(out_of_volume). 3 numbers, each below volume_max_m.",
        volume_max_m="Upper corner of the installation volume in the world, m. 3 numbers.",
        method="Wrist filter: one_euro (default), bspline_foaw (the paper's, sec. 4), holt (Kinect SDK) or none.",
        left_joint="Skeleton joint that drives the left wand (a name of input/skeleton.py JOINT_NAMES).",
        right_joint="Skeleton joint that drives the right wand.",
        left_elbow_joint="Elbow for the gate's forearm-length check of the left hand (skipped if the skeleton lacks "
                         "it).",
        right_elbow_joint="Elbow for the gate's forearm-length check of the right hand.",
        rest_left_m="Left wand position in the world before anyone is tracked, m. 3 numbers.",
        rest_right_m="Right wand position in the world before anyone is tracked, m. 3 numbers.",
    ),
    BSplineFoawParams: schema_docs(BSplineFoawParams),
    OneEuroParams: schema_docs(OneEuroParams),
    HoltParams: schema_docs(HoltParams),
    GateParams: schema_docs(GateParams),
    BodySelectorConfig: schema_docs(
        BodySelectorConfig,
        sweet_spot_m="Camera-frame point (x and z used: floor distance): the visitor nearest it drives the wands, m. "
                     "3 numbers.",
        anchor_joint="Joint whose position places a body (for the sweet-spot distance).",
    ),
}
