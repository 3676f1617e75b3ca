"""The scene survey's code path on one tiny scene: table structure, finite figures, clear errors for bad options.

No wall-clock threshold: only that the figures exist, are finite and positive, and are laid out as documented.
"""
from __future__ import annotations

import json
import math
import re

import numba
import numpy as np
import pytest

from bubble_ros.apps import scene_survey as ss
from bubble_ros.core import oracle

TINY = ss.Settings(scenes=("default",), configs=(ss.Config.SHIPPED, ss.Config.AIR_MASS), threads=(1,), frames=2,
                   warmup=1, particles=200)


def _cells(line: str) -> int:
    """Markdown table cells of a line (escaped pipes are text)."""
    return len(re.findall(r"(?<!\\)\|", line)) - 1


@pytest.fixture(scope="module")
def tiny() -> ss.SceneResult:
    return ss.survey_scene("default", TINY)


def test_every_row_has_finite_positive_figures(tiny: ss.SceneResult) -> None:
    assert [(r.config, r.threads) for r in tiny.rows] == [(ss.Config.SHIPPED, 1), (ss.Config.AIR_MASS, 1)]
    assert tiny.ref_us > 0.0 and math.isfinite(tiny.ref_us)
    assert tiny.ref_oracle_error <= ss.REF_CHECK_RTOL
    for r in tiny.rows:
        assert not r.error and r.finite
        assert len(r.walls) == len(r.substeps) == TINY.frames
        assert 150 <= r.particles <= 250 and r.springs > r.particles and r.particles_end > 0
        assert r.ms > 0.0 and r.best_ms > 0.0 and r.best_ms <= r.ms
        assert r.ref_substeps > 0.0 and math.isfinite(r.ref_substeps)
        assert min(r.substeps) >= 1
        assert math.isfinite(r.speedup) and r.speedup > 0.0
        assert {"wire", "topology", "geometry", "integrate", "other", *r.effects} == set(r.stages)
        assert all(v >= 0.0 and math.isfinite(v) for v in r.stages.values())
        # springs are the only per-substep force: their one-call kernel integrates too (integrate.py's loop idle)
        assert r.stages["surface_tension"] > 0.0 and r.stages["integrate"] == 0.0
    assert tiny.rows[0].speedup == pytest.approx(1.0)
    assert all(r.same_as_first_thread is None for r in tiny.rows)    # one thread count: nothing to compare


def test_configurations_set_their_switches() -> None:
    scene = ss.prepare_scene("fig10a", ss.Settings(scenes=("fig10a",), scale=0.5))
    assert scene.tool.particles == round(0.5 * ss.load_scene("fig10a").tool.particles)
    assert ss.Config.SHIPPED.apply(scene) == scene
    assert ss.Config.AIR_MASS.apply(scene).tool.air_mass is True
    assert ss.Config.IMPLICIT.apply(scene).integrator.method is ss.IntegratorKind.IMPLICIT


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba's pool has one thread")
def test_two_thread_rows_are_compared_bit_for_bit() -> None:
    res = ss.survey_scene("default", ss.Settings(scenes=("default",), configs=(ss.Config.SHIPPED,), threads=(1, 2),
                                                 frames=2, warmup=1, particles=200))
    assert [r.threads for r in res.rows] == [1, 2]
    assert res.rows[0].same_as_first_thread is None and res.rows[1].same_as_first_thread is True


def test_tables_have_one_line_per_row_and_every_column(tiny: ss.SceneResult) -> None:
    lines = ss.format_tables([tiny])
    main = [ln for ln in lines if ln.startswith("| default |")]
    assert len(main) == 2 * len(tiny.rows)     # main table and split table
    n_main = _cells(lines[0])
    n_split = _cells(next(ln for ln in lines if ln.startswith("| scene | config | threads | total")))
    assert [_cells(ln) for ln in main] == [n_main] * len(tiny.rows) + [n_split] * len(tiny.rows)
    assert _cells(lines[1]) == n_main
    header = lines[0]
    for col in ("ms/frame", "real-time factor", "substeps/frame", "ref substeps/frame", "× baseline"):
        assert col in header
    split_header = next(ln for ln in lines if ln.startswith("| scene | config | threads | total"))
    for col in ("surface_tension", "integrate", "air_transfer", "other"):
        assert col in split_header
    with_baseline = ss.format_tables([tiny], {("default", "shipped", 1): 12.0})
    assert "ref substeps/frame in --baseline" in with_baseline[0]
    assert "| 12.0 |" in with_baseline[2]


