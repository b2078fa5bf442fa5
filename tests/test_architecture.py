"""The package's layers (docs/architecture.md): no import cycles, imports only downwards, no
private names imported from another module. Read from the sources: every import is an edge, those
inside functions and those under ``if TYPE_CHECKING:`` included (a type checker or a later
run-time import follows them as well), relative and absolute (``sphysics_rough.x``) alike."""
import ast
import sys
import textwrap
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "python" / "sphysics_rough"
#: a layer may import the layers after it in this list, never those before it
LAYERS = ["", "studies", "legacy", "instruments", "core", "model"]   # "" = the top-level command modules
BOTTOM = {"errors", "version", "cli", "extras"}                                 # top-level modules every layer may use
GENERATED = {"_fortran", "_core", "_build_info"}                      # the f90wrap and f2py modules, meson's build info


def _modules(root: Path = PKG) -> dict[str, Path]:
    out = {}
    for p in root.rglob("*.py"):
        parts = p.relative_to(root).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(name: str, path: Path, modules: dict, top: str = PKG.name) -> set[tuple[str, str]]:
    """(imported module, imported name) pairs of one module: every import statement of the
    package's own modules, wherever it stands (module level, a function, an ``if TYPE_CHECKING:``
    block)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else ".".join(name.split(".")[:-1])
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):   # import sphysics_rough.x.y
            for alias in node.names:
                if alias.name == top or alias.name.startswith(top + "."):
                    sub = alias.name[len(top) + 1:]
                    if sub.split(".")[-1] not in GENERATED:
                        out.add((sub, ""))
            continue
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:                     # from .x import y
            base = package.split(".") if package else []
            base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
            base_name = ".".join(base + ([node.module] if node.module else []))
        elif node.module == top or (node.module or "").startswith(top + "."):   # from sphysics_rough.x import y
            base_name = node.module[len(top) + 1:]
        else:
            continue
        for alias in node.names:
            sub = f"{base_name}.{alias.name}" if base_name else alias.name
            if alias.name in GENERATED:
                continue
            out.add((sub, "") if sub in modules else (base_name, alias.name))
    return out


def _graph(root: Path = PKG):
    modules = _modules(root)
    return modules, {m: _imports(m, p, modules, root.name) for m, p in modules.items()}


def _layer(module: str) -> str:
    head = module.split(".")[0]
    return head if head in LAYERS else ""


def _cycles(modules: dict, imports: dict) -> list[list[str]]:
    """The import circles of the graph, each as its modules from one back to itself (the package
    __init__ is left out as a target: it re-exports the public API lazily, by name)."""
    edges = {m: sorted({t for t, _ in imports[m] if t in modules and t != m and t != ""}) for m in modules}
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for t in edges[m]:
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t, stack + [t])
        state[m] = 2

    for m in sorted(modules):
        if m not in state:
            visit(m, [m])
    return cycles


def test_no_import_cycles():
    cycles = _cycles(*_graph())
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_cycle_finder_sees_every_kind_of_import(tmp_path):
    """The reader counts a type-checking-only import, a function-level import and an absolute
    import as edges: the three close a circle (as config -> core_schema -> profiles -> config did)."""
    root = tmp_path / PKG.name
    files = {
        "__init__.py": "",
        "model/__init__.py": "",
        "model/a.py": "from . import b\n",
        "model/b.py": "def f():\n    from .c import g\n    return g\n",
        "model/c.py": ("from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from .a import A\n\n"
                       "def g():\n    return 1\n"),
        "model/d.py": f"import {PKG.name}.model.e\n",
        "model/e.py": f"def h():\n    from {PKG.name}.model.d import x\n",
    }
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(textwrap.dedent(text))
    cycles = _cycles(*_graph(root))
    assert ["model.a", "model.b", "model.c", "model.a"] in cycles
    assert ["model.d", "model.e", "model.d"] in cycles
    assert len(cycles) == 2
    # without the type-checking import, no circle through a, b, c
    (root / "model/c.py").write_text("def g():\n    return 1\n")
    assert _cycles(*_graph(root)) == [["model.d", "model.e", "model.d"]]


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


# -- the model's constants, each written once (sphysics_rough.model.constants) ----------------------
#: value -> its one home: a literal of this value anywhere else in the package is a restated copy
CONSTANTS = {0.41: "KAPPA", 8.5: "C_ROUGH"}
CONSTANTS_HOME = "model.constants"


def _docstrings(tree) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                out.add(id(first.value))
    return out


def _stray_constants(root: Path = PKG) -> list[str]:
    """Every literal of a constant's value outside its home module: a number (0.41, 8.5), or the
    value written into a message or an f-string's text (docstrings, which describe the laws, and
    comments are left alone)."""
    import re
    texts = {v: re.compile(rf"(?<![0-9.]){re.escape(repr(v))}(?![0-9])") for v in CONSTANTS}
    bad = []
    for name, path in sorted(_modules(root).items()):
        if name == CONSTANTS_HOME:
            continue
        tree = ast.parse(path.read_text())
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            if not isinstance(node, ast.Constant) or id(node) in docs:
                continue
            v = node.value
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v in CONSTANTS:
                bad.append(f"{path.relative_to(root.parent)}:{node.lineno}: {v!r} (use {CONSTANTS_HOME}.{CONSTANTS[v]})")
            elif isinstance(v, str):
                for c, pattern in texts.items():
                    if pattern.search(v):
                        bad.append(f"{path.relative_to(root.parent)}:{node.lineno}: {c!r} in the text {v[:60]!r} "
                                   f"(format {CONSTANTS_HOME}.{CONSTANTS[c]} into it)")
    return bad


def test_kappa_and_the_log_law_constant_are_written_once():
    """kappa = 0.41 and the rough log law's 8.5 live in model/constants.py; every other module of the
    package imports them (a second copy could drift from the one the core and the fits use)."""
    bad = _stray_constants()
    assert not bad, "restated constants:\n" + "\n".join(bad)


def test_the_constants_scan_finds_a_restated_kappa(tmp_path):
    root = tmp_path / PKG.name
    (root / "model").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "model" / "__init__.py").write_text("")
    (root / "model" / "constants.py").write_text("KAPPA = 0.41\nC_ROUGH = 8.5\n")
    (root / "model" / "law.py").write_text(textwrap.dedent('''\
        """u = u*/kappa ln(y/ks) + 8.5 u*, kappa = 0.41 (a docstring may say so)"""
        def u(us, y, kappa=0.41):
            return us / 0.41 * y + 8.5 * us
        def text(n):
            return f"U = (u*/0.41) ln(y/ks) over {n} points; 0.415 and 18.5 are other numbers"
        '''))
    bad = _stray_constants(root)
    assert sorted(b.split(":")[1] for b in bad) == ["2", "3", "3", "5"], bad


def test_the_core_has_the_same_kappa():
    """kappa reaches the Fortran core from the core manifest (the generated sph_manifest), the
    module Python's KAPPA reads too: the hand-written core keeps no copy of it."""
    import re
    sys.path.insert(0, str(PKG.parents[1] / "tools"))
    import gen_manifest
    from sphysics_rough.model import core_manifest
    from sphysics_rough.model.constants import KAPPA
    generated = gen_manifest.fortran(gen_manifest.tomllib.loads(core_manifest.MANIFEST_FILE.read_text()))
    assert re.findall(r"::\s*kappa\s*=\s*([0-9.eE+-]+)_real64", generated) == [repr(KAPPA)]
    for path in (PKG.parents[1] / "fortran").glob("*.f90"):
        assert not re.search(r"parameter\s*::\s*kappa\s*=", path.read_text(), flags=re.I), path


#: the most lines a function of the instruments layer may take (the report's analyse and markdown
#: were 159 and 125 lines: named steps read and test better than one long body)
LONGEST_FUNCTION = 60


def test_the_instruments_have_no_long_functions():
    long = []
    for name, path in sorted(_modules().items()):
        if _layer(name) != "instruments":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > LONGEST_FUNCTION:
                    long.append(f"{path.relative_to(PKG.parent)}:{node.lineno}: {node.name} has {n} lines")
    assert not long, f"functions over {LONGEST_FUNCTION} lines:\n" + "\n".join(long)
