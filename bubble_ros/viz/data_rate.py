"""Measures the .rrd data rate of a RerunLogger for a ~10k-vertex film at 50 Hz (prints bytes/s)."""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from bubble_ros.render.demo import sphere_snapshot
from bubble_ros.viz.rerun_logger import BodySample, RerunLogger, RerunOptions, WandSample

FRAME_NS = 20_000_000  # 50 Hz


def measure_rate(options: RerunOptions, seconds: float = 4.0, rings: int = 71, segments: int = 142,
                 seed: int = 0) -> tuple[float, int]:
    """(bytes per second of stamp time, vertex count) of a synthetic wobbling bubble logged with options."""
    rng = np.random.default_rng(seed)
    snap = sphere_snapshot(rings=rings, segments=segments)
    rest, thickness = snap.positions.copy(), snap.thickness.copy()
    joints = tuple(f"joint_{i}" for i in range(32))
    frames = int(round(seconds * 1e9 / FRAME_NS))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "rate.rrd"
        logger = RerunLogger(replace(options, rrd_path=path))
        for frame in range(frames):
            stamp = frame * FRAME_NS
            phase = 2.0 * np.pi * frame / 50.0
            # every vertex moves every frame, as a live film does (no free compression from repeats)
            wobble = rest * (1.0 + 0.02 * np.sin(phase)) + rng.normal(0.0, 1e-4, rest.shape)
            snap.positions = wobble.astype(np.float32)
            snap.thickness = (thickness * (1.0 + 0.1 * np.sin(phase + rest[:, 2]))).astype(np.float32)
            hand = np.array([0.4 * np.cos(phase), 0.0, 1.2 + 0.2 * np.sin(phase)], dtype=np.float32)
            noisy = hand + rng.normal(0.0, 0.01, 3).astype(np.float32)
            logger.log_skeleton(BodySample(stamp, 1, joints, rng.normal(size=(32, 3)).astype(np.float32),
                                      np.ones(32, np.float32), np.full(32, 2, np.uint8)))
            logger.log_wands(stamp, WandSample(hand, noisy, hand), WandSample(-hand, -noisy, -hand))
            logger.log_snapshot(stamp, snap)
            logger.log_diagnostics(stamp, {f"timing/effect_{k}_s": 1e-3 * k for k in range(6)})
        logger.close()
        size = path.stat().st_size
    return size / (frames * FRAME_NS * 1e-9), len(rest)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: print the data rate at the default decimation and without decimation."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0, help="stamp time to simulate")
    parser.add_argument("--film-interval", type=float, default=None,
                        help="also measure with this film_interval_s (seconds)")
    args = parser.parse_args(argv)
    runs = [("default decimation", RerunOptions()),
            ("no decimation", RerunOptions(film_interval_s=0.0, trail_interval_s=0.0))]
    if args.film_interval is not None:
        runs.append(("chosen decimation", RerunOptions(film_interval_s=args.film_interval)))
    for label, options in runs:
        rate, vertices = measure_rate(options, seconds=args.seconds)
        print(f"{label}: film_every_n={options.film_every_n} film_interval_s={options.film_interval_s} "
              f"trail_interval_s={options.trail_interval_s}, {vertices} vertices at 50 Hz: "
              f"{rate / 1e3:.1f} kB/s = {rate * 86400 / 1e9:.2f} GB/day")


if __name__ == "__main__":
    main()
