"""Every parameter of every node describes itself, and a set is either applied or refused with a reason.

Each node is built in-process in a ROS context of its own and probed through its parameter services
(rcl_interfaces/srv/DescribeParameters, SetParameters, GetParameters) from a second node, as
`ros2 param describe/set` would: non-empty descriptions, a range on every number, read-only parameters
refused, runtime ones refused out of range and applied (the node's config changes) in range.
"""
from __future__ import annotations

import array
import contextlib
import dataclasses
import importlib
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from bubble_ros.input.bodies import BodySelectorConfig  # noqa: E402
from bubble_ros.input.param_docs import FIELD_DOCS  # noqa: E402
from bubble_ros.input.stabilizer import StabilizerConfig  # noqa: E402
from bubble_ros.nodes.params import USE_SIM_TIME, Param, ParameterError, config_params  # noqa: E402

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
NUMERIC = (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER)
# module, class, overrides (a callable of tmp_path) of each node executable
NODES: dict[str, tuple[str, str, Any]] = {
    "skeleton_publisher": ("skeleton_publisher", "SkeletonPublisherNode", lambda tmp: {}),
    "stabilizer": ("stabilizer", "StabilizerNode", lambda tmp: {}),
    "simulator": ("simulator", "SimulatorNode", lambda tmp: {}),
    "visualizer": ("visualizer", "VisualizerNode", lambda tmp: {"rrd_path": str(tmp / "params.rrd")}),
    "bag_recorder": ("bag_recorder", "BagRecorderNode", lambda tmp: {"output": str(tmp / "bag")}),
    "bag_player": ("bag_player", "BagPlayerNode", lambda tmp: {"bag": str(REPO / "bags" / "straight"),
                                                               "wait_for_subscribers_s": 60.0}),
}


class ParamProbe:
    """A second node calling the target node's parameter services; the executor serves both."""

    def __init__(self, target) -> None:
        self.node = rclpy.create_node("param_probe", context=target.context)
        self.client = AsyncParameterClient(self.node, target.get_name())
        self.executor = SingleThreadedExecutor(context=target.context)
        self.executor.add_node(self.node)
        self.executor.add_node(target)
        assert self.client.wait_for_services(timeout_sec=30.0), "parameter services not found"

    def _call(self, future):
        self.executor.spin_until_future_complete(future, timeout_sec=30.0)
        assert future.done(), "parameter service call timed out"
        return future.result()

    def names(self) -> list[str]:
        return list(self._call(self.client.list_parameters()).result.names)

    def describe(self, names: list[str]) -> dict[str, Any]:
        return dict(zip(names, self._call(self.client.describe_parameters(names)).descriptors, strict=True))

    def set(self, *params: Parameter) -> list:
        return list(self._call(self.client.set_parameters(list(params))).results)

    def get(self, name: str) -> Any:
        (value,) = self._call(self.client.get_parameters([name])).values
        return parameter_value_to_python(value)

    def destroy(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@contextlib.contextmanager
def node_and_probe(name: str, domain: int, tmp_path: Path, **extra) -> Iterator[tuple[Any, ParamProbe, tuple]]:
    """The node (and its module's PARAMS) in a context of its own, with a probe; destroyed afterwards."""
    module_name, class_name, overrides = NODES[name]
    module = importlib.import_module(f"bubble_ros.nodes.{module_name}")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = probe = None
    try:
        params = {**overrides(tmp_path), **extra}
        node = getattr(module, class_name)(context=context,
                                            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        probe = ParamProbe(node)
        yield node, probe, module.PARAMS
    finally:
        if probe is not None:
            probe.destroy()
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)


def _another_value(p: Param, current: Any) -> Any:
    """A valid value of `p` different from `current`."""
    if isinstance(p.default, bool):
        return not current
    if p.choices is not None:
        return next(c for c in p.choices if c != current)
    if isinstance(p.default, str):
        return current + "_changed"
    middle = (p.low + p.high) / 2
    if isinstance(p.default, int):
        middle = int(middle)
    return middle if middle != current else type(p.default)(p.low)


def _wrong_type(p: Param) -> Any:
    return 1.5 if isinstance(p.default, str) else "not a value"


@pytest.mark.parametrize("name", sorted(NODES))
def test_every_parameter_describes_itself_and_a_set_is_applied_or_refused(name, ros_domain, tmp_path):
    with node_and_probe(name, ros_domain, tmp_path) as (node, probe, node_params):
        names = probe.names()
        described = probe.describe(names)
        assert set(described) == set(names) and len(names) > len(node_params)

        for pname, d in described.items():
            assert d.description.strip(), f"{name}: parameter {pname} has no description"
            if d.type == ParameterType.PARAMETER_DOUBLE:
                assert len(d.floating_point_range) == 1, f"{name}: number {pname} has no range"
                r = d.floating_point_range[0]
                assert math.isfinite(r.from_value) and math.isfinite(r.to_value) and r.from_value <= r.to_value
            elif d.type == ParameterType.PARAMETER_INTEGER:
                assert len(d.integer_range) == 1, f"{name}: integer {pname} has no range"

        runtime = {p.name: p for p in node_params if p.runtime}
        writable = {n for n, d in described.items() if not d.read_only}
        unapplied = writable - set(runtime) - {USE_SIM_TIME}
        assert writable == set(runtime) | {USE_SIM_TIME}, f"{name}: writable but not applied: {unapplied}"

        # Read-only: refused with a reason even when the value is the current (valid) one, and unchanged.
        read_only = sorted(n for n in names if n not in writable)
        assert read_only, f"{name}: no read-only parameter?"
        before = {n: probe.get(n) for n in read_only}
        results = probe.set(*[Parameter(n, value=before[n]) for n in read_only])
        for pname, result in zip(read_only, results, strict=True):
            assert not result.successful and "read-only" in result.reason, (pname, result)
        assert {n: probe.get(n) for n in read_only} == before

        for p in runtime.values():
            current = node.config[p.name]
            bad = [_wrong_type(p)]
            if isinstance(p.default, float):
                bad += [p.high + (p.high - p.low) + 1.0, p.low - 1.0, math.nan, math.inf]
            elif isinstance(p.default, int) and not isinstance(p.default, bool):
                bad += [p.high + 1, p.low - 1]
            if p.choices is not None:
                bad.append("not_a_choice")
            for value in bad:
                (result,) = probe.set(Parameter(p.name, value=value))
                assert not result.successful and result.reason, f"{name}: {p.name} = {value!r} accepted"
                assert node.config[p.name] == current, f"{name}: refused {p.name} = {value!r} changed the config"
            value = _another_value(p, current)
            (result,) = probe.set(Parameter(p.name, value=value))
            assert result.successful, (p.name, value, result.reason)
            assert node.config[p.name] == value, f"{name}: {p.name} set to {value!r} but the node uses {current!r}"
            assert probe.get(p.name) == value


def test_the_stabilizer_has_runtime_parameters_and_applies_use_sim_time(ros_domain, tmp_path):
    """The runtime path above is exercised (not vacuous), and use_sim_time is applied by rclpy's TimeSource."""
    with node_and_probe("stabilizer", ros_domain, tmp_path) as (node, probe, node_params):
        assert {"hold_after_s", "input_timeout_s", "no_visitor_s"} <= {p.name for p in node_params if p.runtime}
        assert not node.get_clock().ros_time_is_active
        (result,) = probe.set(Parameter(USE_SIM_TIME, value=True))
        assert result.successful and node.get_clock().ros_time_is_active


@pytest.mark.parametrize("override, words", [
    ({"one_euro.beta": -1.0}, ["one_euro.beta", "[0.0, 1000.0]"]),
    ({"gate.max_rejected": 5000}, ["gate.max_rejected", "[0, 1000]"]),
    ({"method": "kalman"}, ["method", "one_euro"]),
    ({"camera_translation_m": [0.0, math.nan, 1.0]}, ["camera_translation_m", "finite"]),
    ({"volume_min_m": [5.0, 0.0, 0.0]}, ["volume_min_m"]),          # the config's own cross-field check
])
def test_a_wrong_config_parameter_stops_the_stabilizer_with_its_name(override, words, ros_domain):
    from bubble_ros.nodes.stabilizer import StabilizerNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        with pytest.raises(ParameterError) as info:
            StabilizerNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in override.items()])
        for word in words:
            assert word in str(info.value), str(info.value)
    finally:
        rclpy.shutdown(context=context)


