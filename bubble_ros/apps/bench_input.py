"""Benchmark of the wand stabiliser against raw input, One Euro and Kinect Holt on every synthetic gesture.

Prints jitter (RMS residual vs ground truth, lag-aligned, still / moving, mm), lag (ms, peak of the
cross-correlation with ground truth), overshoot after sudden redirections (mm) and cost per sample (µs),
and writes the jitter-vs-lag plot. Run: `python -m bubble_ros.apps.bench_input [--seeds N] [--plot PATH]`.
"""
from __future__ import annotations

import argparse
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bubble_ros.input.filters import (
    BSplineFoawParams,
    FilterMethod,
    GateParams,
    HoltParams,
    InnovationGate,
    OneEuroParams,
    make_filter,
)
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer
from bubble_ros.input.synthetic import Gesture, SyntheticSource

STILL_SPEED_MPS = 0.02        # truth speed below which a frame counts as "still"
LAGS_MS = np.arange(-100.0, 301.0, 1.0)
OVERSHOOT_WINDOW_S = 0.4


@dataclass(frozen=True)
class Setting:
    """One filter configuration on the jitter-lag plane."""

    label: str
    config: StabilizerConfig

    @property
    def is_default(self) -> bool:
        d = StabilizerConfig()
        return (self.config.method is d.method and self.config.filter_params() == d.filter_params()
                and self.config.gate == d.gate)


NO_GATE = GateParams(enabled=False)


def settings() -> list[Setting]:
    """Raw input, the paper's filter, One Euro and Holt (published defaults included), with and without the gate.

    Every filter row runs behind the same outlier gate (StabilizerConfig().gate) unless marked "no gate";
    "raw" is the ungated measurement, the reference of the ÷ columns.
    """
    c = StabilizerConfig
    gate = c().gate
    out = [Setting("raw", c(method=FilterMethod.NONE, gate=NO_GATE)),
           Setting("raw +gate", c(method=FilterMethod.NONE, gate=gate))]
    paper = BSplineFoawParams()
    out.append(Setting(f"bspline {_bs(paper)} (paper default) no gate",
                       c(method=FilterMethod.BSPLINE_FOAW, bspline=paper, gate=NO_GATE)))
    for bs in (paper, BSplineFoawParams(foaw_noise_m=0.015, pull_time_s=0.03),
               BSplineFoawParams(foaw_noise_m=0.01, pull_time_s=0.0),
               BSplineFoawParams(foaw_noise_m=0.045, pull_time_s=0.15)):
        tag = " (paper default)" if bs == paper else ""
        out.append(Setting(f"bspline {_bs(bs)}{tag} +gate", c(method=FilterMethod.BSPLINE_FOAW, bspline=bs)))
    out.append(Setting("one_euro fc=0.1 beta=5 (old default) no gate",
                       c(method=FilterMethod.ONE_EURO, one_euro=OneEuroParams(0.1, 5.0), gate=NO_GATE)))
    for oe in (OneEuroParams(), OneEuroParams(0.1, 5.0), OneEuroParams(0.3, 5.0), OneEuroParams(1.0, 2.0),
               OneEuroParams(1.0, 3.0), OneEuroParams(1.0, 5.0), OneEuroParams(1.0, 10.0)):
        tag = " (published default)" if oe == OneEuroParams() else ""
        out.append(Setting(f"one_euro fc={oe.min_cutoff_hz:g} beta={oe.beta:g}{tag} +gate",
                           c(method=FilterMethod.ONE_EURO, one_euro=oe)))
    out.append(Setting("holt SDK default no gate", c(method=FilterMethod.HOLT, holt=HoltParams(), gate=NO_GATE)))
    for name, hp in (("SDK default", HoltParams()), ("smoothed", HoltParams(0.5, 0.1, 0.5, 0.1, 0.1)),
                     ("very smooth", HoltParams(0.7, 0.3, 1.0, 1.0, 1.0))):
        out.append(Setting(f"holt {name} +gate", c(method=FilterMethod.HOLT, holt=hp)))
    return [Setting(s.label + (" [DEFAULT]" if s.is_default else ""), s.config) for s in out]


def _bs(p: BSplineFoawParams) -> str:
    return f"n={p.foaw_max_window} d={p.foaw_noise_m * 1000:g}mm pull={p.pull_time_s * 1000:g}ms"


