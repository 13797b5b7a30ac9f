"""The house of the installed vfcert: its layers, its rooms and its commands.

Layers, bottom up: the bottom modules of ``vfcert`` (errors, validation, files, Lie groups,
the camera model, execution, datasets, tables), ``vfcert.certify`` (every proven number),
``vfcert.sim`` (every simulated or sampled one), ``vfcert.reports``, and at the top the
``vfcert`` package itself and its command line, ``vfcert.commands`` (one module a command).
Imports inside functions count too: a lazy import that dodges a cycle is still a cycle.
"""

import ast
import importlib.util
import os

import pytest

TOP = {"vfcert", "vfcert.__main__", "vfcert._entry", "vfcert.schedule"}
LAYERS = ("vfcert", "vfcert.certify", "vfcert.sim", "vfcert.reports")
ROOMS = ("vfcert.certify", "vfcert.sim")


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
    if name in TOP or name == "vfcert.commands" or name.startswith("vfcert.commands."):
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
    assert {"vfcert.certify.kinds.sampled", "vfcert.sim.loop", "vfcert.reports.study", "vfcert.commands.options",
            "vfcert.camera", "vfcert.certify.realloop.proof", "vfcert.sim.roa.analysis"} <= set(edges)
    assert "vfcert.certify.sampled.bracket" in edges["vfcert.certify.kinds.sampled"]
    assert "vfcert.camera" in edges["vfcert.sim.loop"]


def test_no_import_cycle():
    assert _cycles(_graph()) == []


def test_no_import_against_the_layer_order():
    edges = _graph()
    upward = sorted(f"{a} -> {b}" for a, bs in edges.items() for b in bs if _layer(b) > _layer(a))
    assert upward == []


def test_certify_imports_nothing_of_the_simulator_or_the_reports():
    # every proven number comes from certify, and a proof never rests on a simulation
    edges = _graph()
    bad = sorted(f"{a} -> {b}" for a, bs in edges.items() if a.startswith("vfcert.certify")
                 for b in bs if b.startswith(("vfcert.sim", "vfcert.reports", "vfcert.commands")))
    assert bad == []


def test_the_camera_model_is_the_bottom_and_both_rooms_use_it():
    edges = _graph()
    assert _layer("vfcert.camera") == 0
    assert not {b for b in edges["vfcert.camera"] if _layer(b) > 0}
    users = {a.split(".")[1] for a, bs in edges.items() if "vfcert.camera" in bs}
    assert {"certify", "sim"} <= users


def _files(pkg):
    folder = list(importlib.util.find_spec(pkg).submodule_search_locations)[0]
    for dirpath, dirs, files in os.walk(folder):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        yield dirpath, sorted(f[:-3] for f in files if f.endswith(".py") and f != "__init__.py"), dirs


@pytest.mark.parametrize("pkg", ROOMS)
def test_no_three_modules_of_a_folder_share_a_prefix(pkg):
    # a topic told apart by a prefix (roa_*, sampled_*, design_*) is a folder of its own
    crowded = {}
    for dirpath, mods, dirs in _files(pkg):
        prefixes = {}
        for m in mods + list(dirs):
            prefixes.setdefault(m.split("_")[0], []).append(m)
        crowded.update({f"{dirpath}: {k}_": v for k, v in prefixes.items() if len(v) >= 3})
    assert crowded == {}


def test_command_modules_live_in_vfcert_commands_one_a_command():
    from vfcert.commands import COMMANDS
    stray = [os.path.join(d, m) for pkg in ("vfcert", *ROOMS, "vfcert.reports") for d, mods, _ in _files(pkg) for m in mods
             if "cli" in m and os.path.basename(d) != "commands"]
    assert stray == []
    folder = list(importlib.util.find_spec("vfcert.commands").submodule_search_locations)[0]
    mods = {f[:-3] for f in os.listdir(folder) if f.endswith(".py")} - {"__init__", "options"}
    assert mods == set(COMMANDS)
    import argparse
    from vfcert.commands import build_parser
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == list(COMMANDS)


def test_the_checks_can_fail():
    # a cycle and an upward import planted in a copy of the graph are found
    edges = _graph()
    edges["vfcert.io"] = edges["vfcert.io"] | {"vfcert.certify.files.gainset"}
    edges["vfcert.certify.files.gainset"] = edges["vfcert.certify.files.gainset"] | {"vfcert.io"}
    assert _cycles(edges)
    assert _layer("vfcert.certify.files.gainset") > _layer("vfcert.io")


if __name__ == "__main__":
    pytest.main([__file__])


@pytest.mark.parametrize("pkg,names", [
    ("vfcert.certify.region", ["dumps_region", "region_from_record", "box_region", "certify_region"]),
    ("vfcert.sim.calibration", ["FOCAL_LENGTH", "biased_equilibrium", "_spectral_radius"]),
    ("vfcert.certify.design", ["Design", "theorem2_design", "tight_design", "design", "STRUCTURES"]),
    ("vfcert.certify.sampled", ["lifted_peak", "prove_gain_below", "rate_bound", "StorageTest", "gamma_sampled"]),
    ("vfcert.sim.roa", ["_proven_level", "region_of_attraction", "RegionOfAttraction"]),
])
def test_a_package_that_was_a_module_keeps_every_name_the_module_had(pkg, names):
    # these five were modules before the tree was arranged by topic: code that imported from them still runs
    import importlib
    mod = importlib.import_module(pkg)
    assert all(getattr(mod, n) is not None for n in names)
    with pytest.raises(AttributeError):
        getattr(mod, "no_such_name")
