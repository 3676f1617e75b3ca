"""Compaction of finished .rrd files with Rerun's own `rerun rrd optimize`, in a child process.

A live recording is cut into chunks by the batcher's tick (one chunk per entity per tick), which
`rerun rrd stats` calls unoptimised. Merging needs the whole recording in memory, so it runs on a
file once it is closed, in a child process (the visualiser's own memory stays flat), writing a hidden
copy that replaces the file only when complete. The copy also carries the footer (chunk index) the
live writer leaves out. The replacing is done by the process that prunes old files (Compactor), so a
file removed meanwhile never comes back. By hand: `python -m bubble_ros.viz.compact FILE...`.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from enum import Enum
from pathlib import Path
from typing import IO

from bubble_ros.render.errors import RenderError

NICE = 10  # a compaction yields the CPU to the simulator
RRD_MAGIC = b"RRF2"  # first bytes of an .rrd stream; anything else is never handed to the optimiser


class Compaction(Enum):
    """What happens to a recording file when it is finished (values: `rerun rrd optimize --profile`)."""

    OFF = "off"  # left as the batcher wrote it
    OBJECT_STORE = "object-store"  # chunks up to 2 MiB: what `rerun rrd stats` checks against
    LIVE = "live"  # chunks up to 384 KiB: the live viewer's own compaction target


def rerun_cli() -> Path:
    """The `rerun` binary bundled with rerun-sdk (package rerun_cli, or RERUN_CLI_PATH); RenderError if absent."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return Path(override)
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        raise RenderError("rerun_cli (part of rerun-sdk) is not installed: cannot compact .rrd files")
    binary = Path(spec.origin).parent / "rerun"
    if not binary.is_file():
        raise RenderError(f"no rerun binary at {binary}")
    return binary


def partial_path(path: Path) -> Path:
    """Where the optimised copy is written before it replaces path (hidden, never a session file name)."""
    return path.with_name(f".{path.name}.compacting")


def optimise_command(path: Path, compaction: Compaction) -> list[str]:
    """`rerun rrd optimize` of path into partial_path(path), at a lower priority (`nice`, not preexec_fn:
    the caller may have threads)."""
    command = [str(rerun_cli()), "rrd", "optimize", "--profile", compaction.value, str(path),
               "-o", str(partial_path(path))]
    nice = shutil.which("nice")
    return [nice, "-n", str(NICE), *command] if nice else command


def unsuitable(path: Path, max_mb: float) -> str:
    """Why path is not compacted ('' when it is to be): missing, not an .rrd stream, or over max_mb (> 0)."""
    try:
        size = path.stat().st_size
        with path.open("rb") as file:
            magic = file.read(len(RRD_MAGIC))
    except OSError as exc:
        return f"cannot read: {exc}"
    if magic != RRD_MAGIC:
        return "not an .rrd file (or still empty)"
    if max_mb > 0 and size > max_mb * 1e6:
        return f"{size / 1e6:.0f} MB > {max_mb:g} MB (the optimiser holds the whole file in memory)"
    return ""


class Compactor:
    """One compaction at a time in a child process; counts its outcomes in the counters it is given.

    `start` while one is running skips the file (counted: compaction_skipped), so a burst of rotations
    never piles up processes. `poll`/`wait` replace the file when its child succeeded.
    """

    def __init__(self, compaction: Compaction, max_mb: float = 0.0, counters: Counter[str] | None = None) -> None:
        self.compaction = compaction
        self.max_mb = max_mb
        self.counters: Counter[str] = counters if counters is not None else Counter()
        self.last_error = ""
        self._child: subprocess.Popen | None = None
        self._path: Path | None = None
        self._stderr: IO[bytes] | None = None  # a file, not a pipe: a chatty child never blocks on it

    def start(self, path: str | Path) -> bool:
        """Begin compacting a finished file; False when off, busy, or the file is unsuitable (counted)."""
        if self.compaction is Compaction.OFF:
            return False
        if not self.poll():
            self.counters["compaction_skipped"] += 1
            return False
        path = Path(path)
        reason = unsuitable(path, self.max_mb)
        if reason:
            self._fail(reason, "compaction_not_suitable")
            return False
        try:
            command = optimise_command(path, self.compaction)
            self._stderr = tempfile.TemporaryFile()
            self._child = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                           stderr=self._stderr)
        except (OSError, RenderError) as exc:
            self._close_stderr()
            self._fail(str(exc), "compaction_failed")
            return False
        self._path = path
        self.counters["compactions_started"] += 1
        return True

    def poll(self) -> bool:
        """Finish a child that has exited; True when no compaction is running."""
        if self._child is None:
            return True
        code = self._child.poll()
        if code is None:
            return False
        self._finish(code)
        return True

    def wait(self, timeout_s: float) -> None:
        """Wait for the running compaction; one that takes longer is stopped and the file left as it was."""
        if self._child is None:
            return
        try:
            code = self._child.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._child.kill()
            self._child.wait()
            code = -1
            self.counters["compaction_timed_out"] += 1
        self._finish(code)

    def _finish(self, code: int) -> None:
        assert self._child is not None and self._path is not None
        stderr = self._close_stderr()
        path, partial = self._path, partial_path(self._path)
        self._child, self._path = None, None
        try:
            if code != 0 or not partial.is_file() or partial.stat().st_size == 0:
                tail = stderr.strip().splitlines()[-1:] or ["no output"]
                self._fail(f"rerun rrd optimize exited {code}: {tail[0]}", "compaction_failed")
            elif not path.exists():  # pruned (keep_files) meanwhile: never bring it back
                self.counters["compaction_file_gone"] += 1
            else:
                os.replace(partial, path)
                self.counters["compacted"] += 1
        except OSError as exc:
            self._fail(str(exc), "compaction_failed")
        finally:
            partial.unlink(missing_ok=True)

    def _close_stderr(self) -> str:
        """What the child wrote to stderr (the file is closed)."""
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        text = self._stderr.read().decode(errors="replace")
        self._stderr.close()
        self._stderr = None
        return text

    def _fail(self, reason: str, counter: str) -> None:
        self.last_error = reason
        self.counters[counter] += 1


def compact_rrd(path: str | Path, compaction: Compaction = Compaction.OBJECT_STORE, timeout_s: float = 600.0,
                max_mb: float = 0.0) -> str:
    """Optimise one finished .rrd in place (every store in it, blueprints too); '' or why it was not."""
    compactor = Compactor(compaction, max_mb)
    if compactor.start(path):
        compactor.wait(timeout_s)
    return "" if compactor.counters["compacted"] else (compactor.last_error or "not compacted")


def main(argv: list[str] | None = None) -> int:
    """Console entry point: compact each file given; exit status 1 if any was not replaced."""
    parser = argparse.ArgumentParser(description="Optimise finished bubble_ros .rrd recordings in place.")
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--profile", choices=[c.value for c in Compaction if c is not Compaction.OFF],
                        default=Compaction.OBJECT_STORE.value)
    parser.add_argument("--max-mb", type=float, default=0.0, help="leave files larger than this (0: no limit)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per file")
    args = parser.parse_args(argv)
    failed = 0
    for file in args.files:
        reason = compact_rrd(file, Compaction(args.profile), args.timeout, args.max_mb)
        if reason:
            failed += 1
            print(f"{file}: not compacted ({reason})", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
