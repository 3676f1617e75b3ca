"""A bounded window on message stamps, so no stamp sequence can freeze a node that orders by stamp.

A stamp too far ahead of the node's own clock is rejected (it would otherwise become "the newest stamp"
and lock out everything after it); a jump back longer than the reset gap re-synchronises (the caller
resets its filters / re-anchors its clock) instead of being rejected forever. The past is never
rejected for being old: recorded bags carry 1970 stamps far behind any node clock. ROS-free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from bubble_ros.core.errors import FilmError

__all__ = ["StampVerdict", "StampWindowParams", "StampWindow", "NS_PER_S"]

NS_PER_S = 1_000_000_000
# A second backwards stamp in a row, later than the first, is a new timeline, not a late sample
# (e.g. a clock stepped back by less than the reset gap): it re-synchronises too.
_CONFIRMING_BACKWARDS = 2


class StampVerdict(Enum):
    """What StampWindow.check decided about one stamp."""

    ACCEPTED = "accepted"     # newer than the last accepted stamp (and not too far ahead of the clock)
    DUPLICATE = "duplicate"   # equal to the last accepted stamp: rejected
    BACKWARDS = "backwards"   # a little older than the last accepted stamp (late sample): rejected
    FUTURE = "future"         # further than future_margin_s ahead of the node clock: rejected
    RESYNC = "resync"         # a new timeline (long jump back, or a confirmed short one): accepted

    @property
    def accepted(self) -> bool:
        """True when the caller should use the sample."""
        return self in (StampVerdict.ACCEPTED, StampVerdict.RESYNC)


@dataclass(frozen=True)
class StampWindowParams:
    """Future margin (ahead of the node clock) and reset gap (longest jump back rejected), in seconds."""

    future_margin_s: float = 2.0
    reset_gap_s: float = 0.5

    def __post_init__(self) -> None:
        for name, lo, hi in (("future_margin_s", 0.001, 86400.0), ("reset_gap_s", 0.001, 3600.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not lo <= value <= hi:
                raise FilmError(f"{name} must be a number in [{lo}, {hi}] seconds, got {value!r}")

    @property
    def future_margin_ns(self) -> int:
        return int(round(self.future_margin_s * NS_PER_S))

    @property
    def reset_gap_ns(self) -> int:
        return int(round(self.reset_gap_s * NS_PER_S))


class StampWindow:
    """Accepts or rejects stamps one at a time; `counters` has one fixed key per StampVerdict value."""

    def __init__(self, params: StampWindowParams | None = None) -> None:
        self.params = params or StampWindowParams()
        self._margin_ns = self.params.future_margin_ns
        self._gap_ns = self.params.reset_gap_ns
        self.counters: dict[str, int] = {v.value: 0 for v in StampVerdict}
        self._last_ns: int | None = None
        self._backwards_ns: int | None = None   # the last rejected backwards stamp since the last accepted
        self._backwards_run = 0

    @property
    def last_ns(self) -> int | None:
        """The last accepted stamp (None before the first)."""
        return self._last_ns

    def reset(self) -> None:
        """Forget the timeline (counters kept): the next stamp is accepted as a first one."""
        self._last_ns = None
        self._backwards_ns, self._backwards_run = None, 0

    def check(self, stamp_ns: int, now_ns: int | None = None) -> StampVerdict:
        """Verdict on `stamp_ns`; `now_ns` is the node clock (None offline: no future check)."""
        verdict = self._verdict(int(stamp_ns), now_ns)
        self.counters[verdict.value] += 1
        return verdict

    def _verdict(self, stamp: int, now_ns: int | None) -> StampVerdict:
        if now_ns is not None and stamp > int(now_ns) + self._margin_ns:
            return StampVerdict.FUTURE
        last = self._last_ns
        if last is None or stamp > last:
            self._accept(stamp)
            return StampVerdict.ACCEPTED
        if stamp == last:
            return StampVerdict.DUPLICATE
        if stamp >= last - self._gap_ns:
            rising = self._backwards_ns is not None and stamp > self._backwards_ns
            self._backwards_run = self._backwards_run + 1 if rising else 1
            self._backwards_ns = stamp
            if self._backwards_run < _CONFIRMING_BACKWARDS:
                return StampVerdict.BACKWARDS
        self._accept(stamp)
        return StampVerdict.RESYNC

    def _accept(self, stamp: int) -> None:
        self._last_ns = stamp
        self._backwards_ns, self._backwards_run = None, 0
