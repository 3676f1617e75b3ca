"""bench_flood's end-to-end row and README block (no processes: a synthetic phase)."""
from __future__ import annotations

import argparse

import numpy as np

from bubble_ros.apps import bench_flood, doc_blocks


def _phase() -> bench_flood.PhaseStats:
    return bench_flood.PhaseStats(name="baseline", input_hz=30.0, duration_s=20.0, skeletons_sent=600, wands=600,
                                  meshes=190, latency_ms=np.linspace(100.0, 200.0, 101), coalesced=0, skipped=3,
                                  skeletons_received=600, load=(0.7, 0.5, 0.4), health={},
                                  cpu={"simulator": 99.6, "stabilizer": 8.2, "visualizer": 17.0},
                                  rss_mb={"simulator": 248.4, "stabilizer": 201.0, "visualizer": 289.0})


def test_the_row_has_rate_percentiles_cpu_and_rss():
    row = bench_flood.end_to_end_row(_phase(), threads=2)
    assert row == "| 2 | 9.5 | 150 / 199 | 100, 8, 17 | 248, 201, 289 | 0.70 |"
    assert row.count("|") == bench_flood.E2E_HEADER.count("|") == bench_flood.E2E_RULE.count("|")


def test_write_doc_fills_the_block_of_its_thread_count(tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text("# R\n\n<!-- bench_flood:threads2:begin -->\nold\n<!-- bench_flood:threads2:end -->\ntail\n")
    monkeypatch.setattr(doc_blocks, "README", readme)
    args = argparse.Namespace(threads=2)
    bench_flood.write_doc(args, ["--scene", "fig11b", "--threads", "2"], _phase())
    text = readme.read_text()
    assert "old" not in text and text.endswith("tail\n")
    assert "`bench_flood --scene fig11b --threads 2`" in text and bench_flood.E2E_HEADER in text
    assert "| 2 | 9.5 | 150 / 199 |" in text