def _doc_targets() -> list[tuple[type, str, Any]]:
    return [(t, f, d) for t, docs in FIELD_DOCS.items() for f, d in docs.items()]


def test_field_docs_cover_every_config_field_and_nothing_else():
    params = config_params(StabilizerConfig(), FIELD_DOCS) + config_params(BodySelectorConfig(), FIELD_DOCS, "bodies.")
    assert len(params) == len({p.name for p in params}) >= 48
    for config_type, docs in FIELD_DOCS.items():
        fields = {f.name for f in dataclasses.fields(config_type) if not dataclasses.is_dataclass(
            getattr(config_type(), f.name))}
        assert set(docs) == fields, f"{config_type.__name__}: stale {set(docs) - fields}, missing {fields - set(docs)}"


@pytest.mark.parametrize("config_type, field, doc", _doc_targets(), ids=lambda x: getattr(x, "__name__", str(x)))
def test_field_doc_ranges_lie_inside_what_the_config_accepts(config_type, field, doc):
    default = getattr(config_type(), field)
    numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
    assert numeric == (doc.low is not None and doc.high is not None), f"{field}: a number needs a range (only)"
    if not numeric:
        return
    assert doc.low <= default <= doc.high
    kind = type(default)
    for edge in (doc.low, doc.high):
        config_type(**{field: kind(edge)})   # raises InputError if the descriptor allowed more than the config


def test_a_number_parameter_needs_both_bounds_and_a_description():
    with pytest.raises(ValueError, match="low and high"):
        Param("x", 1.0, "A number.", low=0.0)
    with pytest.raises(ValueError, match="description"):
        Param("x", "a", "")


def test_param_check_takes_ros_double_arrays_and_refuses_non_finite():
    p = Param("v", [0.0, 0.0, 0.0], "A vector.")
    assert p.check(array.array("d", [1.0, 2.0, 3.0])) == [1.0, 2.0, 3.0]
    assert p.check([1, 2, 3]) == [1.0, 2.0, 3.0]
    with pytest.raises(ParameterError, match="finite"):
        p.check([1.0, math.inf, 0.0])
    with pytest.raises(ParameterError, match="not a float"):
        p.check(["a", 1.0, 2.0])
    with pytest.raises(ParameterError, match="finite"):
        Param("x", 1.0, "A number.", low=0.0, high=2.0).check(math.nan)

