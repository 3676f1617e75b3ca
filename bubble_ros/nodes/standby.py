"""A hot standby (bubble_installation `standby: true`): a node process that has done its imports, warms what
every start repeats, then waits for "start" on stdin, so a restart costs only the node's construction.

Warmed here, before any topic exists (nothing is published or subscribed): numba's CPU-target set-up
(~1 s of CPU, else paid by the first cached kernel), inspect's file -> module map (~0.3 s, else paid by the
node's first rclpy log call), for the simulator its scene built and stepped on a throwaway film (every kernel
it uses loaded from the numba cache), for the visualizer its interference colours. Then the process joins
DDS through a hidden placeholder node, so at the hand-over only the node's own endpoints are discovered.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:  # rclpy is imported only once the standby joins DDS
    from rclpy.node import Node

ENV = "BUBBLE_ROS_STANDBY"
START = b"start"


def ros_params(argv: Sequence[str], node_name: str) -> dict[str, Any]:
    """The parameters `--ros-args --params-file F -p k:=v` give `node_name` (later ones win), as plain values."""
    from bubble_ros.config import flatten_mapping, read_ros_params

    params: dict[str, Any] = {}
    args = list(argv)
    for k, arg in enumerate(args[:-1]):
        value = args[k + 1]
        if arg == "--params-file":
            params.update(flatten_mapping(read_ros_params(value, node_name)))
        elif arg in ("-p", "--param") and ":=" in value:
            key, text = value.split(":=", 1)
            params[key] = yaml.safe_load(text)
    return params


def _warm_simulator(params: dict[str, Any]) -> None:
    """Build the configured scene and run core.warmup on it (every kernel of a film's life loaded); the node's
    own warm-up then finds this process warm and steps nothing."""
    from bubble_ros.core.scene import load_scene
    from bubble_ros.core.simulation import Simulation
    from bubble_ros.core.warmup import warm_up

    scene = load_scene(str(params.get("scene", "default")))
    Simulation(scene).snapshot()
    warm_up(scene)


def _warm_visualizer(params: dict[str, Any]) -> None:
    """Colour two film vertices: loads the interference table and the lookup kernel."""
    import numpy as np

    from bubble_ros.render.thinfilm import thickness_to_rgb

    thickness_to_rgb(np.array([1e-7, 5e-7]), np.array([1.0, 0.5]))


NODE_WARM_UPS: dict[str, Callable[[dict[str, Any]], None]] = {"simulator": _warm_simulator,
                                                                "visualizer": _warm_visualizer}


def prewarm(node_name: str, argv: Sequence[str]) -> None:
    """Everything a start repeats that needs no ROS context; a failing node-specific warm-up is only reported
    (the real start will meet the same problem and report it properly)."""
    if "numba" in sys.modules:
        from numba.core.registry import cpu_target

        cpu_target.target_context.refresh()
        cpu_target.typing_context.refresh()
    warm = NODE_WARM_UPS.get(node_name)
    if warm is not None:
        try:
            warm(ros_params(argv, node_name))
        except Exception as exc:  # noqa: BLE001 - a warm-up never decides whether the node starts
            print(f"standby: warm-up of {node_name} failed ({type(exc).__name__}: {exc}); starting cold later",
                  file=sys.stderr, flush=True)
    import inspect

    inspect.getmodule(sys._getframe())  # last: covers the modules the warm-ups imported


_placeholder: Node | None = None  # the hidden node that holds this standby's DDS participant until the real node exists


def join_dds() -> None:
    """Create this process's DDS participant now (a hidden node without topics or services), when rclpy is
    initialised: participant discovery is most of the ~1 s a fresh process needs before it is matched."""
    global _placeholder
    import rclpy

    if _placeholder is None and rclpy.ok():
        _placeholder = rclpy.create_node(f"_standby_{os.getpid()}", enable_rosout=False,
                                         start_parameter_services=False)


def leave_dds() -> None:
    """Drop the placeholder once the real node exists (the participant stays: the real node holds it)."""
    global _placeholder
    if _placeholder is not None:
        _placeholder.destroy_node()
        _placeholder = None


def wait(argv: Sequence[str] | None = None) -> bool:
    """Warm up and join DDS, then block until the supervisor writes "start" (True) or closes stdin / sends
    SIGINT (False)."""
    argv = list(sys.argv if argv is None else argv)
    try:
        prewarm(Path(argv[0]).name, argv[1:])
        join_dds()
        print(f"standby ready (pid {os.getpid()}): waiting for start", file=sys.stderr, flush=True)
        line = sys.stdin.buffer.readline()
    except KeyboardInterrupt:
        return False
    return line.strip() == START
