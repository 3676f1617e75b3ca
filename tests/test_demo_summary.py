"""bubble_demo says how fast the simulator stepped: simulated seconds per second of stepping, frames jumped over."""
from __future__ import annotations

import re

import pytest

from bubble_ros.apps import bubble_demo


def test_stepping_summary_gives_the_real_time_factor_and_the_skipped_frames():
    assert bubble_demo.stepping_summary(3.0, 1.5, 0) == ("stepped 3.00 simulated s in 1.50 s of stepping "
                                                         "(2.00× real time), 0 frames jumped over in gaps of the wand "
                                                         "stream")
    assert "no stepping" in bubble_demo.stepping_summary(0.0, 0.0, 0)


def test_the_demo_prints_how_fast_its_simulator_stepped(tmp_path, capsys):
    assert bubble_demo.main(["--duration", "1.0", "--rrd", str(tmp_path / "demo.rrd")]) == 0
    out = capsys.readouterr().out
    found = re.search(r"simulator stepped ([0-9.]+) simulated s in ([0-9.]+) s of stepping \(([0-9.]+)× real time\)",
                      out)
    assert found, out
    simulated, busy, factor = (float(g) for g in found.groups())
    assert simulated > 0.5 and busy > 0.0 and factor == pytest.approx(simulated / busy, rel=0.01)
