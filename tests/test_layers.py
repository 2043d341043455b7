"""The package's layers: every import goes down (or stays in its layer), no cycle, imports at the top.

LAYERS, bottom first, is the one statement of the order (docs/design.md describes it). A unit is a
subpackage of gem4d_lite or a module at its root. A module may import its own unit, any unit of its
own layer and any unit of a layer listed before its own; never one listed after it. Units of one
layer may import each other, but no two units may import each other, directly or around a loop.
FORBIDDEN adds the arrows that the order would allow and the design does not, FORBIDDEN_MODULES the
same for single modules of a lower unit (AIDS reads no simulator state). Imports sit at the top
of the module (not inside a function or a class), so that this test sees every arrow; only the CLI
imports inside its commands, to keep ``gem4d-lite --help`` fast, and INNER_IMPORTS names the few
third-party imports that have to wait (with the reason).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "gem4d_lite"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("paths",),  # where the shipped data lives
    ("geometry", "metrics", "flow"),  # the pure math: cameras and rigid motions, metrics, flow matching
    ("world",),  # the toy world: scenes, the arm, the expert, the renderer, episodes and datasets
    ("data", "tiny_data"),  # what models read: clip arrays, image tensors, tokens, labels; the shipped files
    ("models",),  # the networks, each beside the config that builds it
    ("checkpoints",),  # sealed files, quantization, the loaders of the shipped models
    ("aids",),  # video -> actions; reads frames, depth and the camera, never simulator state
    ("train",),  # the training jobs and the trainer
    ("eval",),  # the protocol, the tables, motion by part, learning curves, AIDS evaluation
    ("viz",),  # drawing and logging
    ("studies", "bench", "exercises", "solutions", "notebook_html", "docs_sync"),  # orchestration: recipes, studies, speed,
    #                                                                    the notebooks' checks and pages
    ("cli",),  # the command line
)
FORBIDDEN = {
    ("eval", "train"): "eval grades checkpoints; what trains a model lives in train or studies",
}
# aids turns video into actions as a robot would: from world it may take what a robot knows of itself and its
# tasks (the arm's kinematics in world.arm, world.robot_description, the IK seeds of world.expert, the palette
# and object sizes of world.assets, the instruction templates of world.tasks), never the simulator's truth.
# Replaying actions in the simulator and grading AIDS against an episode's truth are evaluation:
# eval.replay and eval.aids_evaluate. (unit, module) -> the reason.
FORBIDDEN_MODULES = {
    ("aids", "gem4d_lite.world.simulator"): "the simulator's state (SimState: object poses, what is held) is what "
                                            "AIDS must recover from the video; replaying in it is eval.replay",
    ("aids", "gem4d_lite.world.scene"): "a Layout is the scene's true object poses, the simulator's start state",
    ("aids", "gem4d_lite.world.episode"): "an Episode carries its frames' truth (EE and object poses, joints, "
                                          "masks, tracks); running AIDS on one and grading it is eval.aids_evaluate",
    ("aids", "gem4d_lite.world.dataset"): "episodes on disk, with the same truth as an Episode",
    ("aids", "gem4d_lite.world.tracks"): "exact point tracks, carried by the simulator's true poses",
    ("aids", "gem4d_lite.world.camera_motion"): "the true camera path; AIDS estimates it or is given it",
    ("aids", "gem4d_lite.world.renderer"): "rendering frames from the simulator's state",
}
TOP_LEVEL_EXEMPT = {"cli"}
INNER_IMPORTS = {  # (module, imported name) allowed inside a function, with the reason
    ("gem4d_lite.viz.rerun_embed", "rerun_notebook"): "importing it starts its asset server: only once a recording "
                                                      "is shown",
}

LAYER_OF = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def unit_of(module: str) -> str:
    """gem4d_lite.eval.tables -> "eval"; gem4d_lite.paths -> "paths"; gem4d_lite -> ""."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The gem4d_lite modules an import statement names (``from gem4d_lite.x import y`` -> x and x.y)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - node.level + 1]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if target == "gem4d_lite":  # from gem4d_lite import paths
        return [f"gem4d_lite.{a.name}" for a in node.names]
    return [target]


def modules():
    return sorted(PACKAGE.rglob("*.py"))


def import_edges() -> list[tuple[str, str, str, int]]:
    """(source unit, target unit, file, line) of every import of gem4d_lite across units."""
    edges = []
    for path in modules():
        module = module_name(path)
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in imported_modules(node, module, path.name == "__init__.py"):
                if target.split(".")[0] != "gem4d_lite":
                    continue
                source_unit, target_unit = unit_of(module), unit_of(target)
                if source_unit and target_unit and source_unit != target_unit:
                    edges.append((source_unit, target_unit, str(path.relative_to(PACKAGE.parent)), node.lineno))
    return edges


