"""The viewer layout sent with every recording: the installation in 3D, the hand paths, the main figures over time.

Entity paths are those RerunLogger writes (viz/scene.py) and the diagnostics the nodes publish
(`diagnostics/<status name>/<key>`). A series that a run never logs is simply an empty plot line.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from bubble_ros.viz import scene

SIMULATOR = f"{scene.DIAGNOSTICS}/bubble_ros/simulator"
STABILIZER = f"{scene.DIAGNOSTICS}/bubble_ros/stabilizer"
FILM_FIGURES = f"{scene.DIAGNOSTICS}/film"

# Eye of the 3D views: behind and left of the visitor's wands, looking at the film (world REP-103, z up).
EYE_POSITION = (-3.2, -2.6, 2.1)
EYE_TARGET = (-0.2, 0.0, 1.2)


def _series(name: str, *entities: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=scene.DIAGNOSTICS, contents=[f"+ {e}" for e in entities], name=name)


def _eye() -> rrb.EyeControls3D:
    return rrb.EyeControls3D(position=EYE_POSITION, look_target=EYE_TARGET, eye_up=(0.0, 0.0, 1.0))


def scene_view() -> rrb.Spatial3DView:
    """Film, wire, wands, droplets and both skeletons (under the camera), without the hand paths."""
    return rrb.Spatial3DView(origin=scene.WORLD, name="Installation",
                             contents=["+ $origin/**", f"- {scene.TRAJECTORIES}/**"], eye_controls=_eye())


def hand_paths_view() -> rrb.Spatial3DView:
    """The input's raw and smoothed wrist paths with the wands they became."""
    return rrb.Spatial3DView(origin=scene.WORLD, name="Hand paths (raw, smoothed)",
                             contents=[f"+ {scene.TRAJECTORIES}/**", f"+ {scene.WANDS}/**", f"+ {scene.CAMERA}"],
                             eye_controls=_eye())


def diagnostics_views() -> list[rrb.TimeSeriesView]:
    """The figures a person watching the installation asks for first."""
    return [
        _series("Real-time factor", f"{SIMULATOR}/real_time_factor", f"{SIMULATOR}/busy_fraction"),
        _series("Rates received (Hz)", f"{scene.RATES}/**"),
        _series("Soap solution", f"{FILM_FIGURES}/solution_level"),
        _series("Films and bubbles", f"{SIMULATOR}/films", f"{SIMULATOR}/bubbles", f"{SIMULATOR}/bursts",
                f"{FILM_FIGURES}/droplets"),
        _series("Step time (s)", f"{SIMULATOR}/time_total_s", f"{SIMULATOR}/callback_s"),
        _series("Input rejections", f"{STABILIZER}/rejected_speed_clamped", f"{STABILIZER}/rejected_gate_rejected",
                f"{STABILIZER}/rejected_out_of_volume", f"{STABILIZER}/rejected_not_tracked",
                f"{STABILIZER}/coalesced"),
    ]


def scene_blueprint() -> rrb.Blueprint:
    """3D scene left; hand paths and the main diagnostics right; every other figure in the last tab."""
    main, *more = diagnostics_views()
    right = rrb.Vertical(
        hand_paths_view(), main, more[0], more[1],
        rrb.Tabs(*more[2:], rrb.TimeSeriesView(origin=scene.DIAGNOSTICS, name="All diagnostics"), name="More"),
        row_shares=[3, 2, 2, 2, 3])
    return rrb.Blueprint(rrb.Horizontal(scene_view(), right, column_shares=[3, 2]),
                         rrb.BlueprintPanel(expanded=False), rrb.SelectionPanel(expanded=False),
                         rrb.TimePanel(timeline=scene.TIMELINE, expanded=True))
