"""The module names before the folders: ``import dmp_obstacle_avoidance.controller``
gives ``dmp_obstacle_avoidance.control.controller`` (the same module object, so
classes and state are shared). Installed once by the package ``__init__``."""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types

PACKAGE = "dmp_obstacle_avoidance"

#: old module (relative to the package) -> where it lives now
MOVED = {
    "paths": "common.paths",
    "limits": "common.limits",
    "obstacles": "geometry.shapes",
    "obstacle_registry": "geometry.registry",
    "scene": "geometry.scenes",
    "features": "coupling.features",
    "model_files": "coupling.model_files",
    "controller": "control.controller",
    "coupling_learning": "learning.coupling_fit",
    "demonstrations": "learning.demonstrations",
    "demo_generator": "learning.generator",
    "default_model": "learning.default_model",
    "parameters": "ros.parameter_tables",
    "marker_conversion": "ros.conversions",
    "ros.markers": "ros.conversions",
    "rosbag_import": "tools.bag_import",
    "evaluation": "tools.evaluation",
    "cli": "tools.cli",
    "plotting": "tools.plotting",
    "ros.demo_run": "tools.system_run",
    "ros.supervisor": "tools.supervisor",
}
#: names that moved out of an old module into a higher layer: the alias of the old
#: module is then a copy of its new home's namespace plus these
EXTRA_NAMES = {
    "scene": {"unroll_scene": "coupling.unroll"},
}
# ``dmp``, ``coupling`` and ``learning`` became folders whose ``__init__`` re-exports
# the old modules' names, so they need no alias.


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str, extras: dict):
        self.target, self.extras = target, extras

    def create_module(self, spec):
        module = importlib.import_module(self.target)
        if not self.extras:
            return module
        merged = types.ModuleType(spec.name, module.__doc__)
        merged.__dict__.update({k: v for k, v in vars(module).items() if not k.startswith("__")})
        for name, home in self.extras.items():
            setattr(merged, name, getattr(importlib.import_module(f"{PACKAGE}.{home}"), name))
        return merged

    def exec_module(self, module):
        pass  # the target module is already executed


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if not fullname.startswith(PACKAGE + "."):
            return None
        old = fullname[len(PACKAGE) + 1:]
        moved = MOVED.get(old)
        if moved is None:
            return None
        return importlib.util.spec_from_loader(fullname, _AliasLoader(f"{PACKAGE}.{moved}", EXTRA_NAMES.get(old, {})))


def install():
    if not any(isinstance(finder, _AliasFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _AliasFinder())