@dataclass
class Run:
    """Recorded wand outputs of one setting on one gesture and seed (world frame)."""

    t: np.ndarray            # (K,) seconds from start
    est: np.ndarray          # (2, K, 3) left/right
    measured: np.ndarray     # (2, K) bool: the hand was measured (not held) in that frame


def run_setting(source: SyntheticSource, setting: Setting) -> Run:
    """Feed one source through a stabiliser; held frames keep the held wand."""
    stab = WandStabilizer(setting.config)
    ts, est, measured = [], [], []
    for sample in source:
        frames = sample.noisy
        e = stab.update(frames[0]) if frames else stab.hold(sample.truth.stamp_ns)
        if e is None:
            continue
        ts.append((sample.truth.stamp_ns - source.start_ns) * 1e-9)
        est.append((e.left.position, e.right.position))
        measured.append((e.left.tracked, e.right.tracked))
    arr = np.asarray(est).transpose(1, 0, 2)
    return Run(np.asarray(ts), arr, np.asarray(measured).T)


class Truth:
    """Ground-truth wrists in the world frame on a 1 ms grid, for sub-frame lag alignment."""

    def __init__(self, source: SyntheticSource, stab: WandStabilizer) -> None:
        self.grid = np.arange(-0.5, source.duration_s + 0.5, 0.001)
        pts = [source.truth_wrists(min(max(t, 0.0), source.duration_s)) for t in self.grid]
        self.pos = np.array([[stab.camera_to_world(p[h]) for p in pts] for h in (0, 1)])  # (2,G,3)
        self.vel = np.gradient(self.pos, 0.001, axis=1)

    def at(self, hand: int, t: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(t, self.grid, self.pos[hand, :, a]) for a in range(3)], axis=1)

    def speed(self, hand: int, t: np.ndarray) -> np.ndarray:
        v = np.stack([np.interp(t, self.grid, self.vel[hand, :, a]) for a in range(3)], axis=1)
        return np.linalg.norm(v, axis=1)


def lag_ms(run: Run, truth: Truth) -> float:
    """Shift τ maximising the normalised cross-correlation of estimate and truth over measured frames."""
    best, best_c = 0.0, -np.inf
    e = [run.est[h][run.measured[h]] for h in (0, 1)]
    t = [run.t[run.measured[h]] for h in (0, 1)]
    e = [x - x.mean(axis=0) for x in e]
    for tau in LAGS_MS:
        num = den_e = den_g = 0.0
        for h in (0, 1):
            g = truth.at(h, t[h] - tau * 1e-3)
            g = g - g.mean(axis=0)
            num += float(np.sum(e[h] * g))
            den_e += float(np.sum(e[h] * e[h]))
            den_g += float(np.sum(g * g))
        c = num / np.sqrt(max(den_e * den_g, 1e-30))
        if c > best_c:
            best, best_c = float(tau), c
    return best


def jitter_mm(run: Run, truth: Truth, lag: float) -> tuple[float, float, float]:
    """RMS residual (mm) against the lag-aligned truth over measured frames: still, moving, all."""
    still, moving = [], []
    for h in (0, 1):
        r = np.linalg.norm(run.est[h] - truth.at(h, run.t - lag * 1e-3), axis=1)
        s = truth.speed(h, run.t) < STILL_SPEED_MPS
        m = run.measured[h]
        still.append(r[s & m])
        moving.append(r[~s & m])
    st, mv = np.concatenate(still), np.concatenate(moving)
    rms = lambda a: float(np.sqrt(np.mean(a * a)) * 1000.0) if a.size else float("nan")  # noqa: E731
    return rms(st), rms(mv), rms(np.concatenate([st, mv]))


