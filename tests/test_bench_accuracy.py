"""bench_accuracy: each closed form within a loose tolerance in the quick mode, unstable points marked (not
dropped), the Pareto front and the guidance on synthetic sets, and the generated doc blocks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from bubble_ros.apps import accuracy_cases as ac, bench_accuracy as ba
from bubble_ros.apps.bench_accuracy import Config, Point, Status, Surface
from film_mesh_builders import one_numba_thread  # noqa: F401 (autouse fixture)

# loose: the quick settings are the coarsest meshes (measured: 0.2-2.6 %)
QUICK_TOLERANCE = {"catenoid": 0.02, "collapse": 0.02, "membrane_vacuum": 0.03, "membrane_air": 0.03,
                   "young_laplace": 0.02, "taylor_culick": 0.05, "drainage": 0.06, "plausibility": 0.5}


def test_closed_forms_match_the_references():
    assert ac.membrane_f01(0.05, 1e-6) == pytest.approx(59.3, abs=0.05)
    assert ac.membrane_f01(0.05, 1e-6, air_wavenumber=ac.J01 / 0.05) == pytest.approx(8.3, abs=0.05)
    assert ac.CATENOID_COLLAPSE == pytest.approx(1.32549, abs=1e-5)
    assert ac.catenoid_neck_ratio(ac.CATENOID_COLLAPSE - 1e-9) == pytest.approx(0.5524, abs=2e-3)
    a = ac.catenoid_neck_ratio(1.0)
    assert a * math.cosh(1.0 / (2.0 * a)) == pytest.approx(1.0, rel=1e-10)      # R = a cosh(h/2a)
    with pytest.raises(ba.FilmError):
        ac.catenoid_neck_ratio(1.4)
    assert ac.taylor_culick(0.03, 1e-6) == pytest.approx(7.75, abs=0.01)
    assert ac.mysels_thickness(np.array([0.1]), 100.0)[0] == pytest.approx(10.1e-6, rel=0.01)


@pytest.mark.parametrize("name", list(ba.CASES))
def test_quick_case_is_finite_and_near_its_closed_form(name):
    spec = ba.CASES[name]
    points = ba.run_case(spec, quick=True)
    assert len(points) == len(ba.configs(spec, quick=True))        # nothing dropped
    usable = [p for p in points if p.usable]
    assert usable, [(p.config.label(), p.status, p.note) for p in points]
    for p in usable:
        assert math.isfinite(p.error) and math.isfinite(p.cpu_per_sim_s) and p.cpu_s > 0.0 and p.sim_s > 0.0
    finest = max(usable, key=lambda p: p.config.resolution)
    assert finest.error < QUICK_TOLERANCE[name], (finest.config.label(), finest.note)


def test_an_unstable_configuration_is_a_marked_point(monkeypatch):
    """A configuration whose film blows up is kept and marked. The loop clamps a too-small max_substeps to the
    stable step (the film lags instead), so the blow-up is injected into that configuration's frames."""
    stable = Config(24, Surface.AREA)
    unstable = Config(24, Surface.AREA, max_substeps=1)
    advance = ba.advance_frame

    def exploding(model, state, control, effects, dt, **kw):  # noqa: ANN001
        report = advance(model, state, control, effects, dt, **kw)
        if kw.get("max_substeps") == 1:
            state.x *= 1e9
        return report

    monkeypatch.setattr(ba, "advance_frame", exploding)
    points = ba.run_case(ba.CASES["catenoid"], True, [stable, unstable])
    assert [p.config for p in points] == [stable, unstable]
    assert points[0].status is Status.OK
    assert points[1].status is Status.UNSTABLE and math.isnan(points[1].error) and not points[1].usable
    assert "blew up" in points[1].note
    assert ba.front_of(points) == {0}
    table = "\n".join(ba.case_table(ba.CASES["catenoid"], points))
    assert "max_substeps 1" in table and "unstable" in table


def test_paper_springs_without_tension_are_reported_not_hidden():
    """Paper springs at their meshed rest length carry no tension: the struck disc does not ring."""
    p = ba.case_membrane(Config(4, Surface.SPRINGS), quick=True)
    assert p.status is Status.IMPLAUSIBLE and math.isnan(p.error) and "no oscillation" in p.note


def test_pareto_front_on_a_synthetic_set():
    costs = [1.0, 2.0, 2.0, 3.0, 0.5, 4.0, math.nan, 5.0, 1.0]
    errors = [0.5, 0.2, 0.3, 0.2, 0.9, 0.01, 0.0, math.inf, 0.5]
    # 4 (cheapest), 0 (1.0, 0.5; its duplicate 8 is dominated), 1 (2.0, 0.2), 5 (4.0, 0.01);
    # 2 and 3 are dominated by 1, 6 and 7 are not finite
    assert ba.pareto_front(costs, errors) == [4, 0, 1, 5]
    assert ba.pareto_front([], []) == []


def _pt(error: float, cpu_s: float, status: Status = Status.OK, res: int = 1) -> Point:
    return Point("synthetic", Config(res), error, cpu_s, 1.0, status)


def test_guidance_picks_from_the_data():
    points = [_pt(0.10, 0.1, res=1), _pt(0.02, 0.8, res=2), _pt(0.005, 5.0, res=3), _pt(0.0051, 3.0, res=4),
              _pt(math.nan, 0.01, Status.UNSTABLE, res=5)]
    install, figure = ba.guidance(points, tolerance=0.05)
    assert install.config.resolution == 2             # the cheapest within the accepted error
    assert figure.config.resolution == 4              # within 10 % of the best error and cheaper
    assert ba.guidance(points, tolerance=0.2)[0].config.resolution == 1
    assert ba.guidance(points, tolerance=1e-4)[0].config.resolution == 2   # none good enough: best at >= 1x
    assert ba.front_of(points) == {0, 1, 2, 3}         # 2 is costlier than 3 but more accurate
    slow = [_pt(0.1, 3.0, res=1), _pt(0.01, 9.0, res=2)]
    assert ba.guidance(slow, tolerance=1e-4)[0].config.resolution == 1    # none real time: the fastest
    assert ba.guidance([_pt(math.nan, 1.0, Status.UNSTABLE)], tolerance=1.0) == (None, None)


def test_plot_and_doc_blocks(tmp_path):
    points = [_pt(0.1, 0.1, res=1), _pt(0.01, 2.0, res=2), _pt(math.nan, 0.05, Status.UNSTABLE, res=3)]
    png = tmp_path / "img" / "accuracy_synthetic.png"
    ba.plot_case(ba.CASES["catenoid"], points, png)
    assert png.stat().st_size > 1000
    doc = tmp_path / "doc.md"
    doc.write_text("# Doc\n\nbefore\n")
    ba.replace_block(doc, ["first"], ba.DOC_TOOL)
    ba.replace_block(doc, ["second", "lines"], ba.DOC_TOOL)
    text = doc.read_text()
    assert text.startswith("# Doc\n\nbefore\n")
    assert text.count("<!-- bench_accuracy:begin -->") == 1 and "first" not in text
    assert "<!-- bench_accuracy:begin -->\nsecond\nlines\n<!-- bench_accuracy:end -->" in text


def test_command_prints_its_tables(tmp_path, capsys):
    assert ba.main(["--quick", "--cases", "drainage", "--img-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "load average at start" in out and "| n31 step 0.1 s |" in out and "**Guidance**" in out
    assert (tmp_path / "accuracy_drainage.png").exists()
