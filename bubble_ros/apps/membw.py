"""Memory-bandwidth probe: STREAM-style copy and triad in numpy and numba, best of repeats, in GB/s.

Bytes are counted the STREAM way (copy 2 x 8 B, triad 3 x 8 B per element; write-allocate traffic
is not counted), so the figure is what a kernel that streams its arrays once can hope to reach.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def _triad_parallel(a: np.ndarray, b: np.ndarray, c: np.ndarray, s: float) -> None:
    for i in prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


@njit(cache=True)
def _triad_serial(a: np.ndarray, b: np.ndarray, c: np.ndarray, s: float) -> None:
    for i in range(a.shape[0]):
        a[i] = b[i] + s * c[i]


@dataclass
class Bandwidth:
    """Best-of-repeats bandwidths in GB/s (1e9 bytes/s) for one array footprint."""

    footprint_bytes: int
    numpy_copy: float
    numpy_triad: float
    numba_triad_serial: float
    numba_triad_parallel: float

    @property
    def best(self) -> float:
        return max(self.numpy_copy, self.numpy_triad, self.numba_triad_serial, self.numba_triad_parallel)


def _best_time(fn, repeats: int, inner: int) -> float:
    """Best over repeats of the mean time of `inner` back-to-back calls."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def measure(footprint_bytes: int = 384 * 2**20, repeats: int = 7) -> Bandwidth:
    """Measure bandwidth with three float64 arrays totalling about footprint_bytes."""
    n = max(1024, footprint_bytes // 24)
    inner = max(1, int(2e7 // n))
    rng = np.random.default_rng(0)
    a, b, c = np.zeros(n), rng.random(n), rng.random(n)
    tmp = np.empty(n)
    _triad_parallel(a, b, c, 3.0)
    _triad_serial(a, b, c, 3.0)

    def np_triad() -> None:
        np.multiply(c, 3.0, out=tmp)
        np.add(b, tmp, out=a)

    t_copy = _best_time(lambda: np.copyto(a, b), repeats, inner)
    t_np_triad = _best_time(np_triad, repeats, inner)
    t_ser = _best_time(lambda: _triad_serial(a, b, c, 3.0), repeats, inner)
    t_par = _best_time(lambda: _triad_parallel(a, b, c, 3.0), repeats, inner)
    return Bandwidth(
        footprint_bytes=3 * 8 * n,
        numpy_copy=16 * n / t_copy / 1e9,
        numpy_triad=24 * n / t_np_triad / 1e9,
        numba_triad_serial=24 * n / t_ser / 1e9,
        numba_triad_parallel=24 * n / t_par / 1e9,
    )


def format_table(rows: list[Bandwidth]) -> str:
    """Markdown table of bandwidths, one row per footprint."""
    out = [
        "| footprint | numpy copy | numpy triad | numba triad 1 thread | "
        f"numba triad {numba.get_num_threads()} threads |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        out.append(
            f"| {r.footprint_bytes / 2**20:.1f} MiB | {r.numpy_copy:.1f} GB/s | {r.numpy_triad:.1f} GB/s "
            f"| {r.numba_triad_serial:.1f} GB/s | {r.numba_triad_parallel:.1f} GB/s |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    """Print this machine's bandwidth at a few footprints (cache-resident to DRAM)."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--mib", default="1,8,24,384", help="comma-separated footprints in MiB")
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    rows = [measure(int(float(m) * 2**20), args.repeats) for m in args.mib.split(",")]
    print(format_table(rows))


if __name__ == "__main__":
    main()
