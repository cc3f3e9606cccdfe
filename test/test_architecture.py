"""The layers of docs/ARCHITECTURE.md, enforced by reading every import of the three packages.

Every ``import`` and ``from ... import`` counts, at module level and inside functions alike (an
import inside a function is still a dependency). A module may import modules of its own layer and
of the layers below it; no two modules may import each other, directly or through others; ROS 2
(rclpy and the message packages) is imported only by the ROS adapters.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ride_sim", "ride_road", "ride_controller")

#: lowest first
LAYERS = ("core", "libraries", "ros adapters", "application", "cli")

#: the folder (a package of the tree) that holds each layer; a module's layer is its folder's
LAYER_OF_FOLDER = {
    "ride_sim/core": "core",
    "ride_sim/wire": "libraries",
    "ride_sim/bagio": "libraries",
    "ride_sim/analysis": "libraries",
    "ride_road": "libraries",
    "ride_controller": "libraries",
    "ride_sim/ros": "ros adapters",
    "ride_sim/app": "application",
    "ride_sim/sweep": "application",
    "ride_sim/cli": "cli",
}
#: the ROS nodes of the road and controller packages live beside their libraries (the package
#: promise: ``ride_road/node.py``, ``ride_controller/node.py``) and are ROS adapters
NODE_MODULES = {"ride_road.node", "ride_controller.node"}
#: the only module directly in ride_sim/: the package's version
ROOT_MODULES = {"ride_sim"}

#: top-level names of ROS 2 itself (rclpy, the message and middleware packages)
ROS_MODULES = {"rclpy", "rcl_interfaces", "rosgraph_msgs", "sensor_msgs", "std_msgs", "diagnostic_msgs",
               "builtin_interfaces", "geometry_msgs", "rmw", "rosidl_runtime_py", "launch", "launch_ros",
               "ament_index_python"}


def folder_of(module: str) -> str:
    """The folder of the tree that holds ``module`` (for a package, the package's own folder)."""
    path, is_package = MODULES[module]
    return (path.parent if is_package else path.parent).relative_to(ROOT).as_posix()


def layer_of(module: str) -> str:
    if module in ROOT_MODULES:
        return "core"
    if module in NODE_MODULES:
        return "ros adapters"
    folder = folder_of(module)
    while folder not in LAYER_OF_FOLDER and "/" in folder:
        folder = folder.rpartition("/")[0]
    assert folder in LAYER_OF_FOLDER, (f"{module} is in the folder {folder_of(module)}, which holds no layer: move it into "
                                       "one, or add the folder to LAYER_OF_FOLDER and docs/ARCHITECTURE.md")
    return LAYER_OF_FOLDER[folder]


def package_modules() -> dict[str, tuple[Path, bool]]:
    """{dotted module name: (file, is a package __init__)}"""
    modules = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return modules


MODULES = package_modules()


def _known(name: str) -> str | None:
    """The module of ours that ``name`` (a module or an attribute of one) is, or None."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str) -> tuple[set[str], set[str]]:
    """(modules of ours it imports, top-level names of everything else it imports)."""
    path, is_package = MODULES[module]
    ours: set[str] = set()
    external: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            submodules = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES]
            targets = submodules + ([target] if len(submodules) < len(node.names) else [])
        for target in targets:
            known = _known(target)
            if known is None:
                external.add(target.split(".")[0])
            elif known != module and not (is_package and known.startswith(module + ".")):
                ours.add(known)  # (a package importing its own submodules is not a dependency on them)
    return ours, external


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_is_in_a_layer():
    for module in MODULES:
        assert layer_of(module) in LAYERS


def test_ride_sim_holds_only_layer_folders():
    """ride_sim/ itself holds no module but its version: every other one lives in a layer's folder."""
    loose = sorted(m for m in MODULES if folder_of(m) == "ride_sim" and m not in ROOT_MODULES)
    assert not loose, f"modules directly in ride_sim/: {loose}"
    folders = {p.name for p in (ROOT / "ride_sim").iterdir() if (p / "__init__.py").exists()}
    assert folders == {f.partition("/")[2] for f in LAYER_OF_FOLDER if f.startswith("ride_sim/")}


def test_road_and_controller_libraries_use_only_the_core():
    """ride_road and ride_controller sit on ride_sim.core alone (their nodes also on the wire format
    and the ROS adapters' runtime), so no ride_sim package and theirs import each other."""
    allowed = {"libraries": ("ride_sim.core", "ride_road", "ride_controller"),
               "ros adapters": ("ride_sim.core", "ride_sim.wire", "ride_sim.ros", "ride_road", "ride_controller")}
    wrong = []
    for module, (ours, _) in GRAPH.items():
        if module.split(".")[0] not in ("ride_road", "ride_controller"):
            continue
        prefixes = allowed[layer_of(module)]
        wrong += [f"{module} imports {t}" for t in sorted(ours)
                  if not any(t == p or t.startswith(p + ".") for p in prefixes) and t != "ride_sim"]
    assert not wrong, "\n".join(wrong)


def test_no_module_imports_a_layer_above_its_own():
    climbs = []
    for module, (ours, _) in GRAPH.items():
        rank = LAYERS.index(layer_of(module))
        for target in sorted(ours):
            if LAYERS.index(layer_of(target)) > rank:
                climbs.append(f"{module} ({layer_of(module)}) imports {target} ({layer_of(target)})")
    assert not climbs, "\n".join(climbs)


def test_ros_is_imported_only_by_the_ros_adapters():
    found = [f"{m} imports {sorted(ext & ROS_MODULES)}" for m, (_, ext) in GRAPH.items()
             if ext & ROS_MODULES and layer_of(m) != "ros adapters"]
    assert not found, "\n".join(found)


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return cycles


def test_no_import_circles():
    cycles = import_cycles({m: ours for m, (ours, _) in GRAPH.items()})
    assert not cycles, "import circles: " + "; ".join(" <-> ".join(c) for c in cycles)


@pytest.mark.parametrize("graph, expected", [
    ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
    ({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}, [["a", "b"], ["c", "d"]]),
])
def test_the_circle_finder_finds_circles(graph, expected):
    assert sorted(import_cycles(graph)) == expected


def test_function_level_imports_are_read_too():
    """An import inside a function is a dependency: the check must see it."""
    ours, _ = GRAPH["ride_sim.cli.sweep"]  # imports the sweep modules inside its command functions
    assert "ride_sim.sweep.check" in ours and "ride_sim.sweep.runner" in ours


#: a class does one job: at most this many lines of code (its ``class`` statement without blank
#: lines, comments and docstrings, so documenting a class never counts against it) ...
MAX_CLASS_LINES = 250
#: ... and this many instance attributes (distinct names assigned as ``self.X = ...``)
MAX_CLASS_ATTRIBUTES = 20
#: none: every class is within the limits
CLASS_SIZE_EXEMPT: set[str] = set()


def instance_attributes(cls: ast.ClassDef) -> set[str]:
    """The names ``cls``'s own methods assign as ``self.X = ...`` (plain, annotated or unpacked)."""
    names: set[str] = set()
    pending: list[ast.AST] = list(cls.body)
    while pending:
        node = pending.pop()
        if isinstance(node, ast.ClassDef):
            continue  # a nested class's attributes are its own
        targets: list[ast.AST] = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AnnAssign):
            targets = [node.target]
        for target in targets:
            for sub in ast.walk(target):
                if isinstance(sub, ast.Attribute) and isinstance(sub.ctx, ast.Store) \
                        and isinstance(sub.value, ast.Name) and sub.value.id == "self":
                    names.add(sub.attr)
        pending.extend(ast.iter_child_nodes(node))
    return names


