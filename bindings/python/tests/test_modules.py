"""The package's modules form a DAG: no module imports, at module level, one
that imports it back (directly or round a longer circle), every import goes
down the layer order of bindings/python/README.md, and every module imports
on its own in a fresh interpreter.

The graph is read from the source with ``ast``, not from sys.modules, so a
circle that Python happens to tolerate (a name looked up late) still fails."""

import ast
import json
import os
import subprocess
import sys

import pytest

from conftest import REPO, package_env

PKG_PARENT = os.path.join(REPO, "bindings", "python")
PKG_DIR = os.path.join(PKG_PARENT, "spsw")
PKG = "spsw"

#: The layer order of the module map (README.md), lowest first: a module may
#: import only modules listed before it.
LAYERS = ["_cdefs", "_lib", "_args", "_handle", "_volume", "_tf", "_box", "_camera",
          "_partition", "_image", "_gl", "_warp", "_render", "_net", "_control", "__init__", "node",
          "view"]

#: Imports inside functions that are there on purpose, with the reason.
LAZY = {
    ("node", PKG): "python -m spsw.node --help works without loading libspsw",
}


def _modules():
    return sorted(f[:-3] for f in os.listdir(PKG_DIR) if f.endswith(".py"))


def _qual(mod):
    return PKG if mod == "__init__" else PKG + "." + mod


def _short(qual):
    return "__init__" if qual == PKG else qual[len(PKG) + 1:]


def _is_module(qual):
    rel = _short(qual)
    return rel == "__init__" or os.path.isfile(os.path.join(PKG_DIR, rel + ".py"))


