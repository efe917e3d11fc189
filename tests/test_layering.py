"""The import rule and the layout rule, checked on the source's AST (docs/architecture.md).

Import rule: the core (``src/shoal``) imports none of zenoh, pymunk, ``shoal.world``,
``shoal.agents``, ``shoal.launch``, ``shoal.proc``; ``world/`` and ``agents/`` import no
``shoal.launch`` and not each other; ``proc/`` (process plumbing) imports none of launch,
world, agents; ``scenarios/`` (data) imports nothing of shoal.  And no import cycle between
modules, counting imports inside functions (a lazy import hides a cycle, it does not
remove it).  Layout rule: no source file over 400 lines, no function over 60 lines.

Each check is a function of a tree of files, so the tests of the checker plant a violation
in a tiny fake tree (tmp_path) and see it reported.
"""

from __future__ import annotations

import ast
import functools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

ROOT = Path(__file__).resolve().parents[1]

#: layer -> the modules (prefixes) it may not import
FORBIDDEN = {
    "core": ("zenoh", "pymunk", "shoal.world", "shoal.agents", "shoal.launch", "shoal.proc"),
    "world": ("shoal.launch", "shoal.agents"),
    "agents": ("shoal.launch", "shoal.world"),
    "proc": ("shoal.launch", "shoal.world", "shoal.agents"),
    "scenarios": ("shoal",),
    "launch": (),
}
#: the layer of a package (longest prefix wins)
LAYERS = {"shoal": "core", "shoal.world": "world", "shoal.agents": "agents",
          "shoal.launch": "launch", "shoal.proc": "proc", "shoal.scenarios": "scenarios"}
#: inside the launcher, the subpackages each may import (the flow of a run, top to bottom:
#: docs/architecture.md "Launcher layout"); ``view`` and ``analysis`` read each other (the
#: record carries the view's Foxglove scene, the view reads the run state), modules acyclic
LAUNCH_MAY_IMPORT = {
    "cli": {"processes", "inproc", "inputs", "view", "analysis"},
    "experiments": {"processes", "inproc", "inputs", "analysis", "cli"},
    "processes": {"inputs", "analysis"},
    "inproc": {"inputs", "analysis"},
    "view": {"inputs", "analysis"},
    "analysis": {"inputs", "view"},
    "inputs": set(),
    "plan": set(),
}
MAX_FILE_LINES, MAX_FUNCTION_LINES = 400, 60
#: today's offenders in src/shoal, being reduced by the [house] vehicle / policy steps; the
#: lead empties this list (launch/, world/, agents/, proc/ have none and may get none)
SRC_ALLOWED: dict[str, str] = {}  # emptied by [plugins]: scenario.py split (schema.py),
# motion.py's loop moved to vehicle/loop.py in steps of at most 60 lines


