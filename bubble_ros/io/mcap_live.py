"""An MCAP file that is complete and readable at every moment while it is written (and after a SIGKILL).

Plain readers (rosbags, `mcap.reader.make_reader`) need the file to end with a Footer. While open the
file is laid out as

    magic, Header, records ..., FREE, Footer(summary_start=0), magic

where FREE is one private MCAP record (opcode 0x80, skipped by every reader) covering the unused,
sparse space before the Footer. New records R are committed in three page-local writes:
(1) a new FREE header after R, (2) R except its first 9 bytes, both inside the old FREE record, then
(3) R's first 9 bytes (its opcode and length) over the old FREE header. Only (3) makes R visible, and a
write of 9 bytes inside one page is never torn by a kill. Positions are padded so that no such write
crosses a page. A reader sees a summary-less MCAP whose records end in a FREE record; `finish`
writes the summary and cuts the file at its final Footer. Growing the FREE space (every
max(1 MiB, size/8)) takes two small writes; between them (microseconds) rosbags would see the old
Footer mid-file, the only moment a plain reader can fail.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
FREE_OPCODE = 0x80  # MCAP private record range 0x80-0xFF: readers skip records they do not know
HEADER_BYTES = 9  # opcode (1) + length (8) of every record
FOOTER_BYTES = 1 + 8 + 8 + 8 + 4 + len(MAGIC)  # Footer record + closing magic = 37
PAGE = 4096
GROW_MIN, GROW_MAX = 1 << 20, 16 << 20


def free_header(length: int) -> bytes:
    """Opcode and length of a FREE record of `length` content bytes."""
    return struct.pack("<BQ", FREE_OPCODE, length)


def padding_record(total: int) -> bytes:
    """A FREE record of exactly `total` bytes (total >= 9), zero content."""
    return free_header(total - HEADER_BYTES) + bytes(total - HEADER_BYTES)


def empty_footer() -> bytes:
    """Footer saying "no summary" (readers then scan the data section), and the closing magic."""
    return struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + MAGIC


def _fits_page(offset: int, size: int) -> bool:
    return offset % PAGE + size <= PAGE


class LiveMcap:
    """File-like sink for `mcap.writer.Writer`: bytes collect in memory until `flush` commits them.

    `tell()` is the position the next written byte will have in the file, so the Writer's chunk
    indexes and summary offsets stay right although commits add padding records.
    """

    def __init__(self, path: Path, fsync: bool = False) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self._pending = bytearray()
        self._fd: int | None = None
        self._data_end = 0  # committed records end here; the FREE header starts here
        self._footer_at = 0
        self.commits = 0
        self.finished = False

    # --- the file-like surface the mcap Writer uses ---------------------------------------------------
    def write(self, data: bytes) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._data_end + len(self._pending)

    def flush(self) -> None:
        """Commit everything written so far (no-op before `create`)."""
        if self._fd is not None and self._pending:
            self._commit()

    # --- lifecycle -----------------------------------------------------------------------------------
    def create(self) -> None:
        """Write the first bytes (magic, Header) under a temporary name, then rename: the file appears whole."""
        if self.path.exists():
            raise FileExistsError(self.path)
        head = bytes(self._pending) + self._alignment(len(self._pending))
        self._pending.clear()
        self._data_end = len(head)
        self._footer_at = self._grown_footer(self._data_end + HEADER_BYTES)
        partial = self.path.with_name(f".{self.path.name}.partial")
        fd = os.open(partial, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            os.pwrite(fd, head + free_header(self._footer_at - self._data_end - HEADER_BYTES), 0)
            os.pwrite(fd, empty_footer(), self._footer_at)
            if self.fsync:
                os.fsync(fd)
            os.rename(partial, self.path)
        except BaseException:
            os.close(fd)
            partial.unlink(missing_ok=True)
            raise
        self._fd = fd

    def finish(self) -> None:
        """After the Writer's finish(): commit the last records and summary, cut the file at its Footer."""
        if self._fd is None or self.finished:
            return
        tail = bytes(self._pending)
        end = self._data_end + len(tail)
        if end > self._footer_at:  # the tail must fit inside FREE, or it would overwrite the live Footer
            self._grow(end)
        os.pwrite(self._fd, tail[HEADER_BYTES:], self._data_end + HEADER_BYTES)
        os.ftruncate(self._fd, end)  # the final Footer is now the file's end: seeking readers use the summary
        os.pwrite(self._fd, tail[:HEADER_BYTES], self._data_end)  # and linear readers see the records
        if self.fsync:
            os.fsync(self._fd)
        self._pending.clear()
        self._data_end = self._footer_at = end
        self.finished = True
        self.close()

    def close(self) -> None:
        """Close the descriptor; an unfinished file stays a valid summary-less MCAP."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    @property
    def committed_bytes(self) -> int:
        """Bytes of records on disk (not counting FREE space)."""
        return self._data_end

    @property
    def pending_bytes(self) -> int:
        return len(self._pending)

    def drop_pending(self) -> None:
        """Forget uncommitted bytes (after repeated write errors); the file stays as last committed."""
        self._pending.clear()

    # --- the commit protocol ---------------------------------------------------------------------------
    def _commit(self) -> None:
        assert self._fd is not None
        records = bytes(self._pending) + self._alignment(self._data_end + len(self._pending))
        start = self._data_end
        new_end = start + len(records)
        if new_end + HEADER_BYTES > self._footer_at:
            self._grow(new_end + HEADER_BYTES)
        fd = self._fd
        os.pwrite(fd, free_header(self._footer_at - new_end - HEADER_BYTES), new_end)  # (1) invisible
        os.pwrite(fd, records[HEADER_BYTES:], start + HEADER_BYTES)  # (2) invisible
        os.pwrite(fd, records[:HEADER_BYTES], start)  # (3) the commit
        if self.fsync:
            os.fsync(fd)
        self._pending.clear()
        self._data_end = new_end
        self.commits += 1

    def _grow(self, needed_end: int) -> None:
        """Move the Footer further out (sparse) so FREE reaches needed_end."""
        assert self._fd is not None
        footer_at = self._grown_footer(needed_end)
        os.pwrite(self._fd, empty_footer(), footer_at)
        os.pwrite(self._fd, free_header(footer_at - self._data_end - HEADER_BYTES), self._data_end)
        self._footer_at = footer_at

    def _grown_footer(self, needed_end: int) -> int:
        grow = min(max(GROW_MIN, needed_end // 8), GROW_MAX)
        return -(-(needed_end + grow) // PAGE) * PAGE  # page-aligned: the Footer write stays in one page

    @staticmethod
    def _alignment(end: int) -> bytes:
        """Padding after records ending at `end` so the next commit's 9-byte header write stays in one page."""
        if _fits_page(end, HEADER_BYTES):
            return b""
        size = PAGE - end % PAGE  # 1..8 bytes to the next page: too short for a record, so add a page
        return padding_record(size + PAGE)
