"""Droplets joined with the film mesh of the same header stamp, whichever of the two arrives first, and
topologies kept by generation for the meshes still to come (the visualizer node and bag conversion share both).

The simulator publishes a frame's mesh and droplets on two topics, so a reader may get them in either order;
pairing by arrival would draw a mesh with the previous frame's droplets. Plain Python (no rclpy).
"""
from __future__ import annotations

from collections import OrderedDict, deque
from typing import Generic, TypeVar

T = TypeVar("T")

KEEP = 8   # droplet messages waiting for their mesh, and mesh stamps drawn still open to late droplets


class StampPairing(Generic[T]):
    """Droplets waiting by stamp for their mesh (`offer`), taken when the mesh is drawn (`take`); droplets
    arriving after their mesh are matched to it (`offer` returns True: draw them at that stamp).

    Counters: `matched` (waited for the mesh), `late` (came after it), `unmatched` (dropped unpaired: pushed
    out by newer droplets, or for a mesh that was never drawn), `duplicate` (a second message of one stamp).
    """

    def __init__(self, keep: int = KEEP) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.keep = keep
        self._waiting: OrderedDict[int, T] = OrderedDict()   # by stamp, oldest first
        self._drawn: deque[int] = deque(maxlen=keep)         # meshes drawn without droplets (yet)
        self.counters: dict[str, int] = {"matched": 0, "late": 0, "unmatched": 0, "duplicate": 0}

    def offer(self, stamp_ns: int, droplets: T) -> bool:
        """A droplet message: True when its mesh is already drawn (draw these now at stamp_ns), else kept."""
        stamp_ns = int(stamp_ns)
        if stamp_ns in self._drawn:
            self._drawn.remove(stamp_ns)
            self.counters["late"] += 1
            return True
        if stamp_ns in self._waiting:
            self.counters["duplicate"] += 1
            del self._waiting[stamp_ns]
        self._waiting[stamp_ns] = droplets
        while len(self._waiting) > self.keep:
            self._waiting.popitem(last=False)
            self.counters["unmatched"] += 1
        return False

    def take(self, stamp_ns: int) -> T | None:
        """The mesh of stamp_ns is drawn: its droplets if they came (older waiting ones can no longer pair
        with a mesh drawn after this one: dropped, counted), else None (later ones are then matched)."""
        stamp_ns = int(stamp_ns)
        droplets = self._waiting.pop(stamp_ns, None)
        for older in [s for s in self._waiting if s < stamp_ns]:
            del self._waiting[older]
            self.counters["unmatched"] += 1
        if droplets is not None:
            self.counters["matched"] += 1
        elif stamp_ns not in self._drawn:
            self._drawn.append(stamp_ns)
        return droplets


class Generations(Generic[T]):
    """The newest `keep` topologies by generation: a repeat replaces its generation's entry and becomes the
    newest; a stale one (another graph, a late duplicate) never evicts the current, only the oldest."""

    def __init__(self, keep: int) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.keep = keep
        self._items: OrderedDict[int, T] = OrderedDict()  # by arrival, oldest first

    def __len__(self) -> int:
        return len(self._items)

    def put(self, generation: int, item: T) -> None:
        self._items.pop(int(generation), None)
        self._items[int(generation)] = item
        while len(self._items) > self.keep:
            self._items.popitem(last=False)

    def get(self, generation: int) -> T | None:
        return self._items.get(int(generation))

    def newest(self) -> T | None:
        """The one that arrived last (None before the first)."""
        return next(reversed(self._items.values()), None)
