"""Software rasteriser: coverage, depth ordering, translucency, determinism, image files, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from bubble_ros.render.demo import DemoSnapshot, disc_snapshot, sphere_snapshot
from bubble_ros.render.errors import RenderError
from bubble_ros.render.raster import (
    BACKGROUND_RGB,
    DROPLET_RGB,
    Camera,
    Shading,
    orbit_camera,
    render_snapshot,
    vertex_normals,
    write_gif,
    write_png,
)
from bubble_ros.render.thinfilm import ColourMode

W, H = 96, 72


def front_camera(distance: float = 2.5) -> Camera:
    return Camera(eye=(0.0, -distance, 1.5), target=(0.0, 0.0, 1.5))


def quad(x0: float, x1: float, y: float, z0: float, z1: float, thickness: float) -> DemoSnapshot:
    """Axis-aligned square in the plane y = const facing the front camera."""
    positions = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]], dtype=np.float32)
    return DemoSnapshot(positions=positions, thickness=np.full(4, thickness, np.float32),
                        air_flow=np.zeros(4, np.float32), triangles=np.array([[0, 1, 2], [0, 2, 3]], np.uint32))


def merge(a: DemoSnapshot, b: DemoSnapshot) -> DemoSnapshot:
    return DemoSnapshot(positions=np.vstack([a.positions, b.positions]),
                        thickness=np.concatenate([a.thickness, b.thickness]),
                        air_flow=np.concatenate([a.air_flow, b.air_flow]),
                        triangles=np.vstack([a.triangles, b.triangles + len(a.positions)]))


def test_sphere_covers_the_centre_and_leaves_the_corners_dark():
    image = render_snapshot(replace(sphere_snapshot(), wire=np.zeros((0, 3), np.float32)), front_camera(), W, H)
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    centre = image[H // 2 - 3:H // 2 + 3, W // 2 - 3:W // 2 + 3].astype(int)
    assert (centre.sum(axis=2) > 3 * sum(BACKGROUND_RGB) + 60).all()
    for corner in (image[0, 0], image[0, -1], image[-1, 0], image[-1, -1]):
        assert tuple(corner) == BACKGROUND_RGB
    # a bubble reads as a bubble: the rim (grazing view, Fresnel) is brighter than the middle
    row = image[H // 2 - 8].astype(int).sum(axis=1)
    lit = np.flatnonzero(row > 3 * sum(BACKGROUND_RGB) + 30)
    assert row[lit[0]:lit[0] + 2].mean() > row[W // 2 - 2:W // 2 + 2].mean() + 60


def test_near_opaque_surface_hides_far_one_whatever_the_triangle_order():
    near = quad(-0.15, 0.15, -0.5, 1.35, 1.65, 2e-6)  # thick: red in THICKNESS mode
    far = quad(-0.6, 0.6, 0.5, 0.9, 2.1, 1e-7)  # thin: blue
    for scene in (merge(near, far), merge(far, near)):
        image = render_snapshot(scene, front_camera(), W, H, ColourMode.THICKNESS, value_range=(0.0, 2e-6))
        centre = image[H // 2, W // 2].astype(int)
        edge = image[H // 2, W // 2 - 12].astype(int)
        assert centre[0] > 150 and centre[2] < 60, centre  # near red square in front
        assert edge[2] > 150 and edge[0] < 60, edge  # far blue square visible beside it


def test_translucent_film_adds_over_what_is_behind_and_not_over_what_is_in_front():
    film = quad(-0.5, 0.5, 0.0, 1.0, 2.0, 300e-9)
    behind = replace(film, droplet_positions=np.array([[0.0, 0.4, 1.5]], np.float32),
                     droplet_radii=np.array([0.05], np.float32))
    in_front = replace(film, droplet_positions=np.array([[0.0, -0.4, 1.5]], np.float32),
                       droplet_radii=np.array([0.05], np.float32))
    seen_behind = render_snapshot(behind, front_camera(), W, H)[H // 2, W // 2].astype(int)
    seen_in_front = render_snapshot(in_front, front_camera(), W, H)[H // 2, W // 2].astype(int)
    assert tuple(seen_in_front) == DROPLET_RGB
    assert (seen_behind >= np.array(DROPLET_RGB)).all() and seen_behind.sum() > sum(DROPLET_RGB) + 30


def test_wire_is_drawn_and_geometry_behind_the_camera_is_culled():
    disc = disc_snapshot(z=1.5)
    top = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 1.5), up=(0.0, 1.0, 0.0))
    image = render_snapshot(disc, top, W, H)
    wire_row = image[H // 2].astype(int).sum(axis=1)
    assert wire_row.max() > 3 * 150  # bright wire ring crosses the middle row
    away = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 4.0), up=(0.0, 1.0, 0.0))
    assert (render_snapshot(disc, away, W, H) == np.array(BACKGROUND_RGB, np.uint8)).all()


def test_render_is_deterministic_and_shading_modes_differ():
    snap = sphere_snapshot(rings=12, segments=24)
    camera = orbit_camera((0.0, 0.0, 1.5), 2.2)
    first = render_snapshot(snap, camera, W, H)
    np.testing.assert_array_equal(first, render_snapshot(snap, camera, W, H))   # same run twice: same bits
    flat = render_snapshot(snap, camera, W, H, shading=Shading.FLAT)
    assert np.abs(flat.astype(int) - first).max() > 10
    for mode in ColourMode:
        assert render_snapshot(snap, camera, W, H, mode).std() > 5


def test_vertex_normals_of_a_sphere_point_outwards():
    snap = sphere_snapshot()
    normals = vertex_normals(snap.positions, snap.triangles)
    radial = snap.positions - np.array([0.0, 0.0, 1.5])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", normals, radial).min() > 0.98


def test_png_and_gif_round_trip(tmp_path):
    frames = [render_snapshot(sphere_snapshot(rings=8, segments=16, centre=(0.0, 0.0, 1.5 + 0.05 * k)),
                              front_camera(), W, H) for k in range(3)]
    png = write_png(tmp_path / "frame.png", frames[0])
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), frames[0])   # PNG is lossless
    gif = write_gif(tmp_path / "anim.gif", frames, fps=10)
    with Image.open(gif) as animation:
        assert animation.n_frames == 3 and animation.size == (W, H)
        assert animation.info["duration"] == 100


def test_bad_input_raises_render_error(tmp_path):
    snap = sphere_snapshot(rings=6, segments=8)
    camera = front_camera()
    with pytest.raises(RenderError, match="non-finite"):
        render_snapshot(replace(snap, positions=np.full_like(snap.positions, np.nan)), camera, W, H)
    with pytest.raises(RenderError, match="index outside"):
        render_snapshot(replace(snap, triangles=snap.triangles + 1000), camera, W, H)
    with pytest.raises(RenderError, match="one value per vertex"):
        render_snapshot(replace(snap, thickness=snap.thickness[:-1]), camera, W, H)
    with pytest.raises(RenderError, match="positive"):
        render_snapshot(snap, camera, 0, H)
    with pytest.raises(RenderError, match="coincide"):
        render_snapshot(snap, Camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, 0.0)), W, H)
    with pytest.raises(RenderError, match="uint8"):
        write_png(tmp_path / "x.png", np.zeros((4, 4, 3), np.float32))
    with pytest.raises(RenderError, match="every frame"):
        write_gif(tmp_path / "x.gif", [np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4, 3), np.uint8)], fps=5)
    with pytest.raises(RenderError, match="at least one"):
        write_gif(tmp_path / "x.gif", [], fps=5)
