"""Every third-party module the project imports is declared in pyproject.toml (the package's
own imports in the core dependencies, the scripts' and tests' in the core or an extra), and
constraints.txt (the tested set) meets the declared bounds."""

from __future__ import annotations

import ast
import importlib.metadata
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: import name -> distribution name, where they differ
DIST_OF = {"pinocchio": "pin", "umsgpack": "u-msgpack-python", "zmq": "pyzmq",
           "PIL": "pillow", "line_profiler": "line-profiler"}


def _extra_distributions(req: Requirement) -> dict[str, Requirement]:
    """The distributions an installed requirement's extras bring in (``dask[distributed]``:
    ``distributed``), read from its metadata."""
    out = {}
    if not req.extras or canonicalize_name(req.name) == "pinwalk":  # pinwalk[x]: _extra
        return out
    for line in importlib.metadata.requires(req.name) or ():
        r = Requirement(line)
        if r.marker is not None and any(r.marker.evaluate({"extra": e}) for e in req.extras):
            out[canonicalize_name(r.name)] = r
    return out


def _requirements(names) -> dict[str, Requirement]:
    out = {}
    for r in map(Requirement, names):
        out[canonicalize_name(r.name)] = r
        for dist, sub in _extra_distributions(r).items():
            out.setdefault(dist, sub)
    return out


CORE = _requirements(PYPROJECT["project"]["dependencies"])
EXTRAS = {k: _requirements(v) for k, v in PYPROJECT["project"]["optional-dependencies"].items()}
BUILD = _requirements(PYPROJECT["build-system"]["requires"])


def _extra(name: str) -> set[str]:
    """Distributions an extra brings in, following ``pinwalk[other]`` self-references."""
    out = set()
    for dist, req in EXTRAS[name].items():
        if dist == "pinwalk":
            for e in req.extras:
                out |= _extra(e)
        else:
            out.add(dist)
    return out


def _third_party_imports(paths, local: set[str]) -> dict[str, list[str]]:
    """{distribution: [where]} of every absolute import that is neither stdlib nor local."""
    found: dict[str, list[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods = [node.module]
            else:
                continue
            for m in mods:
                top = m.split(".")[0]
                if top in sys.stdlib_module_names or top in local:
                    continue
                dist = canonicalize_name(DIST_OF.get(top, top))
                found.setdefault(dist, []).append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return found


def _imports_in_functions(path: Path) -> set[int]:
    """Line numbers of the import statements of ``path`` made inside a function (lazy)."""
    lines = set()
    for fn in ast.walk(ast.parse(path.read_text())):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines |= {n.lineno for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
    return lines


def test_the_package_imports_only_core_dependencies():
    """The package imports its core dependencies; an optional extra's distribution (mujoco)
    only inside a function, so ``import pinwalk`` works without the extra."""
    found = _third_party_imports(sorted((ROOT / "pinwalk").rglob("*.py")), {"pinwalk"})
    optional = {d for e in EXTRAS for d in _extra(e)}
    lazy = {}
    for d in [d for d in found if d not in CORE and d in optional]:
        where = [w.rsplit(":", 1) for w in found[d]]
        if all(int(n) in _imports_in_functions(ROOT / f) for f, n in where):
            lazy[d] = found.pop(d)
    missing = {d: w for d, w in found.items() if d not in CORE}
    assert not missing, f"imported by pinwalk/ but not in [project] dependencies (or, for an " \
        f"extra, not only inside a function): {missing}"
    assert set(lazy) <= {"mujoco"}, lazy  # the one optional engine, behind its extra
    assert {"pin", "proxsuite", "numpy", "scipy", "matplotlib", "meshcat", "u-msgpack-python",
            "pyzmq", "tqdm"} <= set(found)  # the scan sees the imports it must see


def test_scripts_and_tests_import_only_declared_distributions():
    local = {"pinwalk", "markers", "conftest"} | {p.stem for p in (ROOT / "tests").glob("*.py")}
    declared = set(CORE) | set(BUILD) | {d for e in EXTRAS for d in _extra(e)}
    paths = sorted((ROOT / "scripts").glob("*.py")) + sorted((ROOT / "tests").glob("*.py")) + [
        ROOT / "setup.py"]
    found = _third_party_imports(paths, local)
    missing = {d: w for d, w in found.items() if d not in declared}
    assert not missing, f"imported but declared nowhere in pyproject.toml: {missing}"
    tests = _third_party_imports(sorted((ROOT / "tests").glob("*.py")), local)
    dev = set(CORE) | _extra("dev")
    assert not {d for d in tests if d not in dev}, "a test needs a distribution outside [dev]"


def test_the_dev_extra_installs_every_extra_the_tests_need():
    assert "example-robot-data" in _extra("dev")  # the Talos tests run in CI
    assert "mujoco" in _extra("dev")  # and the MuJoCo ones (tests/test_mujoco.py)


def test_constraints_meet_the_declared_bounds():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            r = Requirement(line)
            (spec,) = r.specifier
            assert spec.operator == "==", line
            pins[canonicalize_name(r.name)] = spec.version
    for group in (CORE, *EXTRAS.values()):
        for dist, req in group.items():
            # profile and dashboard (line-profiler, bokeh): not in the tested set
            if dist in ("pinwalk", "line-profiler", "bokeh"):
                continue
            assert dist in pins, f"{dist} is declared but has no tested version"
            assert req.specifier.contains(pins[dist], prereleases=True), (
                f"constraints.txt pins {dist}=={pins[dist]}, outside {req.specifier}")
