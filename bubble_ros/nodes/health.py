"""Health of a node for /diagnostics: OK/WARN/ERROR with one sentence a technician understands.

Each node collects its problems for the last diagnostics period (`Health.warn`, `Health.error`) and
publishes one DiagnosticStatus whose level is the worst problem and whose message joins them, e.g.
"WARN: real-time factor 0.62 < 1 (film slower than the visitor)".
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntEnum

from diagnostic_msgs.msg import DiagnosticArray

from bubble_ros.io import messages as conv


class Level(IntEnum):
    """DiagnosticStatus levels (diagnostic_msgs: OK=0, WARN=1, ERROR=2, STALE=3)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass
class Health:
    """Problems found in one diagnostics period; `report` turns them into one DiagnosticArray."""

    name: str
    problems: list[tuple[Level, str]] = field(default_factory=list)

    def warn(self, text: str) -> None:
        self.problems.append((Level.WARN, text))

    def error(self, text: str) -> None:
        self.problems.append((Level.ERROR, text))

    @property
    def level(self) -> Level:
        return max((lvl for lvl, _ in self.problems), default=Level.OK)

    def message(self, ok_text: str = "running") -> str:
        if not self.problems:
            return ok_text
        worst = sorted(self.problems, key=lambda p: -p[0])
        return "; ".join(text for _, text in worst)

    def report(self, stamp_ns: int, values: Mapping[str, float | int | str],
               ok_text: str = "running") -> DiagnosticArray:
        """The DiagnosticArray of this period (level, message and the figures), then forget the problems."""
        msg = conv.diagnostics_msg(stamp_ns, self.name, values, level=int(self.level), message=self.message(ok_text))
        self.problems.clear()
        return msg


class CounterDelta:
    """Per-period increments of monotone counters (a counter that grew since the last report is news)."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}

    def since_last(self, counters: Mapping[str, int]) -> dict[str, int]:
        grown = {k: int(v) - self._last.get(k, 0) for k, v in counters.items()}
        self._last = {k: int(v) for k, v in counters.items()}
        return {k: d for k, d in grown.items() if d > 0}


def describe_counts(counts: Mapping[str, int]) -> str:
    """{"stamp_backwards": 400, "out_of_volume": 12} -> "400 stamp backwards, 12 out of volume" (largest first)."""
    ranked = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    return ", ".join(f"{n} {name.replace('_', ' ')}" for name, n in ranked)
