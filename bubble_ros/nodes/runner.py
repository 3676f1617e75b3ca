"""The Jazzy main() idiom shared by every node: init, spin, clean exit on SIGINT/SIGTERM."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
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
    # bubble_installation's hot standby (`standby: true`): warm up, wait for "start" (or end unused)
    if os.environ.pop(standby.ENV, None) == "1" and not standby.wait():
        return 0
    configure_middleware()
    try:
        rclpy.init(args=args)
        node = factory()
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
