"""The import graph of the installed vfcert: no cycle, nothing importing against the layer order.

Layers, bottom up: the bottom modules of ``vfcert`` (errors, validation, files, Lie groups,
execution, datasets, command-line helpers), ``vfcert.certify``, ``vfcert.sim``,
``vfcert.reports``, and at the top the ``vfcert`` package itself and its command line.
Imports inside functions count too: a lazy import that dodges a cycle is still a cycle.
"""

import ast
import importlib.util
import os

import pytest

TOP = {"vfcert", "vfcert.cli", "vfcert.__main__", "vfcert._entry", "vfcert.schedule"}
LAYERS = ("vfcert", "vfcert.certify", "vfcert.sim", "vfcert.reports")


def _modules():
    out = {}
    for pkg in ("vfcert", "vfcert.certify", "vfcert.sim", "vfcert.reports"):
        # the package's own folder (a source checkout may append the repository root to vfcert's path)
        for folder in list(importlib.util.find_spec(pkg).submodule_search_locations)[:1]:
            for dirpath, _, files in os.walk(folder):
                for f in files:
                    if not f.endswith(".py"):
                        continue
                    rel = os.path.relpath(os.path.join(dirpath, f), folder)[:-3].replace(os.sep, ".")
                    name = pkg if rel == "__init__" else f"{pkg}.{rel.removesuffix('.__init__')}"
                    if name.split(".")[1:2] in (["certify"], ["sim"], ["reports"]) and pkg == "vfcert":
                        continue  # the subpackages are walked from their own folders
                    out[name] = os.path.join(dirpath, f)
    return out


def _graph():
    mods = _modules()
    edges = {}
    for name, path in mods.items():
        base = name if path.endswith("__init__.py") else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if isinstance(node, ast.ImportFrom):
                b = base
                for _ in range(max(node.level - 1, 0)):
                    b = b.rsplit(".", 1)[0]
                m = (b + ("." + node.module if node.module else "")) if node.level else (node.module or "")
                candidates = [m] + [f"{m}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            found |= {c for c in candidates if c in mods and c != name}
        edges[name] = found
    return edges


def _layer(name):
    if name in TOP:
        return len(LAYERS)
    parts = name.split(".")
    return LAYERS.index(".".join(parts[:2])) if ".".join(parts[:2]) in LAYERS else 0


def _cycles(edges):
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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
    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read_from_the_installed_package():
    edges = _graph()
    assert {"vfcert.certify.kinds.sampled", "vfcert.sim.loop", "vfcert.reports.study", "vfcert.cliutil"} <= set(edges)
    assert "vfcert.certify.sampled" in edges["vfcert.certify.kinds.sampled"]


def test_no_import_cycle():
    assert _cycles(_graph()) == []


def test_no_import_against_the_layer_order():
    edges = _graph()
    upward = sorted(f"{a} -> {b}" for a, bs in edges.items() for b in bs if _layer(b) > _layer(a))
    assert upward == []


def test_the_checks_can_fail():
    # a cycle and an upward import planted in a copy of the graph are found
    edges = _graph()
    edges["vfcert.io"] = edges["vfcert.io"] | {"vfcert.certify.gainfile"}
    edges["vfcert.certify.gainfile"] = edges["vfcert.certify.gainfile"] | {"vfcert.io"}
    assert _cycles(edges)
    assert _layer("vfcert.certify.gainfile") > _layer("vfcert.io")


if __name__ == "__main__":
    pytest.main([__file__])
