"""The layout's one rule, checked on the source: imports only go down the
layers (README "Layout"), nothing imports the tools, and no module imports
itself back through others (no cycles). Function-level imports count too."""
import ast
from pathlib import Path

PACKAGE = "dmp_obstacle_avoidance"
ROOT = Path(__file__).resolve().parent.parent / PACKAGE

#: folder -> layer; a module may import its own folder and lower layers only
LAYERS = {"common": 0, "dmp": 1, "geometry": 1, "coupling": 2, "compiled": 3, "arm": 4, "perception": 5,
          "control": 6, "sim": 6, "bridge": 6, "learning": 7, "ros": 7, "closed_loop": 7, "tools": 8}
#: third-party modules the core (below sim / ros / tools) must never import
NOT_IN_CORE = ("rclpy", "pybullet", "pinocchio", "pin", "coal")
CORE = ("common", "dmp", "geometry", "coupling", "compiled", "perception", "control", "learning")
#: the arm's kinematics and collision libraries, imported in ``arm/`` only (DESIGN.md 5c)
ARM_ONLY = ("pinocchio", "pin", "coal")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path):
    """(imported module, line) for every import in the file, relative ones resolved."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # ``from pkg import name``: the submodule ``pkg.name`` if there is one, else ``pkg``
            yield tuple(f"{target}.{alias.name}" for alias in node.names) + (target,), node.lineno


def package_modules():
    return {module_name(p): p for p in ROOT.rglob("*.py") if "__pycache__" not in p.parts}


def folder_of(module: str):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def internal_edges():
    modules = package_modules()
    edges = {}
    for name, path in modules.items():
        targets = set()
        for imported, line in imports_of(path):
            candidates = imported if isinstance(imported, tuple) else (imported,)
            found = [c for c in candidates[:-1] if c in modules]  # submodules named in a from-import
            if not found:
                target = candidates[-1]
                while target and target not in modules:  # ``pkg.mod.Name`` -> ``pkg.mod``
                    target = target.rpartition(".")[0]
                found = [target] if target else []
            targets.update((t, line) for t in found if t != name and t != PACKAGE)
        edges[name] = targets
    return edges


def test_every_folder_has_a_layer():
    folders = {p.name for p in ROOT.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders == set(LAYERS), f"folders without a layer: {folders - set(LAYERS)}"


def test_imports_only_go_down():
    upward = []
    for module, targets in internal_edges().items():
        source = folder_of(module)
        if source is None:   # the package root: __init__ and the compatibility aliases
            continue
        for target, line in targets:
            dest = folder_of(target)
            if dest is None:
                upward.append(f"{module}:{line} imports the package root module {target}")
            elif dest != source and LAYERS[dest] >= LAYERS[source]:
                upward.append(f"{module}:{line} ({source}, layer {LAYERS[source]}) imports {target} "
                              f"({dest}, layer {LAYERS[dest]})")
    assert not upward, "\n".join(upward)


def test_the_package_root_imports_nothing():
    assert not internal_edges()[PACKAGE]


def test_no_import_cycles():
    edges = {m: {t for t, _ in targets} for m, targets in internal_edges().items()}
    # a package __init__ that re-exports its modules is imported *by* them only as their parent:
    # Python runs the parent first, so an edge module -> its own package's __init__ is a cycle too
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "active"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "active":
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for module in sorted(edges):
        if module not in state:
            visit(module, [])
    assert not cycles, "\n".join(cycles)


def third_party_imports(folders, libraries):
    """``module:line imports target`` for every import of one of ``libraries`` in ``folders``."""
    bad = []
    for name, path in package_modules().items():
        if folder_of(name) not in folders:
            continue
        for imported, line in imports_of(path):
            target = imported[-1] if isinstance(imported, tuple) else imported
            if target.split(".")[0] in libraries:
                bad.append(f"{name}:{line} imports {target}")
    return bad


def test_the_core_never_imports_ros_or_the_simulator():
    bad = third_party_imports(CORE, NOT_IN_CORE)
    assert not bad, "\n".join(bad)


def test_pinocchio_and_coal_live_in_arm_only():
    bad = third_party_imports(set(LAYERS) - {"arm"}, ARM_ONLY)
    assert not bad, "\n".join(bad)


def test_the_checker_sees_an_upward_import(tmp_path):
    """The walk resolves relative imports: a coupling module importing the controller is caught."""
    fake = tmp_path / PACKAGE / "coupling" / "bad.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from ..control import controller\nfrom .models import CouplingModel\n")
    global ROOT
    saved, ROOT = ROOT, tmp_path / PACKAGE
    try:
        targets = [t for imported, _ in imports_of(fake) for t in (imported if isinstance(imported, tuple) else (imported,))]
    finally:
        ROOT = saved
    assert f"{PACKAGE}.control.controller" in targets
    assert f"{PACKAGE}.coupling.models" in targets