@dataclass
class Tree:
    """Every module of a source tree: name -> (path, parsed AST, is a package)."""

    root: Path
    modules: dict[str, tuple[Path, ast.Module, bool]] = field(default_factory=dict)

    @classmethod
    def read(cls, root: Path, package_dir: dict[str, str]) -> Tree:
        tree = cls(root)
        for pkg, folder in package_dir.items():
            base = root / folder
            for path in sorted(base.rglob("*.py")):
                rel = path.relative_to(base).with_suffix("")
                parts = list(rel.parts)
                is_pkg = parts[-1] == "__init__"
                if is_pkg:
                    parts = parts[:-1]
                name = ".".join([pkg, *parts])
                # a sub-package mapped elsewhere (shoal.world inside "shoal") wins
                if name not in tree.modules or is_pkg:
                    tree.modules[name] = (path, ast.parse(path.read_text(), str(path)), is_pkg)
        return tree

    def layer(self, name: str) -> str:
        best = max((p for p in LAYERS if name == p or name.startswith(p + ".")), key=len)
        return LAYERS[best]

    def imports(self, name: str) -> list[tuple[str, int]]:
        """(imported module, line) of every import statement in ``name``, functions included;
        ``from X import y`` names ``X.y`` when that is a module of the tree, else ``X``."""
        path, mod, is_pkg = self.modules[name]
        here = name if is_pkg else name.rpartition(".")[0]
        out = []
        for node in ast.walk(mod):
            if isinstance(node, ast.Import):
                out += [(a.name, node.lineno) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = here.split(".")[: len(here.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in self.modules]
                out += [(s, node.lineno) for s in subs] or [(base, node.lineno)]
        return out


def forbidden_imports(tree: Tree) -> list[str]:
    """Every import a layer may not make, as 'module:line imports target'."""
    bad = []
    for name in tree.modules:
        layer = tree.layer(name)
        for target, line in tree.imports(name):
            for no in FORBIDDEN[layer]:
                if (target == no or target.startswith(no + ".")) and not (
                        layer == "scenarios" and target.startswith("shoal.scenarios")):
                    bad.append(f"{name}:{line} ({layer}) imports {target}")
    return bad


def unresolved_imports(tree: Tree) -> list[str]:
    """Imports of ``shoal...`` that name no module of the tree (a stale path after a move,
    e.g. ``shoal.launch.inproc.runner.runner``), as 'module:line imports target'."""
    return [f"{name}:{line} imports {target}" for name in tree.modules
            for target, line in tree.imports(name)
            if target.split(".")[0] == "shoal" and target not in tree.modules]


def launcher_order(tree: Tree, allowed: dict[str, set[str]] = LAUNCH_MAY_IMPORT) -> list[str]:
    """Imports between the launcher's subpackages that :data:`LAUNCH_MAY_IMPORT` does not
    allow, as 'module:line (from -> to) imports target'."""
    def sub(name: str) -> str | None:
        parts = name.split(".")
        return parts[2] if len(parts) > 2 and parts[:2] == ["shoal", "launch"] else None
    bad = []
    for name in tree.modules:
        a = sub(name)
        for target, line in tree.imports(name):
            b = sub(target)
            if a and b and a != b and b not in allowed.get(a, set()):
                bad.append(f"{name}:{line} ({a} -> {b}) imports {target}")
    return bad


def import_cycles(tree: Tree) -> list[list[str]]:
    """Strongly connected components of more than one module (or a module importing itself)
    of the tree's import graph (function-level imports included)."""
    names = sorted(tree.modules)
    index = {n: i for i, n in enumerate(names)}
    edges = {(index[a], index[t]) for a in names for t, _ in tree.imports(a) if t in index}
    if not edges:
        return []
    src, dst = map(np.array, zip(*sorted(edges), strict=True))
    graph = csr_matrix((np.ones(len(src)), (src, dst)), shape=(len(names), len(names)))
    _, label = connected_components(graph, directed=True, connection="strong")
    groups: dict[int, list[str]] = {}
    for n, lab in zip(names, label, strict=True):
        groups.setdefault(int(lab), []).append(n)
    selfloops = [[names[a]] for a, b in edges if a == b]
    return [g for g in groups.values() if len(g) > 1] + selfloops


def oversized(tree: Tree, allowed: dict[str, str] = {}) -> list[str]:  # noqa: B006 - read only
    """Files over MAX_FILE_LINES and functions over MAX_FUNCTION_LINES, as 'path[:name] N'
    (paths relative to the tree's root), except those ``allowed`` names."""
    out = []
    for path, mod, _ in tree.modules.values():
        rel = path.relative_to(tree.root).as_posix()
        n = len(path.read_text().splitlines())
        if n > MAX_FILE_LINES and rel not in allowed:
            out.append(f"{rel} {n} lines")
        for node in ast.walk(mod):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                k = node.end_lineno - node.lineno + 1
                if k > MAX_FUNCTION_LINES and f"{rel}:{node.name}" not in allowed:
                    out.append(f"{rel}:{node.name} (line {node.lineno}) {k} lines")
    return out


@functools.cache
def project() -> Tree:
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return Tree.read(ROOT, conf["tool"]["setuptools"]["package-dir"])


# ---------------------------------------------------------------- the project
def test_the_project_tree_is_complete():
    t = project()
    for name in ("shoal.scenario", "shoal.vehicle.host", "shoal.world.sim", "shoal.agents.process",
                 "shoal.launch.cli", "shoal.launch.processes.launch", "shoal.proc.signals"):
        assert name in t.modules, name
    assert t.layer("shoal.world.sim") == "world" and t.layer("shoal.vehicle.host") == "core"


def test_no_layer_imports_what_it_may_not():
    assert forbidden_imports(project()) == []


def test_there_is_no_import_cycle():
    assert import_cycles(project()) == []


def test_every_shoal_import_names_a_module_of_the_tree():
    assert unresolved_imports(project()) == []


def test_the_launcher_subpackages_import_in_the_order_of_a_run():
    assert launcher_order(project()) == []


def test_no_file_over_400_lines_and_no_function_over_60():
    assert oversized(project(), SRC_ALLOWED) == []


def test_the_allow_list_names_only_real_offenders_in_src():
    """An allowance that no longer matches an offender must go (the list only shrinks)."""
    now = set(oversized(project()))
    for key in SRC_ALLOWED:
        assert key.startswith("src/"), key
        assert any(o.startswith(key + " ") or o.startswith(key + " (") for o in now), key


# ---------------------------------------------------------------- the checker itself
FAKE_DIRS = {"shoal": "src/shoal", "shoal.world": "world", "shoal.agents": "agents",
             "shoal.launch": "launch", "shoal.proc": "proc"}


def fake_tree(tmp_path: Path, files: dict[str, str]) -> Tree:
    for rel, text in {"src/shoal/__init__.py": "", "world/__init__.py": "",
                      "agents/__init__.py": "", "launch/__init__.py": "", "proc/__init__.py": "",
                      **files}.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return Tree.read(tmp_path, FAKE_DIRS)


def test_a_clean_fake_tree_passes(tmp_path):
    t = fake_tree(tmp_path, {"src/shoal/a.py": "import numpy\n",
                             "world/w.py": "from shoal import a\nfrom shoal.proc import s\n",
                             "proc/s.py": "import signal\n",
                             "launch/l.py": "from shoal.world import w\nfrom shoal.agents import *\n"})
    assert forbidden_imports(t) == [] and import_cycles(t) == [] and oversized(t) == []


def test_planted_upward_and_sideways_imports_are_reported(tmp_path):
    t = fake_tree(tmp_path, {
        "src/shoal/a.py": "def f():\n    import zenoh\n",
        "src/shoal/b.py": "from shoal.launch import l\n",
        "src/shoal/c.py": "import shoal.proc.s\n",
        "world/w.py": "from shoal.agents import g\n",
        "agents/g.py": "from shoal.launch.l import x\n",
        "proc/s.py": "from shoal.world import w\n",
        "launch/l.py": "x = 1\n"})
    bad = forbidden_imports(t)
    for needle in ("shoal.a:2 (core) imports zenoh", "shoal.b:1 (core) imports shoal.launch.l",
                   "shoal.c:1 (core) imports shoal.proc.s", "shoal.world.w:1 (world) imports "
                   "shoal.agents.g", "shoal.agents.g:1 (agents) imports shoal.launch.l",
                   "shoal.proc.s:1 (proc) imports shoal.world.w"):
        assert needle in bad, (needle, bad)
    assert len(bad) == 6


def test_a_cycle_hidden_in_a_function_level_relative_import_is_found(tmp_path):
    t = fake_tree(tmp_path, {
        "launch/__init__.py": "",
        "launch/faults.py": "def run():\n    from .inproc import R\n",
        "launch/inproc.py": "from shoal.launch import safety\nR = 1\n",
        "launch/safety.py": "def f():\n    from . import faults\n",
        "launch/other.py": "from shoal.launch import faults\n"})
    assert import_cycles(t) == [["shoal.launch.faults", "shoal.launch.inproc",
                                 "shoal.launch.safety"]]


def test_a_stale_import_path_and_an_upward_launcher_import_are_reported(tmp_path):
    t = fake_tree(tmp_path, {
        "launch/inproc/__init__.py": "", "launch/inproc/runner.py": "R = 1\n",
        "launch/analysis/__init__.py": "",
        "launch/analysis/report.py": "def f():\n    from shoal.launch.inproc import runner\n",
        "launch/inproc/x.py": "from shoal.launch.inproc.runner.runner import R\n"})
    assert unresolved_imports(t) == ["shoal.launch.inproc.x:1 imports "
                                     "shoal.launch.inproc.runner.runner"]
    assert launcher_order(t) == ["shoal.launch.analysis.report:2 (analysis -> inproc) imports "
                                 "shoal.launch.inproc.runner"]
    assert launcher_order(t, {"analysis": {"inproc"}}) == []


def test_oversized_files_and_functions_are_reported_unless_allowed(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(60))
    t = fake_tree(tmp_path, {"world/big.py": "\n" * 401,
                             "launch/f.py": f"def long():\n{body}\n\ndef short():\n    pass\n"})
    assert sorted(oversized(t)) == ["launch/f.py:long (line 1) 61 lines", "world/big.py 401 lines"]
    assert oversized(t, {"world/big.py": "file", "launch/f.py:long": "function"}) == []
