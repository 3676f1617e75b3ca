"""Droplets are drawn with the mesh of their own header stamp, whichever arrives first (visualizer and bags)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bubble_ros.render.demo import sphere_snapshot
from bubble_ros.viz.pairing import Generations, StampPairing

FRAME_NS = 20_000_000
T0 = 10**9


def test_generations_keep_the_newest_few_and_a_repeat_becomes_the_newest():
    """The visualizer's and the bag conversion's topologies: a stale generation arriving late evicts only the
    oldest, never the current; a repeat replaces its entry."""
    kept: Generations[str] = Generations(keep=2)
    assert kept.newest() is None and kept.get(1) is None
    kept.put(1, "g1")
    kept.put(2, "g2")
    kept.put(1, "g1 again")  # a repeat of 1: now the newest, 2 stays
    assert (kept.newest(), kept.get(2), len(kept)) == ("g1 again", "g2", 2)
    kept.put(7, "g7")  # pushes out the oldest arrival (2)
    assert kept.get(2) is None and kept.get(1) == "g1 again" and kept.newest() == "g7"
    with pytest.raises(ValueError):
        Generations(keep=0)


def test_pairing_matches_droplets_before_and_after_their_mesh_and_counts_the_rest():
    pairing: StampPairing[str] = StampPairing(keep=2)
    assert not pairing.offer(T0, "d0")                 # before its mesh: kept
    assert pairing.take(T0) == "d0"
    assert pairing.take(T0 + FRAME_NS) is None         # mesh first ...
    assert pairing.offer(T0 + FRAME_NS, "d1")          # ... its droplets after it: drawn now, at that stamp
    assert not pairing.offer(T0 + 5 * FRAME_NS, "d5")  # no mesh of this stamp ever comes
    assert not pairing.offer(T0 + 6 * FRAME_NS, "d6")
    assert not pairing.offer(T0 + 7 * FRAME_NS, "d7")  # keep=2: d5 pushed out
    assert pairing.take(T0 + 7 * FRAME_NS) == "d7"     # d6 can no longer meet its mesh
    assert pairing.counters == {"matched": 2, "late": 1, "unmatched": 2, "duplicate": 0}
    with pytest.raises(ValueError):
        StampPairing(keep=0)


def _frames(n: int):
    """n snapshots of one topology whose droplets differ per frame (radius = 0.01 * (k + 1))."""
    base = sphere_snapshot(rings=6, segments=12)
    out = []
    for k in range(n):
        out.append(dataclasses.replace(
            base, positions=base.positions * (1 + 0.01 * k), droplet_positions=np.full((2, 3), k, np.float32),
            droplet_velocities=np.zeros((2, 3), np.float32), droplet_radii=np.full(2, 0.01 * (k + 1), np.float32)))
    return out


@pytest.fixture
def visualizer(tmp_path, ros_domain):
    import rclpy
    from rclpy.parameter import Parameter

    from bubble_ros.nodes.visualizer import VisualizerNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = VisualizerNode(context=context, parameter_overrides=[
        Parameter("rrd_path", value=str(tmp_path / "pairing.rrd")), Parameter("rrd_naming", value="exact"),
        Parameter("film_interval_s", value=0.0)])
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_visualizer_draws_each_mesh_with_the_droplets_of_its_stamp(visualizer):
    from bubble_ros.io import messages as conv

    drawn: dict[int, float] = {}   # stamp -> droplet radius it was drawn with (0: none)
    visualizer.logger.log_snapshot = lambda stamp, view: drawn.__setitem__(
        stamp, float(view.droplet_radii[0]) if len(view.droplet_radii) else 0.0)
    late: dict[int, float] = {}
    visualizer.logger.log_droplets = lambda stamp, positions, radii: late.__setitem__(stamp, float(radii[0]))
    frames = _frames(4)
    stamps = [T0 + k * FRAME_NS for k in range(4)]
    visualizer.on_topology(conv.snapshot_to_topology_msg(frames[0], stamps[0], "world"))
    mesh = [conv.snapshot_to_mesh_msg(f, s, "world") for f, s in zip(frames, stamps, strict=True)]
    drops = [conv.snapshot_to_droplets_msg(f, s, "world") for f, s in zip(frames, stamps, strict=True)]
    visualizer.on_droplets(drops[0])   # frame 0: droplets first
    visualizer.on_mesh(mesh[0])
    visualizer.on_mesh(mesh[1])        # frame 1: mesh first, droplets after (arrival order would give it frame 0's)
    visualizer.on_droplets(drops[1])
    visualizer.on_mesh(mesh[2])        # frame 2: no droplets at all
    visualizer.on_droplets(drops[3])   # frame 3: droplets whose mesh never comes
    assert drawn == {stamps[0]: pytest.approx(0.01), stamps[1]: 0.0, stamps[2]: 0.0}
    assert late == {stamps[1]: pytest.approx(0.02)}
    visualizer.on_droplets(conv.snapshot_to_droplets_msg(frames[0], stamps[0] - FRAME_NS, "world"))
    assert visualizer.droplets.counters["matched"] == 1 and visualizer.droplets.counters["late"] == 1
    visualizer.on_mesh(conv.snapshot_to_mesh_msg(frames[3], stamps[3] + FRAME_NS, "world"))  # a later mesh
    assert visualizer.droplets.counters["unmatched"] == 2   # frame 3's and the stray older one


def test_bag_assembler_joins_droplets_recorded_after_their_mesh():
    """Bags hold a frame's mesh then its droplets (bubble_replay writes them so): each snapshot gets its own."""
    from bubble_ros.io.bags import default_typestore
    from bubble_ros.viz.from_bag import DROPLETS, MESH, TOPOLOGY, LateDroplets, SnapshotAssembler

    T = default_typestore().types
    frames = _frames(4)

    def header(stamp):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9,
                                                                              nanosec=stamp % 10**9), frame_id="world")

    def mesh(k):
        f = frames[k]
        return MESH, T[MESH](header=header(T0 + k * FRAME_NS), topology_generation=0,
                             positions=f.positions.reshape(-1), thickness=f.thickness, air_flow=f.air_flow,
                             film_offsets=f.film_offsets, film_states=f.film_states, wire=f.wire.reshape(-1),
                             solution_level=0.9, film_volumes=f.film_volumes)

    def drops(k):
        f = frames[k]
        return DROPLETS, T[DROPLETS](header=header(T0 + k * FRAME_NS), positions=f.droplet_positions.reshape(-1),
                                     velocities=f.droplet_velocities.reshape(-1), radii=f.droplet_radii)

    topology = (TOPOLOGY, T[TOPOLOGY](header=header(T0), topology_generation=0, vertex_count=len(frames[0].positions),
                                      triangles=frames[0].triangles.reshape(-1).astype(np.uint32)))
    stream = [topology, drops(0), mesh(0), mesh(1), drops(1), mesh(2), mesh(3), drops(2)]
    assembler = SnapshotAssembler()
    out = [o for msgtype, msg in stream for o in assembler.add(msgtype, msg)] + list(assembler.finish())
    snaps = {stamp: view for stamp, view in (o for o in out if not isinstance(o, LateDroplets))}
    radius = {s: float(v.droplet_radii[0]) if len(v.droplet_radii) else 0.0 for s, v in snaps.items()}
    assert radius == {T0: pytest.approx(0.01), T0 + FRAME_NS: pytest.approx(0.02), T0 + 2 * FRAME_NS: 0.0,
                      T0 + 3 * FRAME_NS: 0.0}
    late = [o for o in out if isinstance(o, LateDroplets)]
    assert [(o.stamp_ns, float(o.radii[0])) for o in late] == [(T0 + 2 * FRAME_NS, pytest.approx(0.03))]
    np.testing.assert_allclose(snaps[T0 + FRAME_NS].positions, frames[1].positions, rtol=1e-6)
    counters = assembler.all_counters()
    assert counters["droplets_matched"] == 2 and counters["droplets_late"] == 1
    assert counters["mesh_without_topology"] == 0 and counters["droplets_unmatched"] == 0
