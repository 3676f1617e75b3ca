"""Headless software rasteriser for film snapshots: PNG/GIF pictures without a display or GPU.

Opaque things (wire, droplets, false-colour films) go through a z-buffer; an interference-coloured
film is light reflected off both faces, so it is added on top of what lies behind it (order-free).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Protocol

import numpy as np
from numba import njit

from bubble_ros.render.errors import RenderError
from bubble_ros.render.thinfilm import ColourMode, vertex_colours

BACKGROUND_RGB = (6, 8, 14)
WIRE_RGB = (200, 200, 210)
DROPLET_RGB = (170, 200, 255)
FILM_OPACITY = 0.45  # share of each face's reflected colour that reaches the eye (two faces overlap)


class FilmBlend(Enum):
    """How an interference film's reflected light combines with what lies behind it (both order-free)."""

    ADD = "add"  # light adds up (overlapping folds can saturate to white)
    SCREEN = "screen"  # each face lets (1 - opacity*colour) through: overlaps brighten but never clip


class Shading(Enum):
    """Colour interpolation across a triangle."""

    FLAT = "flat"  # one colour per triangle (mean of its vertices)
    GOURAUD = "gouraud"  # vertex colours interpolated


@dataclass(frozen=True)
class Stick:
    """An opaque straight tube from start to end (world, m), e.g. a wand handle or a floor-grid line.

    shade in [0, 1]: how much the tube darkens towards its silhouette (0 = flat colour, 1 = round look).
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    radius_m: float
    rgb: tuple[int, int, int]
    shade: float = 0.6


class SnapshotLike(Protocol):
    """The FilmSnapshot fields the renderer reads (docs/design.md); read-only, so frozen views fit too."""

    @property
    def positions(self) -> np.ndarray: ...
    @property
    def thickness(self) -> np.ndarray: ...
    @property
    def air_flow(self) -> np.ndarray: ...
    @property
    def triangles(self) -> np.ndarray: ...
    @property
    def wire(self) -> np.ndarray: ...
    @property
    def droplet_positions(self) -> np.ndarray: ...
    @property
    def droplet_radii(self) -> np.ndarray: ...


@dataclass(frozen=True)
class Camera:
    """Pinhole camera looking from eye at target; fov_y in degrees."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_y_deg: float = 45.0
    near: float = 0.01

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Right, true-up and forward unit vectors (world frame)."""
        eye, target, up = (np.asarray(v, dtype=np.float64) for v in (self.eye, self.target, self.up))
        forward = target - eye
        if np.linalg.norm(forward) == 0.0:
            raise RenderError("camera eye and target coincide")
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:
            raise RenderError("camera up is parallel to the viewing direction")
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """(N,3) world points -> (N,3) pixel x, pixel y (down), camera depth (m; <= near means behind)."""
        right, true_up, forward = self.basis()
        rel = np.asarray(points, dtype=np.float64) - np.asarray(self.eye, dtype=np.float64)
        depth = rel @ forward
        focal = 0.5 * height / np.tan(np.radians(self.fov_y_deg) / 2.0)
        safe = np.where(depth > self.near, depth, 1.0)
        x = 0.5 * width + focal * (rel @ right) / safe
        y = 0.5 * height - focal * (rel @ true_up) / safe
        return np.stack([x, y, depth], axis=1)

    def focal_px(self, height: int) -> float:
        """Focal length in pixels for an image of this height."""
        return 0.5 * height / float(np.tan(np.radians(self.fov_y_deg) / 2.0))


def orbit_camera(target: Sequence[float], distance: float, azimuth_deg: float = 30.0,
                 elevation_deg: float = 15.0, fov_y_deg: float = 45.0) -> Camera:
    """Camera on a sphere around target (z up), handy for scene pictures."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    offset = distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    eye = np.asarray(target, dtype=np.float64) + offset
    tx, ty, tz = target
    return Camera(eye=tuple(eye), target=(float(tx), float(ty), float(tz)), fov_y_deg=fov_y_deg)


def vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (N,3); isolated vertices get zero."""
    p = positions.astype(np.float64)
    tri = triangles.astype(np.int64)
    face = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    normals = np.zeros_like(p)
    for corner in range(3):
        np.add.at(normals, tri[:, corner], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


@njit(cache=True)
def _raster_triangles(screen, colour, triangles, near, zbuf, image, additive, opacity, flat):
    """Scan-convert triangles; opaque ones z-test and write, additive ones z-test and accumulate."""
    height, width = zbuf.shape
    for t in range(triangles.shape[0]):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        if screen[a, 2] <= near or screen[b, 2] <= near or screen[c, 2] <= near:
            continue
        ax, ay, bx, by, cx, cy = screen[a, 0], screen[a, 1], screen[b, 0], screen[b, 1], screen[c, 0], screen[c, 1]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if abs(area) < 1e-12:
            continue
        x0 = max(int(np.floor(min(ax, bx, cx))), 0)
        x1 = min(int(np.ceil(max(ax, bx, cx))), width - 1)
        y0 = max(int(np.floor(min(ay, by, cy))), 0)
        y1 = min(int(np.ceil(max(ay, by, cy))), height - 1)
        inv_area = 1.0 / area
        for py in range(y0, y1 + 1):
            sy = py + 0.5
            for px in range(x0, x1 + 1):
                sx = px + 0.5
                wa = ((bx - sx) * (cy - sy) - (by - sy) * (cx - sx)) * inv_area
                wb = ((cx - sx) * (ay - sy) - (cy - sy) * (ax - sx)) * inv_area
                wc = 1.0 - wa - wb
                if wa < 0.0 or wb < 0.0 or wc < 0.0:
                    continue
                # perspective-correct depth: interpolate 1/z in screen space
                inv_z = wa / screen[a, 2] + wb / screen[b, 2] + wc / screen[c, 2]
                z = 1.0 / inv_z
                if z >= zbuf[py, px]:
                    continue
                if not additive:
                    zbuf[py, px] = z
                for k in range(3):
                    if flat:
                        value = (colour[a, k] + colour[b, k] + colour[c, k]) / 3.0
                    else:
                        value = wa * colour[a, k] + wb * colour[b, k] + wc * colour[c, k]
                    if additive:
                        image[py, px, k] += opacity * value
                    else:
                        image[py, px, k] = value


@njit(cache=True)
def _raster_screen(screen, colour, triangles, near, zbuf, trans, opacity, flat):
    """Scan-convert film triangles in front of the z-buffer, multiplying trans by (1 - opacity*colour/255)."""
    height, width = zbuf.shape
    for t in range(triangles.shape[0]):
        a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        if screen[a, 2] <= near or screen[b, 2] <= near or screen[c, 2] <= near:
            continue
        ax, ay, bx, by, cx, cy = screen[a, 0], screen[a, 1], screen[b, 0], screen[b, 1], screen[c, 0], screen[c, 1]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if abs(area) < 1e-12:
            continue
        x0 = max(int(np.floor(min(ax, bx, cx))), 0)
        x1 = min(int(np.ceil(max(ax, bx, cx))), width - 1)
        y0 = max(int(np.floor(min(ay, by, cy))), 0)
        y1 = min(int(np.ceil(max(ay, by, cy))), height - 1)
        inv_area = 1.0 / area
        for py in range(y0, y1 + 1):
            sy = py + 0.5
            for px in range(x0, x1 + 1):
                sx = px + 0.5
                wa = ((bx - sx) * (cy - sy) - (by - sy) * (cx - sx)) * inv_area
                wb = ((cx - sx) * (ay - sy) - (cy - sy) * (ax - sx)) * inv_area
                wc = 1.0 - wa - wb
                if wa < 0.0 or wb < 0.0 or wc < 0.0:
                    continue
                inv_z = wa / screen[a, 2] + wb / screen[b, 2] + wc / screen[c, 2]
                if 1.0 / inv_z >= zbuf[py, px]:
                    continue
                for k in range(3):
                    if flat:
                        value = (colour[a, k] + colour[b, k] + colour[c, k]) / 3.0
                    else:
                        value = wa * colour[a, k] + wb * colour[b, k] + wc * colour[c, k]
                    trans[py, px, k] *= 1.0 - min(opacity * value / 255.0, 1.0)


@njit(cache=True)
def _raster_discs(screen, radius_px, rgb, near, zbuf, image):
    """Opaque z-tested discs (droplets, wire samples) of the given pixel radii."""
    height, width = zbuf.shape
    for i in range(screen.shape[0]):
        z = screen[i, 2]
        if z <= near:
            continue
        r = radius_px[i]
        cx, cy = screen[i, 0], screen[i, 1]
        x0 = max(int(np.floor(cx - r)), 0)
        x1 = min(int(np.ceil(cx + r)), width - 1)
        y0 = max(int(np.floor(cy - r)), 0)
        y1 = min(int(np.ceil(cy + r)), height - 1)
        for py in range(y0, y1 + 1):
            for px in range(x0, x1 + 1):
                dx = px + 0.5 - cx
                dy = py + 0.5 - cy
                if dx * dx + dy * dy > r * r or z >= zbuf[py, px]:
                    continue
                zbuf[py, px] = z
                for k in range(3):
                    image[py, px, k] = rgb[k]


@njit(cache=True)
def _raster_tubes(screen, radius_px, radius_m, rgb, shade, near, zbuf, image):
    """Opaque z-tested sphere impostors (per-pixel depth), darkened towards the rim: dense ones make a tube."""
    height, width = zbuf.shape
    for i in range(screen.shape[0]):
        z = screen[i, 2]
        if z <= near:
            continue
        r = radius_px[i]
        cx, cy = screen[i, 0], screen[i, 1]
        x0 = max(int(np.floor(cx - r)), 0)
        x1 = min(int(np.ceil(cx + r)), width - 1)
        y0 = max(int(np.floor(cy - r)), 0)
        y1 = min(int(np.ceil(cy + r)), height - 1)
        for py in range(y0, y1 + 1):
            for px in range(x0, x1 + 1):
                dx = px + 0.5 - cx
                dy = py + 0.5 - cy
                rho2 = (dx * dx + dy * dy) / (r * r)
                if rho2 > 1.0:
                    continue
                bulge = np.sqrt(1.0 - rho2)
                zp = z - radius_m[i] * bulge
                if zp >= zbuf[py, px]:
                    continue
                zbuf[py, px] = zp
                light = 1.0 - shade[i] * (1.0 - bulge)
                for k in range(3):
                    image[py, px, k] = rgb[i, k] * light


def _stick_samples(sticks: Sequence[Stick]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points along every stick (spaced by a quarter of its radius) with their radius (m), colour and shade."""
    points, radii, colours, shades = [], [], [], []
    for stick in sticks:
        start, end = np.asarray(stick.start, np.float64), np.asarray(stick.end, np.float64)
        if not (np.all(np.isfinite(start)) and np.all(np.isfinite(end)) and stick.radius_m > 0.0):
            raise RenderError(f"stick needs finite ends and a positive radius, got {stick!r}")
        count = max(int(np.ceil(np.linalg.norm(end - start) / (0.25 * stick.radius_m))), 1) + 1
        steps = np.linspace(0.0, 1.0, count)[:, None]
        points.append(start + steps * (end - start))
        radii.append(np.full(count, stick.radius_m))
        colours.append(np.tile(np.asarray(stick.rgb, np.float64), (count, 1)))
        shades.append(np.full(count, min(max(stick.shade, 0.0), 1.0)))
    if not points:
        empty = np.zeros(0)
        return np.zeros((0, 3)), empty, np.zeros((0, 3)), empty
    return np.vstack(points), np.concatenate(radii), np.vstack(colours), np.concatenate(shades)


