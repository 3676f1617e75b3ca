"""simulator node: wand poses in, soap-film meshes out, stepped by the wand messages' stamps.

At start, before the wand subscription exists, every film kernel the scene can use is loaded (core/warmup.py),
so the first wands are not met by seconds of numba cache loading. The topology goes out when it changes and
again every topology_period_s, so a reader that lost or never got the current one (a stale topology from
another graph on the domain, a dropped sample) heals even while the film keeps its generation for minutes.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, WandPair
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import String

from bubble_ros.core.driver import FrameResult, SimulationDriver
from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import FilmState
from bubble_ros.core.scene import load_scene
from bubble_ros.core.simulation import Simulation
from bubble_ros.core.warmup import warm_up
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.health import CounterDelta, Health, describe_counts
from bubble_ros.nodes.params import Param, ParameterError, declare
from bubble_ros.nodes.rates import NS_PER_S, SequenceGaps
from bubble_ros.nodes.runner import run_node
from bubble_ros.nodes.throttle import ThrottledLog

PARAMS = (
    Param("scene", "default", "Scene name (config/scenes/<name>.yaml) or path to a scene YAML."),
    Param("frame_id", "world", "Frame of the published meshes.", runtime=True),
    Param("max_catchup_frames", 25, "Most frames stepped for one wand message; a longer gap jumps the clock.",
          low=1, high=500),
    Param("threads", 1, "numba threads for the film kernels; 1 avoids oversubscribing a machine shared with the "
          "other nodes (results are bit-identical for any count).", low=1, high=256),
    Param("lossless", False, "Keep every wand message (deep queue), for bit-exact replay comparisons; default: step "
          "to the newest message and count the skipped ones, so a flood never builds a backlog."),
    Param("diagnostics_period_s", 1.0, "Period of the timings, counters and health on /diagnostics.", low=0.1,
          high=60.0),
    Param("input_timeout_s", 5.0, "No wand message for this long: diagnostics WARN.", low=0.1, high=86400.0,
          runtime=True),
    Param("film_lost_s", 5.0, "No film for this long while the film is stepped: diagnostics WARN.", low=0.1,
          high=86400.0, runtime=True),
    Param("min_real_time_factor", 0.9, "Simulated / wall seconds below this (and behind the input): WARN.",
          low=0.01, high=1.0, runtime=True),
    Param("warm_up", True, "At start, step a throwaway small copy of the scene through film, pinch-off, burst, "
          "droplets and a new film, so every kernel is loaded before the first wand (about a second)."),
    Param("topology_period_s", 2.0, "Publish the current topology again this often (it also goes out at every "
          "change), so a reader that lost it heals; 0 = only on change.", low=0.0, high=3600.0),
    Param("frame_budget_s", 0.05, "Most wall seconds of stepping per wand message when the film falls behind (fewer "
          "catch-up frames, the rest of the gap jumped and counted), so meshes keep coming at about 1/budget Hz on "
          "a slow or loaded machine; 0 = off (max_catchup_frames only); not used when lossless.", low=0.0, high=10.0,
          runtime=True),
)
# Busy at least this fraction of a diagnostics period (and frames jumped): the film is behind the visitor.
_BUSY_FRACTION = 0.5
# Weight of the newest frame in the running mean of the wall cost of one frame (for frame_budget_s).
_COST_WEIGHT = 0.2
# Rejection counters (DriverCounters fields and node counters) and how a technician reads them.
_REJECTIONS = {"rejected_future": "stamp in the future (ahead of this node's clock)",
               "rejected_backwards": "stamp backwards", "duplicates": "duplicate stamp",
               "malformed": "malformed message", "failures": "film step failed"}
_DRIVER_REJECTIONS = ("rejected_future", "rejected_backwards", "duplicates")


@dataclasses.dataclass(frozen=True)
class _Period:
    """One diagnostics period: node-clock seconds, seconds simulated, seconds of input (stepped + jumped)."""

    wall_s: float
    supply_s: float
    demand_s: float
    jumped: int
    rtf: float | None  # supply / wall; None without input
    busy_s: float      # wall seconds spent handling wand messages


class SimulatorNode(Node):
    """Steps the film to the newest wand message (every one if lossless) and publishes mesh, topology,
    droplets, and timings, counters and health on a timer."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("simulator", **node_kwargs)
        self.config = declare(self, PARAMS)
        import numba
        numba.set_num_threads(min(self.config["threads"], numba.config.NUMBA_NUM_THREADS))
        try:
            scene = load_scene(self.config["scene"])
            self.driver = SimulationDriver(Simulation(scene), self.config["max_catchup_frames"])
        except FilmError as exc:
            raise ParameterError(f"parameter 'scene' = {self.config['scene']!r}: {exc}") from exc
        self.scene_name = scene.name
        if scene.deprecated_keys:
            self.get_logger().warning(f"scene {scene.name!r} uses old keys now in its physics section: "
                                      f"{', '.join(scene.deprecated_keys)} (values taken; move them to physics:)")
        if self.config["warm_up"]:  # before any endpoint: nobody sends wands to a node still loading kernels
            self.get_logger().info(warm_up(scene).describe())
        self.mesh_pub = self.create_publisher(FilmMesh, qos.FILM_MESH, qos.MESH_QOS)
        self.topology_pub = self.create_publisher(FilmTopology, qos.FILM_TOPOLOGY, qos.LATCHED_QOS)
        self.droplets_pub = self.create_publisher(Droplets, qos.DROPLETS, qos.MESH_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.scene_pub = self.create_publisher(String, qos.SCENE, qos.LATCHED_QOS)
        self.scene_pub.publish(String(data=scene.to_yaml()))
        self.failures = 0
        self.malformed = 0
        # cheap under a flood of bad input (rclpy's own throttle costs ~1-2 ms per call)
        self._malformed_log, self._failure_log = ThrottledLog(self.get_logger()), ThrottledLog(self.get_logger())
        self.wand_messages = 0
        self._last_rejection: str | None = None  # why the newest wand message was rejected (None: accepted)
        self.gaps = SequenceGaps()
        self.health = Health("bubble_ros/simulator")
        self._events = CounterDelta()
        self._last_result: FrameResult | None = None
        self._last_callback_s = 0.0
        self._frame_cost_s: float | None = None  # running mean of wall seconds per stepped frame
        now_ns = self.get_clock().now().nanoseconds
        self._started_clock_ns = now_ns
        self._last_wand_clock_ns: int | None = None
        self._film_seen_clock_ns = now_ns
        self._busy_s = 0.0  # wall seconds spent in on_wands, all told
        self._period_start = (now_ns, 0, 0, 0.0)  # node clock, frames, skipped frames, busy s at the last report
        self._topology_msg: FilmTopology | None = None  # the last topology published
        self.topology_repeats = 0
        self.create_timer(self.config["diagnostics_period_s"], self.on_diagnostics)
        if self.config["topology_period_s"] > 0.0:
            self.create_timer(self.config["topology_period_s"], self.on_topology_tick)
        # rclpy also calls (msg, info) callbacks; its annotation names the one-argument form only.
        self.create_subscription(WandPair, qos.WANDS, self.on_wands,  # type: ignore[arg-type]
                                 qos.WANDS_QOS if self.config["lossless"] else qos.WANDS_NEWEST_QOS)
        particles = self.driver.simulation.snapshot().positions.shape[0]
        self.get_logger().info(f"scene '{self.scene_name}' ready: {particles} particles")

    @property
    def busy_s(self) -> float:
        """Wall seconds spent handling wand messages (stepping the film), all told."""
        return self._busy_s

    def on_wands(self, msg: WandPair, info: dict | None) -> None:
        """One wand message (the newest unless lossless). `info` is rclpy's MessageInfo (a required second
        argument makes rclpy pass it), for skip counting; None when called directly."""
        started = time.perf_counter()
        try:
            self._on_wands(msg, info, started)
        finally:
            self._busy_s += time.perf_counter() - started

    def _on_wands(self, msg: WandPair, info: dict | None, started: float) -> None:
        now_ns = self.get_clock().now().nanoseconds
        self.wand_messages += 1
        self._last_wand_clock_ns = now_ns
        if info is not None:
            self.gaps.observe(info.get("publication_sequence_number"))
        try:
            control = conv.msg_to_control(msg)
        except ValueError as exc:  # InputError and any other conversion rejection
            self.malformed += 1
            self._last_rejection = "malformed"
            self._malformed_log.warning(f"wand message rejected: {exc}")
            return
        counters = self.driver.counters
        rejections_before = [getattr(counters, k, 0) for k in _DRIVER_REJECTIONS]
        try:
            self.driver.max_catchup_frames = self._catchup_frames()
            frames_before = counters.frames
            result = self.driver.on_control(conv.stamp_to_ns(msg.header.stamp), control, now_ns=now_ns)
        except FilmError as exc:
            self.failures += 1
            self._last_rejection = "failures"
            self._failure_log.error(f"frame rejected: {exc}")
            return
        self._last_rejection = next((k for k, n in zip(_DRIVER_REJECTIONS, rejections_before, strict=True)
                                     if getattr(counters, k, 0) > n), None)
        if result is None:
            return
        frame_id = self.config["frame_id"]
        if result.topology_changed:
            self._topology_msg = conv.snapshot_to_topology_msg(result.snapshot, result.stamp_ns, frame_id)
            self.topology_pub.publish(self._topology_msg)
        self.mesh_pub.publish(conv.snapshot_to_mesh_msg(result.snapshot, result.stamp_ns, frame_id))
        if len(result.snapshot.droplet_radii):
            self.droplets_pub.publish(conv.snapshot_to_droplets_msg(result.snapshot, result.stamp_ns, frame_id))
        # A film still bursting is not one a visitor sees: a remnant that never finishes must read as lost.
        if np.any(result.snapshot.film_states != np.uint8(FilmState.BURSTING)):
            self._film_seen_clock_ns = now_ns
        self._last_result = result
        self._last_callback_s = time.perf_counter() - started
        if frames_before > 0:  # the first frames load the kernels: not a measure of the film's cost
            cost = self._last_callback_s / max(result.frames_stepped, 1)
            self._frame_cost_s = cost if self._frame_cost_s is None else \
                (1.0 - _COST_WEIGHT) * self._frame_cost_s + _COST_WEIGHT * cost

    def on_topology_tick(self) -> None:
        """The current topology again (the same message), for readers that lost it."""
        if self._topology_msg is not None:
            self.topology_pub.publish(self._topology_msg)
            self.topology_repeats += 1

    def _catchup_frames(self) -> int:
        """max_catchup_frames, lowered to what fits in frame_budget_s at the measured cost per frame."""
        most = self.config["max_catchup_frames"]
        budget = self.config["frame_budget_s"]
        if self.config["lossless"] or budget <= 0.0 or self._frame_cost_s is None:
            return most
        return max(1, min(most, int(budget / self._frame_cost_s)))

    def on_diagnostics(self) -> None:
        """Timings, counters and health on a timer, so they keep coming while every input is rejected."""
        now_ns = self.get_clock().now().nanoseconds
        values, period = self._values(now_ns)
        self._assess(now_ns, period)
        self.diag_pub.publish(self.health.report(now_ns, values, ok_text="simulating"))

    def _values(self, now_ns: int) -> tuple[dict[str, float | int | str], _Period]:
        result = self._last_result
        snap = result.snapshot if result is not None else self.driver.simulation.snapshot()
        counters = self.driver.counters
        values: dict[str, float | int | str] = {f"time_{k}_s": v for k, v in (result.timings if result else {}).items()}
        values.update(
            scene=self.scene_name, particles=int(snap.positions.shape[0]), triangles=int(snap.triangles.shape[0]),
            films=int(len(snap.film_states)), topology_generation=int(snap.topology_generation),
            simulated_s=float(self.driver.simulation.time), frames=counters.frames,
            frames_stepped=result.frames_stepped if result else 0, callback_s=float(self._last_callback_s),
            skipped_frames=counters.skipped_frames, rejected_backwards=counters.rejected_backwards,
            failures=self.failures, solution_level=float(snap.solution_level),
            volume_m3=float(snap.film_volumes.sum()) if len(snap.film_volumes) else 0.0,
            substeps=int(self.driver.simulation.substeps),
        )
        values.update(dataclasses.asdict(counters))
        values.update(self.driver.simulation.counters)
        values.update(malformed=self.malformed, wand_messages=self.wand_messages, skipped_messages=self.gaps.skipped,
                      publisher_restarts=self.gaps.restarts, lossless=int(self.config["lossless"]),
                      topology_repeats=self.topology_repeats)
        # Real-time factor of this period: simulated seconds per node-clock second.
        clock0, frames0, jumped0, busy0 = self._period_start
        wall_s = (now_ns - clock0) / NS_PER_S
        self._period_start = (now_ns, counters.frames, counters.skipped_frames, self._busy_s)
        dt = self.driver.frame_ns / NS_PER_S
        supply_s, demand_s = (counters.frames - frames0) * dt, (counters.frames - frames0 + counters.skipped_frames
                                                                - jumped0) * dt
        rtf = supply_s / wall_s if wall_s > 0 and demand_s > 0 else None
        values["real_time_factor"] = float(rtf) if rtf is not None else -1.0
        values["busy_fraction"] = float((self._busy_s - busy0) / wall_s) if wall_s > 0 else 0.0
        return values, _Period(wall_s, supply_s, demand_s, counters.skipped_frames - jumped0, rtf,
                               self._busy_s - busy0)

    def _assess(self, now_ns: int, period: _Period) -> None:
        """Problems of the last period, worst first in the message (see nodes/health.py)."""
        wall_s, supply_s, demand_s, jumped, rtf = (period.wall_s, period.supply_s, period.demand_s, period.jumped,
                                                   period.rtf)
        sim = self.driver.simulation
        # Behind = frames jumped while the node was busy most of the period (a pause in the input also jumps
        # the clock, but leaves the node idle).
        if rtf is not None and rtf < self.config["min_real_time_factor"] and jumped > 0 \
                and period.busy_s >= _BUSY_FRACTION * wall_s:
            self.health.warn(f"real-time factor {rtf:.2f} < 1: the film runs slower than the visitor "
                             f"({supply_s:.2f} s simulated of {demand_s:.2f} s of input in {wall_s:.1f} s, "
                             f"{jumped} frame(s) jumped, {self.gaps.skipped} wand message(s) skipped so far)")
        silent_s = (now_ns - (self._started_clock_ns if self._last_wand_clock_ns is None
                              else self._last_wand_clock_ns)) / NS_PER_S
        if silent_s >= self.config["input_timeout_s"]:
            sources = self.count_publishers(qos.WANDS)
            hint = "" if sources else ": is the stabilizer running?"
            self.health.warn(f"no wand input for {silent_s:.0f} s ({sources} publisher(s) on {qos.WANDS}{hint})")
        events = {k: v for k, v in dataclasses.asdict(self.driver.counters).items() if k in _REJECTIONS
                  or k.startswith(("rejected_", "clamped_"))}
        events.update(malformed=self.malformed, failures=self.failures, resyncs=self.driver.counters.resyncs,
                      clock_jumps=self.driver.counters.clock_jumps,
                      guard_films_burst=sim.counters.get("guard_films_burst", 0),
                      bursts_finished_by_timeout=sim.counters.get("bursts_finished_by_timeout", 0),
                      spawn_failures=sim.counters.get("spawn_failures", 0))
        events.update({k: v for k, v in sim.counters.items() if k.startswith(("rejected_", "clamped_"))})
        grown = self._events.since_last(events)
        rejected = {_REJECTIONS.get(k, k.replace("rejected_", "").replace("_", " ")): n for k, n in grown.items()
                    if k in _REJECTIONS or k.startswith("rejected_")}
        if rejected:
            self.health.warn(f"rejected {sum(rejected.values())} wand message(s) in the last "
                             f"{self.config['diagnostics_period_s']:g} s: {describe_counts(rejected)}")
        elif self._last_rejection is not None:  # a quiet period while rejecting is not "OK"
            reason = _REJECTIONS.get(self._last_rejection, self._last_rejection)
            self.health.warn(f"the last wand message was rejected ({reason}); none accepted since")
        clamped = {k.replace("clamped_", "").replace("_", " "): n for k, n in grown.items() if k.startswith("clamped_")}
        if clamped:
            self.health.warn(f"clamped {sum(clamped.values())} wand value(s): {describe_counts(clamped)}")
        if grown.get("resyncs"):
            self.health.warn(f"wand stamps jumped back {grown['resyncs']} time(s): clock re-synchronised, "
                             "the film goes on")
        if grown.get("clock_jumps"):
            self.health.warn(f"wand stamps jumped ahead {grown['clock_jumps']} time(s) by more than "
                             f"{self.driver.jump_horizon_ns / NS_PER_S:g} s: clock followed, the film goes on "
                             "(not counted as skipped frames)")
        if grown.get("guard_films_burst"):
            self.health.warn(f"plausibility guard burst {grown['guard_films_burst']} film(s) (implausible motion)")
        if grown.get("bursts_finished_by_timeout"):
            self.health.warn(f"{grown['bursts_finished_by_timeout']} burst(s) outlived their deadline and were "
                             "finished (a remnant no crack reached)")
        if grown.get("spawn_failures"):
            self.health.warn(f"{grown['spawn_failures']} new film(s) failed to form on the wire")
        if not sim.solution.can_make_film():
            self.health.error(f"tool dry: soap solution {sim.solution.level:.2f} is below the "
                              f"{sim.solution.minimum:.2f} a film needs; no new film until it is refilled")
        lost_s = (now_ns - self._film_seen_clock_ns) / NS_PER_S
        if supply_s > 0 and lost_s >= self.config["film_lost_s"]:
            self.health.warn(f"film lost: no film on the wire for {lost_s:.0f} s")


def main(args: list[str] | None = None) -> int:
    return run_node(SimulatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
