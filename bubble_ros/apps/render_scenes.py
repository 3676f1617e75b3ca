"""render_scenes: run every paper scene offline (synthetic gesture -> hand input -> film) and draw it.

For each `config/scenes/<name>.yaml` the scene's synthetic gesture goes through the same hand pipeline
as the stabilizer node (BodySelector + WandStabilizer, default configs), the wand estimates drive
`SimulationDriver` by their stamps, and the headless rasteriser draws a contact sheet of a few moments
(`<out>/<scene>.png`), optionally a GIF; `--scenes all` adds an `overview.png` grid and an `index.md`.
No ROS, no display, one numba thread by default (the machine is shared).

Scenes run at the paper's Table 1 particle counts (`--max-particles` caps them for a quick run; every
picture states the count simulated next to the paper's). Each sheet's moments are picked from what happened
(pick_story: billowing film, pinch-off, a bubble floating free, the burst with droplets, the next film, the
drained end), not at fixed times. The wand handles drawn below the tips and the floor grid are props for
reading the picture, not simulated.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from enum import Enum
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.model import Control, FilmState
from bubble_ros.core.scene import InputSource, Scene, available_scenes, load_scene
from bubble_ros.core.simulation import FilmSnapshot, Simulation
from bubble_ros.core.tools import ToolKind
from bubble_ros.input.pipeline import HandInput
from bubble_ros.input.skeleton import JOINT_NAMES
from bubble_ros.input.synthetic import Gesture, SyntheticSource
from bubble_ros.render.raster import Camera, FilmBlend, Stick, render_snapshot, write_gif, write_png
from bubble_ros.render.thinfilm import ColourMode, false_colour

REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = REPO / "docs" / "img" / "scenes"
# The visitor stands at the world origin facing -x; the Kinect is at (-2.5, 0, 1.05). The render eye sits
# on the camera side, a bit to the visitor's right and above, looking at the film.
REFERENCE_EYE = np.array([-2.2, -0.8, 1.6])
REFERENCE_TARGET = np.array([-0.35, 0.0, 1.0])
VIEW_DIRECTION = (REFERENCE_EYE - REFERENCE_TARGET) / np.linalg.norm(REFERENCE_EYE - REFERENCE_TARGET)
FOV_Y_DEG = 40.0
FILL = 0.78                  # share of the smaller image side the film's bounding box may span
DIVERGED_M = 2.0            # film particles farther than this outside the wire's box: the film blew up
BURST_DROPLETS = 20         # this many new droplets in one frame count as a burst
BURST_GAP_S = 1.0           # ... unless another burst was counted less than this long ago
CAPTURE_DT_S = 0.1           # snapshots kept every this many simulated seconds (GIF frames, moment candidates)
BACKDROP_TOP, BACKDROP_BOTTOM = (16, 20, 33), (4, 5, 9)
INK = (226, 230, 240)
DIM_INK = (150, 158, 178)
ACCENT = (255, 214, 120)
WAND_RGB = (150, 104, 62)    # wooden handles
TIP_RGB = (235, 235, 245)
FLOOR_RGB = (26, 32, 46)
WAND_LENGTH_M = 0.45
HEADER_PX = 54
VISITOR_RGB = (40, 46, 64)
SILHOUETTE_BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "spine_navel"), ("spine_navel", "spine_chest"), ("spine_chest", "neck"),
    ("spine_chest", "shoulder_left"), ("shoulder_left", "elbow_left"), ("elbow_left", "wrist_left"),
    ("spine_chest", "shoulder_right"), ("shoulder_right", "elbow_right"), ("elbow_right", "wrist_right"),
    ("pelvis", "hip_left"), ("hip_left", "knee_left"), ("knee_left", "ankle_left"), ("ankle_left", "foot_left"),
    ("pelvis", "hip_right"), ("hip_right", "knee_right"), ("knee_right", "ankle_right"),
    ("ankle_right", "foot_right"),
)
FILM_OPACITY = 0.45          # per face, screen-blended: folds brighten without clipping to white
HIGHLIGHT = 0.5              # mirrored key light on the film


class ModeChoice(Enum):
    """Colour mode of a scene's pictures: per-scene automatic, or forced for every scene."""

    AUTO = "auto"
    INTERFERENCE = "interference"
    THICKNESS = "thickness"
    AIR_FLOW = "air_flow"


class Event(Enum):
    """Things that happen between captures and make a moment worth showing."""

    NONE = ""
    PINCH_OFF = "pinch-off"
    BURST = "burst"
    NEW_FILM = "new film"


@dataclass
class Captured:
    """One kept frame: simulated time, the snapshot and what happened since the previous capture."""

    time_s: float
    snapshot: FilmSnapshot
    event: Event = Event.NONE
    body: np.ndarray | None = None   # visitor joints (J,3), world frame, in JOINT_NAMES order


@dataclass
class SceneRun:
    """Result of running one scene offline."""

    scene: Scene
    paper_particles: int
    captures: list[Captured] = field(default_factory=list)
    gesture_end_s: float = 0.0
    simulated_s: float = 0.0
    wall_s: float = 0.0
    stopped: str | None = None     # why the run ended early (simulation error), None when it ran through


def is_drainage(scene: Scene, mode: ColourMode) -> bool:
    """Whether the scene's sheet ends on its most drained moment: thickness colour, or paper Fig. 8/9."""
    return mode is ColourMode.THICKNESS or (scene.figure or "").lower() in ("8", "9")


def mode_for(scene: Scene, choice: ModeChoice = ModeChoice.AUTO) -> ColourMode:
    """Colour mode: thickness for the drainage figure (paper Fig. 8), air flow for Fig. 12b (Fig. 13)."""
    if choice is not ModeChoice.AUTO:
        return ColourMode(choice.value)
    figure = (scene.figure or "").lower()
    if figure == "8":
        return ColourMode.THICKNESS
    if figure == "12b":
        return ColourMode.AIR_FLOW
    return ColourMode.INTERFERENCE


def reduced_scene(scene: Scene, max_particles: int | None, max_seconds: float | None) -> Scene:
    """The scene with at most max_particles film particles and at most max_seconds of input."""
    tool, inp = scene.tool, scene.input
    if max_particles is not None and tool.particles > max_particles:
        tool = dataclasses.replace(tool, particles=int(max_particles))
    if max_seconds is not None and inp.duration_s > max_seconds:
        inp = dataclasses.replace(inp, duration_s=float(max_seconds))
    return dataclasses.replace(scene, tool=tool, input=inp)


def gesture_of(scene: Scene) -> Gesture:
    """The synthetic gesture a scene's input names (ValueError for bag input or an unknown gesture)."""
    if scene.input.source is InputSource.BAG:
        raise ValueError("bag input; render it with bubble_render_bag instead")
    return Gesture(scene.input.source.value)


