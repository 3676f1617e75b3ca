"""Stand-in film snapshots (UV sphere, disc) with the FilmSnapshot fields, for pictures, tests and rate checks."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DemoSnapshot:
    """Same attribute names and dtypes as core.simulation.FilmSnapshot (docs/design.md)."""

    positions: np.ndarray
    thickness: np.ndarray
    air_flow: np.ndarray
    triangles: np.ndarray
    topology_generation: int = 0
    film_offsets: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.uint32))
    film_states: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint8))
    film_volumes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))
    wire: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.float32))
    solution_level: float = 1.0
    droplet_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.float32))
    droplet_velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.float32))
    droplet_radii: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))


def sphere_snapshot(radius: float = 0.5, rings: int = 24, segments: int = 48,
                    centre: tuple[float, float, float] = (0.0, 0.0, 1.5)) -> DemoSnapshot:
    """Closed UV-sphere bubble draining like paper Fig. 8: thin (~60 nm) on top, thick (~1 um) below."""
    lat = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    lon = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring_xyz = np.stack([np.outer(np.sin(lat), np.cos(lon)), np.outer(np.sin(lat), np.sin(lon)),
                         np.outer(np.cos(lat), np.ones_like(lon))], axis=-1).reshape(-1, 3)
    unit = np.vstack([[0.0, 0.0, 1.0], ring_xyz, [0.0, 0.0, -1.0]])
    top, bottom = 0, len(unit) - 1
    tris = []
    for j in range(segments):
        k = (j + 1) % segments
        tris.append((top, 1 + j, 1 + k))
        tris.append((bottom, 1 + (rings - 2) * segments + k, 1 + (rings - 2) * segments + j))
        for i in range(rings - 2):
            a, b = 1 + i * segments + j, 1 + i * segments + k
            c, d = a + segments, b + segments
            tris.extend([(a, c, b), (b, c, d)])
    height = (1.0 - unit[:, 2]) / 2.0  # 0 top, 1 bottom
    positions = (np.asarray(centre) + radius * unit).astype(np.float32)
    ring = (np.asarray(centre) + np.stack([radius * np.cos(lon), radius * np.sin(lon), np.zeros_like(lon)], 1))
    return DemoSnapshot(
        positions=positions,
        thickness=(60e-9 + 0.95e-6 * height ** 2).astype(np.float32),
        air_flow=(np.abs(unit[:, 0]) * 2.0).astype(np.float32),
        triangles=np.asarray(tris, dtype=np.uint32),
        film_offsets=np.array([0, len(positions)], dtype=np.uint32),
        film_states=np.array([1], dtype=np.uint8),
        film_volumes=np.array([4.0 / 3.0 * np.pi * radius ** 3], dtype=np.float32),
        wire=ring.astype(np.float32),
    )


def disc_snapshot(radius: float = 0.3, rings: int = 8, segments: int = 32, z: float = 1.0,
                  thickness_m: float = 300e-9) -> DemoSnapshot:
    """Flat film of uniform thickness spanning a ring wire, lying in the plane z = const."""
    points = [np.zeros(3)]
    for i in range(1, rings + 1):
        angle = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
        r = radius * i / rings
        points.extend(np.stack([r * np.cos(angle), r * np.sin(angle), np.zeros_like(angle)], 1))
    positions = np.asarray(points) + [0.0, 0.0, z]
    tris = [(0, 1 + j, 1 + (j + 1) % segments) for j in range(segments)]
    for i in range(rings - 1):
        for j in range(segments):
            k = (j + 1) % segments
            a, b = 1 + i * segments + j, 1 + i * segments + k
            tris.extend([(a, a + segments, b), (b, a + segments, b + segments)])
    n = len(positions)
    return DemoSnapshot(
        positions=positions.astype(np.float32),
        thickness=np.full(n, thickness_m, dtype=np.float32),
        air_flow=np.zeros(n, dtype=np.float32),
        triangles=np.asarray(tris, dtype=np.uint32),
        film_offsets=np.array([0, n], dtype=np.uint32),
        film_states=np.array([0], dtype=np.uint8),
        film_volumes=np.zeros(1, dtype=np.float32),
        wire=positions[1 + (rings - 1) * segments:].astype(np.float32),
    )


def main(argv: list[str] | None = None) -> None:
    """Console entry point: PNG pictures of the stand-in bubble in every colour mode, and colouring cost."""
    import argparse
    import time
    from pathlib import Path

    from bubble_ros.render.raster import orbit_camera, render_snapshot, write_png
    from bubble_ros.render.thinfilm import ColourMode, thickness_to_rgb

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    snap = sphere_snapshot()
    camera = orbit_camera((0.0, 0.0, 1.5), 2.2, azimuth_deg=30.0, elevation_deg=10.0)
    width, height = args.size
    for mode in ColourMode:
        path = write_png(args.out_dir / f"sphere_{mode.value}.png", render_snapshot(snap, camera, width, height, mode))
        print(f"wrote {path}")
    rng = np.random.default_rng(0)
    thickness, cos_view = rng.uniform(0.0, 3e-6, 100_000), rng.uniform(0.0, 1.0, 100_000)
    thickness_to_rgb(thickness, cos_view)  # table and kernel ready
    repeats = 50
    start = time.perf_counter()
    for _ in range(repeats):
        thickness_to_rgb(thickness, cos_view)
    print(f"thickness_to_rgb: {(time.perf_counter() - start) / repeats * 1e3:.3f} ms per 100k vertices"
          " (random thickness and view angle, table built)")


if __name__ == "__main__":
    main()
