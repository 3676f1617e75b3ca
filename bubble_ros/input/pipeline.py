"""The one wand pipeline: pick the driving visitor, stabilise their wrists, hold the wands while nobody is seen.

Driven by explicit times (a skeleton's arrival on the node clock, the hold timer's firings), so the stabilizer
node (its subscription and timer call `offer` and `tick`) and bubble_replay (a bag's log times, the timer
emulated by `timer_firings`) run the same code and publish the same wands, the hold included.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bubble_ros.core.params import check_fields, ranged
from bubble_ros.input.bodies import BodySelector, BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import JOINT_NAMES, SkeletonFrame, make_frame
from bubble_ros.input.stabilizer import StabilizerConfig, WandEstimate, WandStabilizer

NS_PER_S = 1_000_000_000
_WARM_UP_FRAMES = 3


def timer_period_ns(period_s: float) -> int:
    """A timer period in ns as rclpy's create_timer rounds it (int(seconds * 1e9)): offline emulations of a
    node's timers fire when the node's would."""
    return int(float(period_s) * NS_PER_S)


@dataclass(frozen=True)
class HoldConfig:
    """The hold timer: with no skeleton message for hold_after_s, held wands go out at hold_rate_hz."""

    hold_after_s: float = ranged(1.0, 0.1, 60.0, "With no skeleton message for this long the wands are held, s")
    hold_rate_hz: float = ranged(30.0, 1.0, 240.0, "Rate of the held wands, Hz")

    def __post_init__(self) -> None:
        check_fields(self, "", InputError)

    @property
    def period_s(self) -> float:
        """The timer period in seconds (what the node passes to create_timer)."""
        return 1.0 / self.hold_rate_hz

    @property
    def period_ns(self) -> int:
        """The timer period in ns, as the node's timer has it."""
        return timer_period_ns(self.period_s)


class HandInput:
    """BodySelector + WandStabilizer + the hold policy; every rejection is counted in `counters`.

    Per body message: `offer`. Hold timer firing: `tick`. Offline, `timer_firings` says when the node's timer
    fires on a clock that reaches `now_ns` (at timer_phase_ns + k * period; 0 is a node started on sim time
    before the first /clock). `step` takes one camera frame's bodies as a batch (in-process demos).
    """

    def __init__(self, stabilizer: StabilizerConfig | None = None, selector: BodySelectorConfig | None = None,
                 hold: HoldConfig | None = None, timer_phase_ns: int = 0) -> None:
        self.selector = BodySelector(selector)
        self.stabilizer = WandStabilizer(stabilizer)
        self.hold = hold or HoldConfig()
        self.timer_phase_ns = int(timer_phase_ns)
        self.last_arrival_ns: int | None = None   # clock when the newest (well-formed) skeleton message arrived
        self.last_driver_stamp_ns: int | None = None  # stamp of the newest frame of the driving body
        self._timer_ns: int | None = None         # clock up to which timer_firings() has listed firings

    def offer(self, frame: SkeletonFrame, now_ns: int | None) -> WandEstimate | None:
        """One body's skeleton message arriving at now_ns (the node clock): wands when that body drives and
        the stamp is accepted, else None."""
        if now_ns is not None:
            self.last_arrival_ns = int(now_ns)
        if not self.selector.offer(frame):
            return None
        self.last_driver_stamp_ns = frame.stamp_ns
        return self.stabilizer.update(frame, now_ns)

    def tick(self, now_ns: int) -> WandEstimate | None:
        """The hold timer fired at now_ns: after hold_after_s without a skeleton message, held wands stamped
        one period past the last accepted stamp (so a rejected future stamp is never the base and a resync
        is followed), never ahead of now_ns; None otherwise."""
        last_ns = self.stabilizer.last_stamp_ns
        if self.last_arrival_ns is None or self.last_driver_stamp_ns is None or last_ns is None:
            return None
        if now_ns - self.last_arrival_ns < self.hold.hold_after_s * 1e9:
            return None
        stamp_ns = min(last_ns + self.hold.period_ns, now_ns)
        if stamp_ns <= last_ns:
            return None
        return self.stabilizer.hold(stamp_ns, now_ns=now_ns)

    def timer_firings(self, now_ns: int) -> list[int]:
        """Clock times of the hold timer's firings since the last call, up to and including now_ns (the
        first call starts the clock; a clock gone back restarts it there). Firings more than a period before
        hold_after_s has passed since the last arrival are left out: they cannot hold."""
        now_ns = int(now_ns)
        start, self._timer_ns = self._timer_ns, now_ns
        if start is None or now_ns < start or self.last_arrival_ns is None:
            return []
        period, phase = self.hold.period_ns, self.timer_phase_ns
        first = max(start + 1, self.last_arrival_ns + int(self.hold.hold_after_s * 1e9) - period)
        k = -((phase - first) // period)   # smallest k with phase + k * period >= first
        return list(range(phase + k * period, now_ns + 1, period))

    def step(self, frames: list[SkeletonFrame], stamp_ns: int, now_ns: int | None = None) -> WandEstimate | None:
        """All bodies of one camera frame: wands at stamp_ns, held (tracked=False) when the driver is missing;
        None before anyone was seen or for a stamp the window rejects (`now_ns`: the node clock, None offline)."""
        driver = self.selector.update(frames, stamp_ns)
        if driver is None:
            return self.stabilizer.hold(stamp_ns, now_ns)
        return self.stabilizer.update(driver, now_ns)

    def warm_up(self) -> None:
        """Run the filter kernels once on a throwaway stabilizer of the same config, so their JIT load does
        not stall the first real skeletons (best-effort QoS would drop them)."""
        scratch = WandStabilizer(self.stabilizer.config)
        positions = np.tile(np.array([0.0, 0.0, 2.5], np.float32), (len(JOINT_NAMES), 1))
        for k in range(_WARM_UP_FRAMES):
            scratch.update(make_frame(1 + k * 33_000_000, 0, positions))

    @property
    def counters(self) -> dict[str, int]:
        """Stabiliser and selector counters in one dict (selector keys prefixed 'body_')."""
        out = dict(self.stabilizer.counters)
        out.update({f"body_{k}": v for k, v in self.selector.counters.items()})
        return out
