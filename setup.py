"""ament_python package of bubble_ros (also installable with pip; scripts/setup_env.sh does that)."""
from glob import glob
from os.path import isfile

from setuptools import find_packages, setup

PACKAGE = "bubble_ros"

CONSOLE_SCRIPTS = [
    "skeleton_publisher = bubble_ros.nodes.skeleton_publisher:main",
    "stabilizer = bubble_ros.nodes.stabilizer:main",
    "simulator = bubble_ros.nodes.simulator:main",
    "visualizer = bubble_ros.nodes.visualizer:main",
    "bag_recorder = bubble_ros.nodes.bag_recorder:main",
    "bag_player = bubble_ros.nodes.bag_player:main",
    "bubble_demo = bubble_ros.apps.bubble_demo:main",
    "bubble_replay = bubble_ros.apps.bubble_replay:main",
    "bubble_make_bags = bubble_ros.apps.make_bags:main",
    "bubble_render = bubble_ros.apps.render_scenes:main",
    "bubble_render_demo = bubble_ros.render.demo:main",
    "bubble_rerun_rate = bubble_ros.viz.data_rate:main",
    "bubble_render_bag = bubble_ros.viz.from_bag:main_render",
    "bubble_bag_to_rrd = bubble_ros.viz.from_bag:main_rrd",
    "bench_film = bubble_ros.apps.bench_film:main",
    "bench_input = bubble_ros.apps.bench_input:main",
    "bench_plausibility = bubble_ros.apps.bench_plausibility:main",
    "bubble_soak = bubble_ros.apps.soak:main",
    "bench_flood = bubble_ros.apps.bench_flood:main",
    "bubble_installation = bubble_ros.apps.installation:main",
    "bench_restart = bubble_ros.apps.bench_restart:main",
    "bubble_scene_survey = bubble_ros.apps.scene_survey:main",
    "bench_accuracy = bubble_ros.apps.bench_accuracy:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["tests", "tests.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/scenes", glob("config/scenes/*.yaml")),
        (f"share/{PACKAGE}/msg", glob("msg/*.msg")),
    ] + [(f"share/{PACKAGE}/{folder}", [p for p in glob(f"{folder}/*") if isfile(p)]) for folder in glob("bags/*")],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="bubble_ros engineers",
    maintainer_email="bubble-ros@example.org",
    description="Interactive giant soap bubbles: skeleton tracking -> wand stabilizer -> soap-film simulator -> Rerun.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
