"""Choose the visitor who drives the wands: nearest the sweet spot, with hysteresis and timeouts."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bubble_ros.core.params import check_fields, ranged
from bubble_ros.input.errors import InputError
from bubble_ros.input.skeleton import SkeletonFrame


@dataclass(frozen=True)
class BodySelectorConfig:
    """Sweet spot (camera frame, x and z used: floor distance), switch margin and times."""

    sweet_spot_m: tuple[float, float, float] = (0.0, 0.0, 2.5)
    switch_margin_m: float = ranged(0.3, 0.0, 10.0, "A challenger must be this much nearer the sweet spot than "
                                                    "the driver, m")
    switch_time_s: float = ranged(0.5, 0.0, 60.0, "A challenger must stay nearer by switch_margin_m this long to "
                                                  "take over, s")
    timeout_s: float = ranged(0.5, 0.001, 3600.0, "A body unseen this long is forgotten, s")
    anchor_joint: str = "pelvis"

    def __post_init__(self) -> None:
        s = np.asarray(self.sweet_spot_m, dtype=np.float64)
        if s.shape != (3,) or not np.all(np.isfinite(s)):
            raise InputError(f"sweet_spot_m must be 3 finite numbers, got {self.sweet_spot_m!r}")
        check_fields(self, "", InputError)


class BodySelector:
    """Decides which body drives the wands; frames arrive one per body (`offer`) or as a batch (`update`)."""

    def __init__(self, config: BodySelectorConfig | None = None) -> None:
        self.config = config or BodySelectorConfig()
        self._spot = np.asarray(self.config.sweet_spot_m, dtype=np.float64)
        self._timeout_ns = int(self.config.timeout_s * 1e9)
        self._switch_ns = int(self.config.switch_time_s * 1e9)
        self._seen: dict[int, tuple[int, float]] = {}      # body -> (last stamp, distance)
        self._active_id: int | None = None
        self._chosen_at_ns: int | None = None
        self._challenger_id: int | None = None
        self._challenger_since_ns = 0
        self.counters: dict[str, int] = {"no_anchor": 0, "switch": 0, "timeout": 0}

    @property
    def active_body(self) -> int | None:
        """Id of the driving body, None when nobody drives."""
        return self._active_id

    def distance(self, frame: SkeletonFrame) -> float | None:
        """Floor (x-z) distance of the body's anchor joint to the sweet spot; None when unusable."""
        if not frame.has_joint(self.config.anchor_joint):
            return None
        p = frame.positions[frame.index(self.config.anchor_joint)].astype(np.float64)
        if not np.all(np.isfinite(p)):
            return None
        return float(math.hypot(p[0] - self._spot[0], p[2] - self._spot[2]))

    def expire(self, stamp_ns: int) -> None:
        """Forget bodies unseen for timeout_s; a forgotten active body frees the wands for the next body.

        Seen further than timeout_s in the future counts too: after a stamp jump (a far-future frame, a
        restarted source) the old entries belong to another timeline and would otherwise never expire.
        """
        for body in [b for b, (seen, _) in self._seen.items() if abs(stamp_ns - seen) > self._timeout_ns]:
            del self._seen[body]
            if body == self._challenger_id:
                self._challenger_id = None
            if body == self._active_id:
                self.counters["timeout"] += 1
                self._active_id = self._challenger_id = None

    def offer(self, frame: SkeletonFrame) -> bool:
        """Register one body's frame; True when that body drives the wands."""
        d = self.distance(frame)
        if d is None:
            self.counters["no_anchor"] += 1
            return False
        stamp, body = frame.stamp_ns, frame.body_id
        self.expire(stamp)
        self._seen[body] = (stamp, d)
        if self._active_id is None or self._active_id not in self._seen:
            self._choose(stamp)
        elif body != self._active_id:
            d_active = self._seen[self._active_id][1]
            if self._chosen_at_ns == stamp and d < d_active:
                self._choose(stamp)               # same camera frame as the choice: no hysteresis yet
            elif d < d_active - self.config.switch_margin_m:
                if self._challenger_id != body:
                    self._challenger_id, self._challenger_since_ns = body, stamp
                elif stamp - self._challenger_since_ns >= self._switch_ns:
                    self.counters["switch"] += 1
                    self._active_id, self._challenger_id = body, None
            elif self._challenger_id == body:
                self._challenger_id = None
        return body == self._active_id

    def _choose(self, stamp_ns: int) -> None:
        self._active_id = min(self._seen, key=lambda b: self._seen[b][1])
        self._chosen_at_ns = stamp_ns
        self._challenger_id = None

    def update(self, frames: list[SkeletonFrame], stamp_ns: int) -> SkeletonFrame | None:
        """All bodies of one camera frame → the active body's frame (None when it is missing: hold the wands)."""
        self.expire(stamp_ns)
        for f in frames:
            self.offer(f)
        return next((f for f in frames if f.body_id == self._active_id), None)
