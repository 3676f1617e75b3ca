"""stabilizer node: skeletons of the visitors in, the driving visitor's two wand poses out."""
from __future__ import annotations

from bubble_ros_msgs.msg import Skeleton, WandPair
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from bubble_ros.input.bodies import BodySelectorConfig
from bubble_ros.input.errors import InputError
from bubble_ros.input.pipeline import HandInput, HoldConfig
from bubble_ros.input.stabilizer import StabilizerConfig, WandEstimate
from bubble_ros.io import messages as conv
from bubble_ros.nodes import qos
from bubble_ros.nodes.health import CounterDelta, Health, describe_counts
from bubble_ros.nodes.params import Param, declare, declare_config
from bubble_ros.nodes.rates import NS_PER_S, RateLimiter
from bubble_ros.nodes.runner import run_node
from bubble_ros.nodes.tf_static import CameraTfBroadcaster
from bubble_ros.nodes.throttle import ThrottledLog

PARAMS = (
    Param("frame_id", "world", "Frame of the published wands.", runtime=True),
    Param("hold_after_s", 1.0, "With no skeleton for this long, publish held wands so the film keeps living.",
          low=0.1, high=60.0, runtime=True),
    Param("hold_rate_hz", 30.0, "Rate of the held-wand messages while nobody is tracked.", low=1.0, high=240.0),
    Param("diagnostics_period_s", 1.0, "Period of the counters on /diagnostics.", low=0.1, high=60.0),
    Param("max_rate_hz", 60.0, "Most WandPair messages per second whatever the skeleton rate (every skeleton is "
          "filtered; in between the newest estimate wins).", low=1.0, high=240.0),
    Param("input_timeout_s", 10.0, "No skeleton message at all for this long: diagnostics ERROR.", low=0.1,
          high=86400.0, runtime=True),
    Param("no_visitor_s", 60.0, "Skeletons but no tracked visitor for this long: diagnostics WARN.", low=0.1,
          high=86400.0, runtime=True),
)
# Counters that describe normal tracking (not a rejected input): shown in the values, never a warning.
_INFO_COUNTERS = frozenset({"inferred", "not_tracked", "body_switch", "gap_reset", "speed_clamped", "accel_clamped",
                            "gate_fused", "gate_reacquired"})
_RESYNC = "stamp_resync"  # accepted, but a technician should know the camera clock jumped


