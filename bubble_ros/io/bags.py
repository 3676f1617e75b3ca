"""rosbag2 MCAP bags without rclpy: typestore from msg/*.msg, a crash-safe writer, a recovering reader.

The writer commits an MCAP chunk and rewrites metadata.yaml at least every `flush_period_s` (default
0.5 s); its files are valid MCAP at every moment (io/mcap_live.py), so plain rosbags and mcap readers
open a bag being written or left by a SIGKILLed recorder, losing at most that much. The reader scans the
MCAP records in file order, so it also opens bags with no metadata.yaml and torn files (from other
writers or cut copies), and says how much it could not read; `reindex` rewrites such a bag complete.
"""

from __future__ import annotations

import os
import shutil
import struct
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from functools import lru_cache
from pathlib import Path
from typing import IO, Any, cast

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from bubble_ros.io.errors import BagError
from bubble_ros.io.mcap_live import LiveMcap

MSG_PACKAGE = "bubble_ros_msgs"
MSG_DIR_ENV = "BUBBLE_ROS_MSG_DIR"
METADATA_FILE = "metadata.yaml"
ROSBAG2_VERSION = 9  # the metadata version ROS 2 Jazzy writes (offered_qos_profiles as a YAML list)
MCAP_MAGIC = b"\x89MCAP0\r\n"
RawData = bytes | bytearray | memoryview


class Compression(Enum):
    """Chunk compression of written bags."""

    NONE = "none"
    LZ4 = "lz4"
    ZSTD = "zstd"


class Skip(Enum):
    """Why the reader dropped a message or stopped early (keys of BagReader.counters)."""

    TRUNCATED_TAIL = "truncated_tail"  # file ends inside a record: recorder killed, message lost
    STAMP_BACKWARDS = "stamp_backwards"  # log time older than the topic's previous message
    WRONG_TYPE = "wrong_type"  # topic carries a type other than the expected one
    UNKNOWN_CHANNEL = "unknown_channel"  # message on a channel never declared
    NOT_CDR = "not_cdr"  # channel encoding other than cdr
    UNKNOWN_TYPE = "unknown_type"  # deserialize: type not in the typestore
    UNDECODABLE = "undecodable"  # deserialize: CDR bytes do not parse as the type


@dataclass(frozen=True)
class BagMessage:
    """One stored message: topic, type name, log time (ns) and its CDR bytes."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes

    def __iter__(self) -> Iterator[Any]:
        return iter((self.topic, self.msgtype, self.stamp_ns, self.data))


# --- typestore -------------------------------------------------------------------------------------

def msg_directory() -> Path:
    """Folder of the bubble_ros .msg files: $BUBBLE_ROS_MSG_DIR, else the source tree, else the installed share."""
    override = os.environ.get(MSG_DIR_ENV)
    candidates = [Path(override)] if override else [Path(__file__).resolve().parents[2] / "msg"]
    for folder in candidates:
        if folder.is_dir() and any(folder.glob("*.msg")):
            return folder
    if override is None:
        share = _installed_msg_share()
        if share is not None:
            return share
    raise BagError(f"no .msg files found in {[str(c) for c in candidates]} or the {MSG_PACKAGE} share;"
                   f" set {MSG_DIR_ENV}")


def _installed_msg_share() -> Path | None:
    """share/bubble_ros_msgs/msg of a sourced ROS workspace, if any."""
    try:
        from ament_index_python.packages import get_package_share_directory

        folder = Path(get_package_share_directory(MSG_PACKAGE)) / "msg"
    except (ImportError, LookupError, OSError, ValueError):
        return None
    return folder if any(folder.glob("*.msg")) else None


def build_typestore(folder: Path | None = None) -> Typestore:
    """Jazzy typestore plus every msg/<Name>.msg registered as bubble_ros_msgs/msg/<Name>."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted((folder or msg_directory()).glob("*.msg")):
        try:
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{MSG_PACKAGE}/msg/{path.stem}"))
        except Exception as err:  # rosbags raises its own parse errors
            raise BagError(f"cannot parse {path}: {err}") from err
    store.register(types)
    return store