def _checked(name: str, array: object, columns: int | None, dtype: type) -> np.ndarray:
    out: np.ndarray = np.ascontiguousarray(array, dtype=dtype)
    if columns is None and out.ndim != 1 or columns is not None and (out.ndim != 2 or out.shape[1] != columns):
        expected = "N" if columns is None else f"N,{columns}"
        raise RenderError(f"snapshot.{name} has shape {out.shape}, expected ({expected})")
    if out.dtype.kind == "f" and not np.all(np.isfinite(out)):
        raise RenderError(f"snapshot.{name} holds non-finite values")
    return out


def _wire_samples(wire: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points every spacing_m along the closed polyline wire (W,3)."""
    if len(wire) < 2:
        return wire
    closed = np.vstack([wire, wire[:1]])
    pieces = []
    for start, end in zip(closed[:-1], closed[1:], strict=True):
        count = max(int(np.ceil(np.linalg.norm(end - start) / spacing_m)), 1)
        steps = np.arange(count)[:, None] / count
        pieces.append(start + steps * (end - start))
    return np.vstack(pieces)


def _highlight(camera: Camera, normals: np.ndarray, to_eye: np.ndarray, strength: float) -> np.ndarray:
    """Per-vertex brightness (0..255*strength) of a soft key light mirrored in the film (two-sided)."""
    right, true_up, forward = camera.basis()
    light = -0.45 * right + 0.75 * true_up - 0.5 * forward
    light /= np.linalg.norm(light)
    n_dot_v = np.sum(normals * to_eye, axis=1, keepdims=True)
    mirrored = 2.0 * n_dot_v * normals - to_eye
    lobe = np.clip(mirrored @ light, 0.0, 1.0)
    return 255.0 * strength * (lobe ** 24 + 0.15 * lobe ** 4)


def render_snapshot(snapshot: SnapshotLike, camera: Camera, width: int, height: int,
                    mode: ColourMode = ColourMode.INTERFERENCE, shading: Shading = Shading.GOURAUD,
                    value_range: tuple[float, float] | None = None, sticks: Sequence[Stick] = (),
                    background: tuple[int, int, int] | np.ndarray = BACKGROUND_RGB, blend: FilmBlend = FilmBlend.ADD,
                    film_opacity: float = FILM_OPACITY, highlight: float = 0.0) -> np.ndarray:
    """Picture uint8 (H,W,3) of the films, wire, droplets (and optional sticks) on a dark background.

    background is an RGB triple or a (H,W,3) picture to draw over. Interference films combine by `blend`
    with `film_opacity` per face; `highlight` > 0 adds the
    reflection of a soft key light (upper left of the view) as white on the film, scaled by it.
    """
    if not 0.0 <= film_opacity <= 1.0 or not 0.0 <= highlight <= 10.0:
        raise RenderError(f"film_opacity must be in [0, 1] and highlight in [0, 10], got {film_opacity}, {highlight}")
    if width <= 0 or height <= 0:
        raise RenderError(f"image size must be positive, got {width}x{height}")
    positions = _checked("positions", snapshot.positions, 3, np.float64)
    triangles = _checked("triangles", snapshot.triangles, 3, np.int64)
    if triangles.size and (triangles.min() < 0 or triangles.max() >= len(positions)):
        raise RenderError(f"snapshot.triangles index outside the {len(positions)} vertices")
    thickness = _checked("thickness", snapshot.thickness, None, np.float64)
    air_flow = _checked("air_flow", snapshot.air_flow, None, np.float64)
    if len(thickness) != len(positions) or len(air_flow) != len(positions):
        raise RenderError("snapshot.thickness and air_flow need one value per vertex")
    wire = _checked("wire", np.reshape(snapshot.wire, (-1, 3)), 3, np.float64)
    droplets = _checked("droplet_positions", np.reshape(snapshot.droplet_positions, (-1, 3)), 3, np.float64)
    radii = _checked("droplet_radii", snapshot.droplet_radii, None, np.float64)
    if len(radii) != len(droplets):
        raise RenderError("snapshot.droplet_radii needs one radius per droplet")

    zbuf = np.full((height, width), np.inf)
    image = np.zeros((height, width, 3))
    backdrop = np.asarray(background, dtype=np.float64)
    if backdrop.shape not in ((3,), (height, width, 3)):
        raise RenderError(f"background must be an RGB triple or ({height},{width},3), got shape {backdrop.shape}")
    image[:] = backdrop
    focal = camera.focal_px(height)

    stick_points, stick_radii, stick_rgb, stick_shade = _stick_samples(sticks)
    if len(stick_points):
        stick_screen = camera.project(stick_points, width, height)
        stick_px = np.maximum(stick_radii * focal / np.maximum(stick_screen[:, 2], camera.near), 0.7)
        _raster_tubes(stick_screen, stick_px, stick_radii, stick_rgb, stick_shade, camera.near, zbuf, image)

    wire_points = _wire_samples(wire, spacing_m=0.002)
    if len(wire_points):
        wire_screen = camera.project(wire_points, width, height)
        wire_radius = np.maximum(0.004 * focal / np.maximum(wire_screen[:, 2], camera.near), 1.0)
        _raster_discs(wire_screen, wire_radius, np.array(WIRE_RGB, dtype=np.float64), camera.near, zbuf, image)
    if len(droplets):
        drop_screen = camera.project(droplets, width, height)
        drop_radius = np.maximum(radii * focal / np.maximum(drop_screen[:, 2], camera.near), 1.0)
        _raster_discs(drop_screen, drop_radius, np.array(DROPLET_RGB, dtype=np.float64), camera.near, zbuf, image)

    if len(triangles):
        normals = vertex_normals(positions, triangles)
        to_eye = np.asarray(camera.eye, dtype=np.float64) - positions
        to_eye /= np.maximum(np.linalg.norm(to_eye, axis=1, keepdims=True), 1e-12)
        cos_view = np.abs(np.sum(normals * to_eye, axis=1))
        screen = camera.project(positions, width, height)
        if mode is ColourMode.INTERFERENCE:
            colour = vertex_colours(mode, thickness, air_flow, cos_view).astype(np.float64)
            if highlight > 0.0:
                colour += _highlight(camera, normals, to_eye, highlight)[:, None]
            if blend is FilmBlend.SCREEN:
                trans = np.ones_like(image)
                _raster_screen(screen, colour, triangles, camera.near, zbuf, trans, film_opacity,
                               shading is Shading.FLAT)
                image = 255.0 - (255.0 - image) * trans
            else:
                _raster_triangles(screen, colour, triangles, camera.near, zbuf, image, True, film_opacity,
                                  shading is Shading.FLAT)
        else:
            # opaque false colour, two-sided headlight shading so the shape stays readable
            shade = (0.35 + 0.65 * cos_view)[:, None]
            colour = vertex_colours(mode, thickness, air_flow, None, value_range).astype(np.float64) * shade
            _raster_triangles(screen, colour, triangles, camera.near, zbuf, image, False, 1.0,
                              shading is Shading.FLAT)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write a uint8 (H,W,3) image as PNG; returns the path."""
    from PIL import Image

    array = np.asarray(image)
    if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3:
        raise RenderError(f"image must be uint8 (H,W,3), got {array.dtype} {array.shape}")
    out = Path(path)
    Image.fromarray(array, mode="RGB").save(out, format="PNG")
    return out


def write_gif(path: str | Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write uint8 (H,W,3) frames of one size as a looping GIF at fps frames per second."""
    from PIL import Image

    if not frames:
        raise RenderError("write_gif needs at least one frame")
    if not fps > 0:
        raise RenderError(f"fps must be positive, got {fps}")
    shape = np.asarray(frames[0]).shape
    images = []
    for frame in frames:
        array = np.asarray(frame)
        if array.dtype != np.uint8 or array.shape != shape or array.ndim != 3 or shape[2] != 3:
            raise RenderError(f"every frame must be uint8 {shape}, got {array.dtype} {array.shape}")
        # own palette per frame, no dithering: thin wires stay solid lines instead of dotted ones
        images.append(Image.fromarray(array, mode="RGB").quantize(256, method=Image.Quantize.MEDIANCUT,
                                                                  dither=Image.Dither.NONE))
    out = Path(path)
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000.0 / fps)), loop=0)
    return out