def _targets(node):
    """The package modules an Import/ImportFrom statement imports."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name == PKG or a.name.startswith(PKG + ".")]
    if node.level:          # relative: every module of the package is directly inside it
        base = PKG + ("." + node.module if node.module else "")
    elif node.module and (node.module == PKG or node.module.startswith(PKG + ".")):
        base = node.module
    else:
        return []
    if base != PKG:
        return [base]
    # from . import _lib: the submodules named; a name __init__ defines: __init__ itself
    subs = [base + "." + a.name for a in node.names if _is_module(base + "." + a.name)]
    return subs + ([PKG] if len(subs) < len(node.names) else [])


def _module_level(body):
    """The statements that run at import: the module body and the blocks of
    its if/try/with/class statements, not the bodies of functions."""
    for node in body:
        yield node
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for field in ("body", "orelse", "finalbody", "handlers"):
            sub = getattr(node, field, None)
            if isinstance(sub, list):
                yield from _module_level(sub)


def _read(mod, text):
    """(imports at import time, imports inside functions [(target, line)])."""
    tree = ast.parse(text)
    top = {_short(q) for node in _module_level(tree.body)
           if isinstance(node, (ast.Import, ast.ImportFrom)) for q in _targets(node)}
    inner = [(q, sub.lineno) for node in ast.walk(tree)
             if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
             for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))
             for q in _targets(sub)]
    return top - {mod}, inner


def _graph():
    """{module: modules it imports at import time} and the imports made
    inside functions, {module: [(qualified target, line)]}."""
    graph, lazy = {}, {}
    for mod in _modules():
        with open(os.path.join(PKG_DIR, mod + ".py")) as f:
            graph[mod], lazy[mod] = _read(mod, f.read())
    return graph, lazy


def _with_lazy(graph, lazy):
    return {m: graph[m] | {_short(q) for q, _ in lazy[m]} - {m} for m in graph}


def _find_cycle(graph):
    """A list of modules going round a circle, or None."""
    done, stack = set(), []

    def visit(m):
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if n in stack:
                return stack[stack.index(n):] + [n]
            if n not in done:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        done.add(m)
        return None

    for m in sorted(graph):
        if m not in done:
            found = visit(m)
            if found:
                return found
    return None


def test_the_checks_see_the_old_circle():
    """The package as it was (_gl importing _core at module level, _core
    importing _gl inside functions): the reader, the cycle finder and the
    lazy-import check all catch it."""
    old = {"_core": "from . import _lib\nfrom ._lib import core\n"
                    "def warp(w):\n    from . import _gl\n",
           "_gl": "import ctypes\nfrom . import _cdefs, _lib\nfrom ._core import _Handle\n",
           "_lib": "from ._cdefs import CORE_API\n", "_cdefs": "import ctypes\n"}
    graph, lazy = {}, {}
    for mod, text in old.items():
        graph[mod], lazy[mod] = _read(mod, text)
    assert graph == {"_core": {"_lib"}, "_gl": {"_cdefs", "_lib", "_core"}, "_lib": {"_cdefs"},
                     "_cdefs": set()}
    assert lazy["_core"] == [("spsw._gl", 4)]
    assert _find_cycle(graph) is None              # Python tolerated it ...
    assert _find_cycle(_with_lazy(graph, lazy)) == ["_core", "_gl", "_core"]   # ... we do not
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _targets(ast.parse("from . import version, _lib").body[0]) == ["spsw._lib", "spsw"]


def test_package_import_graph_is_a_dag():
    graph, lazy = _graph()
    cycle = _find_cycle(graph)
    assert cycle is None, "import circle: %s" % " -> ".join(cycle)
    cycle = _find_cycle(_with_lazy(graph, lazy))
    assert cycle is None, "import circle through a function-level import: %s" % " -> ".join(cycle)
    assert "_lib" in graph["__init__"] and graph["_lib"] == {"_cdefs"}, graph  # the reader reads


def test_imports_go_down_the_layers():
    graph, _ = _graph()
    unplaced = sorted(set(graph) - set(LAYERS))
    assert not unplaced, ("modules missing from LAYERS (and from the README's module map): %s"
                          % unplaced)
    rank = {m: i for i, m in enumerate(LAYERS)}
    up = ["%s imports %s" % (m, n) for m in graph for n in sorted(graph[m])
          if rank[n] >= rank[m]]
    assert not up, "imports against the layer order %s: %s" % (LAYERS, up)


def test_no_unlisted_lazy_imports():
    _, lazy = _graph()
    extra = ["%s.py:%d imports %s inside a function" % (m, line, q)
             for m in sorted(lazy) for q, line in lazy[m] if (m, q) not in LAZY]
    assert not extra, extra


def _closure(graph, mod):
    seen, todo = set(), [mod]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    return seen


#: Import one module of the package without running spsw/__init__.py first
#: (which imports them all, in its own order): an empty package object
#: stands in for it.  Prints the package modules that got loaded.
ALONE = r"""
import importlib, json, sys, types
name, path = sys.argv[1], sys.argv[2]
if name != "spsw":
    pkg = types.ModuleType("spsw")
    pkg.__path__ = [path]
    sys.modules["spsw"] = pkg
importlib.import_module(name)
print(json.dumps(sorted(m for m in sys.modules if m.startswith("spsw."))))
"""


@pytest.mark.parametrize("mod", _modules())
def test_module_imports_alone(mod):
    r = subprocess.run([sys.executable, "-c", ALONE, _qual(mod), PKG_DIR],
                       capture_output=True, text=True, env=package_env(), timeout=60)
    assert r.returncode == 0, "import %s alone failed:\n%s" % (_qual(mod), r.stderr[-3000:])
    # what got loaded is what the ast graph says the module needs, no more
    graph, _ = _graph()
    want = sorted(_qual(m) for m in _closure(graph, mod) if m != "__init__")
    assert json.loads(r.stdout) == want


def test_import_opens_the_core_library_only():
    """Every module is imported by ``import spsw``, _gl and _net too; the
    optional layers' libraries (and so OSMesa, libzmq) are opened only when
    first used -- a render node never maps OSMesa."""
    if not os.path.exists("/proc/self/maps"):
        pytest.skip("no /proc/self/maps here")
    r = subprocess.run([sys.executable, "-c", "import spsw, spsw.node; "
                        "print(open('/proc/self/maps').read())"],
                       capture_output=True, text=True, env=package_env(), timeout=60)
    assert r.returncode == 0, r.stderr
    assert "libspsw.so" in r.stdout
    for lib in ("libspsw-gl", "libspsw-net", "OSMesa", "libzmq"):
        assert lib not in r.stdout, lib
