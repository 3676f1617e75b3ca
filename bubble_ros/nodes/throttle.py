"""Cheap throttling in front of rclpy logging, for messages that may repeat at the input rate.

rclpy's `throttle_duration_sec` is checked only after the logger has inspected the caller's frame and
source file (1-2 ms per call, throttled or not): a flood of rejected input would spend the node's CPU on
logging. `ThrottledLog` decides first, on the monotonic clock, and counts what it held back.
"""
from __future__ import annotations

import time


class ThrottledLog:
    """At most one line per `period_s` through `logger`; the next line says how many were held back."""

    def __init__(self, logger, period_s: float = 5.0) -> None:
        self.logger = logger
        self.period_s = float(period_s)
        self.suppressed = 0
        self._last: float | None = None

    def _due(self) -> bool:
        now = time.monotonic()
        if self._last is not None and now - self._last < self.period_s:
            self.suppressed += 1
            return False
        self._last = now
        return True

    def _text(self, text: str) -> str:
        held, self.suppressed = self.suppressed, 0
        return f"{text} (+{held} similar in the last {self.period_s:g} s)" if held else text

    def info(self, text: str) -> None:
        if self._due():
            self.logger.info(self._text(text))

    def warning(self, text: str) -> None:
        if self._due():
            self.logger.warning(self._text(text))

    def error(self, text: str) -> None:
        if self._due():
            self.logger.error(self._text(text))