def test_readme_summary_has_one_row_per_scene_and_thread_and_the_ratio_to_the_baseline(tiny) -> None:
    rows = [r for r in tiny.rows if r.config is ss.Config.SHIPPED]
    table = ss.summary_table([tiny], {("default", "shipped", 1): 2.0 * rows[0].ref_substeps})
    assert "× fewer" in table[0] and len(table) == 2 + len(rows)
    assert table[2].startswith("| default |") and table[2].rstrip().endswith("| 2.00× |")
    assert "× fewer" not in ss.summary_table([tiny])[0]


def test_reference_is_the_oracle_step() -> None:
    """The frozen reference substep moves a disc exactly as the numpy oracle does."""
    ref = ss.Reference(300)
    p = ref.problem
    x, v = ref._run(p.x0.copy(), p.v0.copy(), 10)
    xo, vo, f = p.x0.copy(), p.v0.copy(), np.zeros_like(p.x0)
    for _ in range(10):
        oracle.step(xo, vo, p.mesh.ring_ptr, p.mesh.ring_nbr, p.mesh.ring_rest, p.E, ss.KD, p.inv_mass, ss.H, f,
                    p.rows)
    assert np.abs(vo - p.v0).max() > 0.0
    np.testing.assert_allclose(x - p.x0, xo - p.x0, rtol=1e-10, atol=1e-12 * np.abs(xo - p.x0).max())
    np.testing.assert_allclose(v, vo, rtol=1e-10, atol=1e-12 * np.abs(vo).max())
    threads = numba.get_num_threads()
    ref.calibrate(1e-3)
    assert ref.batch >= 1 and ref.time_substep() > 0.0
    assert numba.get_num_threads() == threads


def test_main_writes_json_with_the_table_figures(tmp_path, capsys) -> None:
    out = tmp_path / "survey.json"
    rc = ss.main(["--scenes", "default", "--particles", "200", "--frames", "2", "--warmup", "1", "--threads", "1",
                  "--configs", "shipped", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "load average at start" in text and "load average at end" in text and "numba" in text
    data = json.loads(out.read_text())
    (scene,) = data["scenes"]
    (row,) = scene["rows"]
    assert scene["scene"] == "default" and row["config"] == "shipped" and row["threads"] == 1
    assert row["frames"] == 2 and row["ms_per_frame"] > 0.0 and row["ref_substeps_per_frame"] > 0.0
    assert ss.load_baseline(out) == {("default", "shipped", 1): pytest.approx(row["ref_substeps_per_frame"])}


@pytest.mark.parametrize("argv, message", [
    (["--scenes", "nope"], "unknown scene"),
    (["--configs", "fast"], "--configs"),
    (["--threads", "0"], "--threads"),
    (["--threads", "1,x"], "--threads"),
    (["--threads", str(numba.config.NUMBA_NUM_THREADS + 1)], "numba's pool"),
    (["--particles", "10"], "outside"),
    (["--particles", "300", "--scale", "0.5"], "exclude"),
    (["--scale", "nan"], "--scale"),
    (["--frames", "0"], "--frames"),
])
def test_bad_options_are_a_clear_error(argv: list[str], message: str, capsys) -> None:
    assert ss.main(argv) == 2
    assert message in capsys.readouterr().err


def test_bad_baseline_file_is_a_clear_error(tmp_path, capsys) -> None:
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    assert ss.main(["--scenes", "default", "--baseline", str(bad)]) == 2
    assert "not a scene survey JSON" in capsys.readouterr().err
