"""Advance a Simulation by message stamps in fixed frames, never by wall clock.

The first wand message fixes the time origin; each later one steps every whole frame that fits before
its stamp, holding that message's Control (zero-order hold). So the same stamped input gives the same
frames, live or from a bag. Stamps pass a bounded window (core/timeline.py): too far ahead of the node
clock is rejected, a long jump back re-anchors the clock and the film goes on. A gap longer than the
catch-up is jumped: counted as skipped frames when it is an ordinary gap (a slow frame, a short pause), as
one clock jump when it is longer than the jump horizon (a bag's 1970 stamps followed by wall-clock ones, a
long silence), so the figure stays a measure of the film falling behind. Shared by the simulator node and
bubble_replay.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from bubble_ros.core.errors import FilmError
from bubble_ros.core.model import Control
from bubble_ros.core.simulation import FilmSnapshot, Simulation
from bubble_ros.core.timeline import StampVerdict, StampWindow, StampWindowParams

NS_PER_S = 1_000_000_000


@dataclass
class DriverCounters:
    """What the driver did, for diagnostics."""

    messages: int = 0
    frames: int = 0
    rejected_backwards: int = 0
    skipped_frames: int = 0    # frames jumped over in ordinary gaps (longer than the catch-up, within the horizon)
    rejected_future: int = 0   # further ahead of the node clock than the window's margin
    resyncs: int = 0           # jumps back past the reset gap: the clock re-anchored, the film went on
    duplicates: int = 0        # the stamp of the previous message again (no frame due)
    clock_jumps: int = 0       # gaps past the jump horizon: the clock jumped, their frames are not counted


@dataclass
class FrameResult:
    """The state after the last frame stepped for one wand message."""

    stamp_ns: int
    snapshot: FilmSnapshot
    topology_changed: bool
    frames_stepped: int
    timings: dict[str, float] = field(default_factory=dict)


class SimulationDriver:
    """Turns stamped Controls into whole simulation frames of `frame_dt` seconds."""

    def __init__(self, simulation: Simulation, max_catchup_frames: int = 25,
                 stamps: StampWindowParams | None = None, jump_horizon_s: float | None = None) -> None:
        """`jump_horizon_s`: a gap longer than this is a clock jump, not skipped frames (default: the stamp
        window's future margin, the most a live stamp may lead the clock)."""
        self.simulation = simulation
        self.frame_ns = int(round(simulation.scene.frame_dt * NS_PER_S))
        self.max_catchup_frames = max_catchup_frames
        self.counters = DriverCounters()
        self.window = StampWindow(stamps)
        horizon_s = self.window.params.future_margin_s if jump_horizon_s is None else float(jump_horizon_s)
        if not (math.isfinite(horizon_s) and horizon_s > 0.0):
            raise FilmError(f"jump_horizon_s must be a finite number > 0 seconds, got {jump_horizon_s!r}")
        self.jump_horizon_ns = int(round(horizon_s * NS_PER_S))
        self._origin_ns: int | None = None
        self._frames_done = 0
        self._sent_generation: int | None = None

    @property
    def frame_stamp_ns(self) -> int:
        """Stamp of the state the simulation is at (origin + frames * frame_dt)."""
        return (self._origin_ns or 0) + self._frames_done * self.frame_ns

    def on_control(self, stamp_ns: int, control: Control, now_ns: int | None = None) -> FrameResult | None:
        """Step the frames due by `stamp_ns`; None when no frame was due or the stamp was rejected.

        `now_ns` is the node clock (None offline: only the stamp order counts). On a resync the clock
        re-anchors one frame before `stamp_ns` and steps that frame, so the film goes on at once.
        """
        self.counters.messages += 1
        stamp_ns = int(stamp_ns)
        verdict = self.window.check(stamp_ns, now_ns)
        if verdict is StampVerdict.DUPLICATE:
            self.counters.duplicates += 1
            return None
        if verdict is StampVerdict.BACKWARDS:
            self.counters.rejected_backwards += 1
            return None
        if verdict is StampVerdict.FUTURE:
            self.counters.rejected_future += 1
            return None
        if verdict is StampVerdict.RESYNC:
            self.counters.resyncs += 1
            self._origin_ns, self._frames_done = stamp_ns - self.frame_ns, 0
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
            return None
        due = (stamp_ns - self._origin_ns) // self.frame_ns - self._frames_done
        if due <= 0:
            return None
        if due > self.max_catchup_frames:  # a long gap: jump the clock, do not stall the node
            jumped = int(due - self.max_catchup_frames)
            if due * self.frame_ns > self.jump_horizon_ns:
                self.counters.clock_jumps += 1
            else:
                self.counters.skipped_frames += jumped
            self._frames_done += jumped
            due = self.max_catchup_frames
        timings: dict[str, float] = {}
        for _ in range(int(due)):
            self.simulation.step(control)
            self._frames_done += 1
            for name, seconds in self.simulation.timings.items():
                timings[name] = timings.get(name, 0.0) + seconds
        self.counters.frames += int(due)
        snap = self.simulation.snapshot()
        changed = snap.topology_generation != self._sent_generation
        self._sent_generation = snap.topology_generation
        return FrameResult(self.frame_stamp_ns, snap, changed, int(due), timings)
