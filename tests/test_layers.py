"""The package's imports point down the layers of the design (DESIGN.md, "Layers").

base → physics → composition → FMI → applications → cli: a module may import its own layer or a lower one.
The physics packages are FMI-free and independent: a physics module imports no other physics package and
nothing above base; each physics package's `fmu` module is its FMI adapter and sits in the FMI layer.
Every import is read from the source (module level and inside functions alike), so a late import inside a
function cannot hide an upward edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "raybot_fmu"
PHYSICS = ("multibody", "hydro", "actuator", "controller")
LAYERS = (  # (name, top-level names of the package in it), lowest first
    ("base", {"", "errors", "tables", "spatial", "spec", "compiled", "linalg", "cli_options"}),
    ("physics", set(PHYSICS)),
    ("composition", {"vehicle", "system"}),
    ("fmi", {"fmi", "components"}),
    ("applications", {"control", "cil", "experiments", "study", "viewer", "plots"}),
    ("cli", {"cli"}),
)


def module_name(path: Path) -> str:
    """'raybot_fmu.a.b' for src/raybot_fmu/a/b.py; a package's __init__ is the package."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_type_checking_block(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and getattr(test, "id", getattr(test, "attr", None)) == "TYPE_CHECKING"


def imports_of(path: Path, *, type_only: bool = True) -> set[str]:
    """Every raybot_fmu module or package that `path` imports, relative imports resolved; with
    type_only=False the imports under `if TYPE_CHECKING:` (never executed) are left out."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    pending = [ast.parse(path.read_text(), str(path))]
    while pending:
        node = pending.pop()
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "raybot_fmu":
                found.add(target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "raybot_fmu")
        if type_only or not is_type_checking_block(node):
            pending.extend(ast.iter_child_nodes(node))
    return found


def import_graph(*, type_only: bool = True) -> dict[str, set[str]]:
    return {module_name(p): imports_of(p, type_only=type_only) for p in sorted(PACKAGE.rglob("*.py"))}


def top(module: str) -> str:
    """'hydro' for raybot_fmu.hydro.loads, '' for the package itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def is_adapter(module: str) -> bool:
    """A physics package's FMI adapter: raybot_fmu.<physics>.fmu."""
    parts = module.split(".")
    return len(parts) == 3 and parts[1] in PHYSICS and parts[2] == "fmu"


def layer(module: str) -> int:
    if is_adapter(module):
        return [name for name, _ in LAYERS].index("fmi")
    for rank, (_, tops) in enumerate(LAYERS):
        if top(module) in tops:
            return rank
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py: place it in LAYERS")


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every edge that points up a layer or joins two physics packages outside their adapters."""
    found = []
    for module, targets in graph.items():
        for target in sorted(targets):
            if layer(target) > layer(module):
                found.append(f"{module} ({LAYERS[layer(module)][0]}) imports {target} "
                             f"({LAYERS[layer(target)][0]})")
            elif (top(module) in PHYSICS and not is_adapter(module) and top(target) in PHYSICS
                  and top(target) != top(module)):
                found.append(f"{module} imports another physics package: {target}")
    return found


def test_every_module_is_placed_in_a_layer():
    for module in import_graph():
        layer(module)


def test_imports_point_down_the_layers():
    assert violations(import_graph()) == []


def test_the_check_flags_an_upward_import_and_a_physics_cross_import():
    graph = {"raybot_fmu.hydro.loads": {"raybot_fmu.fmi.ports", "raybot_fmu.multibody.model",
                                        "raybot_fmu.spatial"},
             "raybot_fmu.hydro.fmu": {"raybot_fmu.multibody", "raybot_fmu.fmi.ports"},
             "raybot_fmu.fmi.build": {"raybot_fmu.study.engine"}}
    assert violations(graph) == [
        "raybot_fmu.hydro.loads (physics) imports raybot_fmu.fmi.ports (fmi)",
        "raybot_fmu.hydro.loads imports another physics package: raybot_fmu.multibody.model",
        "raybot_fmu.fmi.build (fmi) imports raybot_fmu.study.engine (applications)",
    ]


def first_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle among the modules of `graph` ([] when there is none); a submodule importing
    its own package (the package's __init__ runs first) is no cycle."""
    modules = set(graph)

    def resolve(target: str) -> str | None:  # `from pkg import name` names a module or an attribute
        while target and target not in modules:
            target = target.rsplit(".", 1)[0] if "." in target else ""
        return target or None

    edges = {m: sorted({r for t in ts if (r := resolve(t)) and r != m and not m.startswith(r + ".")})
             for m, ts in graph.items()}
    state: dict[str, int] = {}

    def visit(module: str, path: list[str]) -> list[str]:
        state[module] = 1
        for target in edges[module]:
            if state.get(target) == 1:
                return (path + [module])[(path + [module]).index(target):] + [target]
            if target not in state and (cycle := visit(target, path + [module])):
                return cycle
        state[module] = 2
        return []

    for module in sorted(edges):
        if module not in state and (cycle := visit(module, [])):
            return cycle
    return []


def test_no_import_cycle_among_the_modules():
    assert first_cycle(import_graph(type_only=False)) == []


def test_the_cycle_check_finds_a_cycle_through_three_modules():
    graph = {"raybot_fmu.a": {"raybot_fmu.b.f"}, "raybot_fmu.b": {"raybot_fmu.c"},
             "raybot_fmu.c": {"raybot_fmu.a"}, "raybot_fmu.c.d": {"raybot_fmu.c"}}
    assert first_cycle(graph) == ["raybot_fmu.a", "raybot_fmu.b", "raybot_fmu.c", "raybot_fmu.a"]
