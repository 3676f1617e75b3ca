"""The Jazzy main() idiom shared by every node: init, spin, clean exit on SIGINT/SIGTERM; and spinning until a
condition holds, for the probes of the benchmarks and tests."""
from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from functools import partial

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node

from bubble_ros.nodes import standby
from bubble_ros.nodes.params import ParameterError
from bubble_ros.paths import data_path

LOCALHOST_PROFILE = data_path("config", "fastdds_localhost.xml")


def configure_middleware() -> None:
    """Keep DDS on this machine (loopback + shared memory) unless BUBBLE_ROS_NETWORK=1 or already set."""
    if os.environ.get("BUBBLE_ROS_NETWORK") == "1":
        return
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if LOCALHOST_PROFILE.is_file():
        os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(LOCALHOST_PROFILE))


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Build the node, spin until shutdown; a ParameterError exits with status 2 and its message."""
    node = None
    is_standby = os.environ.pop(standby.ENV, None) == "1"
    configure_middleware()
    try:
        rclpy.init(args=args)
        # bubble_installation's hot standby (`standby: true`): warm up, join DDS, wait for "start" (or end unused)
        if is_standby and not standby.wait():
            return 0
        node = factory()
        standby.leave_dds()
        finished = getattr(node, "finished", None)
        if finished is None:
            rclpy.spin(node)
        else:  # a node with a finite job (a bag, a bounded synthetic run) ends itself
            while rclpy.ok() and not finished():
                rclpy.spin_once(node, timeout_sec=0.05)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while a callback was still publishing: a clean stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def spin_until(executor_or_node: Executor | Node, predicate: Callable[[], object], timeout_s: float,
               step_s: float = 0.05) -> bool:
    """Spin once (waiting at most step_s), test predicate, until it holds or timeout_s has passed; returns its
    last value. A bare node is spun by rclpy's global executor."""
    spin_once = (partial(rclpy.spin_once, executor_or_node) if isinstance(executor_or_node, Node)
                 else executor_or_node.spin_once)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        spin_once(timeout_sec=step_s)
        if predicate():
            return True
    return bool(predicate())