def wand_controls(scene: Scene) -> Iterator[tuple[int, Control, np.ndarray]]:
    """(stamp_ns, Control, visitor joints (J,3) in world) of the scene's gesture after body selection and the
    wand stabiliser; the joints are the gesture's noise-free pose, only drawn as a silhouette."""
    source = SyntheticSource(gesture_of(scene), seed=scene.input.seed, duration_s=scene.input.duration_s)
    hands = HandInput()
    for sample in source:
        estimate = hands.step(sample.noisy, sample.truth.stamp_ns)
        if estimate is None:
            continue
        body = np.array([hands.stabilizer.camera_to_world(p) for p in sample.truth.positions])
        left, right = estimate.left, estimate.right
        yield estimate.stamp_ns, Control(left=np.asarray(left.position, np.float64),
                                         right=np.asarray(right.position, np.float64),
                                         left_velocity=np.asarray(left.velocity, np.float64),
                                         right_velocity=np.asarray(right.velocity, np.float64),
                                         left_tracked=bool(left.tracked), right_tracked=bool(right.tracked)), body


def _event(previous: FilmSnapshot | None, snap: FilmSnapshot) -> Event:
    """What changed from the previous frame: a new bubble, a burst (film state or a droplet spray), a new film."""
    if previous is None:
        return Event.NONE
    before, after = np.bincount(previous.film_states, minlength=3), np.bincount(snap.film_states, minlength=3)
    if after[FilmState.BUBBLE] > before[FilmState.BUBBLE]:
        return Event.PINCH_OFF
    if after[FilmState.BURSTING] > before[FilmState.BURSTING] or (
            len(snap.droplet_radii) > len(previous.droplet_radii) + BURST_DROPLETS):
        return Event.BURST
    if after[FilmState.ATTACHED] > before[FilmState.ATTACHED]:
        return Event.NEW_FILM
    return Event.NONE


def run_scene(scene: Scene, paper_particles: int | None = None, capture_dt_s: float = CAPTURE_DT_S) -> SceneRun:
    """Simulate the scene by the stamps of its gesture, keeping a snapshot every capture_dt_s, at events and
    every frame while a film bursts."""
    started = time.perf_counter()
    run = SceneRun(scene, paper_particles or scene.tool.particles)
    source = SyntheticSource(gesture_of(scene), seed=scene.input.seed, duration_s=scene.input.duration_s)
    run.gesture_end_s = min(max(source.left_track.end_s, source.right_track.end_s), scene.input.duration_s)
    simulation = Simulation(scene)
    driver = SimulationDriver(simulation)
    previous: FilmSnapshot | None = None
    next_capture = 0.0
    last_burst = -np.inf
    try:
        for stamp_ns, control, body in wand_controls(scene):
            result = driver.on_control(stamp_ns, control)
            if result is None:
                continue
            snap = result.snapshot
            event = _event(previous, snap)
            if event is Event.BURST:   # a crack front spreads over many frames: one burst per second at most
                if simulation.time - last_burst < BURST_GAP_S:
                    event = Event.NONE
                else:
                    last_burst = simulation.time
            bursting = bool(np.any(np.asarray(snap.film_states) == FilmState.BURSTING))
            # every frame while a crack runs (it crosses a film in about 0.1 s), else every capture_dt_s
            if simulation.time >= next_capture - 1e-9 or event is not Event.NONE or bursting:
                run.captures.append(Captured(simulation.time, snap, event, body))
                while next_capture <= simulation.time + 1e-9:
                    next_capture += capture_dt_s
            previous = snap
    except Exception as exc:   # noqa: BLE001 - a failing core must not stop the other scenes' pictures
        run.stopped = f"{type(exc).__name__}: {exc}"
        if previous is not None and (not run.captures or run.captures[-1].snapshot is not previous):
            run.captures.append(Captured(simulation.time, previous))
    run.simulated_s = simulation.time
    run.wall_s = time.perf_counter() - started
    return run


class Story(Enum):
    """What a picked moment shows (the paper's figures tell these)."""

    SPREAD = ""                      # a moment spread in time, no event of its own
    BILLOW = "billowing"
    PINCH_OFF = "pinch-off"
    FREE = "floating free"
    BURST = "burst"
    NEXT_FILM = "next film"
    DRAINED = "drained"


@dataclass(frozen=True)
class Features:
    """What one capture holds, for picking moments: film counts, droplets, how far the farthest bubble is from
    the wire (m, 0 with no bubble), how much the attached film bulges (m), its particle count and how many
    particles the bursting films have left."""

    time_s: float
    event: Event = Event.NONE
    attached: int = 0
    bubbles: int = 0
    bursting: int = 0
    droplets: int = 0
    free_m: float = 0.0
    bulge_m: float = 0.0
    film_particles: int = 0
    bursting_particles: int = 0
    top_nm: float = 0.0        # median thickness of the attached film's highest tenth of particles, nm
    bottom_nm: float = 0.0     # ... and of its lowest tenth (drainage thins the top, thickens the bottom)


@dataclass(frozen=True)
class Pick:
    """A picked moment: the capture's index, what it shows, and a short note (distance, droplets, particles)."""

    index: int
    story: Story
    note: str = ""


FREE_MIN_M = 0.1        # a bubble this far from the wire (nearest particles) counts as free of the wands
FREE_GOAL_M = 0.3       # ... and the first one this far is shown (else the farthest one)
NEXT_FILM_SETTLE_S = 0.6  # the next film is shown this long after it spans the wire (or just before its pinch-off)
WIRE_SAMPLE = 256       # wire points used for the bubble-to-wire distance
FILM_SAMPLE = 2000      # bubble particles used for it


