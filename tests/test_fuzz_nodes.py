"""Fuzz every node's subscriptions: >= 10,000 malformed messages per topic parsed, 0 crashes, 0 non-finite out.

In-process: each node class is built in its own rclpy Context (use_sim_time, the fuzz drives /clock so
the run is deterministic), every publisher's `publish` is replaced by a capture that checks each float
of each outgoing message, and the subscription callbacks are called directly with seeded malformed
messages (numpy RNG: NaN/inf/1e30/negative values, wrong and huge lengths, mismatched joint counts,
empty arrays, stamps of every kind, unicode names, topology indices out of range, meshes with a wrong
or no topology). Timers are fired every few messages, so timer-driven publishing is exercised too.
The visualiser's output is what it logs to Rerun: every logged archetype is checked the same way.
A short transport run then publishes malformed messages over DDS to running node processes, which
must stay alive and keep publishing for valid input.
"""
from __future__ import annotations

import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator

import numpy as np
import pytest

import bubble_ros.io.messages as conv
from bubble_ros.apps.soak import light_scene, nonfinite_fields
from bubble_ros.input.skeleton import JOINT_NAMES
from conftest import wait_until

rclpy = pytest.importorskip("rclpy")

from bubble_ros_msgs.msg import Droplets, FilmMesh, FilmTopology, Skeleton, WandPair  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from bubble_ros.nodes import qos  # noqa: E402
from bubble_ros.nodes.runner import spin_until  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

N_PER_TOPIC = 10_000
SEED = 20_250_609
T0_NS = 1_700_000_000 * conv.NS_PER_S   # fuzz clock origin (the nodes run on sim time = this clock)
TIMERS_EVERY = 50                       # fire every timer of the node after this many messages
INT32_MIN, INT32_MAX, UINT32_MAX = -2**31, 2**31 - 1, 2**32 - 1
F32_MAX = float(np.finfo(np.float32).max)
SPECIALS = np.array([np.nan, np.inf, -np.inf, 1e30, -1e30, F32_MAX, -F32_MAX, 1e-45, -0.0, 0.0, 1e6, -5.0, 1e10])
SPECIALS64 = np.concatenate([SPECIALS, [1e300, -1e300, 5e-324, 1e20]])
TEXTS = ["", "wrist_left", "wrist_left\x00", "ручка", "手首", "🫧💥", "a" * 5000, " ", "/", "//x//", "\\", "\n\t",
         "nan", "inf", "-inf", "1e999", "1e30", "-0", "١٢٣", "1_000", "0x10", " 5 ", "NaN", "-Infinity", "3.5",
         "\u202e", "\ud7ff", "\ufeffwrist_right"]


# --- the fuzzer -----------------------------------------------------------------------------------

