"""The layout rules of docs/architecture.md, checked on the source tree (static, no imports run).

Each rule is one a reviewer would otherwise have to check by eye on every change: module size,
the layer order, no import cycle, no private name used across subpackages, ``__all__`` in every
module, and a generic set library that does not know it serves a gantry.
"""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "mpc_gantry"
SETS_LIB = ROOT / "invariant_sets"
GENERATED = {"mpc_gantry.machine.generated"}
MAX_LINES = 800

#: Layers of mpc_gantry, lowest first; a module may import its own layer and the ones before it.
LAYERS = [
    {"errors", "fileio", "validation"},
    {"machine"},
    {"models"},
    {"motion"},
    {"sets"},
    {"control"},
    {"workflows"},
    {"commissioning"},
    {"reports"},
    {"testing"},
    {"cli"},
]


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules(PKG) | _modules(SETS_LIB)


def _imports(name: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, imported names, line) for every import in the file, function-level
    imports included (a cycle hidden inside a function is still a cycle)."""
    tree = ast.parse(path.read_text("utf-8"))
    pkg_parts = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                found.append((a.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg_parts[: len(pkg_parts) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.append((mod, [a.name for a in node.names], node.lineno))
    return found


def _resolve(mod: str, names: list[str]) -> list[str]:
    """The project modules an import statement depends on."""
    out = []
    if mod in MODULES:
        out.append(mod)
    for n in names:
        sub = f"{mod}.{n}"
        if sub in MODULES:
            out.append(sub)
    return out


def _layer(mod: str) -> int:
    parts = mod.split(".")
    key = parts[1] if len(parts) > 1 else ""
    for i, layer in enumerate(LAYERS):
        if key in layer:
            return i
    return len(LAYERS)  # the package __init__ (lazy public API) sits on top


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = {m: set() for m in MODULES}
    for m, p in MODULES.items():
        for mod, names, _ in _imports(m, p):
            for dep in _resolve(mod, names):
                if dep != m and not m.startswith(dep + ".") and dep != m.rsplit(".", 1)[0]:
                    g[m].add(dep)
    return g


def test_no_module_is_longer_than_800_lines_outside_generated_code():
    long = {m: n for m, p in MODULES.items()
            if m not in GENERATED and (n := len(p.read_text("utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_the_import_graph_has_no_cycle():
    g = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(g[m]):
            if d.endswith("__init__"):
                continue
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (cyc := visit(d)):
                return cyc
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if m not in state and (cyc := visit(m)):
            # A package __init__ that re-exports its own modules is not a cycle of concerns.
            if all(x.count(".") >= 1 for x in cyc) and len({x for x in cyc}) > 1:
                pytest.fail("import cycle: " + " -> ".join(cyc))


def test_every_module_imports_only_its_own_layer_and_the_layers_below():
    bad = []
    for m, p in MODULES.items():
        if not m.startswith("mpc_gantry."):
            continue
        for mod, names, line in _imports(m, p):
            for dep in _resolve(mod, names):
                if dep.startswith("mpc_gantry.") and _layer(dep) > _layer(m):
                    bad.append(f"{p.relative_to(ROOT)}:{line} imports {dep}")
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_the_set_library_imports_nothing_from_the_gantry_package_and_never_names_it():
    bad = []
    for m, p in MODULES.items():
        if not m.startswith("invariant_sets"):
            continue
        text = p.read_text("utf-8")
        if re.search("gantry", text, re.IGNORECASE):
            bad.append(f"{p.relative_to(ROOT)} mentions 'gantry'")
        for mod, _, line in _imports(m, p):
            if mod.startswith("mpc_gantry"):
                bad.append(f"{p.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def _subpackage(mod: str) -> str:
    """``mpc_gantry.control`` for ``mpc_gantry.control.mpc``; the flat set library is one."""
    parts = mod.split(".")
    return parts[0] if parts[0] == "invariant_sets" else ".".join(parts[:2])


def test_no_private_name_is_imported_across_subpackages():
    bad = []
    for m, p in MODULES.items():
        sub = _subpackage(m)
        for mod, names, line in _imports(m, p):
            if not (mod.startswith("mpc_gantry") or mod.startswith("invariant_sets")):
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    if _subpackage(mod) != sub:
                        bad.append(f"{p.relative_to(ROOT)}:{line} imports {mod}.{n}")
    assert not bad, "private names used across subpackages:\n" + "\n".join(bad)


def test_every_module_declares_its_public_names_in_dunder_all():
    missing = []
    for m, p in MODULES.items():
        if m in GENERATED or p.name == "__main__.py":
            continue
        tree = ast.parse(p.read_text("utf-8"))
        has_all = any(
            isinstance(node, ast.Assign | ast.AnnAssign)
            and any(isinstance(t, ast.Name) and t.id == "__all__"
                    for t in (node.targets if isinstance(node, ast.Assign) else [node.target]))
            for node in tree.body
        )
        if not has_all:
            missing.append(str(p.relative_to(ROOT)))
    assert not missing, "modules without __all__: " + ", ".join(missing)


def test_the_code_cites_the_projects_own_theory_not_a_page_outside_the_repository():
    bad = []
    for _, p in MODULES.items():
        for i, line in enumerate(p.read_text("utf-8").splitlines(), 1):
            if re.search(r"\bDESIGN\b", line):
                bad.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "cite docs/theory.md instead:\n" + "\n".join(bad)
    assert (ROOT / "docs" / "theory.md").is_file()


def _public_callables():
    import mpc_gantry

    for name in mpc_gantry.__all__:
        obj = getattr(mpc_gantry, name)
        if inspect.isclass(obj):
            yield name, obj
            for meth_name, meth in vars(obj).items():
                if meth_name.startswith("_"):  # __init__ is checked with the class
                    continue
                if inspect.isfunction(meth):
                    yield f"{name}.{meth_name}", meth
        elif inspect.isfunction(obj):
            yield name, obj


def _documented_parameters(doc: str) -> set[str]:
    """Parameter names in a numpydoc ``Parameters`` section (``a, b : float`` counts both)."""
    lines = inspect.cleandoc(doc).splitlines()
    names: set[str] = set()
    inside = False
    for k, line in enumerate(lines):
        if line.strip() in ("Parameters", "Attributes", "Other Parameters") and k + 1 < len(lines) \
                and set(lines[k + 1].strip()) == {"-"}:
            inside = True
            continue
        if inside and k + 1 < len(lines) and lines[k + 1].strip() and \
                set(lines[k + 1].strip()) == {"-"}:
            inside = lines[k].strip() in ("Parameters", "Attributes", "Other Parameters")
            continue
        if inside and line and not line.startswith(" "):
            head = line.split(":")[0]
            for n in head.split(","):
                names.add(n.strip().lstrip("*"))
    return names


def test_every_parameter_of_the_public_api_is_documented():
    undocumented = []
    for qual, obj in _public_callables():
        fn = obj.__init__ if inspect.isclass(obj) else obj
        if inspect.isclass(obj):
            doc = (obj.__doc__ or "") + "\n" + (fn.__doc__ or "" if fn is not object.__init__
                                                 else "")
        else:
            doc = obj.__doc__ or ""
        try:
            params = [n for n, p in inspect.signature(fn).parameters.items()
                      if n not in ("self", "cls") and not n.startswith("_")
                      and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        except (TypeError, ValueError):
            continue
        documented = _documented_parameters(doc)
        for p in params:
            if p not in documented:
                undocumented.append(f"{qual}({p})")
    assert not undocumented, "undocumented parameters: " + ", ".join(undocumented)
