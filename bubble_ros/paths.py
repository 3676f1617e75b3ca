"""Where the package's data lives: the source checkout (editable install) or the installed share dir."""
from __future__ import annotations

from pathlib import Path

SOURCE_ROOT = Path(__file__).resolve().parents[1]


def data_path(*parts: str) -> Path:
    """`config/...`, `msg/...`, `bags/...` from the checkout if present, else from share/bubble_ros (colcon)."""
    local = SOURCE_ROOT.joinpath(*parts)
    if local.exists():
        return local
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return local
    try:
        return Path(get_package_share_directory("bubble_ros")).joinpath(*parts)
    except PackageNotFoundError:
        return local