@lru_cache(maxsize=1)
def default_typestore() -> Typestore:
    """The typestore of this checkout's msg/ folder, built once per process."""
    return build_typestore()


def canonical_cdr(data: bytes, msgtype: str, store: Typestore | None = None) -> bytes:
    """The same message re-encoded with zeroed padding: rclpy/Fast-CDR leave CDR padding bytes
    uninitialised, so equal messages can differ in bytes across processes; these bytes do not."""
    store = store or default_typestore()
    try:
        return bytes(store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype))
    except Exception as err:
        raise BagError(f"bytes do not decode as {msgtype}: {err}") from err


def bubble_msgtypes(store: Typestore | None = None) -> list[str]:
    """Names of the bubble_ros message types in the typestore."""
    return sorted(t for t in (store or default_typestore()).types if t.startswith(f"{MSG_PACKAGE}/"))


# --- writer ----------------------------------------------------------------------------------------

@dataclass
class _Topic:
    msgtype: str
    offered_qos: tuple[Qos, ...] = ()  # the publishers' QoS when the topic was declared
    channel_id: int = 0  # in the current file
    count: int = 0


def qos_profiles_yaml(offered: Sequence[Qos]) -> list[dict[str, Any]]:
    """offered_qos_profiles as rosbag2 (Jazzy, metadata v9) writes them: policies by name, times as sec/nsec."""
    return [dict(profile) for profile in dump_qos_v9(list(offered))]


@dataclass
class _File:
    """One MCAP file of the bag and what it holds."""

    path: Path
    count: int = 0
    start_ns: int | None = None
    end_ns: int = 0
    last_log_ns: int | None = None


@dataclass(frozen=True)
class Split:
    """When to start the bag's next file (rosbag2 max_bag_size / max_bag_duration; 0 = never)."""

    max_bytes: int = 0
    max_duration_ns: int = 0