def docstring_lines(tree: ast.AST) -> set[int]:
    """The line numbers of every docstring (module, class and function) in ``tree``."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                lines.update(range(first.lineno, first.end_lineno + 1))
    return lines


def code_lines(source_lines: list[str], first: int, last: int, docstrings: set[int]) -> int:
    """Lines ``first``..``last`` (1-based) that hold code: not blank, not a comment, not a docstring."""
    return sum(1 for n in range(first, last + 1)
               if n not in docstrings and source_lines[n - 1].strip() and not source_lines[n - 1].lstrip().startswith("#"))


def class_sizes() -> dict[str, tuple[int, int]]:
    """{dotted class name: (lines of code, instance attributes)} of every class in the three packages."""
    sizes = {}
    for module, (path, _) in MODULES.items():
        text = path.read_text()
        tree = ast.parse(text, str(path))
        lines, docstrings = text.splitlines(), docstring_lines(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                sizes[f"{module}.{node.name}"] = (code_lines(lines, node.lineno, node.end_lineno, docstrings),
                                                  len(instance_attributes(node)))
    return sizes


def test_code_lines_leave_out_docstrings_comments_and_blank_lines():
    text = 'class A:\n    """Doc\n    string."""\n\n    # a comment\n    x = 1\n\n    def f(self):\n        """One."""\n        return 2\n'
    tree = ast.parse(text)
    assert code_lines(text.splitlines(), 1, 10, docstring_lines(tree)) == 4  # class, x, def, return


def test_no_class_does_several_jobs():
    """No class over MAX_CLASS_LINES lines or MAX_CLASS_ATTRIBUTES instance attributes: a class
    past either has grown several jobs, each of which belongs in a class of its own."""
    sizes = class_sizes()
    assert CLASS_SIZE_EXEMPT <= set(sizes), f"exempt classes that do not exist: {CLASS_SIZE_EXEMPT - set(sizes)}"
    big = [f"{name}: {lines} lines, {attributes} attributes" for name, (lines, attributes) in sorted(sizes.items())
           if name not in CLASS_SIZE_EXEMPT and (lines > MAX_CLASS_LINES or attributes > MAX_CLASS_ATTRIBUTES)]
    assert not big, "classes over the size limits:\n" + "\n".join(big)


def test_the_class_size_check_counts_lines_and_self_assignments():
    source = ("class A:\n    def __init__(self):\n        self.a = self.b = 1\n        self.c: int = 2\n"
              "        self.d, (self.e, x) = 3, (4, 5)\n        self.a += 1\n        other.f = 6\n"
              "    class B:\n        def g(self):\n            self.h = 7\n")
    cls = ast.parse(source).body[0]
    assert instance_attributes(cls) == {"a", "b", "c", "d", "e"}
    assert cls.end_lineno - cls.lineno + 1 == 10
