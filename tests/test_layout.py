"""The package's layers (docs/ARCHITECTURE.md): no import circles, no upward import, and an
import inside a function only where it keeps a light command from loading a heavy dependency
(marked ``# lazy: <why>``)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pinwalk

PKG = Path(pinwalk.__file__).resolve().parent

#: layer of each part of the package; an import must go to a strictly lower layer, or stay
#: inside its own sub-package (stabilizers and multibody share a layer and never import
#: each other: a stabilizer knows nothing of a robot)
LAYERS = {
    "pinwalk.errors": 0, "pinwalk.progress": 0, "pinwalk.signals": 0,
    "pinwalk.params": 1,
    "pinwalk.lipm": 2,
    "pinwalk.stabilizers": 3, "pinwalk.multibody": 3,
    "pinwalk.plants": 4,
    "pinwalk.gait": 5,
    "pinwalk.output": 6, "pinwalk.arguments": 6,
    "pinwalk.studies": 7,
    "pinwalk.cli": 8, "pinwalk.api": 8,
    "pinwalk": 9,  # the public API (pinwalk/__init__.py) may gather anything
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _part(mod: str) -> str:
    """The LAYERS key a module belongs to (its longest listed prefix)."""
    best = None
    for key in LAYERS:
        if mod == key or mod.startswith(key + "."):
            if best is None or len(key) > len(best):
                best = key
    assert best is not None, f"module {mod} is in no layer of tests/test_layout.py"
    return best


def _imports():
    """(importer, imported module, line, nested in a function, marked lazy) for every import of
    a pinwalk module, plus the nested third-party ones (for the lazy-marker check)."""
    out = []
    for path in sorted(PKG.rglob("*.py")):
        src = path.read_text()
        lines = src.splitlines()
        tree = ast.parse(src)
        me = _module_name(path)
        nested = set()
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                nested |= {id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import,
                                                                         ast.ImportFrom))}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:  # relative imports resolve against the package
                    base = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    mods = [".".join(base + ([node.module] if node.module else []))]
                else:
                    mods = [node.module]
                if node.module is None or mods[0] == "pinwalk":  # from pinwalk import x
                    mods = [f"{mods[0]}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            k = node.lineno - 1
            while k > 0 and lines[k - 1].lstrip().startswith(("from ", "import ")):
                k -= 1  # the first line of a group of consecutive imports
            marked = "# lazy:" in lines[node.lineno - 1] or (k > 0 and "# lazy:" in lines[k - 1])
            for m in mods:
                out.append((me, m, f"{path.relative_to(PKG.parent)}:{node.lineno}",
                            id(node) in nested, marked))
    return out


IMPORTS = _imports()


def test_no_upward_import_between_layers():
    bad = []
    for me, mod, where, _, _ in IMPORTS:
        if not (mod == "pinwalk" or mod.startswith("pinwalk.")):
            continue
        a, b = _part(me), _part(mod)
        if a != b and LAYERS[a] <= LAYERS[b]:
            bad.append(f"{where}: {me} (layer {LAYERS[a]}) imports {mod} (layer {LAYERS[b]})")
    assert not bad, "upward or sideways imports:\n" + "\n".join(bad)


def test_no_import_circle():
    graph: dict[str, set[str]] = {}
    modules = {_module_name(p) for p in PKG.rglob("*.py")}
    for me, mod, _, _, _ in IMPORTS:
        while mod not in modules and "." in mod:  # from pinwalk.x import name
            mod = mod.rsplit(".", 1)[0]
        if mod in modules and mod != me:
            graph.setdefault(me, set()).add(mod)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(m):]
                                                                     + [m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_imports_inside_functions_are_marked_lazy():
    bad = [f"{where}: {mod}" for me, mod, where, nested, marked in IMPORTS
           if nested and not marked]
    assert not bad, ("imports inside functions without a '# lazy: <why>' comment:\n"
                     + "\n".join(bad))


def test_cli_imports_no_pinocchio_and_no_matplotlib():
    code = ("import sys, pinwalk.cli; bad = [m for m in ('pinocchio', 'matplotlib', "
            "'proxsuite', 'meshcat') if m in sys.modules]; print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"import pinwalk.cli loaded {out}"