class BagWriter:
    """rosbag2 MCAP bag directory writer taking raw CDR bytes or rosbags message objects; crash-safe.

    Every flush (at least every flush_period_s, from a background thread and from write()) commits the
    messages so far to the file (see io/mcap_live.py: the file is a valid MCAP at every moment) and
    then replaces metadata.yaml (tmp + rename), so plain rosbags and mcap readers open the bag while it
    is written and after a SIGKILL, losing at most flush_period_s. The folder appears only once it holds
    its first file and metadata.yaml. `split` starts `<name>_1.mcap`, `<name>_2.mcap`, ... by size or
    log-time duration; `ordered_log_time` keeps log times non-decreasing within a file (unindexed
    files are read in file order): a step back of up to a second is clamped, a longer one starts a new file.
    """

    def __init__(self, path: str | Path, typestore: Typestore | None = None, flush_period_s: float = 0.5,
                 compression: Compression = Compression.NONE, fsync: bool = False, background_flush: bool = True,
                 split: Split = Split(), ordered_log_time: bool = False):
        if not 0.0 < flush_period_s <= 1.0:
            raise BagError(f"flush_period_s must be in (0, 1] to lose at most a second, got {flush_period_s}")
        if split.max_bytes < 0 or split.max_duration_ns < 0:
            raise BagError(f"split limits must be >= 0, got {split}")
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f"bag {self.path} already exists")
        self.typestore = typestore or default_typestore()
        self.flush_period_s = flush_period_s
        self.fsync = fsync
        self.split = split
        self.ordered_log_time = ordered_log_time
        self.flush_count = 0
        self.write_errors = 0
        self.lost_messages = 0  # dropped after repeated write errors
        self.clamped_stamps = 0  # log times held at the previous one (clock stepped back < 1 s)
        self.last_error = ""
        self._codec = {Compression.NONE: CompressionType.NONE, Compression.LZ4: CompressionType.LZ4,
                       Compression.ZSTD: CompressionType.ZSTD}[compression]
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._hashes: dict[str, str] = {}
        self.files: list[_File] = []
        self._live: LiveMcap | None = None
        self._mcap: Writer | None = None
        self._pending: Counter[str] = Counter()  # messages per topic written but not committed
        self._since_flush_bytes = 0
        self._meta_written: tuple | None = None
        self._lock = threading.Lock()
        self._closed = False
        partial = self.path.with_name(f".{self.path.name}.partial")
        shutil.rmtree(partial, ignore_errors=True)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        partial.mkdir()
        try:
            live = self._open_file(partial / self._file_name(0))
            self._write_metadata(partial)
            os.rename(partial, self.path)
        except OSError as err:
            shutil.rmtree(partial, ignore_errors=True)
            raise BagError(f"cannot create bag {self.path}: {err}") from err
        self.files[0].path = self.path / self.files[0].path.name
        live.path = self.files[0].path
        self._last_flush = time.monotonic()
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, daemon=True) if background_flush else None
        if self._flusher:
            self._flusher.start()

    @property
    def file_path(self) -> Path:
        """The MCAP file being written now."""
        return self.files[-1].path

    @property
    def file_bytes(self) -> int:
        """Bytes of the current file (committed records and what waits for the next flush)."""
        live = self._live
        return live.committed_bytes + self._since_flush_bytes if live is not None else 0

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Declare a topic with its type (which must be in the typestore) and the QoS its publishers offer
        (rosbags Qos, one per publisher; written to metadata.yaml and the MCAP channel as rosbag2 does)."""
        with self._lock:
            self._check_open()
            if topic in self._topics:
                if self._topics[topic].msgtype != msgtype:
                    raise BagError(f"topic {topic} already declared as {self._topics[topic].msgtype}, not {msgtype}")
                return
            if msgtype not in self.typestore.types:
                raise BagError(f"message type {msgtype} is not in the typestore")
            self._topics[topic] = _Topic(msgtype, tuple(offered_qos))
            if self._mcap is not None:
                self._register(topic)

    def write(self, topic: str, stamp_ns: int, message: RawData | object) -> None:
        """Append one message: CDR bytes (raw subscription) or a rosbags message object (serialised here)."""
        if topic not in self._topics:
            msgtype = getattr(message, "__msgtype__", None)
            if msgtype is None:
                raise BagError(f"topic {topic} not declared with add_topic")
            self.add_topic(topic, msgtype)
        entry = self._topics[topic]
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
        else:
            carried = getattr(message, "__msgtype__", entry.msgtype)
            if carried != entry.msgtype:
                raise BagError(f"topic {topic} carries {entry.msgtype}, got a {carried}")
            try:
                data = bytes(self.typestore.serialize_cdr(message, entry.msgtype))
            except Exception as err:
                raise BagError(f"cannot serialise message for {topic} as {entry.msgtype}: {err}") from err
        stamp = int(stamp_ns)
        with self._lock:
            self._check_open()
            try:
                log_time = self._prepare_file(stamp)
                self._writer().add_message(entry.channel_id, log_time=log_time, data=data, publish_time=stamp)
            except OSError as err:
                self._write_failed(err)
                raise BagError(f"bag {self.path}: cannot write {topic}: {err}") from err
            entry.count += 1
            self._pending[topic] += 1
            self._since_flush_bytes += len(data) + 31  # record overhead: opcode, length, channel, times
            current = self.files[-1]
            current.count += 1
            current.start_ns = log_time if current.start_ns is None else min(current.start_ns, log_time)
            current.end_ns = max(current.end_ns, log_time)
            current.last_log_ns = log_time
            if time.monotonic() - self._last_flush >= self.flush_period_s:
                try:
                    self._flush_locked()
                except BagError:
                    pass  # the message is kept (pending); the error is counted and the next flush retries

    @property
    def message_count(self) -> int:
        """Messages written so far (flushed or not)."""
        return sum(t.count for t in self._topics.values())

    def flush(self) -> None:
        """Commit every message so far to the file and rewrite metadata.yaml."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def close(self) -> None:
        """Finish the current MCAP (summary, footer) and write the final metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if self._flusher:
            self._flusher.join()
        with self._lock:
            try:
                self._finish_file()
                self._write_metadata(self.path, closed=True)
            except OSError as err:
                self._write_failed(err)
                raise BagError(f"bag {self.path}: cannot finish: {err}") from err

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.path} is closed")

    def _file_name(self, index: int) -> str:
        return f"{self.path.name}_{index}.mcap"

    def _writer(self) -> Writer:
        """The MCAP writer of the open file (_prepare_file opens one after a file was given up)."""
        if self._mcap is None:
            raise BagError(f"bag {self.path}: no open file")
        return self._mcap

    def _open_file(self, path: Path) -> LiveMcap:
        """Start the MCAP file `path` with every declared topic; returns its sink."""
        live = LiveMcap(path, fsync=self.fsync)
        # LiveMcap is the duck-typed file (write, tell, flush) the Writer needs, not an IO subclass.
        writer = Writer(cast(IO[Any], live), compression=self._codec, chunk_size=1 << 20)
        writer.start(profile="ros2", library="bubble_ros")
        live.create()
        self._live, self._mcap = live, writer
        self._schemas.clear()
        self.files.append(_File(path))
        for topic in self._topics:
            self._register(topic)
        return live

    def _register(self, topic: str) -> None:
        entry = self._topics[topic]
        if entry.msgtype not in self._schemas:
            msgdef, _ = self.typestore.generate_msgdef(entry.msgtype, ros_version=2)
            self._schemas[entry.msgtype] = self._writer().register_schema(entry.msgtype, "ros2msg", msgdef.encode())
        offered = qos_profiles_yaml(entry.offered_qos)
        metadata = {"offered_qos_profiles": yaml.safe_dump(offered, sort_keys=False) if offered else "",
                    "topic_type_hash": self._hash(entry.msgtype)}
        entry.channel_id = self._writer().register_channel(topic, "cdr", self._schemas[entry.msgtype], metadata)

    def _hash(self, msgtype: str) -> str:
        if msgtype not in self._hashes:
            self._hashes[msgtype] = _rihs01(self.typestore, msgtype)
        return self._hashes[msgtype]

    def _prepare_file(self, stamp: int) -> int:
        """The log time for a message stamped `stamp`, after starting the next file if one is due."""
        if self._mcap is None:  # the last file was given up after write errors
            self._next_file()
        current = self.files[-1]
        last = current.last_log_ns
        jumped_back = self.ordered_log_time and last is not None and stamp < last - 1_000_000_000
        too_long = (self.split.max_duration_ns and current.start_ns is not None
                    and stamp - current.start_ns >= self.split.max_duration_ns)
        too_big = self.split.max_bytes and current.count and self.file_bytes >= self.split.max_bytes
        if jumped_back or too_long or too_big:
            self._next_file()
            return stamp
        if self.ordered_log_time and last is not None and stamp < last:
            self.clamped_stamps += 1
            return last
        return stamp

    def _next_file(self) -> None:
        self._finish_file()
        self._open_file(self.path / self._file_name(len(self.files)))
        self._write_metadata(self.path)

    def _finish_file(self) -> None:
        if self._mcap is None:
            return
        self._mcap.finish()
        assert self._live is not None  # opened together with _mcap
        self._live.finish()
        self._pending.clear()
        self._since_flush_bytes = 0
        self.flush_count += 1
        self._mcap = None

    def _flush_locked(self) -> None:
        self._last_flush = time.monotonic()
        try:
            if self._live is not None and self._mcap is not None:
                self._mcap.flush()  # closes the chunk into the LiveMcap, which commits it
                self._pending.clear()
                self._since_flush_bytes = 0
            self._write_metadata(self.path)
        except OSError as err:
            self._write_failed(err)
            raise BagError(f"bag {self.path}: flush failed: {err}") from err
        self.flush_count += 1

    def _write_failed(self, err: OSError) -> None:
        """Count a write error; past MAX_PENDING_BYTES the uncommitted data is given up (the file stays valid)."""
        self.write_errors += 1
        self.last_error = str(err)
        live = self._live
        if live is not None and live.pending_bytes + self._since_flush_bytes > MAX_PENDING_BYTES:
            for topic, n in self._pending.items():  # metadata must not claim what never reached the file
                self._topics[topic].count -= n
                self.files[-1].count -= n
                self.lost_messages += n
            self._pending.clear()
            self._since_flush_bytes = 0
            live.drop_pending()
            live.close()
            self._mcap = None  # the next write starts a new file

    def _write_metadata(self, bag: Path, closed: bool = False) -> None:
        """metadata.yaml of what is committed (called only when nothing is pending); skipped if unchanged."""
        topics = {t: (e.msgtype, e.count) for t, e in self._topics.items()}
        state = (tuple(f.count for f in self.files), tuple(topics.items()), closed)
        if state == self._meta_written:
            return
        write_metadata(bag, self.files, topics, self.typestore, closed=closed, hashes=self._hashes,
                       offered_qos={t: e.offered_qos for t, e in self._topics.items()})
        self._meta_written = state

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_period_s / 2.0):
            with self._lock:
                if not self._closed and time.monotonic() - self._last_flush >= self.flush_period_s:
                    try:
                        self._flush_locked()
                    except BagError:
                        pass  # counted in write_errors; write() and the next period try again


MAX_PENDING_BYTES = 64 << 20  # uncommitted data kept for a retry after write errors
CLOSED_KEY = "bubble_ros.closed"  # custom_data: "false" while the writer runs, "true" once closed


def write_metadata(bag: Path, entries: list[_File], topics: Mapping[str, tuple[str, int]], typestore: Typestore,
                   closed: bool = True, hashes: dict[str, str] | None = None,
                   offered_qos: Mapping[str, Sequence[Qos]] | None = None) -> Path:
    """Write a rosbag2 (Jazzy, version 9) metadata.yaml for the bag's MCAP files atomically; returns its path."""
    count = sum(n for _, n in topics.values())
    starts = [f.start_ns for f in entries if f.start_ns is not None and f.count]
    start = min(starts) if starts else 0
    end = max((f.end_ns for f in entries if f.count), default=start)
    hashes = {} if hashes is None else hashes
    offered_qos = offered_qos or {}
    for _, (msgtype, _) in topics.items():
        if msgtype not in hashes:
            hashes[msgtype] = _rihs01(typestore, msgtype)
    info = {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "relative_file_paths": [f.path.name for f in entries],
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": topic, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": qos_profiles_yaml(offered_qos.get(topic, ())),
                                "type_description_hash": hashes[msgtype]},
             "message_count": n}
            for topic, (msgtype, n) in topics.items()
        ],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": f.path.name,
                   "starting_time": {"nanoseconds_since_epoch": f.start_ns if f.count and f.start_ns else 0},
                   "duration": {"nanoseconds": max(0, f.end_ns - (f.start_ns or 0)) if f.count else 0},
                   "message_count": f.count} for f in entries],
        "custom_data": {CLOSED_KEY: "true" if closed else "false"},
        "ros_distro": "jazzy",
    }
    target = bag / METADATA_FILE
    partial = target.with_suffix(".yaml.tmp")
    partial.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False), encoding="utf-8")
    partial.replace(target)
    return target


