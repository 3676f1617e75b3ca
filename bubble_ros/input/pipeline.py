"""Per camera frame: pick the driving visitor, then stabilise their wrists (lost body → wands hold)."""
from __future__ import annotations

from bubble_ros.input.bodies import BodySelector, BodySelectorConfig
from bubble_ros.input.skeleton import SkeletonFrame
from bubble_ros.input.stabilizer import StabilizerConfig, WandEstimate, WandStabilizer


class HandInput:
    """BodySelector + WandStabilizer; what the stabilizer node calls for every skeleton frame batch."""

    def __init__(self, stabilizer: StabilizerConfig | None = None, selector: BodySelectorConfig | None = None) -> None:
        self.selector = BodySelector(selector)
        self.stabilizer = WandStabilizer(stabilizer)

    def step(self, frames: list[SkeletonFrame], stamp_ns: int, now_ns: int | None = None) -> WandEstimate | None:
        """Wands at stamp_ns; held (tracked=False) when the driver is missing; None before anyone was seen or
        for a stamp the window rejects (`now_ns`: the node clock, None offline)."""
        driver = self.selector.update(frames, stamp_ns)
        if driver is None:
            return self.stabilizer.hold(stamp_ns, now_ns)
        return self.stabilizer.update(driver, now_ns)

    @property
    def counters(self) -> dict[str, int]:
        """Stabiliser and selector counters in one dict (selector keys prefixed 'body_')."""
        out = dict(self.stabilizer.counters)
        out.update({f"body_{k}": v for k, v in self.selector.counters.items()})
        return out
