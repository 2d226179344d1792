"""The package's structure: no import cycle (imports inside functions included), every declared
dependency imported by the code, nothing that points outside the repository, a clean linter."""

import ast
import re
import shutil
import subprocess
import sys
import tomllib

import pytest

from conftest import ROOT

PKG = ROOT / "afc_jax"


def module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def internal_imports(path):
    """Every afc_jax module that ``path`` imports, at module level or inside a function."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("afc_jax")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("afc_jax"):
                out.add(mod)
                out |= {f"{mod}.{a.name}" for a in node.names}  # `from . import distributed`
    return out


def graph():
    mods = {module_name(p): p for p in PKG.rglob("*.py")}
    return {m: {d for d in internal_imports(p) if d in mods and d != m and not m.startswith(d + ".")}
            for m, p in mods.items()}


def test_no_import_cycle():
    g = graph()
    g = {m: {d for d in deps if not d.endswith("__init__")} for m, deps in g.items()}
    # a package's __init__ re-exports its modules: edges into a package from its own modules are not cycles
    state, cycle = {}, []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(g.get(m, ())):
            if d == "afc_jax" or m == "afc_jax" or (d.startswith(m + ".") and m != d):
                continue
            if state.get(d) == 1:
                cycle.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    assert cycle == [], " -> ".join(cycle[0])


IMPORT_NAME = {"jax": "jax", "numpy": "numpy", "matplotlib": "matplotlib", "equinox": "equinox",
               "jaxtyping": "jaxtyping", "tqdm": "tqdm", "orjson": "orjson", "optax": "optax", "mujoco": "mujoco",
               "dask": "distributed", "shapely": "shapely", "trimesh": "trimesh", "scipy": "scipy",
               "flatbuffers": "flatbuffers"}


def _name(requirement: str) -> str:
    """The distribution name of a requirement string (``"numpy>=1.26"`` -> ``"numpy"``)."""
    return re.split(r"[<>=!\[ ;(]", requirement)[0]


CONSTRAINTS = {"ml_dtypes": "jax"}  # declared only to exclude a release of a dependency of the named package


def test_constraints_only_exclude_releases_of_a_dependency_of_a_dependency():
    """A package declared but not imported must be a requirement of the package named in CONSTRAINTS, and
    its specifier may only exclude releases (``!=``): it narrows what pip picks, never widens or pins it."""
    import importlib.metadata as md

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert set(CONSTRAINTS) <= {_name(d) for d in meta["dependencies"]}
    for dep in meta["dependencies"]:
        name = _name(dep)
        if name in CONSTRAINTS:
            spec = dep[len(name):].replace(" ", "")
            assert spec and all(part.startswith("!=") for part in spec.split(",")), dep
            required = [_name(r).replace("-", "_") for r in md.requires(CONSTRAINTS[name])]
            assert name in required, f"{name} is no longer a requirement of {CONSTRAINTS[name]}"


def test_every_dependency_is_imported():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = [meta["optional-dependencies"][k] for k in ("mujoco", "cluster", "shapes", "sampling")]
    declared = [_name(d) for d in meta["dependencies"] + [d for extra in extras for d in extra]]
    used = set()
    for p in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                used |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                used.add(node.module.split(".")[0])
    missing = [d for d in declared if d not in CONSTRAINTS and IMPORT_NAME[d] not in used]
    assert missing == []
    assert "jaxopt" not in declared


def test_nothing_points_outside_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    bad = []
    for f in files:
        if f.endswith((".py", ".md", ".toml", ".txt")) or f.startswith(".ci/"):
            text = (ROOT / f).read_text(errors="replace")
            if re.search(r"\.\./shared|shared/(notes|cases|paper)", text):
                bad.append(f)
    assert bad == []


@pytest.mark.skipif(shutil.which("ruff") is None and not (ROOT / ".venv" / "bin" / "ruff").exists(),
                    reason="ruff is in the test extra")
def test_ruff_is_clean():
    p = subprocess.run([sys.executable, "-m", "ruff", "check", "."], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-3000:]