class Fuzzer:
    """Seeded malformed messages of every subscribed type, stamped on a fuzz clock."""

    def __init__(self, seed: int, period_ns: int = 33_333_333) -> None:
        self.rng = np.random.default_rng(seed)
        self.period_ns = period_ns
        self.clock_ns = T0_NS              # the node's (sim) clock
        self.wild_stamps = False           # phase 2: stamps of every kind
        self.vertex_count = 0              # of the last topology sent (meshes mostly match it)
        self.generation = 0
        from bubble_ros.input.synthetic import Gesture, SyntheticSource

        source = SyntheticSource(Gesture.BLOW_AND_CLOSE, seed=seed % 1000, duration_s=6.0)
        self.poses = [s.truth.positions.astype(np.float32) for s in source]

    # primitives
    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def pick(self, options):
        return options[int(self.rng.integers(len(options)))]

    def text(self) -> str:
        if self.chance(0.2):  # random code points (no surrogates: rclpy strings are UTF-8)
            cps = self.rng.integers(1, 0x2FFFF, int(self.rng.integers(0, 40)))
            return "".join(chr(int(c)) for c in cps if not 0xD800 <= c <= 0xDFFF)
        return self.pick(TEXTS)

    def length(self, right: int) -> int:
        """Mostly the right length; else off by one, empty, or huge."""
        u = self.rng.random()
        if u < 0.6:
            return right
        if u < 0.8:
            return max(0, right + int(self.pick([-1, 1, -3, 2])))
        if u < 0.9:
            return 0
        if u < 0.98:
            return int(self.rng.integers(0, 4 * right + 8))
        return int(self.rng.integers(20_000, 120_000))

    def poison(self, values: np.ndarray, p: float = 0.5, specials: np.ndarray = SPECIALS) -> np.ndarray:
        """With probability p, overwrite a few entries (or all) with NaN/inf/huge/tiny/negative values."""
        values = np.array(values, dtype=values.dtype if values.dtype.kind == "f" else np.float32, copy=True)
        if values.size and self.chance(p):
            flat = values.reshape(-1)
            if self.chance(0.1):
                flat[:] = self.pick(specials)
            else:
                idx = self.rng.integers(0, flat.size, int(self.rng.integers(1, 4)))
                flat[idx] = self.rng.choice(specials, idx.size)
        return values

    def floats(self, n: int, scale: float = 3.0, p: float = 0.5) -> np.ndarray:
        return self.poison((self.rng.standard_normal(n) * scale).astype(np.float32), p)

    def f64(self, nominal: float, p: float = 0.15) -> float:
        return float(self.pick(SPECIALS64)) if self.chance(p) else float(nominal)

    def stamp(self, header) -> None:
        """Advance the clock; stamp mostly now, else duplicate/backwards/future, and in phase 2 anything."""
        self.clock_ns += self.period_ns
        u = self.rng.random()
        ns = self.clock_ns
        if u < 0.05:
            ns = self.clock_ns - self.period_ns                       # duplicate of the previous
        elif u < 0.08:
            ns = self.clock_ns - int(self.rng.integers(1, 2_000_000_000))  # a little backwards
        elif u < 0.10:
            ns = self.clock_ns + int(self.rng.integers(1, 200_000_000))    # a little ahead
        elif self.wild_stamps and u < 0.30:
            kind = int(self.rng.integers(9))
            if kind == 0:
                header.stamp = Time(sec=INT32_MAX, nanosec=UINT32_MAX)   # largest representable, nanosec invalid
                return
            if kind == 1:
                header.stamp = Time(sec=INT32_MIN, nanosec=0)
                return
            if kind == 2:
                header.stamp = Time(sec=0, nanosec=0)
                return
            if kind == 3:  # nanosec out of [0, 1e9)
                header.stamp = Time(sec=int(self.clock_ns // conv.NS_PER_S),
                                    nanosec=int(self.rng.integers(10**9, 2**32)))
                return
            if kind == 4:
                header.stamp = Time(sec=int(self.rng.integers(INT32_MIN, INT32_MAX)),
                                    nanosec=int(self.rng.integers(0, 2**32)))
                return
            ns = self.clock_ns + self.pick([10 * 365 * 86400, 3600, 60, -3600, -10 * 365 * 86400]) * conv.NS_PER_S
        sec, nanosec = divmod(ns, conv.NS_PER_S)
        header.stamp = Time(sec=int(min(max(sec, INT32_MIN), INT32_MAX)), nanosec=int(nanosec))

    def frame_id(self) -> str:
        return self.text() if self.chance(0.05) else "fuzz"

    # messages
    def skeleton(self, valid: float = 0.5) -> Skeleton:
        """With probability `valid` well-formed and finite (values still extreme now and then); else broken
        names or lengths, and/or non-finite positions."""
        msg = Skeleton()
        self.stamp(msg.header)
        msg.header.frame_id = self.frame_id()
        msg.body_id = int(self.pick([1, 1, 1, 1, 2, 0, UINT32_MAX, int(self.rng.integers(0, 2**32))]))
        names = list(JOINT_NAMES)
        pose = self.poses[int(self.clock_ns // self.period_ns) % len(self.poses)]
        ok = self.chance(valid)
        broken = not ok and self.chance(0.5)   # structure broken; else well-formed with non-finite values
        length = self.length if broken else (lambda right: right)
        if broken and self.chance(0.5):  # the names are wrong
            kind = int(self.rng.integers(5))
            if kind == 0:
                names = [names[i] for i in self.rng.permutation(len(names))]
            elif kind == 1:
                names = names[: int(self.rng.integers(0, len(names)))]
            elif kind == 2:
                names[int(self.rng.integers(len(names)))] = names[7]     # a duplicate wrist
            elif kind == 3:
                names = [self.text() for _ in range(int(self.rng.integers(0, 40)))]
            else:
                names[int(self.rng.integers(len(names)))] = self.text()
        n = len(names)
        positions = pose[:n] if n <= len(pose) else np.resize(pose, (n, 3))
        positions = positions + self.rng.normal(0.0, 0.01, positions.shape).astype(np.float32)
        if self.chance(0.1):  # far outside the volume / sensor range, still finite
            positions = positions * np.float32(self.pick([1e3, -1e3, 1e6, 30.0]))
        positions = positions.reshape(-1)
        if not ok and not broken:
            positions = self.poison(positions, 1.0, np.array([np.nan, np.inf, -np.inf]))
        elif broken:
            positions = self.poison(positions, 0.4)
        positions = np.resize(positions, length(3 * n)) if positions.size else self.floats(length(3 * n))
        confidence = np.resize(self.poison(np.ones(n, np.float32) * np.float32(self.rng.random()), 0.3 * (not ok)),
                               length(n) if n else int(self.rng.integers(0, 3)))
        states = np.full(n, 2, np.uint8)
        if self.chance(0.3):
            states = self.rng.integers(0, 3, n).astype(np.uint8)
        if broken and self.chance(0.2):
            states = self.rng.integers(0, 256, n).astype(np.uint8)
        msg.joint_names = names
        msg.positions = conv.float32_field(positions)
        msg.confidence = conv.float32_field(confidence)
        msg.tracking_state = conv.uint8_field(np.resize(states, length(n)) if n else states)
        return msg

    def _wand(self, wand, rest: np.ndarray, valid: bool) -> None:
        t = self.clock_ns * 1e-9
        p = rest + 0.2 * np.array([math.sin(t), math.cos(0.7 * t), 0.5 * math.sin(1.3 * t)])
        v = 0.2 * np.array([math.cos(t), -0.7 * math.sin(0.7 * t), 0.65 * math.cos(1.3 * t)])
        if valid and self.chance(0.3):  # valid but extreme: edge of the workspace, fast, crossed wands
            kind = int(self.rng.integers(4))
            if kind == 0:
                p = self.rng.uniform(-1.0, 1.0, 3) * 11.0
            elif kind == 1:
                v = self.rng.uniform(-1.0, 1.0, 3) * 550.0
            elif kind == 2:
                p = np.array([0.0, 0.0, 1.3])      # both wands at one point
            else:
                p = p + self.rng.normal(0.0, 0.5, 3)
        p_out = [self.f64(x, 0.0 if valid else 0.2) for x in p]
        v_out = [self.f64(x, 0.0 if valid else 0.2) for x in v]
        wand.pose.position.x, wand.pose.position.y, wand.pose.position.z = p_out
        wand.velocity.x, wand.velocity.y, wand.velocity.z = v_out
        q = [self.f64(x, 0.1) for x in (0.0, 0.0, 0.0, 1.0)]
        wand.pose.orientation.x, wand.pose.orientation.y, wand.pose.orientation.z, wand.pose.orientation.w = q
        for point in (wand.raw_position, wand.smoothed_position):
            point.x, point.y, point.z = (self.f64(x, 0.0 if valid else 0.2) for x in p)
        wand.tracked = self.chance(0.85)

    def wand_pair(self, valid_fraction: float = 0.1) -> WandPair:
        """Mostly values the simulator must reject (cheap); `valid_fraction` finite and in range (they step)."""
        msg = WandPair()
        self.stamp(msg.header)
        msg.header.frame_id = self.frame_id()
        msg.body_id = int(self.pick([1, 0, UINT32_MAX]))
        valid = self.chance(valid_fraction)
        self._wand(msg.left, np.array([-0.35, -0.3, 1.3]), valid)
        self._wand(msg.right, np.array([-0.35, 0.3, 1.3]), valid)
        if not valid and all(np.isfinite([msg.left.pose.position.x, msg.right.velocity.z])):
            bad = self.pick([msg.left.pose.position, msg.right.pose.position, msg.left.velocity, msg.right.velocity])
            setattr(bad, self.pick("xyz"), float(self.pick([np.nan, np.inf, -np.inf, 1e30, -1e30, 1e300, 1e5])))
        return msg

    def topology(self) -> FilmTopology:
        """Mostly a good topology of a few hundred vertices (meshes follow it); else one defect."""
        msg = FilmTopology()
        self.stamp(msg.header)
        msg.header.frame_id = self.frame_id()
        v = int(self.pick([3, 12, 60, 200, 400]))
        triangles = self.rng.integers(0, v, 3 * int(self.rng.integers(1, 2 * v))).astype(np.uint32)
        self.generation += 1
        generation, count = self.generation, v
        if self.chance(0.3):
            kind = int(self.rng.integers(6))
            if kind == 0:                                   # an index out of range
                triangles[int(self.rng.integers(triangles.size))] = self.pick([v, v + 1, UINT32_MAX, 2**31])
            elif kind == 1:                                 # not a multiple of 3
                triangles = triangles[: max(0, triangles.size - int(self.rng.integers(1, 3)))]
            elif kind == 2:
                triangles = triangles[:0]
            elif kind == 3:
                count = int(self.pick([0, UINT32_MAX, v + 1]))
            elif kind == 4:
                generation = int(self.pick([0, UINT32_MAX]))
            else:
                size = int(self.rng.integers(0, 30_000))
                triangles = self.rng.integers(0, 2**32, size, dtype=np.uint64).astype(np.uint32)
        msg.topology_generation, msg.vertex_count = generation, count
        msg.triangles = conv.uint32_field(triangles)
        self.vertex_count, self.generation = v, generation
        return msg

    def mesh(self, valid: float = 0.5) -> FilmMesh:
        """With probability `valid` a well-formed mesh of the last topology (finite, right lengths); else 1-3
        defects."""
        msg = FilmMesh()
        self.stamp(msg.header)
        msg.header.frame_id = self.frame_id()
        v = self.vertex_count
        films = int(self.rng.integers(0, 4))
        offsets = np.concatenate([[0], np.sort(self.rng.integers(0, v + 1, max(films - 1, 0))), [v]])[: films + 1]
        if films == 0:
            offsets = offsets[:0]
        fields = {
            "positions": (self.rng.standard_normal(3 * v) * 0.5 + 1.3).astype(np.float32),
            "thickness": self.rng.uniform(1e-7, 2e-6, v).astype(np.float32),
            "air_flow": self.rng.uniform(0.0, 2.0, v).astype(np.float32),
            "film_volumes": self.rng.uniform(0.0, 0.05, films).astype(np.float32),
            "wire": (self.rng.standard_normal(3 * int(self.rng.integers(0, 80))) * 0.5).astype(np.float32),
        }
        states = self.rng.integers(0, 3, films).astype(np.uint8)
        generation, solution = self.generation, float(self.rng.random())
        for _ in range(0 if self.chance(valid) else int(self.rng.integers(1, 4))):
            kind = int(self.rng.integers(8))
            name = self.pick(list(fields))
            if kind == 0:
                fields[name] = self.poison(fields[name], 1.0)
            elif kind == 1:
                size = self.length(fields[name].size) + int(self.pick([1, -1, 0]))
                fields[name] = np.resize(fields[name], max(0, size))
            elif kind == 2:
                offsets = self.rng.integers(0, 2**32, int(self.rng.integers(0, 5)), dtype=np.uint64)
            elif kind == 3:
                states = self.rng.integers(0, 256, self.length(films)).astype(np.uint8)
            elif kind == 4:
                generation = int(self.rng.integers(0, 2**32))
            elif kind == 5:
                solution = float(self.pick(SPECIALS))
            elif kind == 6:
                fields["positions"] = self.floats(self.length(3 * int(self.rng.integers(0, 500))), 0.5, 0.3)
            else:
                offsets = offsets[::-1].copy()
        msg.topology_generation = int(generation)
        for name, values in fields.items():
            setattr(msg, name, conv.float32_field(values))
        msg.film_offsets = conv.uint32_field(offsets.astype(np.uint32))
        msg.film_states = conv.uint8_field(states)
        msg.solution_level = float(np.float32(solution)) if np.isfinite(solution) else solution
        return msg

    def droplets(self) -> Droplets:
        msg = Droplets()
        self.stamp(msg.header)
        msg.header.frame_id = self.frame_id()
        d = int(self.rng.integers(0, 60))
        broken = self.chance(0.5)
        length = self.length if broken else (lambda right: right)
        p = 0.5 if broken else 0.0
        msg.positions = conv.float32_field(self.floats(length(3 * d), 1.0, p))
        msg.velocities = conv.float32_field(self.floats(length(3 * d), 2.0, p))
        radii = np.abs(self.floats(length(d), 1e-3, p))
        if broken and radii.size and self.chance(0.3):
            radii[0] = -radii[0] - 1e-4
        msg.radii = conv.float32_field(radii)
        return msg

    def diagnostics(self) -> DiagnosticArray:
        msg = DiagnosticArray()
        self.stamp(msg.header)
        for _ in range(int(self.rng.integers(0, 4))):
            status = DiagnosticStatus()
            status.level = bytes([int(self.pick([0, 1, 2, 3, 255, 7]))])
            status.name = self.pick(["bubble_ros/simulator", "bubble_ros/stabilizer", self.text()])
            status.message = self.text()
            status.hardware_id = self.text()
            values = []
            for _ in range(int(self.rng.integers(0, 6))):
                number = self.pick(SPECIALS64)
                value = self.pick([repr(float(number)), f"{self.rng.normal():.6g}", self.text(),
                                   str(int(self.rng.integers(-9, 9)))])
                key = self.text() if self.chance(0.3) else f"k{self.rng.integers(20)}"
                values.append(KeyValue(key=key, value=value))
            status.values = values
            msg.status.append(status)
        return msg

    def marker_array(self) -> MarkerArray:
        """Azure Kinect body-tracking markers: ids body*100+joint, positions and stamps malformed."""
        msg = MarkerArray()
        pose = self.poses[int(self.clock_ns // self.period_ns) % len(self.poses)]
        stamp = Marker().header
        self.stamp(stamp)
        count = int(self.pick([3, 3, 3, 32, 0, 1, 5, 40]))   # mostly small: Marker() is slow to build
        body = int(self.pick([1, 2, 0, 21_474_835]))
        for k in range(count):
            m = self._marker(k)
            m.header.stamp = stamp.stamp if self.chance(0.9) else Time(sec=int(self.rng.integers(INT32_MIN, INT32_MAX)))
            m.header.frame_id = self.frame_id()
            joint = (7, 14, 0)[k] if count == 3 else k % 32   # wrists and pelvis, or a whole body
            m.id = int(body * 100 + joint if self.chance(0.8) else
                       self.pick([-1, INT32_MIN, INT32_MAX, 31, 32, 99, int(self.rng.integers(INT32_MIN, INT32_MAX))]))
            m.action = int(self.pick([Marker.ADD, Marker.ADD, Marker.ADD, Marker.DELETE, Marker.DELETEALL]))
            # optical axes: x right, y down (the bridge flips x and y back)
            x, y, z = -float(pose[joint, 0]), -float(pose[joint, 1]), float(pose[joint, 2])
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (self.f64(c, 0.05) for c in (x, y, z))
            msg.markers.append(m)
        return msg

    def _marker(self, k: int) -> Marker:
        """The k-th of a pool of Marker objects, every field the bridge reads set anew by the caller (building a
        Marker costs ~50 us; the node keeps none of them)."""
        pool = self.__dict__.setdefault("_marker_pool", [])
        while len(pool) <= k:
            pool.append(Marker())
        return pool[k]

    def raw(self) -> bytes:
        """Anything a DDS sample could carry: empty, CDR-like headers, random bytes of any length."""
        u = self.rng.random()
        if u < 0.05:
            return b""
        size = int(self.rng.integers(1, 64 if u < 0.7 else 4096))
        data = self.rng.integers(0, 256, size, dtype=np.uint8).tobytes()
        return (b"\x00\x01\x00\x00" + data) if u < 0.5 else data


# --- harness --------------------------------------------------------------------------------------

class Capture:
    """Replaces every publisher's publish: counts outgoing messages, records the non-finite fields found,
    and serialises each one as rclpy would (a field out of its type's range raises there)."""

    def __init__(self, node) -> None:
        self.sent: Counter[str] = Counter()
        self.bad: list[str] = []
        for pub in node.publishers:
            pub.publish = self._sink(pub.topic_name)

    def _sink(self, topic: str) -> Callable[[object], None]:
        from rclpy.serialization import serialize_message

        def publish(msg) -> None:
            self.sent[topic] += 1
            if not isinstance(msg, (bytes, bytearray)):
                self.bad.extend(f"{topic}: {path}" for path in nonfinite_fields(msg))
                stamp = getattr(getattr(msg, "header", None), "stamp", None)
                if stamp is not None and not (INT32_MIN <= stamp.sec <= INT32_MAX and 0 <= stamp.nanosec < 10**9):
                    self.bad.append(f"{topic}: stamp {stamp.sec} s {stamp.nanosec} ns does not fit a Time")
                serialize_message(msg)   # what publish does (rclpy wraps an int32 overflow silently)
        return publish


def rerun_nonfinite(archetype) -> list[str]:
    """Names of the float components of a Rerun archetype holding NaN/inf."""
    import pyarrow as pa

    bad = []
    for batch in archetype.as_component_batches():
        arr = batch.as_arrow_array()
        while pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type) or pa.types.is_large_list(arr.type):
            arr = arr.flatten()
        if pa.types.is_floating(arr.type):
            values = np.asarray(arr.to_numpy(zero_copy_only=False), dtype=np.float64)
            if not np.all(np.isfinite(values)):
                bad.append(str(batch.component_descriptor()))
    return bad


@contextlib.contextmanager
def built(node_class, domain: int, **params) -> Iterator[object]:
    """The node in a context of its own, on sim time (the fuzz clock), destroyed afterwards."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = None
    try:
        overrides = [Parameter("use_sim_time", value=True)] + [Parameter(k, value=v) for k, v in params.items()]
        node = node_class(context=context, parameter_overrides=overrides)
        yield node
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)


def deliver(node, fuzz: Fuzzer, stream: Iterable[tuple[str, object]]) -> Counter[str]:
    """Call the node's subscription callback of each (topic, message); fire its timers now and then.

    Returns how many messages each topic's callback took; an exception names the topic and message number."""
    from rclpy.subscription import Subscription

    def call(sub):  # rclpy passes a MessageInfo dict to a callback taking two arguments
        if getattr(sub, "_callback_type", None) is not Subscription.CallbackType.WithMessageInfo:
            return sub.callback
        sequence = iter(range(1, 1 << 62))
        return lambda msg: sub.callback(msg, {"publication_sequence_number": next(sequence),
                                              "reception_sequence_number": 0, "source_timestamp": 0,
                                              "received_timestamp": 0})

    callbacks = {sub.topic_name: call(sub) for sub in node.subscriptions}
    tick = callbacks.pop("/clock", None)
    taken: Counter[str] = Counter()
    for i, (topic, msg) in enumerate(stream):
        if tick is not None:
            tick(Clock(clock=Time(sec=fuzz.clock_ns // conv.NS_PER_S, nanosec=fuzz.clock_ns % conv.NS_PER_S)))
        try:
            callbacks[topic](msg)
            if i % TIMERS_EVERY == TIMERS_EVERY - 1:
                for timer in list(node.timers):
                    timer.callback()
        except Exception as exc:
            text = repr(msg)
            raise AssertionError(f"{node.get_name()}: message {i} on {topic} raised {exc!r}\n"
                                 f"{text[:1500]}{'...' if len(text) > 1500 else ''}") from exc
        taken[topic] += 1
    return taken


def two_phase(make: Callable[[], object], topic: str, fuzz: Fuzzer, n: int = N_PER_TOPIC):
    """n messages of one topic: the first half with sane stamps, the second with stamps of every kind."""
    fuzz.wild_stamps = False
    for i in range(n):
        if i == n // 2:
            fuzz.wild_stamps = True
        yield topic, make()


class Counting:
    """Counts calls of converters of bubble_ros.io.messages (what the nodes parse through)."""

    def __init__(self, monkeypatch, names: Iterable[str]) -> None:
        self.calls: Counter[str] = Counter()
        for name in names:
            original = getattr(conv, name)

            def counted(*args, _original=original, _name=name, **kwargs):
                self.calls[_name] += 1
                return _original(*args, **kwargs)

            monkeypatch.setattr(conv, name, counted)


def _assert_clean(name: str, capture: Capture, taken: Counter[str], topics: Iterable[str]) -> None:
    for topic in topics:
        assert taken[topic] >= N_PER_TOPIC, f"{name}: only {taken[topic]} messages on {topic} were taken"
    assert not capture.bad, f"{name} published non-finite values ({len(capture.bad)}): {capture.bad[:10]}"


# --- the converters' contract ---------------------------------------------------------------------

def test_converters_reject_what_a_node_cannot_use():
    """The receive-side converters raise (InputError/ValueError, never anything else) for what the fuzz
    found: non-finite wands, float64 values that are inf as float32, triangles out of range, arrays of the
    wrong length; and a stamp beyond int32 seconds saturates instead of wrapping into 1901."""
    from bubble_ros.input.errors import InputError

    assert conv.ns_to_stamp(2**63 - 1) == Time(sec=INT32_MAX, nanosec=10**9 - 1)
    assert conv.ns_to_stamp(-(2**63)) == Time(sec=INT32_MIN, nanosec=0)
    assert conv.stamp_to_ns(conv.ns_to_stamp(T0_NS + 5)) == T0_NS + 5
    pair = WandPair()
    pair.left.velocity.y = float("nan")
    with pytest.raises(InputError, match="left wand velocity"):
        conv.msg_to_control(pair)
    pair.left.velocity.y = 1e300                      # finite for the simulator (its range check judges it) ...
    conv.msg_to_control(pair)
    with pytest.raises(InputError, match="float32"):  # ... but inf for a float32 viewer
        conv.msg_to_wand_views(pair)
    topo = FilmTopology(topology_generation=1, vertex_count=3, triangles=conv.uint32_field(np.array([0, 1, 3])))
    mesh = FilmMesh(topology_generation=1, positions=conv.float32_field(np.zeros(9)),
                    thickness=conv.float32_field(np.ones(3)), air_flow=conv.float32_field(np.zeros(3)),
                    film_offsets=conv.uint32_field(np.array([0, 3])), film_states=b"\x00",
                    film_volumes=conv.float32_field(np.zeros(1)))
    with pytest.raises(ValueError, match="triangle index 3"):
        conv.mesh_msgs_to_view(mesh, topo)
    topo.triangles = conv.uint32_field(np.array([0, 1, 2]))
    view = conv.mesh_msgs_to_view(mesh, topo, Droplets(radii=conv.float32_field(np.ones(2))))
    assert view.triangles.shape == (1, 3) and len(view.droplet_radii) == 0   # bad droplets left out
    mesh.thickness = conv.float32_field(np.ones(2))
    with pytest.raises(ValueError, match="thickness has 2 entries"):
        conv.mesh_msgs_to_view(mesh, topo)
    skel = Skeleton(joint_names=["a"], positions=conv.float32_field(np.array([0.0, np.nan, 0.0])),
                    confidence=conv.float32_field(np.ones(1)), tracking_state=b"\x02")
    assert conv.msg_to_skeleton(skel).positions.shape == (1, 3)   # the stabilizer judges joints one by one
    with pytest.raises(InputError, match="non-finite"):
        conv.msg_to_skeleton(skel, require_finite=True)


# --- one test per node ----------------------------------------------------------------------------

def test_stabilizer_parses_10k_malformed_skeletons(ros_domain, monkeypatch):
    from bubble_ros.nodes.stabilizer import StabilizerNode

    counting = Counting(monkeypatch, ["msg_to_skeleton"])
    fuzz = Fuzzer(SEED)
    with built(StabilizerNode, ros_domain) as node:
        capture = Capture(node)
        taken = deliver(node, fuzz, two_phase(fuzz.skeleton, qos.SKELETON, fuzz))
    _assert_clean("stabilizer", capture, taken, [qos.SKELETON])
    assert counting.calls["msg_to_skeleton"] >= N_PER_TOPIC
    assert capture.sent[qos.WANDS] > 100, f"the valid skeletons among the malformed gave no wands: {capture.sent}"
    assert capture.sent[qos.DIAGNOSTICS] > 0


def test_simulator_parses_10k_malformed_wand_pairs(ros_domain, monkeypatch, tmp_path):
    """Most wand pairs are out of range or non-finite (rejected before a step, cheap); ~3% are finite, in
    range and extreme (far, fast, crossed wands) and step the film, at most 2 frames each."""
    from bubble_ros.nodes.simulator import SimulatorNode

    counting = Counting(monkeypatch, ["msg_to_control"])
    fuzz = Fuzzer(SEED + 1, period_ns=20_000_000)
    scene = light_scene("default", 300, tmp_path)
    with built(SimulatorNode, ros_domain, scene=str(scene), max_catchup_frames=2, diagnostics_every=25) as node:
        capture = Capture(node)
        taken = deliver(node, fuzz, two_phase(lambda: fuzz.wand_pair(0.03), qos.WANDS, fuzz))
        fuzzed = (f"sent {dict(capture.sent)}, driver {node.driver.counters}, malformed {node.malformed}, "
                  f"failures {node.failures}, {node.driver.simulation.snapshot().positions.shape[0]} particles")
        # The fuzz may end with no film (burst, tool dry): a visitor dipping and presenting the wands gets one.
        for wand_pair in _dip_and_present(node):
            node.on_wands(wand_pair, None)
        particles = int(node.driver.simulation.snapshot().positions.shape[0])
        films = len(node.driver.simulation.snapshot().film_states)
    _assert_clean("simulator", capture, taken, [qos.WANDS])
    assert counting.calls["msg_to_control"] >= N_PER_TOPIC, fuzzed
    assert capture.sent[qos.FILM_MESH] > 50, f"the valid wand pairs stepped too little film: {fuzzed}"
    assert capture.sent[qos.DIAGNOSTICS] > 0
    assert particles > 0 and films > 0, f"no film formed after the fuzz ({fuzzed}; then {particles} particles)"


def _dip_and_present(node, dip_frames: int = 50, present_frames: int = 200):
    """Valid wand pairs a frame apart: wands dipped below refill_z, then raised and held apart. Stamped
    from well before both the node clock and the last accepted stamp (a re-synchronisation), so the whole
    sequence stays inside the window's future margin."""
    from bubble_ros_msgs.msg import WandPair

    now_ns = node.get_clock().now().nanoseconds
    last_ns = node.driver.window.last_ns if node.driver.window.last_ns is not None else now_ns
    frame_ns = node.driver.frame_ns
    start_ns = min(now_ns, last_ns) - (dip_frames + present_frames + 25) * frame_ns
    for k in range(dip_frames + present_frames):
        msg = WandPair()
        msg.header.stamp = conv.ns_to_stamp(start_ns + k * frame_ns)
        z = 0.3 + min(max(k - dip_frames, 0) / 25.0, 1.0)  # dipped, then raised to 1.3 m at 2 m/s
        for wand, y in ((msg.left, -0.3), (msg.right, 0.3)):
            wand.pose.position.x, wand.pose.position.y, wand.pose.position.z = -0.35, y, z
            wand.pose.orientation.w = 1.0
            wand.tracked = True
        yield msg


def test_visualizer_parses_10k_malformed_messages_per_topic(ros_domain, monkeypatch, tmp_path):
    from bubble_ros.nodes.visualizer import VisualizerNode

    counting = Counting(monkeypatch, ["msg_to_skeleton", "msg_to_wand_views", "mesh_msgs_to_view",
                                      "diagnostics_values"])
    fuzz = Fuzzer(SEED + 2, period_ns=5_000_000)
    # Mostly malformed (rejected by the converters, cheap); the ~15% valid ones are logged to Rerun.
    makers = {qos.SKELETON: lambda: fuzz.skeleton(0.15), qos.WANDS: lambda: fuzz.wand_pair(0.1),
              qos.FILM_TOPOLOGY: fuzz.topology, qos.FILM_MESH: lambda: fuzz.mesh(0.2), qos.DROPLETS: fuzz.droplets,
              qos.DIAGNOSTICS: fuzz.diagnostics}
    order = np.repeat(np.arange(len(makers)), N_PER_TOPIC)
    fuzz.rng.shuffle(order)
    topics = list(makers)

    def stream():
        yield qos.FILM_TOPOLOGY, fuzz.topology()   # a topology first, so meshes get joined from the start
        for i, k in enumerate(order):
            fuzz.wild_stamps = i >= len(order) // 2
            yield topics[k], makers[topics[k]]()

    logged: list[str] = []
    # Thickness colours: the interference table costs the visualiser ~10-20 s at its first film (not parsing).
    with built(VisualizerNode, ros_domain, rrd_path=str(tmp_path / "fuzz.rrd"), colour_mode="thickness") as node:
        capture = Capture(node)
        stream_log = node.logger.stream.log

        def checked_log(entity, archetype, *args, **kwargs):
            logged.append(entity)
            capture.bad.extend(f"rerun {entity}: {c}" for c in rerun_nonfinite(archetype))
            return stream_log(entity, archetype, *args, **kwargs)

        node.logger.stream.log = checked_log
        taken = deliver(node, fuzz, stream())
    _assert_clean("visualizer", capture, taken, topics)
    for name in ("msg_to_skeleton", "msg_to_wand_views", "diagnostics_values"):
        assert counting.calls[name] >= N_PER_TOPIC, (name, counting.calls)
    assert counting.calls["mesh_msgs_to_view"] >= N_PER_TOPIC // 2, counting.calls
    entities = Counter(e.split("/")[1] if "/" in e else e for e in logged)
    skeletons = sum("/skeleton/" in e for e in logged)  # under world/camera (the skeleton is in camera coordinates)
    assert entities["film"] > 50 and entities["wands"] > 1000 and skeletons > 500, entities
    assert (tmp_path / "fuzz.rrd").stat().st_size > 10_000


def test_markers_source_parses_10k_malformed_marker_arrays(ros_domain):
    from bubble_ros.nodes.skeleton_publisher import SkeletonPublisherNode

    fuzz = Fuzzer(SEED + 3)
    topic = "/body_tracking_data"
    with built(SkeletonPublisherNode, ros_domain, source="markers", markers_topic=topic) as node:
        capture = Capture(node)
        taken = deliver(node, fuzz, two_phase(fuzz.marker_array, topic, fuzz))
        rejected = dict(node._bridge.counters)
    _assert_clean("skeleton_publisher", capture, taken, [topic])
    assert capture.sent[qos.SKELETON] > N_PER_TOPIC // 2, capture.sent
    assert all(rejected.values()), f"every kind of bad marker was met and counted: {rejected}"


def test_bag_recorder_keeps_10k_raw_messages_per_topic(ros_domain, tmp_path):
    """Raw subscriptions: any bytes (empty, random, CDR-like) are recorded as they came, none lost."""
    from bubble_ros.io.bags import BagReader
    from bubble_ros.nodes.bag_recorder import DEFAULT_TOPICS, TOPIC_QOS, BagRecorderNode, _import_type

    types = {qos.SKELETON: "bubble_ros_msgs/msg/Skeleton", qos.SKELETON_TRUTH: "bubble_ros_msgs/msg/Skeleton",
             qos.WANDS: "bubble_ros_msgs/msg/WandPair", qos.FILM_MESH: "bubble_ros_msgs/msg/FilmMesh",
             qos.FILM_TOPOLOGY: "bubble_ros_msgs/msg/FilmTopology", qos.DROPLETS: "bubble_ros_msgs/msg/Droplets",
             qos.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray", qos.SCENE: "std_msgs/msg/String",
             qos.TF_STATIC: "tf2_msgs/msg/TFMessage"}
    assert set(types) == set(DEFAULT_TOPICS)
    fuzz = Fuzzer(SEED + 4)
    bag = tmp_path / "fuzz_bag"
    sent: dict[str, list[bytes]] = {t: [] for t in types}
    with built(BagRecorderNode, ros_domain, output=str(bag), use_sim_time=False) as node:
        # publishers in the same context, so the recorder discovers the topics and subscribes raw
        helper = rclpy.create_node("fuzz_publishers", context=node.context)
        _pubs = [helper.create_publisher(_import_type(t), topic, TOPIC_QOS[topic]) for topic, t in types.items()]
        assert wait_until(lambda: (node.discover(), {s.topic_name for s in node.subscriptions} >= set(types))[1],
                          30), [s.topic_name for s in node.subscriptions]
        capture = Capture(node)
        order = np.repeat(np.arange(len(types)), N_PER_TOPIC)
        fuzz.rng.shuffle(order)
        topics = list(types)

        def stream():
            for k in order:
                data = fuzz.raw()
                sent[topics[k]].append(data)
                yield topics[k], data

        taken = deliver(node, fuzz, stream())
        helper.destroy_node()
    _assert_clean("bag_recorder", capture, taken, topics)
    got: dict[str, list[bytes]] = {t: [] for t in types}
    for m in BagReader(bag):
        got[m.topic].append(bytes(m.data))
    for topic in topics:
        assert got[topic] == sent[topic], f"{topic}: {len(got[topic])} of {len(sent[topic])} recorded as sent"


# --- transport ------------------------------------------------------------------------------------

def test_transport_fuzz_leaves_stabilizer_and_simulator_publishing(node_procs, ros_domain, tmp_path):
    """A few hundred malformed skeletons and wand pairs over DDS, then valid skeletons: both processes are
    alive and the valid input still gives wands and finite meshes. Stamps here stay near the wall clock
    (the in-process tests above cover stamps of every kind)."""
    from rclpy.executors import SingleThreadedExecutor

    from bubble_ros.input.synthetic import Gesture, SyntheticSource

    sim = node_procs("simulator", scene=str(light_scene("default", 300, tmp_path)))
    stab = node_procs("stabilizer")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = rclpy.create_node("fuzz_transport", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    wands, meshes = [], []
    node.create_subscription(WandPair, qos.WANDS, wands.append, qos.WANDS_QOS)
    node.create_subscription(FilmMesh, qos.FILM_MESH, meshes.append, qos.MESH_QOS)
    skel_pub = node.create_publisher(Skeleton, qos.SKELETON, qos.SKELETON_QOS)
    wand_pub = node.create_publisher(WandPair, qos.WANDS, qos.WANDS_QOS)

    def spin(seconds: float, predicate=lambda: False) -> bool:
        return spin_until(executor, predicate, seconds, step_s=0.01)

    try:
        assert spin(120, lambda: node.count_publishers(qos.FILM_TOPOLOGY) > 0 and skel_pub.get_subscription_count() > 0
                    and wand_pub.get_subscription_count() > 0), sim.log() + stab.log()
        fuzz = Fuzzer(SEED + 5)
        fuzz_body = 4_000_000_000
        for _ in range(300):
            fuzz.clock_ns = time.time_ns()
            skel_pub.publish(fuzz.skeleton())
            pair = fuzz.wand_pair(0.0)
            pair.body_id = fuzz_body
            wand_pub.publish(pair)
            spin(0.005)
        spin(1.0)
        assert sim.proc.poll() is None and stab.proc.poll() is None, sim.log() + stab.log()
        fuzzed_meshes, fuzzed_wands = len(meshes), len(wands)
        start_ns = time.time_ns()
        source = SyntheticSource(Gesture.STRAIGHT, seed=3, duration_s=4.0, start_ns=start_ns)
        for k, sample in enumerate(source):
            for frame in sample.noisy:
                skel_pub.publish(conv.skeleton_to_msg(frame, "camera"))
            spin(max(0.0, start_ns * 1e-9 + (k + 1) / source.rate_hz - time.time()))
        spin(20, lambda: len(meshes) >= fuzzed_meshes + 20)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert sim.proc.poll() is None and stab.proc.poll() is None, sim.log() + stab.log()
    from_stabilizer = [w for w in wands if w.body_id != fuzz_body]
    after = [w for w in wands[fuzzed_wands:] if w.body_id != fuzz_body]
    assert len(after) >= 30, f"{len(after)} wands after the fuzz\n" + stab.log()[-3000:]
    after_meshes = len(meshes) - fuzzed_meshes
    assert after_meshes >= 20, f"{after_meshes} meshes after the fuzz\n" + sim.log()[-3000:]
    bad = [p for m in meshes + from_stabilizer for p in nonfinite_fields(m)]   # during the fuzz too
    assert not bad, bad[:10]
