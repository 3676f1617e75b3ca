"""bubble_demo: the four nodes in one process and one executor, on the embedded default scene, for a bounded time."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from bubble_ros.nodes.params import ParameterError
from bubble_ros.nodes.runner import configure_middleware


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scene", default="default", help="scene name or YAML path (default: default)")
    parser.add_argument("--gesture", default=None, help="synthetic gesture (default: the scene's input gesture)")
    parser.add_argument("--seed", type=int, default=None, help="noise seed (default: the scene's)")
    parser.add_argument("--duration", type=float, default=0.0, help="seconds of input (0 = the gesture's length)")
    parser.add_argument("--speed", type=float, default=1.0, help="input speed factor (1 = real time)")
    parser.add_argument("--rrd", default="out/demo.rrd", help="Rerun recording to write (default: out/demo.rrd)")
    parser.add_argument("--spawn", action="store_true", help="also open a Rerun viewer")
    parser.add_argument("--threads", type=int, default=None,
                        help="simulator numba threads (default: config/simulator.yaml's)")
    return parser.parse_args(argv)


def stepping_summary(simulated_s: float, busy_s: float, skipped_frames: int) -> str:
    """How fast the simulator stepped: simulated seconds per wall second spent stepping (> 1: faster than the
    visitor's hand), and the frames the driver jumped over where the wand stream had a gap longer than its
    catch-up (e.g. while the graph started)."""
    factor = f"{simulated_s / busy_s:.2f}× real time" if busy_s > 0.0 else "no stepping"
    return f"stepped {simulated_s:.2f} simulated s in {busy_s:.2f} s of stepping ({factor}), " \
           f"{skipped_frames} frames jumped over in gaps of the wand stream"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from bubble_ros.core.errors import FilmError
    from bubble_ros.core.scene import InputSource, load_scene
    from bubble_ros.nodes.simulator import SimulatorNode
    from bubble_ros.nodes.skeleton_publisher import SkeletonPublisherNode
    from bubble_ros.nodes.stabilizer import StabilizerNode
    from bubble_ros.nodes.visualizer import VisualizerNode

    try:
        scene = load_scene(args.scene)
    except FilmError as exc:
        print(f"error: {exc}")
        return 2
    if args.gesture is None:
        args.gesture = "straight" if scene.input.source is InputSource.BAG else scene.input.source.value
    if args.seed is None:
        args.seed = scene.input.seed
    rrd = Path(args.rrd)
    rrd.parent.mkdir(parents=True, exist_ok=True)
    if rrd.exists():
        rrd.unlink()
    configure_middleware()
    rclpy.init()
    nodes: list[Node] = []
    graph: tuple[SkeletonPublisherNode, StabilizerNode, SimulatorNode, VisualizerNode] | None = None
    started = time.monotonic()
    try:
        def p(**kw):
            return [Parameter(k, value=v) for k, v in kw.items()]
        skeleton = SkeletonPublisherNode(parameter_overrides=p(source="synthetic", gesture=args.gesture,
                                                               seed=args.seed, duration_s=args.duration,
                                                               speed=args.speed))
        stabilizer = StabilizerNode()
        simulator = SimulatorNode(parameter_overrides=p(scene=args.scene) if args.threads is None
                                  else p(scene=args.scene, threads=args.threads))
        visualizer = VisualizerNode(parameter_overrides=p(
            output="save_and_connect" if args.spawn else "save", rrd_path=str(rrd), film_interval_s=0.04))
        graph = (skeleton, stabilizer, simulator, visualizer)
        nodes = list(graph)
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        done_at = None
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if skeleton.finished() and done_at is None:
                done_at = time.monotonic()
            if done_at is not None and time.monotonic() - done_at > 1.0:  # let the last meshes through
                break
    except ParameterError as exc:
        print(f"error: {exc}")
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        summary = None
        if graph is not None:
            skel_node, stab_node, sim, vis_node = graph
            snap = sim.driver.simulation.snapshot()
            summary = (f"bubble_demo: scene '{sim.scene_name}', gesture '{args.gesture}': "
                       f"{skel_node.published} skeletons -> {stab_node.published} wand poses -> "
                       f"{sim.driver.counters.frames} film frames ({sim.driver.simulation.time:.2f} simulated s, "
                       f"{snap.positions.shape[0]} particles, {len(snap.film_states)} film(s), "
                       f"solution {snap.solution_level:.2f}) -> {vis_node.meshes} meshes in Rerun; "
                       f"wall {time.monotonic() - started:.1f} s")
            counters = sim.driver.counters
            stepping = stepping_summary(counters.frames * sim.driver.simulation.scene.frame_dt, sim.busy_s,
                                        counters.skipped_frames)
            summary += f"\nbubble_demo: simulator {stepping}"
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        if summary:
            print(summary)
            print(f"bubble_demo: recording written to {rrd.resolve()} ({rrd.stat().st_size / 1e6:.1f} MB); "
                  f"open it with: .venv/bin/rerun {rrd}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
