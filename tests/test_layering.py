"""The import graph of src/piars, read from the code itself: the layers in order, no cycles.

Every ``import`` counts, also those inside functions. Subpackages (``piars.algos``,
``piars.envs``, ...) and top-level modules (``piars.config``, ``piars.cli``, ...) form the
layers, stacked in `LAYERS`: a layer imports only layers below it, so a new subpackage needs a
place in the stack and an import that points up fails with the line that makes it. A cycle
between modules fails too. Imports of piars code sit at the top of the files; a local one (for a
module that loads a heavy dependency such as pybullet or numba) says why in a comment.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "piars"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """(imported piars module, line, inside a function) for every import in the file."""
    tree = ast.parse(path.read_text())
    found: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                found.extend((a.name, child.lineno, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                found.append((child.module, child.lineno, in_function))
                # `from piars import envs` imports the submodule piars.envs
                if child.module == "piars":
                    found.extend((f"piars.{a.name}", child.lineno, in_function)
                                 for a in child.names)
            visit(child, nested)

    visit(tree, False)
    return [(name, line, local) for name, line, local in found
            if name == "piars" or name.startswith("piars.")]


def _graph() -> tuple[dict[str, set[str]], dict[tuple[str, str], str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    edges: dict[str, set[str]] = {m: set() for m in modules}
    where: dict[tuple[str, str], str] = {}
    for name, path in modules.items():
        for target, line, _ in _imports(path):
            # `import piars.a.b` names the module piars.a.b; a name inside a module maps to it
            while target not in modules and "." in target:
                target = target.rsplit(".", 1)[0]
            if target != name and target in modules:
                edges[name].add(target)
                where.setdefault((name, target), f"{path.relative_to(SRC)}:{line}")
    return edges, where


# Lowest first; the layers of one tier are independent of each other. `piars` itself (whose
# __init__ registers the environments) sits above them all and is left out.
LAYERS: list[set[str]] = [
    {"piars.errors", "piars.moments"},
    {"piars.plugins", "piars.extras", "piars.normalization"},
    {"piars.algorithm_registry"},           # names the algorithms' code, imports none of it
    {"piars.envs", "piars.nets"},           # the simulator and the networks, independent
    {"piars.env_kwargs"},                   # a config's env.kwargs against the env's factory
    {"piars.env_api", "piars.runtime", "piars.sb3"},
    {"piars.config"},
    {"piars.algos"},
    {"piars.experiment"},
    {"piars.deploy"},
    {"piars.cli"},
]


def _layer(module: str) -> str:
    """piars.algos.ars -> piars.algos; piars.config -> piars.config; piars -> piars."""
    parts = module.split(".")
    return ".".join(parts[:2])


def _find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := dfs(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (cycle := dfs(node)) is not None:
            return cycle
    return None


def _describe(cycle: list[str], where: dict[tuple[str, str], str]) -> str:
    return " -> ".join(cycle) + "  (" + ", ".join(
        where.get((a, b), "?") for a, b in zip(cycle, cycle[1:], strict=False)) + ")"


def _layer_graph(edges, where):
    layers: dict[str, set[str]] = {}
    layer_where: dict[tuple[str, str], str] = {}
    for a, targets in edges.items():
        for b in targets:
            la, lb = _layer(a), _layer(b)
            layers.setdefault(la, set())
            layers.setdefault(lb, set())
            # the root package's __init__ registers the environments: a module above it
            if la != lb and la != "piars":
                layers[la].add(lb)
                layer_where.setdefault((la, lb), where[(a, b)])
    return layers, layer_where


def _upward_imports(layers: dict[str, set[str]], layer_where: dict[tuple[str, str], str],
                    order: list[set[str]]) -> list[str]:
    tier = {layer: i for i, tier_layers in enumerate(order) for layer in tier_layers}
    return [f"{a} imports {b} ({layer_where[(a, b)]})"
            for a in sorted(layers) for b in sorted(layers[a])
            if a in tier and b in tier and tier[b] >= tier[a]]


def test_every_layer_has_a_place_in_the_stack():
    edges, where = _graph()
    layers, _ = _layer_graph(edges, where)
    placed = set().union(*LAYERS)
    assert set(layers) - {"piars"} == placed, (
        f"not in LAYERS: {sorted(set(layers) - placed - {'piars'})}; "
        f"in LAYERS but gone: {sorted(placed - set(layers))}")


def test_each_layer_imports_only_layers_below_it():
    edges, where = _graph()
    layers, layer_where = _layer_graph(edges, where)
    upward = _upward_imports(layers, layer_where, LAYERS)
    assert not upward, "imports that point up the stack: " + "; ".join(upward)


def test_the_order_check_finds_an_import_that_points_up():
    layers = {"piars.a": {"piars.b"}, "piars.b": set(), "piars.c": {"piars.b"}}
    where = {("piars.a", "piars.b"): "a.py:1", ("piars.c", "piars.b"): "c.py:3"}
    assert _upward_imports(layers, where, [{"piars.a"}, {"piars.b"}, {"piars.c"}]) == [
        "piars.a imports piars.b (a.py:1)"]
    # the same tier is not below
    assert _upward_imports(layers, where, [{"piars.b", "piars.c"}, {"piars.a"}]) == [
        "piars.c imports piars.b (c.py:3)"]
    assert _upward_imports(layers, where, [{"piars.b"}, {"piars.a", "piars.c"}]) == []


def test_the_modules_have_no_cycle():
    edges, where = _graph()
    cycle = _find_cycle(edges)
    assert cycle is None, "import cycle: " + _describe(cycle, where)


def test_the_cycle_finder_finds_a_two_way_dependency():
    edges = {"piars.a": {"piars.b"}, "piars.b": {"piars.c"}, "piars.c": {"piars.a"},
             "piars.d": set()}
    assert _find_cycle(edges) == ["piars.a", "piars.b", "piars.c", "piars.a"]
    assert _find_cycle({"piars.a": {"piars.b"}, "piars.b": set()}) is None


def _commented(lines: list[str], line: int) -> bool:
    """A comment on the import's line or on the line above it."""
    return "#" in lines[line - 1] or lines[line - 2].strip().startswith("#")


def test_piars_imports_inside_functions_say_why():
    bare = []
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = path.read_text().splitlines()
        bare += [f"{path.relative_to(SRC)}:{line} imports {name}"
                 for name, line, inside in _imports(path)
                 if inside and not _commented(lines, line)]
    assert not bare, "local imports of piars code without a reason: " + "; ".join(bare)


def _reachable(edges: dict[str, set[str]], start: set[str]) -> set[str]:
    seen: set[str] = set()
    todo = list(start)
    while todo:
        node = todo.pop()
        if node not in seen:
            seen.add(node)
            todo.extend(edges.get(node, ()))
    return seen


def test_the_robot_side_imports_nothing_of_the_training_side():
    """deploy sits above experiment in the stack, but a robot loads an exported file without
    the training code: nothing in piars.deploy reaches piars.experiment, even through other
    modules, and the file's loader (piars.nets.exported) needs only piars.errors."""
    edges, where = _graph()
    deploy = {m for m in edges if _layer(m) == "piars.deploy"}
    reached = _reachable(edges, deploy)
    training = sorted(m for m in reached if _layer(m) == "piars.experiment")
    assert not training, f"piars.deploy reaches {training} " + "; ".join(
        f"{a} imports {b} ({where[(a, b)]})" for a in sorted(reached) for b in sorted(edges[a])
        if _layer(b) == "piars.experiment")
    assert _reachable(edges, {"piars.nets.exported"}) == {"piars.nets.exported", "piars.errors"}
