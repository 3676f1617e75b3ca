"""Recording file names of a visualiser session: never overwrite, rotate by size or duration, keep the last N.

A session writing base `out/bubble.rrd` makes `out/bubble_<UTC start>_<k>.rrd` with k = 000, 001, ...
per rotation. Names sort in time order, each is claimed with an exclusive create before Rerun opens it,
so neither a restart nor a second process can overwrite an earlier recording.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from bubble_ros.core.params import check_fields, ranged
from bubble_ros.render.errors import RenderError


@dataclass(frozen=True)
class Rotation:
    """When to start the next file (0 = never for that criterion) and how many files to keep (0 = all)."""

    rotate_mb: float = ranged(0.0, 0.0, None, "Start the next file at this size, MB (0 = never)")
    rotate_s: float = ranged(0.0, 0.0, None, "Start the next file after this long, s (0 = never)")
    keep_files: int = ranged(0, 0, None, "Files kept, the oldest deleted (0 = all)")
    size_check_s: float = ranged(1.0, 0.0, None, "The size is looked at at most this often, s (a stat per log "
                                                 "call is waste)")

    def validate(self) -> None:
        check_fields(self, "rotation", RenderError)


def session_files(base: Path) -> list[Path]:
    """Every file an earlier or current session wrote for base, oldest first."""
    pattern = re.compile(rf"^{re.escape(base.stem)}_\d{{8}}T\d{{6}}_\d{{3}}Z_\d{{3,}}{re.escape(base.suffix)}$")
    if not base.parent.is_dir():
        return []
    return sorted(p for p in base.parent.iterdir() if pattern.match(p.name))


class SessionFiles:
    """Claims the next file name of this session, says when to rotate, removes files beyond keep_files."""

    def __init__(self, base: Path, rotation: Rotation = Rotation(), clock: Callable[[], float] = time.monotonic,
                 now_utc: Callable[[], datetime] = lambda: datetime.now(timezone.utc)) -> None:
        rotation.validate()
        self.base = Path(base)
        self.rotation = rotation
        self._clock = clock
        self.base.parent.mkdir(parents=True, exist_ok=True)
        start = now_utc()
        self.session = f"{start:%Y%m%dT%H%M%S}_{start.microsecond // 1000:03d}Z"
        self.index = -1
        self.current: Path | None = None
        self.removed = 0  # files deleted to keep keep_files
        self._opened_at = 0.0
        self._size_checked_at = 0.0

    def open_next(self) -> Path:
        """Claim (create empty) the next file of the session and prune old ones; returns its path."""
        while True:
            self.index += 1
            path = self.base.with_name(f"{self.base.stem}_{self.session}_{self.index:03d}{self.base.suffix}")
            try:
                path.open("xb").close()  # exclusive: an existing recording is never reused
            except FileExistsError:
                continue
            break
        self.current = path
        self._opened_at = self._size_checked_at = self._clock()
        self._prune()
        return path

    def due(self) -> bool:
        """True when the current file has reached rotate_s of wall time or rotate_mb of size."""
        if self.current is None:
            return False
        now = self._clock()
        rotation = self.rotation
        if rotation.rotate_s > 0 and now - self._opened_at >= rotation.rotate_s:
            return True
        if rotation.rotate_mb > 0 and now - self._size_checked_at >= rotation.size_check_s:
            self._size_checked_at = now
            return self.current_size() >= rotation.rotate_mb * 1e6
        return False

    def current_size(self) -> int:
        try:
            return self.current.stat().st_size if self.current is not None else 0
        except OSError:
            return 0

    def _prune(self) -> None:
        keep = self.rotation.keep_files
        if keep <= 0:
            return
        files = [p for p in session_files(self.base) if p != self.current]
        for old in files[:max(0, len(files) - (keep - 1))]:
            try:
                old.unlink()
                self.removed += 1
            except OSError:
                pass  # already gone or not ours to remove: the next rotation tries again