def _bulge(points: np.ndarray) -> float:
    """RMS distance of points from their best-fit plane (m): how far a film billows out of the wire's plane."""
    if len(points) < 3:
        return 0.0
    points = points[:: max(1, len(points) // FILM_SAMPLE)]
    return float(np.linalg.svd(points - points.mean(axis=0), compute_uv=False)[-1] / np.sqrt(len(points)))


def _gap_to_wire(points: np.ndarray, wire: np.ndarray) -> float:
    """Smallest distance (m) from a (subsampled) film to the (subsampled) wire; inf without a wire."""
    if not len(points) or not len(wire):
        return float("inf")
    a = points[:: max(1, len(points) // FILM_SAMPLE)]
    b = wire[:: max(1, len(wire) // WIRE_SAMPLE)]
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2).min()))


def _top_bottom_nm(points: np.ndarray, thickness: np.ndarray) -> tuple[float, float]:
    """Median thickness (nm) of the highest and of the lowest tenth of a film's particles."""
    if len(points) < 10 or len(thickness) != len(points):
        return 0.0, 0.0
    order = np.argsort(points[:, 2])
    tenth = max(1, len(order) // 10)
    return float(np.median(thickness[order[-tenth:]]) * 1e9), float(np.median(thickness[order[:tenth]]) * 1e9)


def features(capture: Captured) -> Features:
    """The Features of one capture (non-finite particles ignored)."""
    snap = capture.snapshot
    x = np.asarray(snap.positions, np.float64).reshape(-1, 3)
    wire = np.asarray(snap.wire, np.float64).reshape(-1, 3)
    wire = wire[np.all(np.isfinite(wire), axis=1)]
    offsets = np.asarray(snap.film_offsets, np.int64)
    states = np.asarray(snap.film_states, np.int64)
    counts = np.bincount(states, minlength=3)
    thickness = np.asarray(snap.thickness, np.float64)
    free, bulge, film_particles, burning, top, bottom = 0.0, 0.0, 0, 0, 0.0, 0.0
    for k, state in enumerate(states):
        part = x[offsets[k]:offsets[k + 1]]
        finite = np.all(np.isfinite(part), axis=1)
        part, e = part[finite], thickness[offsets[k]:offsets[k + 1]][finite]
        burning += len(part) if state == FilmState.BURSTING else 0
        if state == FilmState.BUBBLE:
            gap = _gap_to_wire(part, wire)
            free = max(free, gap if np.isfinite(gap) else 0.0)
        elif state == FilmState.ATTACHED and len(part) > film_particles:
            bulge, film_particles = _bulge(part), len(part)
            top, bottom = _top_bottom_nm(part, e)
    return Features(capture.time_s, capture.event, int(counts[FilmState.ATTACHED]), int(counts[FilmState.BUBBLE]),
                    int(counts[FilmState.BURSTING]), len(snap.droplet_radii), free, bulge, film_particles, burning,
                    top, bottom)


def _first(feats: Sequence[Features], event: Event, after: int = -1) -> int | None:
    """Index of the first capture after `after` with this event, None if there is none."""
    return next((i for i, f in enumerate(feats) if i > after and f.event is event), None)


def _story_picks(feats: Sequence[Features], drainage: bool) -> list[Pick]:
    """The moments that tell the scene's story, in story order: billowing film, pinch-off, free bubble, burst
    with droplets, the next (smaller) film; for a drainage scene also the end (most drained)."""
    picks: list[Pick] = []
    pinch = _first(feats, Event.PINCH_OFF)
    before = [i for i in range(len(feats) if pinch is None else max(pinch - 1, 1)) if feats[i].attached]
    if before:
        best = max(before, key=lambda i: feats[i].bulge_m)
        if feats[best].bulge_m > 0.0:
            picks.append(Pick(best, Story.BILLOW, f"bulge {100 * feats[best].bulge_m:.0f} cm"))
    if pinch is not None:
        picks.append(Pick(pinch, Story.PINCH_OFF))
        free = [i for i in range(pinch, len(feats)) if feats[i].bubbles and feats[i].free_m >= FREE_MIN_M]
        if free:
            far = next((i for i in free if feats[i].free_m >= FREE_GOAL_M), max(free, key=lambda i: feats[i].free_m))
            picks.append(Pick(far, Story.FREE, f"{100 * feats[far].free_m:.0f} cm from the wands"))
    burst = [i for i, f in enumerate(feats) if f.bursting and f.droplets]
    if burst:   # mid-burst: droplets flying and film left to burn (the largest product of the two)
        first_burst = feats[burst[0]].time_s
        spreading = [i for i in burst if feats[i].time_s - first_burst < BURST_GAP_S]
        best = max(spreading, key=lambda i: (feats[i].droplets * max(feats[i].bursting_particles, 1), i))
        picks.append(Pick(best, Story.BURST, f"{feats[best].droplets:,} droplets"))
    first_film = feats[0].film_particles if feats else 0
    new = _first(feats, Event.NEW_FILM, after=-1 if pinch is None else pinch)
    if new is not None:
        settle = feats[new].time_s + NEXT_FILM_SETTLE_S
        stop = _first(feats, Event.PINCH_OFF, after=new)
        span = [i for i in range(new, len(feats) if stop is None else stop) if feats[i].time_s <= settle + 1e-9]
        k = span[-1] if span else new
        picks.append(Pick(k, Story.NEXT_FILM, f"{feats[k].film_particles:,} particles (first {first_film:,})"))
    if drainage and feats:
        end = feats[-1]
        note = f"top {end.top_nm:.0f} nm, bottom {end.bottom_nm:.0f} nm" if end.film_particles else ""
        picks.append(Pick(len(feats) - 1, Story.DRAINED, note))
    return picks


def pick_story(feats: Sequence[Features], count: int, drainage: bool = False) -> list[Pick]:
    """At most count moments in time order: the story's moments first (see _story_picks), the rest spread over
    the run; a capture is shown once."""
    if not feats:
        return []
    count = max(1, count)
    chosen: dict[int, Pick] = {}
    for pick in _story_picks(feats, drainage):
        if len(chosen) < count and pick.index not in chosen:
            chosen[pick.index] = pick
    times = np.array([f.time_s for f in feats])
    while len(chosen) < min(count, len(feats)):   # fill in: the capture farthest in time from those chosen
        if chosen:
            gap = np.min(np.abs(times[:, None] - times[None, sorted(chosen)]), axis=1)
        else:   # nothing happened: start in the middle
            gap = -np.abs(times - 0.5 * (times[0] + times[-1]))
        gap[list(chosen)] = -np.inf
        k = int(np.argmax(gap))
        chosen[k] = Pick(k, Story.SPREAD)
    return [chosen[i] for i in sorted(chosen)]


def pick_moments(run: SceneRun, count: int, drainage: bool = False) -> list[tuple[Captured, Pick]]:
    """The run's captures to show (see pick_story), with what each shows."""
    feats = [features(c) for c in run.captures]
    return [(run.captures[p.index], p) for p in pick_story(feats, count, drainage)]


def wand_tips(snap: FilmSnapshot, kind: ToolKind) -> list[np.ndarray]:
    """Where the visitor holds the wire: the two rope tips, or the ring point nearest the hand below it."""
    wire = np.asarray(snap.wire, np.float64).reshape(-1, 3)
    if len(wire) < 2:
        return []
    if kind is ToolKind.TWO_WAND:
        return [wire[0], wire[len(wire) // 2]]
    centre = wire.mean(axis=0)
    score = (wire - centre) @ np.array([0.6, 0.0, -0.8])   # towards the visitor and down
    return [wire[int(np.argmax(score))]]


def visitor_sticks(body: np.ndarray) -> list[Stick]:
    """The visitor as a dark silhouette: limbs and torso as tubes, the head as a ball."""
    index = {name: k for k, name in enumerate(JOINT_NAMES)}
    sticks = []
    for a, b in SILHOUETTE_BONES:
        if a in index and b in index:
            radius = 0.06 if "spine" in a or a == "pelvis" else 0.035
            sticks.append(Stick(tuple(body[index[a]]), tuple(body[index[b]]), radius, VISITOR_RGB, 0.5))
    if "head" in index:
        head = body[index["head"]]
        sticks.append(Stick(tuple(head), tuple(head + [0.0, 0.0, 0.02]), 0.1, VISITOR_RGB, 0.5))
    return sticks


def scene_sticks(snap: FilmSnapshot, kind: ToolKind, body: np.ndarray | None = None) -> list[Stick]:
    """Wand handles (drawn from each tip down towards the visitor), the visitor and a faint floor grid."""
    sticks: list[Stick] = [] if body is None else visitor_sticks(body)
    toward_visitor = np.array([0.3, 0.0, -0.95])
    toward_visitor /= np.linalg.norm(toward_visitor)
    for tip in wand_tips(snap, kind):
        side = np.array([0.0, np.sign(tip[1]) * 0.15, 0.0])
        direction = toward_visitor + side
        direction /= np.linalg.norm(direction)
        sticks.append(Stick(tuple(tip), tuple(tip + WAND_LENGTH_M * direction), 0.011, WAND_RGB))
        sticks.append(Stick(tuple(tip), tuple(tip + 0.012 * direction), 0.016, TIP_RGB, 0.4))
    for k in np.arange(-2.0, 2.01, 0.5):
        sticks.append(Stick((k - 0.35, -2.0, 0.0), (k - 0.35, 2.0, 0.0), 0.004, FLOOR_RGB, 0.0))
        sticks.append(Stick((-2.35, k, 0.0), (1.65, k, 0.0), 0.004, FLOOR_RGB, 0.0))
    return sticks


def drawable(snap: FilmSnapshot) -> tuple[FilmSnapshot, int]:
    """The snapshot without non-finite parts (such droplets, triangles on such vertices or on vertices blown
    farther than DIVERGED_M off the wire), and how many particles were non-finite; the renderer refuses
    non-finite input, and a picture of the rest still helps."""
    x = np.asarray(snap.positions, np.float64).reshape(-1, 3)
    bad = ~np.all(np.isfinite(x), axis=1)
    wire = np.asarray(snap.wire, np.float64).reshape(-1, 3)
    far = np.zeros(len(x), bool)
    if len(wire) and np.all(np.isfinite(wire)):   # blown-up particles: their triangles would cover the frame
        low, high = wire.min(axis=0) - DIVERGED_M, wire.max(axis=0) + DIVERGED_M
        with np.errstate(invalid="ignore"):
            far = ~bad & np.any((x < low) | (x > high), axis=1)
    drops = np.asarray(snap.droplet_positions, np.float64).reshape(-1, 3)
    radii = np.asarray(snap.droplet_radii, np.float64).reshape(-1)
    good_drop = np.all(np.isfinite(drops), axis=1) & np.isfinite(radii)
    values_ok = np.all(np.isfinite(snap.thickness)) and np.all(np.isfinite(snap.air_flow))
    if not bad.any() and not far.any() and good_drop.all() and values_ok and np.all(np.isfinite(snap.wire)):
        return snap, 0
    tri = np.asarray(snap.triangles, np.int64).reshape(-1, 3)
    keep = ~(bad | far)[tri].any(axis=1) if len(tri) else np.zeros(0, bool)
    fill = x[~bad][0] if (~bad).any() else np.zeros(3)
    x = np.where(bad[:, None], fill, x)
    clean = dataclasses.replace(
        snap, positions=x.astype(np.float32), triangles=np.asarray(snap.triangles)[keep],
        thickness=np.nan_to_num(np.asarray(snap.thickness, np.float32), nan=0.0, posinf=0.0, neginf=0.0),
        air_flow=np.nan_to_num(np.asarray(snap.air_flow, np.float32), nan=0.0, posinf=0.0, neginf=0.0),
        wire=np.nan_to_num(np.asarray(snap.wire, np.float32)),
        droplet_positions=np.asarray(snap.droplet_positions)[good_drop],
        droplet_radii=np.asarray(snap.droplet_radii)[good_drop],
        droplet_velocities=np.asarray(snap.droplet_velocities).reshape(-1, 3)[good_drop]
        if len(np.asarray(snap.droplet_velocities).reshape(-1, 3)) == len(good_drop) else snap.droplet_velocities)
    return clean, int(bad.sum() + (~good_drop).sum())


def diverged(snap: FilmSnapshot, margin_m: float = DIVERGED_M) -> int:
    """How many film particles lie more than margin_m outside the wire's bounding box (a blown-up film)."""
    points = np.asarray(snap.positions, np.float64).reshape(-1, 3)
    wire = np.asarray(snap.wire, np.float64).reshape(-1, 3)
    if not len(points) or not len(wire):
        return 0
    low, high = wire.min(axis=0) - margin_m, wire.max(axis=0) + margin_m
    return int(np.sum(np.any((points < low) | (points > high), axis=1)))


def view_direction(cloud: np.ndarray, min_cos: float = 0.55) -> np.ndarray:
    """Unit vector film -> eye: the visitor's-side reference, turned towards the film's face when that
    would see the film (best-fit plane of the points) more edge-on than arccos(min_cos)."""
    if len(cloud) < 3:
        return VIEW_DIRECTION.copy()
    centred = cloud - cloud.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    if normal @ VIEW_DIRECTION < 0.0:
        normal = -normal
    direction = VIEW_DIRECTION.copy()
    for _ in range(20):
        if direction @ normal >= min_cos:
            break
        direction = direction + 0.25 * normal
        direction /= np.linalg.norm(direction)
    if direction[2] < 0.15:   # keep looking slightly down on it, as from a visitor's eye height
        direction[2] = 0.15
        direction /= np.linalg.norm(direction)
    return direction


def auto_camera(snapshots: Sequence[FilmSnapshot], width: int, height: int) -> Camera:
    """Camera on the visitor's-side view direction, framing the films and wires of all snapshots.

    Film particles are trimmed to their 0.5-99.5 % range (a stray particle does not zoom out); wire points
    are all kept, so the wand tips stay in the picture."""
    snapshots = [drawable(s)[0] for s in snapshots]
    films = [np.asarray(s.positions, np.float64).reshape(-1, 3) for s in snapshots]
    wires = [np.asarray(s.wire, np.float64).reshape(-1, 3) for s in snapshots]
    film = np.vstack([p for p in films if len(p)] or [np.zeros((0, 3))])
    wire_all = np.vstack([w for w in wires if len(w)] or [np.zeros((0, 3))])
    if len(film) and len(wire_all):   # a blown-up film must not push the wire out of the picture
        low, high = wire_all.min(axis=0) - DIVERGED_M, wire_all.max(axis=0) + DIVERGED_M
        film = film[np.all((film >= low) & (film <= high), axis=1)]
    if len(film):
        low, high = np.percentile(film, 0.5, axis=0), np.percentile(film, 99.5, axis=0)
        film = film[np.all((film >= low) & (film <= high), axis=1)]
        film = film[:: max(1, len(film) // 20000)]
    cloud = np.vstack([film, *[w for w in wires if len(w)]])
    if not len(cloud):
        cloud = REFERENCE_TARGET[None, :].copy()
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    centre = 0.5 * (low + high)
    direction = view_direction(cloud)
    distance = 2.0
    for _ in range(5):   # the projected extent scales with 1/distance: a few fixed-point steps fit it
        camera = Camera(tuple(centre + distance * direction), tuple(centre), fov_y_deg=FOV_Y_DEG)
        screen = camera.project(cloud, width, height)
        mid_x, mid_y = 0.5 * (screen[:, 0].min() + screen[:, 0].max()), 0.5 * (screen[:, 1].min() + screen[:, 1].max())
        half_w = 0.5 * np.ptp(screen[:, 0]) / (0.5 * width)
        half_h = 0.5 * np.ptp(screen[:, 1]) / (0.5 * height)
        # re-centre on the projected middle, then scale the distance to fill FILL of the frame
        right, true_up, _ = camera.basis()
        focal = camera.focal_px(height)
        centre = centre + distance * ((mid_x - 0.5 * width) * right - (mid_y - 0.5 * height) * true_up) / focal
        distance = float(np.clip(distance * max(half_w, half_h) / FILL, 0.9, 8.0))
    return Camera(tuple(centre + distance * direction), tuple(centre), fov_y_deg=FOV_Y_DEG)


def value_range(mode: ColourMode, snapshots: Sequence[FilmSnapshot]) -> tuple[float, float] | None:
    """One false-colour range for all moments of a scene (2-98 % of their values), None for interference."""
    if mode is ColourMode.INTERFERENCE:
        return None
    snapshots = [drawable(s)[0] for s in snapshots]
    if mode is ColourMode.THICKNESS:
        values = np.concatenate([np.asarray(s.thickness, np.float64) for s in snapshots] or [np.zeros(1)])
    else:
        values = np.abs(np.concatenate([np.asarray(s.air_flow, np.float64) for s in snapshots] or [np.zeros(1)]))
    if not values.size:
        return (0.0, 1.0)
    low, high = (float(v) for v in np.percentile(values, [2.0, 98.0]))
    if mode is ColourMode.AIR_FLOW:
        low = 0.0
    return (low, high if high > low else low + 1e-12)


def _font(size: int) -> ImageFont.FreeTypeFont:
    """Pillow's bundled scalable font (the same glyphs on every machine)."""
    font = ImageFont.load_default(size=size)
    if not isinstance(font, ImageFont.FreeTypeFont):   # Pillow without FreeType: bitmap font, fixed size
        raise RuntimeError("render_scenes needs Pillow with FreeType for its labels")
    return font


def _fmt_count(n: int) -> str:
    return f"{n:,}"


@lru_cache(maxsize=8)
def backdrop(width: int, height: int) -> np.ndarray:
    """Dark-room backdrop float (H,W,3): lighter above, darker towards the floor, a soft vignette."""
    v = np.linspace(0.0, 1.0, height)[:, None, None]
    top, bottom = np.asarray(BACKDROP_TOP, np.float64), np.asarray(BACKDROP_BOTTOM, np.float64)
    image = np.broadcast_to(top + (bottom - top) * v, (height, width, 3)).copy()
    x = np.linspace(-1.0, 1.0, width)[None, :]
    y = np.linspace(-1.0, 1.0, height)[:, None]
    image *= (1.0 - 0.35 * np.clip(0.5 * (x * x + y * y), 0.0, 1.0))[:, :, None]
    image.setflags(write=False)
    return image


def draw_frame(run: SceneRun, moment: Captured, camera: Camera, width: int, height: int, mode: ColourMode,
               values: tuple[float, float] | None, visitor: bool = False, pick: Pick | None = None) -> np.ndarray:
    """One rendered moment with its time, particle count and what it shows (the pick's story and note, else the
    capture's event) written on it (and the visitor)."""
    snap, non_finite = drawable(moment.snapshot)
    body = moment.body if visitor else None
    image = render_snapshot(snap, camera, width, height, mode, value_range=values,
                            sticks=scene_sticks(snap, run.scene.tool.kind, body), background=backdrop(width, height),
                            blend=FilmBlend.SCREEN, film_opacity=FILM_OPACITY, highlight=HIGHLIGHT)
    picture = Image.fromarray(image).convert("RGBA")
    overlay = Image.new("RGBA", picture.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(overlay)
    big, small = _font(max(11, height // 18)), _font(max(10, height // 26))
    states = np.bincount(np.asarray(snap.film_states, np.int64), minlength=3)
    lines = [f"{_fmt_count(len(snap.positions))} particles", f"films {states[0]}  bubbles {states[1]}"
             + (f"  bursting {states[2]}" if states[2] else "")]
    if len(snap.droplet_radii):
        lines.append(f"{_fmt_count(len(snap.droplet_radii))} droplets")
    if non_finite:
        lines.append(f"NON-FINITE: {_fmt_count(non_finite)} particles/droplets not drawn")
    blown = diverged(moment.snapshot)
    if blown:
        lines.append(f"DIVERGED: {_fmt_count(blown)} particles > {DIVERGED_M:g} m off the wire")
    title = f"t = {moment.time_s:4.1f} s"
    big_h, small_h = int(big.size), int(small.size)
    box_w = 16 + max([draw.textlength(title, font=big)] + [draw.textlength(x, font=small) for x in lines])
    box_h = 12 + big_h + 4 + len(lines) * (small_h + 3)
    draw.rounded_rectangle((2, 2, int(box_w), box_h), radius=6, fill=(0, 0, 0, 120))   # readable over film
    draw.text((8, 6), title, font=big, fill=INK + (255,))
    y = 8 + big_h + 4
    for line in lines:
        draw.text((8, y), line, font=small, fill=DIM_INK + (255,))
        y += small_h + 3
    headline, note = (pick.story.value, pick.note) if pick is not None else (moment.event.value, "")
    if headline:
        w = max(draw.textlength(headline, font=big), draw.textlength(note, font=small) if note else 0.0)
        bottom = 12 + big_h + (small_h + 4 if note else 0)
        draw.rounded_rectangle((width - 16 - int(w), 2, width - 2, bottom), radius=6, fill=(0, 0, 0, 120))
        draw.text((width - 8, 6), headline, font=big, fill=ACCENT + (255,), anchor="ra")
        if note:
            draw.text((width - 8, 10 + big_h), note, font=small, fill=INK + (255,), anchor="ra")
    return np.asarray(Image.alpha_composite(picture, overlay).convert("RGB"))


def _legend(draw: ImageDraw.ImageDraw, x: int, y: int, mode: ColourMode, values: tuple[float, float]) -> None:
    """Colour bar of the false-colour ramp with its range."""
    bar_w, bar_h = 180, 10
    ramp = false_colour(np.linspace(0.0, 1.0, bar_w), (0.0, 1.0))
    for i in range(bar_w):
        draw.line([(x + i, y), (x + i, y + bar_h)], fill=tuple(int(c) for c in ramp[i]))
    font = _font(12)
    if mode is ColourMode.THICKNESS:
        low, high, unit, label = values[0] * 1e9, values[1] * 1e9, "nm", "film thickness"
    else:
        low, high, unit, label = values[0], values[1], "", "air flow |a|"
    draw.text((x, y + bar_h + 3), f"{low:.3g}", font=font, fill=DIM_INK)
    draw.text((x + bar_w, y + bar_h + 3), f"{high:.3g} {unit}".strip(), font=font, fill=DIM_INK, anchor="ra")
    draw.text((x + bar_w // 2, y - 3), label, font=font, fill=DIM_INK, anchor="md")


def scene_order(name: str) -> tuple[int, int, str]:
    """Sort key: the demo first, then paper figures in numeric order (fig8, fig9, fig10a, ...)."""
    digits = "".join(ch for ch in name if ch.isdigit())
    return (0 if not digits else 1, int(digits) if digits else 0, name)


def scene_title(run: SceneRun) -> str:
    """'fig10a · Kim & Park 2017 Fig. 10a' (or the bare name for scenes without a figure)."""
    figure = run.scene.figure
    return f"{run.scene.name} \u00b7 Kim & Park 2017, Fig. {figure}" if figure else f"{run.scene.name} \u00b7 demo"


def contact_sheet(run: SceneRun, moments: Sequence[Captured], width: int, height: int, mode: ColourMode,
                  camera: Camera | None = None, visitor: bool = False, picks: Sequence[Pick] | None = None,
                  columns: int | None = None) -> np.ndarray:
    """Moments in rows of `columns` (default all in one row) under a header with the scene, colour mode and
    particle counts; picks (one per moment) label what each shows."""
    camera = camera or auto_camera([m.snapshot for m in moments], width, height)
    values = value_range(mode, [m.snapshot for m in moments])
    gap = 4
    labels: Sequence[Pick | None] = picks if picks is not None else [None] * len(moments)
    panels = [draw_frame(run, m, camera, width, height, mode, values, visitor, pick)
              for m, pick in zip(moments, labels, strict=True)]
    columns = max(1, min(columns or len(panels), max(len(panels), 1)))
    rows = max(1, (len(panels) + columns - 1) // columns)
    total_w = columns * width + gap * (columns - 1)
    sheet = Image.new("RGB", (total_w, HEADER_PX + rows * height + gap * (rows - 1)), (2, 3, 6))
    draw = ImageDraw.Draw(sheet)
    draw.text((10, 6), scene_title(run), font=_font(20), fill=INK)
    scene = run.scene
    particles = scene.tool.particles
    reduced = f"{_fmt_count(particles)} particles (paper {_fmt_count(run.paper_particles)})" \
        if particles != run.paper_particles else f"{_fmt_count(particles)} particles"
    colour = {ColourMode.INTERFERENCE: "thin-film interference colour",
              ColourMode.THICKNESS: "thickness false colour (as paper Fig. 8)",
              ColourMode.AIR_FLOW: "air-flow false colour (as paper Fig. 13)"}[mode]
    info = (f"{scene.input.source.value} gesture \u00b7 {colour} \u00b7 {reduced}"
            f" \u00b7 {run.simulated_s:.1f} s simulated")
    if run.stopped:
        info += f" \u00b7 stopped: {run.stopped[:60]}"
    draw.text((10, 32), info, font=_font(13), fill=DIM_INK)
    if values is not None:
        _legend(draw, total_w - 200, 20, mode, values)
    for k, panel in enumerate(panels):
        corner = ((k % columns) * (width + gap), HEADER_PX + (k // columns) * (height + gap))
        sheet.paste(Image.fromarray(panel), corner)
    return np.asarray(sheet)


HERO_ORDER = (Story.FREE, Story.BURST, Story.PINCH_OFF, Story.BILLOW)   # the overview tile: the first shown


def hero(moments: Sequence[Captured], mode: ColourMode = ColourMode.INTERFERENCE,
         picks: Sequence[Pick] | None = None, burst_first: bool = False) -> int:
    """Index of the moment for the overview: the strongest air flow (air-flow mode), the last (thickness:
    drainage), else by story (a free bubble, a burst, a pinch-off, the billowing film; HERO_ORDER, the burst
    first for a bursting scene), else an event, else the most deformed film (farthest from a plane)."""
    if mode is ColourMode.AIR_FLOW:
        return max(range(len(moments)), key=lambda k: float(np.mean(np.abs(moments[k].snapshot.air_flow)))
                   if len(moments[k].snapshot.air_flow) else 0.0)
    if mode is ColourMode.THICKNESS:
        return len(moments) - 1
    order = (Story.BURST, *(s for s in HERO_ORDER if s is not Story.BURST)) if burst_first else HERO_ORDER
    for story in order:
        for k, pick in enumerate(picks or ()):
            if pick.story is story:
                return k
    for k, m in enumerate(moments):
        if m.event in (Event.PINCH_OFF, Event.BURST):
            return k
    return max(range(len(moments)),
               key=lambda k: _bulge(np.asarray(moments[k].snapshot.positions, np.float64).reshape(-1, 3)))


def overview(tiles: Sequence[tuple[SceneRun, np.ndarray]], columns: int = 4, note: str = "") -> np.ndarray:
    """Grid of one labelled frame per scene; note (how they were made) goes into the first free cell."""
    height, width = tiles[0][1].shape[:2]
    rows = (len(tiles) + columns - 1) // columns
    gap, label = 4, 22
    grid = Image.new("RGB", (columns * width + (columns - 1) * gap, rows * (height + label + gap) - gap), (2, 3, 6))
    draw = ImageDraw.Draw(grid)
    for k, (run, tile) in enumerate(tiles):
        x, y = (k % columns) * (width + gap), (k // columns) * (height + label + gap)
        draw.text((x + 6, y + 3), scene_title(run), font=_font(14), fill=INK)
        grid.paste(Image.fromarray(tile), (x, y + label))
    if note and len(tiles) % columns:
        k = len(tiles)
        x, y = (k % columns) * (width + gap) + 12, (k // columns) * (height + label + gap) + label + 12
        draw.multiline_text((x, y), note, font=_font(max(11, height // 24)), fill=DIM_INK, spacing=6)
    return np.asarray(grid)


def gif_frames(run: SceneRun, camera: Camera, width: int, height: int, mode: ColourMode,
               every_s: float, visitor: bool = False) -> list[np.ndarray]:
    """Frames of the whole run every every_s simulated seconds (one colour range for all)."""
    kept, next_t = [], -1.0
    for c in run.captures:
        if c.time_s >= next_t - 1e-9:
            kept.append(c)
            next_t = c.time_s + every_s
    values = value_range(mode, [c.snapshot for c in kept])
    return [draw_frame(run, c, camera, width, height, mode, values, visitor) for c in kept]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["all"], help="scene names or 'all' (default all)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--width", type=int, default=480, help="width of one moment in pixels (default 480)")
    parser.add_argument("--height", type=int, default=360, help="height of one moment in pixels (default 360)")
    parser.add_argument("--frames", type=int, default=6, help="moments per contact sheet (default 6)")
    parser.add_argument("--columns", type=int, default=0,
                        help="moments per row of a sheet (default 0: one row up to 4 moments, else two rows)")
    parser.add_argument("--gif", action="store_true", help="also write <scene>.gif of the whole run, every scene")
    parser.add_argument("--gif-scenes", nargs="*", default=["default"],
                        help="scenes that get a GIF without --gif (default: default)")
    parser.add_argument("--gif-fps", type=float, default=10.0, help="GIF frames per simulated second (default 10)")
    parser.add_argument("--gif-scale", type=float, default=1.0, help="GIF frame size relative to a moment")
    parser.add_argument("--max-particles", type=int, default=0,
                        help="cap on film particles per scene for quick runs (default 0: the paper's Table 1 counts)")
    parser.add_argument("--save-runs", type=Path, default=None,
                        help="also keep each simulated run as <dir>/<scene>.pkl (to redraw without simulating)")
    parser.add_argument("--load-runs", type=Path, default=None,
                        help="draw the runs kept by --save-runs in <dir> (same scene settings) instead of simulating")
    parser.add_argument("--max-seconds", type=float, default=None, help="cap on simulated seconds per scene")
    parser.add_argument("--mode", choices=[m.value for m in ModeChoice], default=ModeChoice.AUTO.value,
                        help="colour mode (default auto: thickness for fig8, air flow for fig12b)")
    parser.add_argument("--threads", type=int, default=1, help="numba threads (default 1: the machine is shared)")
    parser.add_argument("--visitor", action="store_true", help="draw the visitor's (noise-free) pose as a silhouette")
    parser.add_argument("--overview", action="store_true", help="write overview.png also for a list of scenes")
    parser.add_argument("--no-overview", action="store_true", help="do not write overview.png")
    args = parser.parse_args(argv)
    if args.width < 32 or args.height < 32:
        parser.error("--width and --height must be at least 32")
    if not 1 <= args.frames <= 8:
        parser.error("--frames must be in [1, 8]")
    if not 0 <= args.columns <= 8:
        parser.error("--columns must be in [0, 8]")
    if args.max_particles and args.max_particles < 50:
        parser.error("--max-particles must be 0 (paper counts) or at least 50 (the tool's lower bound)")
    if args.max_seconds is not None and not args.max_seconds > 0.0:
        parser.error("--max-seconds must be positive")
    return args


def main(argv: list[str] | None = None) -> int:
    """Console entry point: contact sheets (and GIFs) of the paper scenes, plus an overview grid."""
    args = parse_args(argv)
    args.command = " ".join(["bubble_render", *(sys.argv[1:] if argv is None else argv)])
    import numba

    threads = numba.get_num_threads()
    args.threads_used = max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(args.threads_used)
    try:
        return _render_all(args)
    finally:
        numba.set_num_threads(threads)


@dataclass
class SceneOutput:
    """What one scene produced: files, the overview tile and a row for index.md."""

    paths: list[Path]
    tile: np.ndarray | None
    row: str


def render_run(run: SceneRun, args: argparse.Namespace, mode: ColourMode) -> SceneOutput:
    """Contact sheet (and GIF, overview tile) of one finished run."""
    scene = run.scene
    chosen = pick_moments(run, args.frames, drainage=is_drainage(scene, mode))
    moments, picks = [c for c, _ in chosen], [p for _, p in chosen]
    camera = auto_camera([m.snapshot for m in moments], args.width, args.height)
    columns = args.columns or (len(moments) if len(moments) <= 4 else (len(moments) + 1) // 2)
    sheet = contact_sheet(run, moments, args.width, args.height, mode, camera, args.visitor, picks, columns)
    paths = [write_png(args.out / f"{scene.name}.png", sheet)]
    if args.gif or scene.name in args.gif_scenes:
        gw, gh = max(32, int(args.width * args.gif_scale)), max(32, int(args.height * args.gif_scale))
        frames = gif_frames(run, auto_camera([c.snapshot for c in run.captures], gw, gh), gw, gh, mode,
                            1.0 / args.gif_fps, args.visitor)
        paths.append(write_gif(args.out / f"{scene.name}.gif", frames, args.gif_fps))
    tile = None
    if args.overview:
        k = hero(moments, mode, picks, burst_first="burst" in (scene.description or "").lower())
        tile = draw_frame(run, moments[k], camera, args.width, args.height, mode,
                          value_range(mode, [m.snapshot for m in moments]), args.visitor, picks[k])
    summary = []
    for kind in (Event.PINCH_OFF, Event.BURST):
        times = [c.time_s for c in run.captures if c.event is kind]
        if times:
            summary.append(f"{len(times)} {kind.value}{'s' if len(times) > 1 else ''} (first {times[0]:.1f} s)")
    blown_at = next((c.time_s for c in run.captures if diverged(c.snapshot)), None)
    if blown_at is not None:
        summary.append(f"film diverged from {blown_at:.1f} s")
    shows = "; ".join(f"{p.story.value or 'spread'} {m.time_s:.1f} s" + (f" ({p.note})" if p.note else "")
                      for m, p in zip(moments, picks, strict=True))
    row = (f"| [{scene.name}]({scene.name}.png) | {scene.figure or 'demo'} | {scene.input.source.value} | "
           f"{mode.value} | {_fmt_count(scene.tool.particles)} of {_fmt_count(run.paper_particles)} | "
           f"{run.simulated_s:.1f} | {run.wall_s:.0f} | {', '.join(summary) or 'none'} | {shows} |"
           + (f" stopped: {run.stopped} |" if run.stopped else ""))
    return SceneOutput(paths, tile, row)


INDEX_HEAD = """# Scene pictures

Written by `python -m bubble_ros.apps.render_scenes` (`bubble_render`, `make render`): each scene's synthetic
gesture runs through the hand pipeline (default configs) and the film simulator offline, by message stamps;
the headless rasteriser draws the moments. Particles: simulated of the paper's (Table 1) count.

Each sheet shows the moments picked from what happened in the run (render_scenes.pick_story), not at fixed
times: the attached film when it billows most before the first pinch-off (*billowing*: its RMS distance from
its best-fit plane), the first *pinch-off*, a bubble *floating free* (the first capture with its nearest
particle >= 30 cm from the wire, else the farthest >= 10 cm), the first *burst* mid-way (the capture with
the largest product of droplets and particles left on the bursting film), the *next film* 0.6 s after it
spans the wire (before its own pinch-off; its particle count against the first film's), and for the
drainage scenes (fig8, fig9) the end, *drained* (median thickness of the film's top and bottom tenth). The
other tiles are spread in time. A scene without a kind of event has no tile of that kind. Simulated every
frame, kept every 0.1 s and every frame while a film bursts.

![overview](overview.png)

| scene | figure | gesture | colour | particles | simulated s | wall s (simulating) | events | tiles |
|---|---|---|---|---|---|---|---|---|
"""


def index_text(rows: Sequence[str], command: str, wall_s: float, simulating_s: float, load_start: str,
               load_end: str, loaded: int = 0, threads: int = 1) -> str:
    """index.md: the head, one row per scene and how the pictures were made (command, time, load)."""
    kept = (f" {loaded} of the {len(rows)} runs were kept ones (`--load-runs`): simulated by an earlier run with "
            "`--save-runs`, their wall column measured then, this run only drew them.") if loaded else ""
    return (INDEX_HEAD + "\n".join(rows) + "\n\n"
            f"Made with `{command}`: {wall_s / 60.0:.1f} min wall on this machine; simulating took "
            f"{simulating_s / 60.0:.1f} min (the sum of the wall column), "
            f"{'one numba thread' if threads == 1 else f'{threads} numba threads'}; load average "
            f"{load_start} at the start and {load_end} at the end.{kept}\n")


def _load() -> str:
    """The 1/5/15-minute load average as 'a b c'."""
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


class _RunUnpickler(pickle.Unpickler):
    """Unpickles kept runs; classes pickled under `__main__` (a `python -m` run) are this module's."""

    def find_class(self, module: str, name: str) -> Any:
        return super().find_class(__name__ if module == "__main__" else module, name)


def load_run(scene: Scene, load_dir: Path | None) -> SceneRun | None:
    """The run kept in load_dir/<name>.pkl for this very scene (same settings), else None."""
    if load_dir is not None and (load_dir / f"{scene.name}.pkl").is_file():
        with open(load_dir / f"{scene.name}.pkl", "rb") as f:
            kept = _RunUnpickler(f).load()   # a file this tool wrote (--save-runs), not untrusted input
        if isinstance(kept, SceneRun) and repr(kept.scene) == repr(scene):
            return kept
        print(f"{scene.name}: kept run in {load_dir} has other settings; simulating", flush=True)
    return None


def obtain_run(scene: Scene, paper_particles: int, load_dir: Path | None, save_dir: Path | None) -> SceneRun:
    """The scene's run: the one kept in load_dir (load_run), else simulated (and kept in save_dir/<name>.pkl
    when given)."""
    kept = load_run(scene, load_dir)
    if kept is not None:
        return kept
    run = run_scene(scene, paper_particles)
    if save_dir is not None:
        save_dir.mkdir(parents=True, exist_ok=True)
        with open(save_dir / f"{scene.name}.pkl", "wb") as f:
            pickle.dump(run, f, protocol=pickle.HIGHEST_PROTOCOL)
    return run


def _render_all(args: argparse.Namespace) -> int:
    """Run and draw every requested scene; 1 when any scene was skipped or failed."""
    everything = "all" in args.scenes
    names = sorted(available_scenes(), key=scene_order) if everything else list(args.scenes)
    args.overview = (everything or args.overview) and not args.no_overview
    args.out.mkdir(parents=True, exist_ok=True)
    mode_choice = ModeChoice(args.mode)
    tiles: list[tuple[SceneRun, np.ndarray]] = []
    rows: list[str] = []
    failures = 0
    started, load_start, simulating, loaded = time.perf_counter(), _load(), 0.0, 0
    for name in names:
        t0 = time.perf_counter()
        try:
            paper = load_scene(name)
            scene = reduced_scene(paper, args.max_particles or None, args.max_seconds)
            kept = load_run(scene, args.load_runs)
            run = kept or obtain_run(scene, paper.tool.particles, None, args.save_runs)
            loaded += kept is not None
            if not run.captures:
                raise RuntimeError(run.stopped or "no wand input reached the simulator")
            mode = mode_for(scene, mode_choice)
            out = render_run(run, args, mode)
        except Exception as exc:   # noqa: BLE001 - report and go on with the other scenes
            failures += 1
            print(f"{name}: skipped ({type(exc).__name__}: {exc})", flush=True)
            continue
        if out.tile is not None:
            tiles.append((run, out.tile))
        rows.append(out.row)
        simulating += run.wall_s
        live = len(run.captures[-1].snapshot.positions)
        note = f"; stopped early: {run.stopped}" if run.stopped else ""
        blown_at = next((c.time_s for c in run.captures if diverged(c.snapshot)), None)
        if blown_at is not None:
            note += f"; WARNING film diverged (particles > {DIVERGED_M:g} m off the wire) from t = {blown_at:.1f} s"
        print(f"{scene.name}: {run.simulated_s:.2f} s simulated, {time.perf_counter() - t0:.1f} s wall "
              f"({run.wall_s:.1f} s simulating), {scene.tool.particles} particles "
              f"(paper {paper.tool.particles}, {live} at the end), {mode.value} -> "
              f"{', '.join(str(p) for p in out.paths)}{note}", flush=True)
    if tiles and args.overview:
        cap = f"at most {_fmt_count(args.max_particles)} particles" if args.max_particles else "paper particle counts"
        note = ("bubble_ros \u00b7 headless renders\n"
                "synthetic gesture -> hand input -> film,\n"
                f"offline, by message stamps; {cap}\n"
                "(each tile states what was simulated)\n\n"
                "colour: thin-film interference,\n"
                "fig8 thickness, fig12b air flow\n\n"
                "python -m bubble_ros.apps.render_scenes")
        path = write_png(args.out / "overview.png", overview(tiles, note=note))
        print(f"overview: {len(tiles)} scenes -> {path}")
    if everything and rows:
        index = args.out / "index.md"
        index.write_text(index_text(rows, args.command, time.perf_counter() - started, simulating, load_start,
                                    _load(), loaded, threads=args.threads_used))
        print(f"index: {index}")
    print(f"render_scenes: {len(names) - failures}/{len(names)} scenes in {time.perf_counter() - started:.1f} s wall")
    return 1 if failures else 0


if __name__ == "__main__":   # run the imported module's main, so kept runs pickle this module's classes
    from bubble_ros.apps import render_scenes

    sys.exit(render_scenes.main())
