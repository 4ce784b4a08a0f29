"""Where the package's data files are, on a colcon install or in a source tree.

After ``colcon build`` (or ``pip install .``) the config files live under
``<prefix>/share/dmp_obstacle_avoidance``, found through the ament index. In a
source checkout or an editable install no ament prefix knows the package, so
the files next to the sources are used.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "dmp_obstacle_avoidance"
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # <root>/dmp_obstacle_avoidance/common/paths.py


def share_dir() -> Path:
    """The package's share directory (holding ``config/``)."""
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import (PackageNotFoundError,
                                                     get_package_share_directory)
            try:
                return Path(get_package_share_directory(PACKAGE))
            except PackageNotFoundError:
                pass
        except ImportError:
            pass
    installed = Path(sys.prefix) / "share" / PACKAGE
    if (SOURCE_ROOT / "config").is_dir():
        return SOURCE_ROOT
    if (installed / "config").is_dir():
        return installed
    return SOURCE_ROOT


def config_path(*parts: str) -> Path:
    """A file under ``config/`` of the share directory."""
    return share_dir().joinpath("config", *parts)


def data_dir() -> Path:
    """Writable folder for generated data (default demos, default model).

    ``DMP_OA_DATA`` overrides it; otherwise ``data/`` of a source checkout or
    ``~/.local/share/dmp_obstacle_avoidance`` for an installed package.
    """
    env = os.environ.get("DMP_OA_DATA")
    if env:
        return Path(env)
    if (SOURCE_ROOT / "setup.py").is_file() and os.access(SOURCE_ROOT, os.W_OK):
        return SOURCE_ROOT / "data"
    return Path.home() / ".local" / "share" / PACKAGE