def _check_magic(file: Path) -> None:
    """BagError unless the file starts as an MCAP (an empty or cut magic is a torn file, read as such later)."""
    try:
        with file.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
    except OSError as err:
        raise BagError(f"cannot read {file}: {_one_line(err)}") from err
    if not MCAP_MAGIC.startswith(head):
        raise BagError(f"{file} is not an MCAP file (bad magic)")


def _one_line(err: BaseException) -> str:
    """An exception's text on one line (YAML errors span several)."""
    return " ".join(str(err).split()) or type(err).__name__


def _rihs01(typestore: Typestore, msgtype: str) -> str:
    try:
        return typestore.hash_rihs01(msgtype)
    except Exception:  # type unknown to this typestore: the hash is optional in metadata
        return ""


# --- reader ----------------------------------------------------------------------------------------

class BagReader:
    """Reads a bag directory or a bare .mcap in file order, recovering from a killed recorder.

    Iterating yields BagMessage (unpacks as topic, msgtype, stamp_ns, raw_bytes). Messages that cannot
    be trusted are skipped and counted in `counters` (keys: Skip values); strict=True raises BagError
    instead. Not-MCAP files, CRC failures and metadata claiming more messages than the file holds
    always raise BagError.
    """

    def __init__(self, path: str | Path, typestore: Typestore | None = None,
                 expected_types: Mapping[str, str] | None = None, strict: bool = False, progress: bool = False):
        self.path = Path(path)
        self.typestore = typestore or default_typestore()
        self.expected_types = dict(expected_types or {})
        self.strict = strict
        self.progress = progress  # a tqdm bar on stderr while iterating (the bag tools' long runs)
        self.counters: Counter[str] = Counter()
        self.truncated_bytes = 0
        self.yielded = 0  # messages the last iteration yielded
        self.files, self.metadata = self._locate()
        for file in self.files:
            _check_magic(file)

    @property
    def recovered(self) -> bool:
        """True when metadata.yaml was missing, says the writer never closed the bag, or a file was torn."""
        if self.metadata is None or self.counters[Skip.TRUNCATED_TAIL.value] > 0:
            return True
        custom = self.metadata.get("custom_data") or {}
        return isinstance(custom, dict) and custom.get(CLOSED_KEY) == "false"

    @property
    def truncated(self) -> bool:
        """True when the last iteration met a file that ends inside a record (counted, see truncation())."""
        return self.counters[Skip.TRUNCATED_TAIL.value] > 0

    def truncation(self) -> str | None:
        """'truncated: N messages recovered, M bytes unreadable' after an iteration met a torn file; else None."""
        if not self.truncated:
            return None
        return f"truncated: {self.yielded} messages recovered, {self.truncated_bytes} bytes unreadable"

    def __iter__(self) -> Iterator[BagMessage]:
        """Every readable message; BagError at the end if a torn bag gave none (never "empty, all fine")."""
        self.counters.clear()
        self.truncated_bytes = 0
        self.yielded = 0
        last_stamp: dict[str, int] = {}
        bar = self._progress_bar()
        try:
            for file in self.files:
                for message in self._scan(file):
                    bar.update(1)
                    if message.stamp_ns < last_stamp.get(message.topic, message.stamp_ns):
                        self._skip(Skip.STAMP_BACKWARDS, f"{message.topic} at {message.stamp_ns} ns")
                        continue
                    last_stamp[message.topic] = message.stamp_ns
                    self.yielded += 1
                    yield message
        finally:
            bar.close()
        self._check_against_metadata(self.yielded)
        if self.truncated and self.yielded == 0:
            raise BagError(f"{self.path}: {self.truncation()}")

    def _progress_bar(self) -> Any:
        """tqdm over the bag's messages (total from metadata.yaml when there is one); disabled unless asked."""
        from tqdm import tqdm

        total = None
        if self.metadata is not None:
            try:
                total = int(self.metadata.get("message_count", 0)) or None
            except (TypeError, ValueError):
                total = None
        return tqdm(total=total, unit="msg", desc=self.path.name, file=sys.stderr, disable=not self.progress,
                    dynamic_ncols=True)

    def messages(self) -> Iterator[BagMessage]:
        """Same as iterating the reader."""
        return iter(self)

    def topics(self) -> dict[str, str]:
        """Topic -> type of every declared channel, in declaration order (scans the files)."""
        found: dict[str, str] = {}
        for file in self.files:
            schemas: dict[int, str] = {}
            with file.open("rb") as stream:
                try:
                    for record in StreamReader(stream, record_size_limit=file.stat().st_size).records:
                        if isinstance(record, Schema):
                            schemas[record.id] = record.name
                        elif isinstance(record, Channel):
                            found.setdefault(record.topic, schemas.get(record.schema_id, ""))
                except Exception:  # a torn tail or a corrupted chunk: the channels before it are all there is
                    pass
        return found

    def topic_types(self) -> dict[str, str]:
        """Topic -> type of the topics that hold messages: from metadata.yaml if there is one (no scan), else
        every channel declared in the files."""
        if self.metadata is None:
            return self.topics()
        try:
            return {entry["topic_metadata"]["name"]: entry["topic_metadata"]["type"]
                    for entry in self.metadata.get("topics_with_message_count") or []
                    if int(entry.get("message_count", 1)) > 0}
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise BagError(f"{self.path / METADATA_FILE}: topics_with_message_count is malformed ({err})") from err

    def offered_qos(self) -> dict[str, list[Qos]]:
        """Topic -> the QoS its publishers offered, from metadata.yaml (v8 YAML string or v9 list; {} without)."""
        if self.metadata is None:
            return {}
        found: dict[str, list[Qos]] = {}
        try:
            for entry in self.metadata.get("topics_with_message_count") or []:
                topic = entry["topic_metadata"]
                found[topic["name"]] = parse_qos(topic.get("offered_qos_profiles") or [])
        except Exception as err:  # rosbags' ReaderError, or a malformed entry
            raise BagError(f"{self.path / METADATA_FILE}: offered_qos_profiles do not parse: {err}") from err
        return found

    def deserialize(self, message: BagMessage) -> Any:
        """rosbags message object of a stored message; BagError if its type is unknown or bytes are bad.

        Typed Any: the message class follows from `message.msgtype` at run time (a rosbags dataclass)."""
        if message.msgtype not in self.typestore.types:
            raise BagError(f"type {message.msgtype} on {message.topic} is not in the typestore")
        try:
            return self.typestore.deserialize_cdr(message.data, message.msgtype)
        except Exception as err:
            raise BagError(f"{message.topic} at {message.stamp_ns} ns does not decode as {message.msgtype}: "
                           f"{err}") from err

    def decoded(self) -> Iterator[tuple[str, str, int, Any]]:
        """(topic, msgtype, stamp_ns, message object); undecodable messages are counted and skipped."""
        for message in self:
            try:
                obj = self.deserialize(message)
            except BagError as err:
                unknown = message.msgtype not in self.typestore.types
                self._skip(Skip.UNKNOWN_TYPE if unknown else Skip.UNDECODABLE, str(err))
                continue
            yield message.topic, message.msgtype, message.stamp_ns, obj

    def _locate(self) -> tuple[list[Path], dict[str, Any] | None]:
        if self.path.is_file() and self.path.name == METADATA_FILE:  # `tool bag/metadata.yaml` means the bag
            self.path = self.path.parent
        if self.path.is_file():
            if self.path.suffix != ".mcap":
                raise BagError(f"{self.path} is not an .mcap file (only MCAP storage is supported)")
            return [self.path], None
        if not self.path.is_dir():
            raise BagError(f"no bag at {self.path}")
        meta_path = self.path / METADATA_FILE
        if meta_path.is_file():
            try:
                meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
                storage = meta.get("storage_identifier")
                files = [self.path / str(name) for name in meta["relative_file_paths"]]
                int(meta.get("message_count", 0))
            except (yaml.YAMLError, KeyError, TypeError, AttributeError, ValueError, OSError) as err:
                raise BagError(f"{meta_path} is not rosbag2 metadata ({_one_line(err)})") from err
            if storage != "mcap":
                raise BagError(f"{self.path} uses storage {storage!r}; only mcap is supported")
            missing = [str(f) for f in files if not f.is_file()]
            if missing:
                raise BagError(f"{meta_path} lists missing files {missing}")
            return files, meta
        files = sorted(self.path.glob("*.mcap"))
        if not files:
            raise BagError(f"{self.path} holds neither {METADATA_FILE} nor .mcap files")
        return files, None

    def _scan(self, file: Path) -> Iterator[BagMessage]:
        try:
            yield from self._scan_records(file)
        except OSError as err:  # unreadable (permissions, I/O error, removed meanwhile)
            raise BagError(f"cannot read {file}: {_one_line(err)}") from err

    def _skip(self, reason: Skip, detail: str) -> None:
        if self.strict:
            raise BagError(f"{reason.value}: {detail}")
        self.counters[reason.value] += 1

    def _scan_records(self, file: Path) -> Iterator[BagMessage]:
        size = file.stat().st_size
        with file.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                if MCAP_MAGIC.startswith(head):  # empty or cut inside the magic: a torn file, not a foreign one
                    self.truncated_bytes += size
                    self._skip(Skip.TRUNCATED_TAIL, f"{file} holds only {size} bytes")
                    return
                raise BagError(f"{file} is not an MCAP file (bad magic)")
            stream.seek(0)
            reader = StreamReader(stream, validate_crcs=True, record_size_limit=size)
            schemas: dict[int, str] = {}
            channels: dict[int, Channel] = {}
            records = reader.records
            while True:
                position = stream.tell()
                try:
                    record = next(records)
                except StopIteration:
                    break
                except CRCValidationError as err:
                    raise BagError(f"{file}: corrupted data ({err})") from err
                except (McapError, EOFError, ValueError, struct.error) as err:
                    self.truncated_bytes += size - position
                    self._skip(Skip.TRUNCATED_TAIL, f"{file} ends inside a record at byte {position} ({err})")
                    break
                except Exception as err:  # a chunk's zstd/lz4 decoder rejects its bytes (their own error types)
                    raise BagError(f"{file}: corrupted data ({type(err).__name__}: "
                                   f"{_one_line(err)})") from err
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        self._skip(Skip.UNKNOWN_CHANNEL, f"channel {record.channel_id} in {file}")
                        continue
                    if channel.message_encoding != "cdr":
                        self._skip(Skip.NOT_CDR, f"{channel.topic} is {channel.message_encoding}")
                        continue
                    msgtype = schemas.get(channel.schema_id, "")
                    expected = self.expected_types.get(channel.topic)
                    if expected is not None and expected != msgtype:
                        self._skip(Skip.WRONG_TYPE, f"{channel.topic} carries {msgtype}, expected {expected}")
                        continue
                    yield BagMessage(channel.topic, msgtype, int(record.log_time), bytes(record.data))

    def _check_against_metadata(self, yielded: int) -> None:
        if self.metadata is None:
            return
        claimed = int(self.metadata.get("message_count", 0))
        dropped = sum(self.counters[s.value] for s in (Skip.STAMP_BACKWARDS, Skip.WRONG_TYPE, Skip.NOT_CDR,
                                                       Skip.UNKNOWN_CHANNEL))
        if self.counters[Skip.TRUNCATED_TAIL.value] or yielded + dropped < claimed:
            raise BagError(f"{self.path}: metadata claims {claimed} messages, the files hold {yielded + dropped}"
                           " (truncated or corrupted)")


