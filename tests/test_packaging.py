"""ROS packaging: every third-party import of bubble_ros/ is declared (package.xml rosdep key, or a pip install
the README names), no rosdep key is one that does not exist, and setup.cfg puts the executables where
`ros2 run bubble_ros <executable>` looks.
"""
from __future__ import annotations

import ast
import configparser
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "bubble_ros"

# Top-level import -> its dependency key in package.xml. ROS packages are their own key; the python3-* keys
# were looked up in ros/rosdistro rosdep/python.yaml (each has an ubuntu entry).
ROSDEP_KEYS = {
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "builtin_interfaces": "builtin_interfaces",
    "std_msgs": "std_msgs", "geometry_msgs": "geometry_msgs", "visualization_msgs": "visualization_msgs",
    "diagnostic_msgs": "diagnostic_msgs", "ament_index_python": "ament_index_python",
    "bubble_ros_msgs": "bubble_ros_msgs", "tf2_msgs": "tf2_msgs",
    "numpy": "python3-numpy", "scipy": "python3-scipy", "numba": "python3-numba", "yaml": "python3-yaml",
    "tqdm": "python3-tqdm", "matplotlib": "python3-matplotlib", "PIL": "python3-pil",
}
# No usable rosdep key: installed with pip from requirements-runtime.txt (import -> PyPI name), as README says.
PIP_RUNTIME = {"rerun": "rerun-sdk", "mcap": "mcap", "rosbags": "rosbags"}
# Benchmark-only peers, from requirements-bench.txt.
PIP_BENCH = {"warp": "warp-lang"}
TEST_KEYS = {"python3-pytest", "python3-hypothesis"}


def _third_party_imports() -> dict[str, set[str]]:
    """Top-level module -> files of bubble_ros/ importing it (absolute imports, stdlib and own package left out)."""
    found: dict[str, set[str]] = {}
    for path in sorted((REPO / PACKAGE).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            for module in modules:
                top = module.split(".")[0]
                # _typeshed: the type checker's own stubs, imported only under TYPE_CHECKING
                if top not in sys.stdlib_module_names and top not in (PACKAGE, "__future__", "_typeshed"):
                    found.setdefault(top, set()).add(str(path.relative_to(REPO)))
    return found


def _depends(*tags: str) -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {el.text.strip() for tag in tags for el in root.iter(tag)}


def _pinned(requirements: str) -> set[str]:
    names = set()
    for line in (REPO / requirements).read_text().splitlines():
        match = re.match(r"^([A-Za-z0-9_.\-]+)(\[[^\]]*\])?==", line.strip())
        if match:
            names.add(match.group(1).lower())
    return names


def _readme_section(title: str) -> str:
    text = (REPO / "README.md").read_text()
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else None]


def test_every_third_party_import_is_declared():
    known = set(ROSDEP_KEYS) | set(PIP_RUNTIME) | set(PIP_BENCH)
    unknown = {m: sorted(files) for m, files in _third_party_imports().items() if m not in known}
    assert not unknown, f"imports without a dependency (add a key to package.xml and ROSDEP_KEYS): {unknown}"


def test_package_xml_declares_exactly_the_imports_keys():
    imports = _third_party_imports()
    runtime = _depends("depend", "exec_depend")
    needed = {ROSDEP_KEYS[m] for m in imports if m in ROSDEP_KEYS}
    assert needed <= runtime, f"missing in package.xml: {sorted(needed - runtime)}"
    # Nothing else: a key no import needs is stale, and one not in the table may not exist in rosdep.
    extra = runtime - set(ROSDEP_KEYS.values())
    assert not extra, f"unchecked or stale keys (e.g. python3-rerun-sdk-pip does not exist): {sorted(extra)}"
    assert _depends("test_depend") == TEST_KEYS


def test_pip_only_dependencies_are_pinned_and_the_readme_says_how_to_install_them():
    runtime_pins, bench_pins = _pinned("requirements-runtime.txt"), _pinned("requirements-bench.txt")
    assert {name.lower() for name in PIP_RUNTIME.values()} <= runtime_pins
    assert {name.lower() for name in PIP_BENCH.values()} <= bench_pins
    colcon = _readme_section("Building with colcon")
    assert "requirements-runtime.txt" in colcon
    for name in PIP_RUNTIME.values():
        assert name in colcon, f"README's colcon section does not say where {name} comes from"


def test_setup_cfg_installs_the_executables_where_ros2_run_looks():
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(REPO / "setup.cfg")
    assert cfg.get("develop", "script_dir") == f"$base/lib/{PACKAGE}"
    assert cfg.get("install", "install_scripts") == f"$base/lib/{PACKAGE}"
    assert (REPO / "resource" / PACKAGE).exists()   # the ament index marker setup.py installs
