"""A fresh bubble's mesh: closed, no sliver vertices at the seam's ends, no stiff outliers in its filled seam, and no
stiffer than the film it came from."""
from __future__ import annotations

import numpy as np
import pytest

from bubble_ros.apps.render_scenes import wand_controls
from bubble_ros.core import topology
from bubble_ros.core.driver import SimulationDriver
from bubble_ros.core.geometry import voronoi_areas
from bubble_ros.core.model import FilmState
from bubble_ros.core.scene import load_scene
from bubble_ros.core.simulation import Simulation


def first_bubble(monkeypatch: pytest.MonkeyPatch, passes: int, stiff_passes: int, name: str = "default") -> Simulation:
    """A scene's visitor until the first pinch-off, with `passes` rounds of small-vertex merging and `stiff_passes`
    of stiff-outlier merging."""
    monkeypatch.setattr(topology, "MERGE_PASSES", passes)
    monkeypatch.setattr(topology, "STIFF_PASSES", stiff_passes)
    scene = load_scene(name)
    sim = Simulation(scene)
    driver = SimulationDriver(sim)
    for stamp, ctl, _ in wand_controls(scene):
        driver.on_control(stamp, ctl)
        if sim.counters["bubbles"]:
            return sim
    raise AssertionError(f"the {name} gesture made no bubble")


@pytest.fixture(scope="module")
def bubbles():
    with pytest.MonkeyPatch.context() as mp:
        merged = first_bubble(mp, topology.MERGE_PASSES, 0)
    with pytest.MonkeyPatch.context() as mp:
        raw = first_bubble(mp, 0, 0)
    return merged, raw


@pytest.fixture(scope="module")
def filled_bubbles():
    """fig10b's first bubble (9k particles, a thick filled seam) with and without the stiff-outlier merges."""
    with pytest.MonkeyPatch.context() as mp:
        merged = first_bubble(mp, topology.MERGE_PASSES, topology.STIFF_PASSES, "fig10b")
    with pytest.MonkeyPatch.context() as mp:
        unmerged = first_bubble(mp, topology.MERGE_PASSES, 0, "fig10b")
    return merged, unmerged


def bubble_range(sim: Simulation) -> tuple[int, int]:
    k = int(np.flatnonzero(sim.state.film_state == FilmState.BUBBLE)[0])
    return int(sim.model.film_offsets[k]), int(sim.model.film_offsets[k + 1])


def test_the_bubble_is_closed_without_sliver_vertices(bubbles):
    merged, raw = bubbles
    for sim, min_area in ((merged, 0.2), (raw, 0.0)):
        m, s = sim.model, sim.state
        a, b = bubble_range(sim)
        tri = m.triangles[(m.triangles[:, 0] >= a) & (m.triangles[:, 0] < b)]
        assert topology.boundary_edge_count(tri) == 0
        area = voronoi_areas(s.x, m.triangles, m.vt_ptr, m.vt_tri)[a:b]
        assert area.min() >= min_area * np.median(area)
    a, b = bubble_range(merged)
    assert np.diff(merged.model.ring_ptr)[a:b].min() >= 3           # the zip left valence-2 seam ends
    ra, rb = bubble_range(raw)
    assert np.diff(raw.model.ring_ptr)[ra:rb].min() == 2             # ... which is what the merging removes


def test_merging_keeps_the_liquid_and_the_volume(bubbles):
    merged, raw = bubbles
    for sim in (merged, raw):
        a, b = bubble_range(sim)
        assert sim.state.film_volume0[sim.model.film_of_vertex[a]] > 0.0
    wa = merged.state.water[slice(*bubble_range(merged))].sum()
    wr = raw.state.water[slice(*bubble_range(raw))].sum()
    assert wa == pytest.approx(wr, rel=0.02)                        # merged vertices add their water up


def test_the_merged_bubble_needs_fewer_substeps(bubbles):
    """The seam's ends were light (little air) and thick (stiff): they set the frame's stability bound."""
    merged, raw = bubbles
    assert merged.substeps < 0.7 * raw.substeps


def bubble_rows(sim: Simulation) -> np.ndarray:
    a, b = bubble_range(sim)
    return sim.stiffness_rows(sim.model, sim.state)[a:b]


def test_the_filled_seam_keeps_no_stiff_outlier_and_the_bubble_its_liquid(filled_bubbles):
    """Without the merges a few thick, small seam vertices have 3–4 × the median step-bound row and set every
    frame's substeps; with them none is far above the rest, the bubble stays closed and keeps its water."""
    merged, unmerged = filled_bubbles
    rows_merged, rows_unmerged = bubble_rows(merged), bubble_rows(unmerged)
    assert rows_unmerged.max() > 2.5 * np.median(rows_unmerged)
    assert rows_merged.max() < 2.0 * np.median(rows_merged)
    assert merged.substeps < 0.85 * unmerged.substeps
    m = merged.model
    a, b = bubble_range(merged)
    tri = m.triangles[(m.triangles[:, 0] >= a) & (m.triangles[:, 0] < b)]
    assert topology.boundary_edge_count(tri) == 0
    assert np.diff(m.ring_ptr)[a:b].min() >= 3
    water = merged.state.water[a:b].sum()
    assert water == pytest.approx(unmerged.state.water[slice(*bubble_range(unmerged))].sum(), rel=1e-9)
    assert np.all(np.isfinite(merged.state.x)) and merged.counters["guard_frames_redone"] == 0
