"""A short soak through bubble_soak's own code: the graph as processes, a random-gesture visitor, sampled.

The hour-long run (`bubble_soak --minutes 60`) is where the < 5 % RSS growth is measured. Here the run
is ~75 s on a light scene: counts only (every process alive and stopping cleanly, meshes and wands in
every sampling window, no non-finite mesh, RSS read for every process in every sample). RSS is bounded
only very generously (< 2x the first sample at or after 20 s): on a shared CI machine a run this short
is dominated by start-up allocations (numba caches, Rerun buffers, the first film's colour table) and
by the scheduling of the other jobs, so a tight threshold would measure the machine, not a leak.
"""
from __future__ import annotations

import pytest

from bubble_ros.apps.soak import RATE_TOPICS, Soak, SoakConfig, format_summary

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_short_soak_keeps_every_process_alive_and_the_film_coming(ros_domain, tmp_path):
    config = SoakConfig(minutes=1.25, scene="default", particles=300, gesture="random", seed=7, sample_s=10.0,
                        baseline_s=20.0, log_dir=tmp_path, domain=ros_domain, restart=False)
    soak = Soak(config)
    summary = soak.run(progress=False)
    report = format_summary(summary)
    logs = "\n".join(f"--- {p.name}\n{p.log_tail(2000)}" for p in soak.procs.values())

    names = {p.name for p in summary.processes}
    assert names == {"simulator", "stabilizer", "visualizer", "skeleton_publisher"}, report
    for p in summary.processes:
        assert p.alive and p.restarts == 0, f"{p.name} died\n{report}\n{logs}"
        assert p.stop_code == 0, f"{p.name} did not stop cleanly ({p.stop_code})\n{logs}"
    assert len(summary.samples) >= 7, report
    for s in summary.samples:
        assert all(s.alive.values()), (s, logs)
        assert all(kb for kb in s.rss_kb.values()), f"RSS not read at {s.t_s:.0f} s: {s.rss_kb}"
    for s in summary.samples[1:]:   # the first window holds the visitor's start
        for topic in RATE_TOPICS:
            assert s.counts[topic] > 0, f"no {topic} in the window ending at {s.t_s:.0f} s\n{report}\n{logs}"
    assert summary.meshes > 0 and summary.nonfinite_meshes == 0, report
    assert {"bubble_ros/simulator", "bubble_ros/stabilizer"} <= set(summary.diagnostics), report
    for p in summary.processes:
        assert p.rss_end_mb < 2.0 * p.rss_baseline_mb, (
            f"{p.name}: RSS {p.rss_baseline_mb:.0f} -> {p.rss_end_mb:.0f} MB\n{report}")
    recorded = sum(f.stat().st_size for f in tmp_path.glob("soak*.rrd"))   # one file, or rotated parts
    assert recorded > 10_000, sorted(tmp_path.iterdir())
