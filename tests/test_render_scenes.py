"""render_scenes: a small scene run offline gives a real, deterministic picture; modes, moments, camera, bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from bubble_ros.apps import render_scenes as rs
from bubble_ros.core.scene import SCENES_DIR, load_scene
from bubble_ros.render.demo import DemoSnapshot, disc_snapshot, sphere_snapshot
from bubble_ros.render.thinfilm import ColourMode

W, H = 120, 90
SMALL = ["--width", str(W), "--height", str(H), "--max-particles", "150", "--max-seconds", "0.8"]


@pytest.fixture(scope="module")
def small_run() -> rs.SceneRun:
    paper = load_scene("default")
    return rs.run_scene(rs.reduced_scene(paper, 150, 0.8), paper.tool.particles)


def frozen_scene(tmp_path: Path) -> Path:
    """The shipped default scene copied once under another name (so concurrent edits cannot differ runs)."""
    data = yaml.safe_load((SCENES_DIR / "default.yaml").read_text())
    data["name"] = "small"
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_small_scene_writes_a_deterministic_contact_sheet(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    scene = str(frozen_scene(tmp_path))
    first, second = tmp_path / "a", tmp_path / "b"
    assert rs.main(["--scenes", scene, "--out", str(first), "--frames", "2", *SMALL]) == 0
    printed = capsys.readouterr().out
    assert "small:" in printed and "s simulated" in printed and "s wall" in printed
    assert str(first / "small.png") in printed
    assert rs.main(["--scenes", scene, "--out", str(second), "--frames", "2", *SMALL]) == 0
    png = (first / "small.png").read_bytes()
    assert png == (second / "small.png").read_bytes()
    sheet = np.asarray(Image.open(first / "small.png").convert("RGB"))
    assert sheet.shape == (rs.HEADER_PX + H, 2 * W + 4, 3)
    panel = sheet[rs.HEADER_PX:, :W].astype(int)
    differs = np.abs(panel - rs.backdrop(W, H)).sum(axis=2) > 30
    assert differs.mean() > 0.05, differs.mean()   # film, wire and wands cover a good part of the frame
    assert not (first / "overview.png").exists()   # one scene: no overview grid


def test_film_pixels_differ_from_the_same_frame_without_the_film(small_run: rs.SceneRun):
    with_triangles = [c for c in small_run.captures if len(c.snapshot.triangles)]
    assert with_triangles, "the small run never had a film on the wire"
    moment = with_triangles[-1]
    camera = rs.auto_camera([moment.snapshot], W, H)
    with_film = rs.draw_frame(small_run, moment, camera, W, H, ColourMode.INTERFERENCE, None).astype(int)
    bare = replace(moment.snapshot, triangles=np.zeros((0, 3), np.uint32))
    without = rs.draw_frame(small_run, rs.Captured(moment.time_s, bare), camera, W, H,
                            ColourMode.INTERFERENCE, None).astype(int)
    changed = np.abs(with_film - without).sum(axis=2) > 20
    assert changed.mean() > 0.03, changed.mean()
    # iridescent, not grey: some film pixels carry colour (channels differ)
    film = with_film[changed]
    assert (film.max(axis=1) - film.min(axis=1) > 25).mean() > 0.05


def test_run_follows_the_gesture_stamps_and_keeps_snapshots(small_run: rs.SceneRun):
    assert small_run.stopped is None
    assert small_run.simulated_s == pytest.approx(0.8, abs=0.1)
    times = [c.time_s for c in small_run.captures]
    assert times == sorted(times) and len(times) >= 5
    assert small_run.scene.tool.particles == 150 and small_run.paper_particles == load_scene("default").tool.particles


def test_full_particle_count_is_the_default_and_the_cap_an_option():
    paper = load_scene("fig11b")
    args = rs.parse_args([])
    assert args.max_particles == 0 and args.frames == 6 and args.gif_scenes == ["default"]
    assert rs.reduced_scene(paper, args.max_particles or None, None).tool.particles == paper.tool.particles
    quick = rs.parse_args(["--max-particles", "1000"])
    assert rs.reduced_scene(paper, quick.max_particles or None, None).tool.particles == 1000


def test_colour_mode_per_scene():
    assert rs.mode_for(load_scene("fig8")) is ColourMode.THICKNESS
    assert rs.mode_for(load_scene("fig12b")) is ColourMode.AIR_FLOW
    assert rs.mode_for(load_scene("fig10a")) is ColourMode.INTERFERENCE
    assert rs.mode_for(load_scene("fig8"), rs.ModeChoice.INTERFERENCE) is ColourMode.INTERFERENCE


def _story(free_m: list[float], burst_at: int | None = None, new_film_at: int | None = None) -> list[rs.Features]:
    """Synthetic run, one capture per 0.1 s: an attached film billowing most at 0.8 s, pinched off at 1.0 s, the
    bubble then at the given distances from the wire; optionally a burst and a next film."""
    feats = [rs.Features(0.1 * k, attached=1, bulge_m=0.01 + 0.04 * (k == 8), film_particles=3000)
             for k in range(10)]
    for k, gap in enumerate(free_m):
        feats.append(rs.Features(1.0 + 0.1 * k, rs.Event.PINCH_OFF if k == 0 else rs.Event.NONE, bubbles=1,
                                 free_m=gap))
    if new_film_at is not None:
        feats[new_film_at] = replace(feats[new_film_at], event=rs.Event.NEW_FILM, attached=1, film_particles=2400)
        for k in range(new_film_at + 1, len(feats)):
            feats[k] = replace(feats[k], attached=1, film_particles=2400)
    if burst_at is not None:
        for k, (droplets, left) in enumerate([(0, 2800), (300, 2000), (900, 1200), (1500, 100), (1600, 0)]):
            if burst_at + k < len(feats):
                feats[burst_at + k] = replace(feats[burst_at + k], event=rs.Event.BURST if k == 0 else rs.Event.NONE,
                                              bursting=int(left > 0), droplets=droplets, bursting_particles=left)
    return feats


def test_story_shows_the_first_bubble_far_enough_from_the_wands():
    feats = _story([0.0, 0.05, 0.12, 0.2, 0.31, 0.45, 0.6])
    picks = rs.pick_story(feats, 6)
    by_story = {p.story: p for p in picks}
    assert feats[by_story[rs.Story.FREE].index].free_m == pytest.approx(0.31)   # the first >= FREE_GOAL_M
    assert by_story[rs.Story.PINCH_OFF].index == 10 and feats[10].event is rs.Event.PINCH_OFF
    assert by_story[rs.Story.BILLOW].index == 8                                 # the most billowing film
    assert "31 cm" in by_story[rs.Story.FREE].note
    indices = [p.index for p in picks]
    assert indices == sorted(set(indices)) and len(picks) == 6                  # in time order, each once


def test_story_falls_back_to_the_farthest_bubble_and_shows_none_stuck_on_the_wands():
    near = rs.pick_story(_story([0.0, 0.05, 0.15, 0.12]), 6)
    free = [p for p in near if p.story is rs.Story.FREE]
    assert len(free) == 1 and free[0].index == 12                               # 0.15 m, the farthest
    stuck = rs.pick_story(_story([0.0, 0.02, 0.05, 0.08]), 6)
    assert not any(p.story is rs.Story.FREE for p in stuck)                     # never closer than FREE_MIN_M
    assert rs.pick_story([], 4) == []


def test_story_shows_the_burst_mid_way_and_the_next_smaller_film():
    feats = _story([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0], burst_at=13, new_film_at=12)
    by_story = {p.story: p for p in rs.pick_story(feats, 8)}
    burst = by_story[rs.Story.BURST]
    assert burst.index == 15 and "900 droplets" in burst.note                  # droplets x film left is largest
    nxt = by_story[rs.Story.NEXT_FILM]
    assert nxt.index > 12 and feats[nxt.index].time_s <= feats[12].time_s + rs.NEXT_FILM_SETTLE_S + 1e-9
    assert "2,400 particles (first 3,000)" in nxt.note


def test_story_without_events_spreads_over_the_run_and_drainage_ends_drained():
    quiet = [rs.Features(0.5 * k, attached=1, bulge_m=0.01 * (k == 3)) for k in range(25)]
    picks = rs.pick_story(quiet, 4)
    times = [quiet[p.index].time_s for p in picks]
    assert len(picks) == 4 and times == sorted(times)
    assert min(np.diff(times)) >= 2.0                                           # spread, not bunched
    assert times[-1] == pytest.approx(12.0) and quiet[picks[0].index].bulge_m > 0.0   # the end; the billow
    quiet[-1] = replace(quiet[-1], film_particles=900, top_nm=612.4, bottom_nm=1004.0)
    drained = rs.pick_story(quiet, 3, drainage=True)
    assert drained[-1].index == len(quiet) - 1 and drained[-1].story is rs.Story.DRAINED
    assert drained[-1].note == "top 612 nm, bottom 1004 nm"
    assert len(rs.pick_story(quiet[:2], 4)) == 2


def test_features_measure_a_bubble_away_from_the_wire():
    film = disc_snapshot(radius=0.3, z=1.0)
    bubble = sphere_snapshot(radius=0.2, rings=6, segments=8, centre=(0.0, 0.0, 0.3))
    n = len(film.positions)
    snap = replace(film, positions=np.vstack([film.positions, bubble.positions]).astype(np.float32),
                   thickness=np.concatenate([film.thickness, bubble.thickness]),
                   air_flow=np.zeros(n + len(bubble.positions), np.float32),
                   triangles=np.vstack([film.triangles, bubble.triangles + n]).astype(np.uint32),
                   film_offsets=np.array([0, n, n + len(bubble.positions)], np.uint32),
                   film_states=np.array([0, 1], np.uint8))
    f = rs.features(rs.Captured(2.0, snap))
    assert (f.attached, f.bubbles, f.bursting, f.film_particles) == (1, 1, 0, n)
    ring = np.asarray(film.wire, np.float64)
    expected = np.min(np.linalg.norm(bubble.positions[:, None, :] - ring[None, :, :], axis=2))
    assert f.free_m == pytest.approx(expected, rel=1e-6)
    assert f.bulge_m == pytest.approx(0.0, abs=1e-6)                           # a flat film does not billow
    assert (f.top_nm, f.bottom_nm) == (pytest.approx(300.0, rel=1e-3), pytest.approx(300.0, rel=1e-3))


def test_contact_sheet_rows_and_kept_runs(small_run: rs.SceneRun, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch):
    moments = small_run.captures[:5]
    picks = [rs.Pick(k, rs.Story.SPREAD) for k in range(5)]
    sheet = rs.contact_sheet(small_run, moments, W, H, ColourMode.INTERFERENCE, picks=picks, columns=3)
    assert sheet.shape == (rs.HEADER_PX + 2 * H + 4, 3 * W + 2 * 4, 3)
    saved = tmp_path / "runs"
    monkeypatch.setattr(rs, "run_scene", lambda scene, paper: small_run)
    assert rs.obtain_run(small_run.scene, 3000, None, saved) is small_run
    assert (saved / f"{small_run.scene.name}.pkl").is_file()

    def no_simulation(scene, paper):
        raise AssertionError("a kept run of the same scene must be reused")
    monkeypatch.setattr(rs, "run_scene", no_simulation)
    kept = rs.obtain_run(small_run.scene, 3000, saved, None)
    assert [c.time_s for c in kept.captures] == [c.time_s for c in small_run.captures]
    other = rs.reduced_scene(small_run.scene, 100, None)
    monkeypatch.setattr(rs, "run_scene", lambda scene, paper: rs.SceneRun(scene, paper))
    assert rs.obtain_run(other, 3000, saved, None).scene.tool.particles == 100   # other settings: simulated


def test_auto_camera_frames_the_film():
    snap = sphere_snapshot(radius=0.3, centre=(-0.4, 0.2, 1.2))
    camera = rs.auto_camera([snap], W, H)
    screen = camera.project(snap.positions, W, H)
    assert (screen[:, 2] > 0).all()
    assert screen[:, 0].min() >= 0 and screen[:, 0].max() <= W and screen[:, 1].min() >= 0 and screen[:, 1].max() <= H
    span = max(np.ptp(screen[:, 0]) / W, np.ptp(screen[:, 1]) / H)
    assert span > 0.5        # fills the frame, not a speck
    eye_dir = np.asarray(camera.eye) - np.asarray(camera.target)
    assert eye_dir[0] < 0 and eye_dir[2] > 0   # from the camera side (-x), above


def test_bad_scene_is_reported_and_the_others_still_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    bag_scene = tmp_path / "from_bag.yaml"
    bag_scene.write_text("name: from_bag\ninput: {source: bag, bag: nowhere}\n")
    code = rs.main(["--scenes", str(bag_scene), "default", "--out", str(tmp_path / "out"), "--frames", "1", *SMALL])
    printed = capsys.readouterr().out
    assert code == 1
    assert "skipped" in printed and "default:" in printed
    assert (tmp_path / "out" / "default.png").is_file() and not (tmp_path / "out" / "from_bag.png").exists()


def _quad(y: float, thickness: float) -> DemoSnapshot:
    """A 1 m square film in the plane y = const, facing a camera on -y."""
    positions = np.array([[-0.5, y, 1.0], [0.5, y, 1.0], [0.5, y, 2.0], [-0.5, y, 2.0]], np.float32)
    return replace(sphere_snapshot(rings=3, segments=4), positions=positions,
                   thickness=np.full(4, thickness, np.float32), air_flow=np.zeros(4, np.float32),
                   triangles=np.array([[0, 1, 2], [0, 2, 3]], np.uint32), wire=np.zeros((0, 3), np.float32))


def _stack(a: DemoSnapshot, b: DemoSnapshot) -> DemoSnapshot:
    """Both films in one snapshot, a's triangles first."""
    return replace(a, positions=np.vstack([a.positions, b.positions]),
                   thickness=np.concatenate([a.thickness, b.thickness]),
                   air_flow=np.concatenate([a.air_flow, b.air_flow]),
                   triangles=np.vstack([a.triangles, b.triangles + len(a.positions)]))