def reindex(path: str | Path, typestore: Typestore | None = None) -> Path:
    """Rewrite a recovered bag folder (no metadata.yaml / no footer) as a complete one; returns the folder.

    Readable messages are copied into a fresh MCAP with summary and a new metadata.yaml; each original
    file is kept as <name>.mcap.orig.
    """
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"reindex needs a bag folder, got {bag}")
    reader = BagReader(bag, typestore)
    staging = bag.parent / f".{bag.name}.reindex"
    if staging.exists():
        shutil.rmtree(staging)
    offered = reader.offered_qos()
    with BagWriter(staging, reader.typestore, background_flush=False) as writer:
        declared = set()
        for topic, msgtype in reader.topics().items():
            if msgtype in reader.typestore.types:
                writer.add_topic(topic, msgtype, offered.get(topic, ()))
                declared.add(topic)
        for message in reader:
            if message.topic in declared:
                writer.write(message.topic, message.stamp_ns, message.data)
    for old in reader.files:
        old.replace(old.with_name(old.name + ".orig"))
    new_file = bag / f"{bag.name}_0.mcap"
    (staging / f"{staging.name}_0.mcap").replace(new_file)
    meta = yaml.safe_load((staging / METADATA_FILE).read_text(encoding="utf-8"))
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [new_file.name]
    for entry in info["files"]:
        entry["path"] = new_file.name
    partial = bag / f"{METADATA_FILE}.tmp"
    partial.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    partial.replace(bag / METADATA_FILE)
    shutil.rmtree(staging)
    return bag