def test_every_unit_has_a_layer():
    units = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    units |= {p.stem for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py")}
    missing = sorted(units - set(LAYER_OF))
    assert not missing, f"units without a layer (add them to LAYERS): {missing}"
    listed_twice = [u for u in LAYER_OF if sum(u in layer for layer in LAYERS) > 1]
    assert not listed_twice, f"units in two layers: {listed_twice}"


def test_no_import_goes_up_a_layer():
    upward = [f"{file}:{line}: {a} (layer {LAYER_OF[a]}) imports {b} (layer {LAYER_OF[b]})"
              for a, b, file, line in import_edges() if LAYER_OF[b] > LAYER_OF[a]]
    assert not upward, "imports from a lower layer to a higher one:\n" + "\n".join(upward)


def test_no_forbidden_arrow():
    found = [f"{file}:{line}: {a} imports {b} ({FORBIDDEN[(a, b)]})"
             for a, b, file, line in import_edges() if (a, b) in FORBIDDEN]
    assert not found, "\n".join(found)


def is_module(name: str) -> bool:
    path = PACKAGE.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def is_package_dir(name: str) -> bool:
    return name.split(".")[0] == "gem4d_lite" and (PACKAGE.parent.joinpath(*name.split(".")) / "__init__.py").exists()


def reexports(package: str) -> dict[str, str]:
    """{name: module it comes from} of the imports in a package's __init__ (gem4d_lite.world: Episode -> .episode)."""
    init = PACKAGE.parent.joinpath(*package.split("."), "__init__.py")
    out = {}
    for node in ast.parse(init.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.update({a.asname or a.name: node.module for a in node.names})
    return out


def named_modules(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """The gem4d_lite modules an import takes names from, through a package's re-exports:
    ``from gem4d_lite.world import scene`` -> gem4d_lite.world.scene, ``from gem4d_lite.world import Episode``
    -> gem4d_lite.world.episode, ``from gem4d_lite.world.arm import ToyArm`` -> gem4d_lite.world.arm."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    targets = imported_modules(node, module, is_package)
    if len(targets) != 1 or not is_package_dir(targets[0]):  # a module, or gem4d_lite's units already named
        return targets
    package, names = targets[0], reexports(targets[0])
    return [f"{package}.{a.name}" if is_module(f"{package}.{a.name}") else names.get(a.name, package)
            for a in node.names]


def test_no_forbidden_module():
    found = []
    for path in modules():
        module = module_name(path)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                found += [f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {target} "
                          f"({FORBIDDEN_MODULES[(unit_of(module), target)]})"
                          for target in named_modules(node, module, path.name == "__init__.py")
                          if (unit_of(module), target) in FORBIDDEN_MODULES]
    assert not found, "\n".join(found)


def test_forbidden_modules_exist():
    missing = sorted(m for _, m in FORBIDDEN_MODULES if not is_module(m))
    assert not missing, f"FORBIDDEN_MODULES names modules that do not exist (renamed?): {missing}"


def test_named_modules_sees_through_a_package():
    node = ast.parse("from gem4d_lite.world import Episode, scene\nfrom gem4d_lite.world.simulator import SimState")
    first, second = node.body
    assert named_modules(first, "gem4d_lite.aids.x", False) == ["gem4d_lite.world.episode", "gem4d_lite.world.scene"]
    assert named_modules(second, "gem4d_lite.aids.x", False) == ["gem4d_lite.world.simulator"]


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one unit."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_cycle_between_units():
    graph: dict[str, set[str]] = {}
    for a, b, _, _ in import_edges():
        graph.setdefault(a, set()).add(b)
    assert strongly_connected(graph) == []


def test_strongly_connected_finds_a_loop():
    assert strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert strongly_connected({"a": {"b"}, "b": set()}) == []


def allowed_inside(module: str, node: ast.Import | ast.ImportFrom) -> bool:
    names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
    return all((module, name) in INNER_IMPORTS for name in names)


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_sit_at_the_top_of_the_module(path):
    module = module_name(path)
    if unit_of(module) in TOP_LEVEL_EXEMPT:
        pytest.skip("the CLI imports inside its commands")
    inner = []
    for scope in ast.walk(ast.parse(path.read_text())):
        if isinstance(scope, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            inner += [f"line {n.lineno} (in {scope.name})" for n in ast.walk(scope)
                      if isinstance(n, (ast.Import, ast.ImportFrom)) and not allowed_inside(module, n)]
    assert not inner, f"{path.relative_to(PACKAGE.parent)}: imports inside a function or class: {sorted(set(inner))}"
