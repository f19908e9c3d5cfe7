"""The import map of the whole tree: each top-level folder is one layer, imports run one way only, the
shipped layers reach each other only by relative imports (as an installed extension must), nothing
imports a layer under a second name, and no module imports itself round a circle.

Layers, bottom up (docs/dev-interfaces.md, "Layers"):
  gaip_blender/  shipped runtime, no bpy          mocap_data/  data tools (readers, synthesis, corpus)
  blender/       shipped Blender helpers          models/      torch networks, training, export
  operators/     shipped registered operators     devtools/    the command line and what only it runs
  ui/            shipped panels and preferences
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "gaip_mocap"  # the repository root's name in the development install (pyproject.toml)
ALLOWED = {
    "gaip_blender": {"gaip_blender"},
    "blender": {"gaip_blender", "blender"},
    "operators": {"gaip_blender", "blender", "operators"},
    "ui": {"gaip_blender", "blender", "operators", "ui"},
    "": {"operators", "ui"},  # the extension's root __init__ (register / unregister)
    "mocap_data": {"gaip_blender", "mocap_data"},
    "models": {"gaip_blender", "mocap_data", "models"},
    "devtools": {"", "gaip_blender", "blender", "mocap_data", "models", "devtools"},
}
SHIPPED = {"gaip_blender", "blender", "operators", "ui", ""}
LAYERS = set(ALLOWED) - {""}
# Third-party packages the shipped layers must never import (the zips carry onnxruntime and pyserial).
NOT_SHIPPED = {"torch", "matplotlib", "hypothesis", "pytest"}
# `python -m gaip_blender ...` is an entry point that dispatches to the command line above it; it is not
# part of the runtime and the zips leave it out.
ENTRY_POINTS = {"gaip_blender/__main__.py": {"devtools"}}


def module_of(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(module):
    top = module.split(".")[0]
    return top if top in LAYERS else ("" if module == "" else None)


def layer_files():
    files = [ROOT / "__init__.py"]
    for layer in sorted(LAYERS):
        files += sorted((ROOT / layer).rglob("*.py"))
    return files


def imports_of(path):
    """[(line, target module, relative?, third-party top name or None)] for every import in the file,
    those inside functions included. Targets are named from the repository root (no gaip_mocap.)."""
    module = module_of(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                if node.level > 1:
                    base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
                names = [f"{target}.{a.name}" if target else a.name for a in node.names]
                out += [(node.lineno, n, True) for n in (names if not node.module else [target])]
            else:
                out.append((node.lineno, node.module, False))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name, False) for a in node.names]
    return out


def classify(target):
    """(our module named from the root or None, spelled under a second name?)"""
    top = target.split(".")[0]
    if top == PACKAGE:
        return target[len(PACKAGE) + 1:] if target != PACKAGE else "", False
    if top in LAYERS or top == "tests":
        return target, True
    return None, False


def edges():
    """{module: {(line, our target module)}} plus the list of rule violations found on the way."""
    graph, problems = {}, []
    for path in layer_files():
        rel = path.relative_to(ROOT).as_posix()
        module = module_of(path)
        layer = layer_of(module)
        allowed = ALLOWED[layer] | ENTRY_POINTS.get(rel, set())
        graph[module] = set()
        for line, target, relative in imports_of(path):
            ours, second_name = (target, False) if relative else classify(target)
            where = f"{rel}:{line}"
            if ours is None:
                if layer in SHIPPED and target.split(".")[0] in NOT_SHIPPED:
                    problems.append(f"{where}: shipped layer imports {target}")
                continue
            if second_name:
                problems.append(f"{where}: imports {target} as a top-level package (a second copy); "
                                f"use {'a relative import' if layer in SHIPPED else PACKAGE + '.' + target}")
            if ours.split(".")[0] == "tests":
                problems.append(f"{where}: imports the tests ({target})")
                continue
            if layer in SHIPPED and not relative and rel not in ENTRY_POINTS:
                problems.append(f"{where}: shipped layer imports {target} absolutely (an installed extension "
                                "is not named gaip_mocap: use a relative import)")
            target_layer = layer_of(ours) if ours else ""
            if target_layer not in allowed and not (ours == "" and layer == ""):
                problems.append(f"{where}: layer {layer or 'root'} imports {ours} (layer {target_layer or 'root'}); "
                                f"allowed: {sorted(allowed)}")
            graph[module].add(ours)
    return graph, problems


def known_module(graph, target):
    """The module a target names: itself, or the package it is an attribute of."""
    while target and target not in graph:
        target = target.rpartition(".")[0]
    return target


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    succ = {m: {known_module(graph, t) for t in ts} - {m, ""} for m, ts in graph.items()}

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in succ.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(succ):
        if v not in index:
            visit(v)
    return out


def test_every_import_runs_down_the_layers_and_shipped_ones_are_relative():
    graph, problems = edges()
    assert len(graph) > 100  # the whole tree was read
    assert not problems, "\n".join(problems)


def test_the_import_map_has_no_circles():
    graph, _ = edges()
    assert not cycles(graph), cycles(graph)


def test_the_checker_catches_what_it_forbids(tmp_path):
    # a circle and the checker's own rules, on a made-up graph and made-up imports
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b.x"}, "b": {"a"}, "b.x": set()}) == []
    assert classify("gaip_blender.engine") == ("gaip_blender.engine", True)
    assert classify("gaip_mocap.models.train") == ("models.train", False)
    assert classify("numpy") == (None, False)
    assert "blender" not in ALLOWED["gaip_blender"] and "models" not in ALLOWED["blender"]


def test_the_runtime_never_imports_blender():
    for path in sorted((ROOT / "gaip_blender").rglob("*.py")):
        names = {t.split(".")[0] for _, t, rel in imports_of(path) if not rel}
        assert not names & {"bpy", "bpy_extras", "mathutils", "bmesh"}, path


def test_code_and_docs_cite_only_what_the_repository_holds():
    outside = "FACT" + "S"  # the shared notes of the sessions that built this, not part of the repository
    for layer in sorted(LAYERS) + ["tests", "scripts", "docs"]:
        for path in sorted((ROOT / layer).rglob("*")):
            if path.suffix in (".py", ".md") and path.is_file():
                assert outside not in path.read_text(encoding="utf-8"), \
                    f"{path}: cite docs/references.md instead"