def overshoot_mm(run: Run, truth: Truth, events: dict[str, list[float]]) -> float:
    """Mean over sudden redirections of how far the wand runs on past the corner along the old direction."""
    values = []
    for h, side in enumerate(("left", "right")):
        for tr in events[side]:
            d_in = truth.at(h, np.array([tr - 0.03]))[0] - truth.at(h, np.array([tr - 0.06]))[0]
            if np.linalg.norm(d_in) < 1e-6:
                continue
            d_in /= np.linalg.norm(d_in)
            corner = truth.at(h, np.array([tr]))[0]
            win = (run.t >= tr) & (run.t <= tr + OVERSHOOT_WINDOW_S)
            if not np.any(win):
                continue
            ahead = (run.est[h][win] - corner) @ d_in
            truth_ahead = np.maximum((truth.at(h, run.t[win]) - corner) @ d_in, 0.0)
            values.append(max(0.0, float(np.max(ahead - truth_ahead))))
    return float(np.mean(values) * 1000.0) if values else float("nan")


def cost_us(setting: Setting, positions: np.ndarray, t: np.ndarray, repeats: int = 3) -> float:
    """Mean µs per filter update, plus the gate update for gated settings (best of `repeats`)."""
    best = np.inf
    gp = setting.config.gate
    for _ in range(repeats):
        f = make_filter(setting.config.method, setting.config.filter_params())
        gate = InnovationGate(gp) if gp.enabled else None
        t0 = time.perf_counter()
        for k in range(t.shape[0]):
            x = positions[k]
            if gate is not None:
                x = gate.update(float(t[k]), x, False)[0]
            f.update(float(t[k]), x, 1.0)
        best = min(best, (time.perf_counter() - t0) / t.shape[0])
    return best * 1e6


def measurement_stream(source: SyntheticSource, stab: WandStabilizer) -> tuple[np.ndarray, np.ndarray]:
    """Left-wrist measurements (world) and times of the non-dropped frames, for the cost figure."""
    ts, ps = [], []
    for s in source:
        if s.noisy:
            ts.append((s.truth.stamp_ns - source.start_ns) * 1e-9)
            ps.append(stab.camera_to_world(s.noisy[0].position("wrist_left")))
    return np.asarray(ts), np.asarray(ps)


