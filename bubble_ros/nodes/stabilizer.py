"""stabilizer node: skeletons of the visitors in, the driving visitor's two wand poses out."""
from __future__ import annotations

from rclpy.node import Node

from bubble_ros.input.bodies import BodySelector, BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.stabilizer import StabilizerConfig, WandStabilizer
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.params import Param, declare, declare_config
from bubble_ros.nodes.runner import run_node
from bubble_ros_msgs.msg import Skeleton, WandPair
from diagnostic_msgs.msg import DiagnosticArray

PARAMS = (
    Param("frame_id", "world", "Frame of the published wands."),
    Param("hold_after_s", 1.0, "With no skeleton for this long, publish held wands so the film keeps living.",
          low=0.1, high=60.0),
    Param("hold_rate_hz", 30.0, "Rate of the held-wand messages while nobody is tracked.", low=1.0, high=240.0),
    Param("diagnostics_period_s", 1.0, "Period of the counters on /diagnostics.", low=0.1, high=60.0),
)


class StabilizerNode(Node):
    """Selects the driving body, stabilises its wrists into wands (paper sec. 4) and publishes them."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("stabilizer", **node_kwargs)
        self.config = declare(self, PARAMS)
        config = declare_config(self, StabilizerConfig, (InputError,))
        self.stabilizer = WandStabilizer(config)
        _warm_up(config)
        self.selector = BodySelector(declare_config(self, BodySelectorConfig, (InputError,), prefix="bodies."))
        self.malformed = 0
        self.published = 0
        self._last_input_ns: int | None = None      # stamp of the newest skeleton
        self._last_input_clock_ns: int | None = None  # node clock when it arrived
        self.pub = self.create_publisher(WandPair, qos.WANDS, qos.WANDS_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.create_subscription(Skeleton, qos.SKELETON, self.on_skeleton, qos.SKELETON_QOS)
        self.create_timer(1.0 / self.config["hold_rate_hz"], self.on_hold_tick)
        self.create_timer(self.config["diagnostics_period_s"], self.on_diagnostics)

    def on_skeleton(self, msg: Skeleton) -> None:
        try:
            frame = conv.msg_to_skeleton(msg)
        except InputError as exc:
            self.malformed += 1
            self.get_logger().warning(f"skeleton rejected: {exc}", throttle_duration_sec=5.0)
            return
        self._last_input_clock_ns = self.get_clock().now().nanoseconds
        if not self.selector.offer(frame):
            return
        self._last_input_ns = frame.stamp_ns
        estimate = self.stabilizer.update(frame)
        if estimate is not None:
            self._publish(estimate)

    def on_hold_tick(self) -> None:
        """Nobody tracked for a while: hold the wands, stamped on from the last input."""
        if self._last_input_clock_ns is None or self._last_input_ns is None:
            return
        silent_ns = self.get_clock().now().nanoseconds - self._last_input_clock_ns
        if silent_ns < self.config["hold_after_s"] * 1e9:
            return
        # One hold period per tick past the last input: never far ahead of frames still queued.
        self._last_input_ns += int(1e9 / self.config["hold_rate_hz"])
        estimate = self.stabilizer.hold(self._last_input_ns)
        if estimate is not None:
            self._publish(estimate)

    def _publish(self, estimate) -> None:
        self.pub.publish(conv.wands_to_msg(estimate, self.config["frame_id"]))
        self.published += 1

    def on_diagnostics(self) -> None:
        values: dict[str, float | int | str] = {f"rejected_{k}": v for k, v in self.stabilizer.counters.items()}
        values.update(malformed=self.malformed, published=self.published,
                      driving_body=self.selector.active_body if self.selector.active_body is not None else -1,
                      method=self.stabilizer.config.method.value)
        stamp = self._last_input_ns if self._last_input_ns is not None else self.get_clock().now().nanoseconds
        self.diag_pub.publish(conv.diagnostics_msg(stamp, "bubble_ros/stabilizer", values))


def _warm_up(config: StabilizerConfig) -> None:
    """Run the filter kernels once on a throwaway stabilizer, so their JIT load does not stall the first
    real skeletons (best effort would drop them)."""
    import numpy as np

    from bubble_ros.input.skeleton import JOINT_NAMES, make_frame

    scratch = WandStabilizer(config)
    positions = np.tile(np.array([0.0, 0.0, 2.5], np.float32), (len(JOINT_NAMES), 1))
    for k in range(3):
        scratch.update(make_frame(1 + k * 33_000_000, 0, positions))


def main(args: list[str] | None = None) -> int:
    return run_node(StabilizerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