class StabilizerNode(Node):
    """Selects the driving body, stabilises its wrists into wands (paper sec. 4) and publishes them: a thin
    wrapper over input.pipeline.HandInput (its subscription calls `offer`, its hold timer `tick`)."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("stabilizer", **node_kwargs)
        self.config = declare(self, PARAMS)
        config = declare_config(self, StabilizerConfig, (InputError,))
        bodies = declare_config(self, BodySelectorConfig, (InputError,), prefix="bodies.")
        self.hands = HandInput(config, bodies, self._hold_config())
        self.hands.warm_up()
        self.camera_tf = CameraTfBroadcaster(self, config, self.config["frame_id"])  # world→camera, latched
        self.malformed = 0
        self._rejected_log = ThrottledLog(self.get_logger())  # cheap under a flood of bad input
        self.published = 0
        self.skeletons = 0
        self.limiter: RateLimiter = RateLimiter(self.config["max_rate_hz"])
        self.health = Health("bubble_ros/stabilizer")
        self._rejections = CounterDelta()
        self._started_clock_ns = self.get_clock().now().nanoseconds
        self._last_visitor_clock_ns: int | None = None  # node clock of the last estimate with a tracked wand
        self._last_input_clock_ns: int | None = None  # node clock when the newest skeleton arrived
        self.pub = self.create_publisher(WandPair, qos.WANDS, qos.WANDS_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.create_subscription(Skeleton, qos.SKELETON, self.on_skeleton, qos.SKELETON_QOS)
        self.create_timer(self.hands.hold.period_s, self.on_hold_tick)
        self.create_timer(self.config["diagnostics_period_s"], self.on_diagnostics)
        # Publishes a pending (rate-limited) estimate one period after the last publish; idle otherwise.
        self._rate_timer = self.create_timer(1.0 / self.config["max_rate_hz"], self.on_rate_tick)
        self._rate_timer.cancel()

    def on_skeleton(self, msg: Skeleton) -> None:
        try:
            frame = conv.msg_to_skeleton(msg)
        except InputError as exc:
            self.malformed += 1
            self._rejected_log.warning(f"skeleton rejected: {exc}")
            return
        now_ns = self.get_clock().now().nanoseconds
        self._last_input_clock_ns = now_ns
        self.skeletons += 1
        self.camera_tf.check(msg.header.frame_id)  # another frame than /tf_static places: said once
        estimate = self.hands.offer(frame, now_ns)
        if estimate is not None:
            self._publish(estimate)

    def on_hold_tick(self) -> None:
        """Nobody tracked for a while: hold the wands (HandInput.tick; hold_after_s may change at run time)."""
        if self.hands.hold.hold_after_s != self.config["hold_after_s"]:
            self.hands.hold = self._hold_config()
        estimate = self.hands.tick(self.get_clock().now().nanoseconds)
        if estimate is not None:
            self._publish(estimate)

    def _hold_config(self) -> HoldConfig:
        return HoldConfig(self.config["hold_after_s"], self.config["hold_rate_hz"])

    def _publish(self, estimate: WandEstimate) -> None:
        """Offer an estimate to the rate limiter: sent now, or kept pending for on_rate_tick (newest wins)."""
        now_ns = self.get_clock().now().nanoseconds
        if estimate.left.tracked or estimate.right.tracked:
            self._last_visitor_clock_ns = now_ns
        ready = self.limiter.offer(estimate, estimate.stamp_ns, now_ns)
        if ready is not None:
            self._send(ready)
        elif self._rate_timer.is_canceled():
            self._rate_timer.reset()

    def on_rate_tick(self) -> None:
        ready = self.limiter.due(self.get_clock().now().nanoseconds)
        if ready is not None:
            self._send(ready)
        elif not self.limiter.pending:
            self._rate_timer.cancel()

    def _send(self, estimate: WandEstimate) -> None:
        self.pub.publish(conv.wands_to_msg(estimate, self.config["frame_id"]))
        self.published += 1
        self._rate_timer.reset()  # the next pending one goes exactly one period after this

    def on_diagnostics(self) -> None:
        """Counters and the health of the last period (no input: ERROR; no visitor, rejections: WARN)."""
        now_ns = self.get_clock().now().nanoseconds
        stabilizer, active = self.hands.stabilizer, self.hands.selector.active_body
        values: dict[str, float | int | str] = {f"rejected_{k}": v for k, v in stabilizer.counters.items()}
        values.update(malformed=self.malformed, published=self.published,
                      driving_body=active if active is not None else -1,
                      method=stabilizer.config.method.value, skeletons=self.skeletons,
                      coalesced=self.limiter.coalesced, max_rate_hz=float(self.config["max_rate_hz"]),
                      wand_subscribers=self.pub.get_subscription_count())  # matched: who gets the wands
        self._assess(now_ns)
        self.diag_pub.publish(self.health.report(now_ns, values, ok_text="tracking"))

    def _assess(self, now_ns: int) -> None:
        period_s = self.config["diagnostics_period_s"]
        since = self._started_clock_ns if self._last_input_clock_ns is None else self._last_input_clock_ns
        silent_s = (now_ns - since) / NS_PER_S
        if silent_s >= self.config["input_timeout_s"]:
            sources = self.count_publishers(qos.SKELETON)
            hint = "" if sources else ": is the camera node / skeleton_publisher running?"
            self.health.error(
                f"no skeleton input for {silent_s:.0f} s ({sources} publisher(s) on {qos.SKELETON}{hint})")
        else:
            seen = self._started_clock_ns if self._last_visitor_clock_ns is None else self._last_visitor_clock_ns
            lonely_s = (now_ns - seen) / NS_PER_S
            if lonely_s >= self.config["no_visitor_s"]:
                self.health.warn(f"no visitor tracked for {lonely_s:.0f} s (skeletons arrive, but no tracked wrist "
                                 "in the installation volume)")
        events = {k: v for k, v in self.hands.stabilizer.counters.items() if k not in _INFO_COUNTERS}
        events["malformed"] = self.malformed
        grown = self._rejections.since_last(events)
        resyncs = grown.pop(_RESYNC, 0)
        if grown:
            self.health.warn(f"rejected {sum(grown.values())} input(s) in the last {period_s:g} s: "
                             f"{describe_counts(grown)}")
        if resyncs:
            self.health.warn(f"skeleton stamps jumped back {resyncs} time(s): filters re-synchronised")


def main(args: list[str] | None = None) -> int:
    return run_node(StabilizerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
