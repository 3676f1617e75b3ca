"""Advance a Simulation by message stamps in fixed frames, never by wall clock.

The first wand message fixes the time origin; each later one steps every whole frame that fits before
its stamp, holding that message's Control (zero-order hold). So the same stamped input gives the same
frames, live or from a bag. Shared by the simulator node and bubble_replay.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from bubble_ros.core.model import Control
from bubble_ros.core.simulation import FilmSnapshot, Simulation

NS_PER_S = 1_000_000_000


@dataclass
class DriverCounters:
    """What the driver did, for diagnostics."""

    messages: int = 0
    frames: int = 0
    rejected_backwards: int = 0
    skipped_frames: int = 0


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

    def __init__(self, simulation: Simulation, max_catchup_frames: int = 25) -> None:
        self.simulation = simulation
        self.frame_ns = int(round(simulation.scene.frame_dt * NS_PER_S))
        self.max_catchup_frames = max_catchup_frames
        self.counters = DriverCounters()
        self._origin_ns: int | None = None
        self._frames_done = 0
        self._last_stamp_ns: int | None = None
        self._sent_generation: int | None = None

    @property
    def frame_stamp_ns(self) -> int:
        """Stamp of the state the simulation is at (origin + frames * frame_dt)."""
        return (self._origin_ns or 0) + self._frames_done * self.frame_ns

    def on_control(self, stamp_ns: int, control: Control) -> FrameResult | None:
        """Step the frames due by `stamp_ns`; None when no frame was due (or the stamp went backwards)."""
        self.counters.messages += 1
        if self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns:
            self.counters.rejected_backwards += 1
            return None
        self._last_stamp_ns = stamp_ns
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
            return None
        due = (stamp_ns - self._origin_ns) // self.frame_ns - self._frames_done
        if due <= 0:
            return None
        if due > self.max_catchup_frames:  # a long gap: jump the clock, do not stall the node
            self.counters.skipped_frames += int(due - self.max_catchup_frames)
            self._frames_done += int(due - self.max_catchup_frames)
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