def main(argv: list[str] | None = None) -> None:
    """Print the per-gesture and summary tables; write the jitter-lag plot."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="noise seeds per gesture (default 2)")
    ap.add_argument("--plot", type=Path, default=Path("docs/img/filters_jitter_lag.png"))
    args = ap.parse_args(argv)
    sets = settings()
    ref = WandStabilizer(StabilizerConfig())
    stats: dict[str, list[tuple[float, float, float, float, float]]] = {s.label: [] for s in sets}
    print(f"{'gesture':22s} {'filter':56s} {'still':>7s} {'moving':>7s} {'lag':>6s} {'oversh':>7s}")
    print(f"{'':22s} {'':56s} {'mm':>7s} {'mm':>7s} {'ms':>6s} {'mm':>7s}")
    for gesture in Gesture:
        truth = Truth(SyntheticSource(gesture, 0), ref)
        for s in sets:
            rows = []
            for seed in range(args.seeds):
                src = SyntheticSource(gesture, seed)
                run = run_setting(src, s)
                lag = lag_ms(run, truth)
                st, mv, al = jitter_mm(run, truth, lag)
                rows.append((st, mv, al, lag, overshoot_mm(run, truth, src.events_s)))
            m = np.nanmean(np.array(rows), axis=0) if any(np.isfinite(r[4]) for r in rows) else \
                np.array([np.mean([r[i] for r in rows]) for i in range(4)] + [np.nan])
            stats[s.label].append(tuple(m))
            osh = f"{m[4]:7.1f}" if np.isfinite(m[4]) else f"{'-':>7s}"
            print(f"{gesture.value:22s} {s.label:56s} {m[0]:7.1f} {m[1]:7.1f} {m[3]:6.0f} {osh}")
        print()
    t_stream, p_stream = measurement_stream(SyntheticSource(Gesture.BOTH_CIRCLE, 0), ref)
    for s in sets:   # warm the numba kernels before timing
        cost_us(s, p_stream[:5], t_stream[:5], repeats=1)
    raw = np.array(stats["raw"])
    raw_jitter = float(np.mean(raw[:, 2]))
    print("summary over all gestures (mean); jitter = RMS of the lag-aligned residual over all frames")
    raw_still = float(np.mean(raw[:, 0]))
    print(f"{'filter':56s} {'still':>7s} {'moving':>7s} {'jitter':>7s} {'still÷':>7s} {'jitter÷':>7s} "
          f"{'lag':>6s} {'oversh':>7s} {'us/upd':>7s}")
    print(f"{'':56s} {'mm':>7s} {'mm':>7s} {'mm':>7s} {'raw/x':>7s} {'raw/x':>7s} {'ms':>6s} {'mm':>7s} {'':>7s}")
    summary = {}
    for s in sets:
        a = np.array(stats[s.label])
        overshoot = float(np.nanmean(a[:, 4]))
        cost = cost_us(s, p_stream, t_stream)
        summary[s.label] = (float(np.mean(a[:, 0])), float(np.mean(a[:, 1])), float(np.mean(a[:, 2])),
                            float(np.mean(a[:, 3])), overshoot, cost)
        st, mv, al, lg, os_, c = summary[s.label]
        print(f"{s.label:56s} {st:7.1f} {mv:7.1f} {al:7.1f} {raw_still / st:6.1f}x {raw_jitter / al:6.1f}x "
              f"{lg:6.0f} {os_:7.1f} {c:7.2f}")
    default = next(s for s in sets if s.is_default and s.label != "raw")
    ds, dj, dl = summary[default.label][0], summary[default.label][2], summary[default.label][3]
    dominators = [lab for lab, v in summary.items() if lab != default.label and lab != "raw"
                  and v[2] <= dj and v[3] <= dl and (v[2] < dj or v[3] < dl)]
    print(f"\ngoal: default '{default.label}': jitter {raw_jitter / dj:.1f}x lower than raw over all frames, "
          f"{raw_still / ds:.1f}x while still (>= 5x: {'yes' if raw_jitter / dj >= 5 else 'NO'}); "
          f"lag {dl:.0f} ms (<= 50 ms: {'yes' if dl <= 50 else 'NO'}); "
          f"dominated on the jitter-lag plane by: {', '.join(dominators) if dominators else 'none'}")
    _plot(summary, default.label, args.plot)
    print(f"plot written to {args.plot}")


def _plot(summary: Mapping[str, tuple[float, ...]], default_label: str, path: Path) -> None:
    """Two panels (still jitter, all-frame jitter) against lag; the goal box is raw/5 and 50 ms."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colours = {"raw": "black", "bspline": "tab:red", "one_euro": "tab:blue", "holt": "tab:green"}
    fig, axes = plt.subplots(1, 3, figsize=(16, 6), gridspec_kw={"width_ratios": [1, 1, 0.75]})
    order = sorted(summary, key=lambda lab: summary[lab][3])
    number = {label: k + 1 for k, label in enumerate(order)}     # points carry a number, the legend its label
    for ax, col, name in ((axes[0], 0, "still"), (axes[1], 2, "all frames")):
        raw = summary["raw"][col]
        ax.axhline(raw / 5.0, color="grey", ls="--", lw=0.8)
        ax.axvline(50.0, color="grey", ls="--", lw=0.8)
        ax.text(52, raw / 5.0 * 1.03, "goal: raw/5, 50 ms", fontsize=7, color="grey")
        for n, label in enumerate(order):
            v = summary[label]
            fam = label.split()[0]
            star = label == default_label
            c = colours.get(fam, "grey")
            hollow = "no gate" in label or label == "raw"
            ax.scatter(v[3], v[col], s=140 if star else 40, marker="*" if star else "o", zorder=3,
                       facecolors="none" if hollow else c, edgecolors=c)
            ax.annotate(str(number[label]), (v[3], v[col]), fontsize=7, xytext=(4, 4 if n % 2 else -9),
                        textcoords="offset points")
        ax.set_xlabel("lag (ms, cross-correlation with ground truth)")
        ax.set_ylabel(f"jitter {name} (mm, RMS of lag-aligned residual)")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"jitter {name} vs lag (lower-left is better)", fontsize=10)
    legend = axes[2]
    legend.axis("off")
    lines = [f"{number[label]:>2}  {label}" + ("  ★" if label == default_label else "") for label in order]
    legend.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=7.5,
                transform=legend.transAxes)
    legend.set_title("points, by lag", fontsize=10, loc="left")
    fig.suptitle(f"Wrist filters on the {len(Gesture)} synthetic gestures (30 Hz, visitor at 2.5 m); "
                 "star = StabilizerConfig default, hollow = no outlier gate")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