def test_screen_blend_brightens_overlaps_without_clipping_and_ignores_order():
    from bubble_ros.render.raster import Camera, FilmBlend, render_snapshot

    camera = Camera(eye=(0.0, -2.5, 1.5), target=(0.0, 0.0, 1.5))
    one, other = _quad(0.0, 95e-9), _quad(0.3, 95e-9)   # ~white first-order film
    kw = dict(blend=FilmBlend.SCREEN, film_opacity=0.8)
    single = render_snapshot(one, camera, W, H, **kw)[H // 2, W // 2].astype(int)
    double = render_snapshot(_stack(one, other), camera, W, H, **kw)[H // 2, W // 2].astype(int)
    swapped = render_snapshot(_stack(other, one), camera, W, H, **kw)[H // 2, W // 2].astype(int)
    added = render_snapshot(_stack(one, other), camera, W, H, blend=FilmBlend.ADD, film_opacity=0.8)
    assert (double > single).all() and double.max() < 255
    assert np.abs(double - swapped).max() <= 1
    assert added[H // 2, W // 2].min() == 255          # plain addition clips the same overlap


def test_stick_is_opaque_in_front_and_seen_through_the_film_behind():
    from bubble_ros.render.raster import Camera, Stick, render_snapshot

    camera = Camera(eye=(0.0, -2.5, 1.5), target=(0.0, 0.0, 1.5))
    film = _quad(0.0, 300e-9)
    red = (220, 30, 30)
    front = Stick((0.0, -0.3, 1.0), (0.0, -0.3, 2.0), 0.03, red, shade=0.0)
    behind = Stick((0.0, 0.3, 1.0), (0.0, 0.3, 2.0), 0.03, red, shade=0.0)
    seen_front = render_snapshot(film, camera, W, H, sticks=[front])[H // 2, W // 2]
    seen_behind = render_snapshot(film, camera, W, H, sticks=[behind])[H // 2, W // 2].astype(int)
    assert tuple(seen_front) == red
    assert seen_behind[0] >= red[0] and seen_behind[1:].sum() > sum(red[1:])   # film light added on top


def test_overview_moment_is_the_most_telling_one():

    flat, round_ = disc_snapshot(), sphere_snapshot(rings=6, segments=8)
    windy = replace(flat, air_flow=np.full(len(flat.positions), 2.0, np.float32))
    moments = [rs.Captured(1.0, flat), rs.Captured(2.0, round_), rs.Captured(3.0, windy)]
    assert rs.hero(moments) == 1                                       # the most deformed film
    assert rs.hero(moments, ColourMode.AIR_FLOW) == 2                  # the strongest air flow
    assert rs.hero(moments, ColourMode.THICKNESS) == 2                 # drainage: the latest
    burst = [rs.Captured(0.5, flat, rs.Event.BURST), *moments]
    assert rs.hero(burst) == 0
    picks = [rs.Pick(0, rs.Story.BURST), rs.Pick(1, rs.Story.BILLOW), rs.Pick(2, rs.Story.FREE),
             rs.Pick(3, rs.Story.SPREAD)]
    assert rs.hero(burst, picks=picks) == 2                             # a free bubble first
    assert rs.hero(burst, picks=picks, burst_first=True) == 0           # ... unless the scene is about bursting


def test_visitor_silhouette_is_opt_in_and_stands_behind_the_film(small_run: rs.SceneRun):
    moment = small_run.captures[-1]
    assert moment.body is not None and moment.body.shape[1] == 3
    # the visitor stands about at the origin, feet on the floor, the film in front of them (towards -x)
    assert abs(moment.body[:, 0].mean()) < 0.3 and moment.body[:, 2].min() < 0.15
    assert np.mean(moment.snapshot.positions[:, 0]) < moment.body[:, 0].mean()
    camera = rs.auto_camera([moment.snapshot], W, H)
    plain = rs.draw_frame(small_run, moment, camera, W, H, ColourMode.INTERFERENCE, None)
    again = rs.draw_frame(small_run, moment, camera, W, H, ColourMode.INTERFERENCE, None, visitor=False)
    with_visitor = rs.draw_frame(small_run, moment, camera, W, H, ColourMode.INTERFERENCE, None, visitor=True)
    np.testing.assert_array_equal(plain, again)   # the same drawing twice: same bits
    assert (np.abs(with_visitor.astype(int) - plain).sum(axis=2) > 20).mean() > 0.02


def test_a_blown_up_film_is_flagged_and_the_wire_stays_in_the_picture(small_run: rs.SceneRun):
    moment = [c for c in small_run.captures if len(c.snapshot.triangles)][-1]
    snap = moment.snapshot
    assert rs.diverged(snap) == 0
    positions = snap.positions.copy()
    positions[: len(positions) // 2] *= 1000.0          # half the film flies off to kilometres
    blown = replace(snap, positions=positions)
    assert rs.diverged(blown) >= len(positions) // 2 - 1
    camera = rs.auto_camera([blown], W, H)
    screen = camera.project(np.asarray(snap.wire, np.float64), W, H)
    assert (screen[:, 2] > 0).all() and screen[:, 0].min() >= 0 and screen[:, 0].max() <= W
    assert screen[:, 1].min() >= 0 and screen[:, 1].max() <= H


def test_non_finite_parts_are_left_out_and_counted(small_run: rs.SceneRun):
    moment = [c for c in small_run.captures if len(c.snapshot.triangles)][-1]
    positions = moment.snapshot.positions.copy()
    positions[5] = np.inf
    broken = replace(moment.snapshot, positions=positions,
                     droplet_positions=np.array([[0.0, 0.0, np.inf], [-0.3, 0.0, 1.0]], np.float32),
                     droplet_radii=np.array([0.002, 0.002], np.float32),
                     droplet_velocities=np.zeros((2, 3), np.float32))
    clean, count = rs.drawable(broken)
    assert count == 2 and len(clean.droplet_radii) == 1
    assert np.all(np.isfinite(clean.positions)) and not (clean.triangles == 5).any()
    image = rs.draw_frame(small_run, rs.Captured(moment.time_s, broken), rs.auto_camera([broken], W, H), W, H,
                          ColourMode.INTERFERENCE, None)
    assert image.shape == (H, W, 3)
