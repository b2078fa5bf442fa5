"""The package's layers (docs/architecture.md): no import cycles, imports only downwards, no
private names imported from another module. Read from the sources (every import, those inside
functions included; type-checking-only imports left out)."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "python" / "sphysics_rough"
#: a layer may import the layers after it in this list, never those before it
LAYERS = ["", "studies", "legacy", "instruments", "core", "model"]   # "" = the top-level command modules
BOTTOM = {"errors", "version", "cli"}                                 # top-level modules every layer may use
GENERATED = {"_fortran", "_core"}                                     # the f90wrap and f2py modules


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = p.relative_to(PKG).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(name: str, path: Path, modules: dict) -> set[tuple[str, str]]:
    """(imported module, imported name) pairs of one module."""
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):   # `if TYPE_CHECKING:` blocks
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            skip |= {id(n) for b in node.body for n in ast.walk(b)}
    package = name if path.name == "__init__.py" else ".".join(name.split(".")[:-1])
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip or not isinstance(node, ast.ImportFrom) or not node.level:
            continue
        base = package.split(".") if package else []
        base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
        base_name = ".".join(base + ([node.module] if node.module else []))
        for alias in node.names:
            sub = f"{base_name}.{alias.name}" if base_name else alias.name
            if alias.name in GENERATED:
                continue
            out.add((sub, "") if sub in modules else (base_name, alias.name))
    return out


def _graph():
    modules = _modules()
    return modules, {m: _imports(m, p, modules) for m, p in modules.items()}


def _layer(module: str) -> str:
    head = module.split(".")[0]
    return head if head in LAYERS else ""


def test_no_import_cycles():
    modules, imports = _graph()
    edges = {m: {t for t, _ in imports[m] if t in modules and t != m and t != ""} for m in modules}
    # the package __init__ re-exports the public API; importing it from inside is an edge too
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for t in edges[m]:
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t, stack + [t])
        state[m] = 2

    for m in modules:
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_layers_import_only_downwards():
    modules, imports = _graph()
    bad = []
    for m, targets in imports.items():
        for t, _ in targets:
            if t in BOTTOM or t not in modules or t == "":
                continue
            lm, lt = _layer(m), _layer(t)
            if LAYERS.index(lt) < LAYERS.index(lm):
                bad.append(f"{m} ({lm or 'top'}) imports {t} ({lt or 'top'})")
    assert not bad, "\n".join(bad)


def test_no_private_names_across_modules():
    modules, imports = _graph()
    bad = [f"{m} imports {t}.{name}" for m, targets in imports.items() for t, name in targets
           if name.startswith("_") and not name.startswith("__") and t.split(".")[0] != m.split(".")[0]
           and t != m]
    assert not bad, "\n".join(bad)


def test_the_layers_exist():
    modules = _modules()
    for layer in LAYERS[1:]:
        assert layer in modules, layer
    assert len([m for m in modules if m.startswith("model.")]) >= 5


def test_the_imports_in_the_readme_and_docs_work():
    """Every import line of the python code blocks in README.md and docs/ names a real module and
    name (a moved module would leave a user's first copy-paste broken)."""
    import re
    import subprocess
    import sys
    root = PKG.parents[1]
    lines = set()
    for path in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        for block in re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S):
            lines |= {ln.strip() for ln in block.splitlines()
                      if re.match(r"\s*(from sphysics_rough\S* import |import sphysics_rough)", ln)}
    assert len(lines) >= 3
    code = "\n".join(sorted(lines))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, code + "\n" + proc.stderr[-1500:]
