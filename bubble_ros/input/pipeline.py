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

    def step(self, frames: list[SkeletonFrame], stamp_ns: int) -> WandEstimate | None:
        """Wands at stamp_ns; held (tracked=False) when the driver is missing; None before anyone was seen."""
        driver = self.selector.update(frames, stamp_ns)
        if driver is None:
            return self.stabilizer.hold(stamp_ns)
        return self.stabilizer.update(driver)

    @property
    def counters(self) -> dict[str, int]:
        """Stabiliser and selector counters in one dict (selector keys prefixed 'body_')."""
        out = dict(self.stabilizer.counters)
        out.update({f"body_{k}": v for k, v in self.selector.counters.items()})
        return out
