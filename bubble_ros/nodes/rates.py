"""Output rate limiting and input skip counting for the nodes (plain Python, no rclpy: unit-testable).

`RateLimiter` lets a node filter every input but publish at most `max_rate_hz` (newest sample wins);
`SequenceGaps` counts the messages a keep-last-1 subscription never saw, from the publication sequence
numbers in rclpy's MessageInfo; `RecordedPacing` says which messages of a recording are due (bag_player and
the skeleton publisher's bag source).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

NS_PER_S = 1_000_000_000
# Outputs released by the node clock are also this fraction of a period apart in *stamp*: after a stall, a
# burst of queued samples cannot become a burst of near-identical stamps downstream. Half a period, so a
# jittered input at exactly max_rate_hz is delayed, never halved.
MIN_STAMP_FRACTION = 0.5

T = TypeVar("T")


class RateError(ValueError):
    """A rate limiter was configured with a rate outside (0, inf)."""


@dataclass
class _Pending(Generic[T]):
    item: T
    stamp_ns: int


class RateLimiter(Generic[T]):
    """At most max_rate_hz outputs; in between the newest offer waits (newest wins).

    A sample goes out at once when its stamp is a full period after the last output's (so a camera at or
    below the rate never loses a frame, however bunched its frames arrive after a stall), or when a period
    of the node clock has passed and its stamp is at least MIN_STAMP_FRACTION of a period on. `offer`
    returns the item to publish now or None (kept pending); the node's timer calls `due` at `next_due_ns`
    to publish the pending one. `coalesced` counts the offers replaced before publication.
    """

    def __init__(self, max_rate_hz: float) -> None:
        if not max_rate_hz > 0.0 or max_rate_hz == float("inf"):
            raise RateError(f"max_rate_hz must be a positive finite rate, got {max_rate_hz}")
        # rounded as rclpy rounds a timer period (int(seconds * 1e9)), so the node's rate timer finds it due
        self.period_ns = int((1.0 / max_rate_hz) * NS_PER_S)
        self.min_stamp_ns = int(self.period_ns * MIN_STAMP_FRACTION)
        self.coalesced = 0
        self.published = 0
        self._last_clock_ns: int | None = None
        self._last_stamp_ns: int | None = None
        self._pending: _Pending[T] | None = None

    @property
    def pending(self) -> bool:
        return self._pending is not None

    @property
    def next_due_ns(self) -> int | None:
        """Node-clock time from which the next output may go (None: now)."""
        return None if self._last_clock_ns is None else self._last_clock_ns + self.period_ns

    def _may_publish(self, stamp_ns: int, now_ns: int) -> bool:
        last = self._last_stamp_ns
        if last is None or stamp_ns < last or stamp_ns - last >= self.period_ns:  # backwards: a resync
            return True
        if self._last_clock_ns is not None and 0 <= now_ns - self._last_clock_ns < self.period_ns:
            return False  # a clock jumping backwards (negative elapsed) does not block
        return stamp_ns - last >= self.min_stamp_ns

    def _take(self, item: T, stamp_ns: int, now_ns: int) -> T:
        self._pending = None
        self._last_clock_ns = now_ns
        self._last_stamp_ns = stamp_ns
        self.published += 1
        return item

    def offer(self, item: T, stamp_ns: int, now_ns: int) -> T | None:
        """A new sample: returned if it may go out now, else kept pending (replacing, and counting, an older one)."""
        if self._pending is not None:
            self.coalesced += 1
            self._pending = None
        if self._may_publish(stamp_ns, now_ns):
            return self._take(item, stamp_ns, now_ns)
        self._pending = _Pending(item, stamp_ns)
        return None

    def due(self, now_ns: int) -> T | None:
        """The pending sample if its time has come (timer side), else None."""
        p = self._pending
        if p is None or not self._may_publish(p.stamp_ns, now_ns):
            return None
        return self._take(p.item, p.stamp_ns, now_ns)


class SequenceGaps:
    """Messages skipped between consecutive publication sequence numbers of one publisher.

    MessageInfo carries no publisher id, so a number that does not increase (a restarted or a second
    publisher) starts a new run instead of counting; None (an RMW without sequence numbers) counts nothing.
    """

    def __init__(self) -> None:
        self.skipped = 0
        self.restarts = 0
        self._last: int | None = None

    def observe(self, sequence_number: int | None) -> int:
        """Register one received message; returns how many were skipped just before it."""
        if sequence_number is None or sequence_number <= 0:
            return 0
        last, self._last = self._last, int(sequence_number)
        if last is None:
            return 0
        if sequence_number <= last:
            self.restarts += 1
            return 0
        gap = int(sequence_number) - last - 1
        self.skipped += gap
        return gap


class RecordedPacing:
    """Messages of a recording sent at their recorded spacing: a message is due once the clock elapsed since
    the first `take` (times `speed`) reaches its log time's offset from the first message's."""

    def __init__(self, stamps_ns: Sequence[int]) -> None:
        self.stamps_ns = list(stamps_ns)
        self.index = 0  # the next message to send
        self._start_ns: int | None = None

    @property
    def done(self) -> bool:
        return self.index >= len(self.stamps_ns)

    def take(self, now_ns: int, speed: float = 1.0) -> range:
        """The indices due at now_ns (in order), counted as sent; the clock starts at the first call."""
        if self._start_ns is None:
            self._start_ns = now_ns
        elapsed_ns = (now_ns - self._start_ns) * speed
        start = end = self.index
        while end < len(self.stamps_ns) and self.stamps_ns[end] - self.stamps_ns[0] <= elapsed_ns:
            end += 1
        self.index = end
        return range(start, end)

    def take_next(self, count: int) -> range:
        """The next `count` indices regardless of timing (as fast as the readers take them)."""
        start, self.index = self.index, min(self.index + count, len(self.stamps_ns))
        return range(start, self.index)

    def at_end(self, loop: bool) -> bool:
        """True once every message was sent without `loop`; with it, the recording starts over (False)."""
        if not self.done:
            return False
        if loop:
            self.index, self._start_ns = 0, None
            return False
        return True
