"""Optional extras (sphysics_rough.extras): a feature whose extra is missing says in one line which
``pip install`` fixes it, instead of an ImportError traceback; no module of the package imports an
extra's module when it is imported itself."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from sphysics_rough import extras
from sphysics_rough.errors import MissingExtra

PKG = Path(__file__).resolve().parents[1] / "python" / "sphysics_rough"
OPTIONAL = {m for names, _ in extras.EXTRAS.values() for m in names}


def _without(modules, code: str) -> subprocess.CompletedProcess:
    """``code`` run in a fresh interpreter where ``modules`` cannot be imported (as if not installed)."""
    block = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in modules)
    return subprocess.run([sys.executable, "-c", block + code], capture_output=True, text=True, timeout=300)


def test_sweep_without_the_sweep_extra_is_one_line_naming_the_pip_install(tmp_path):
    out = _without(["dask", "distributed", "pyarrow"],
                   "from sphysics_rough import command\n"
                   f"sys.exit(command.main(['sweep', 'still_water', '--quick', '--set', 'geometry.dx=0.05', "
                   f"'--out', {str(tmp_path / 'sw')!r}]))")
    assert out.returncode == 2, out.stderr[-2000:]
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert "pip install 'sphysics_rough[sweep]'" in out.stderr and "pyarrow" in out.stderr


def test_calibrate_and_ensembles_without_the_sweep_extra(tmp_path):
    out = _without(["distributed", "pyarrow"],
                   "from sphysics_rough import command\n"
                   f"sys.exit(command.main(['calibrate', '--conditions', '8', '--predict', '2', '--out', "
                   f"{str(tmp_path / 'cal')!r}]))")
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr[-2000:]
    assert "pip install 'sphysics_rough[sweep]'" in out.stderr
    out = _without(["pyarrow"], "from sphysics_rough import command\n"
                                f"sys.exit(command.main(['ensembles', {str(tmp_path)!r}]))")
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr[-2000:]
    assert "pyarrow from the optional [sweep] extra" in out.stderr


def test_vtk_export_and_xarray_datasets_without_their_extras(tmp_path):
    out = _without(["meshio"], "from sphysics_rough.core import export\n"
                               f"export.write_vtk({str(tmp_path)!r})")
    assert "MissingExtra: export --vtk (VTU files) needs meshio from the optional [vtk] extra" in out.stderr
    assert "pip install 'sphysics_rough[vtk]'" in out.stderr
    out = _without(["xarray"], "from sphysics_rough.instruments.run_folder import Run\nRun.probe_dataset(None)")
    assert "pip install 'sphysics_rough[xarray]'" in out.stderr


def test_missing_extra_is_an_import_error_and_a_value_error():
    with pytest.raises(MissingExtra) as err:
        extras.module("no_such_module_of_sphysics", "vtk", "a feature")
    assert isinstance(err.value, ImportError) and isinstance(err.value, ValueError)
    assert str(err.value) == ("a feature needs no_such_module_of_sphysics from the optional [vtk] extra, which is not "
                              "installed: pip install 'sphysics_rough[vtk]'")
    assert "[sweep]" in extras.hint_for(ModuleNotFoundError("No module named 'dask'", name="dask.array"))
    assert extras.hint_for(ModuleNotFoundError("x", name="numpy")) is None
    assert extras.hint_for(ValueError("x")) is None


def test_every_extra_is_declared_in_pyproject():
    try:
        import tomllib
    except ModuleNotFoundError:   # Python 3.10
        import tomli as tomllib
    declared = tomllib.loads((PKG.parents[1] / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert set(extras.EXTRAS) <= set(declared)


def test_no_module_imports_an_extra_when_it_is_imported():
    """An extra's module is imported only inside the functions that need it (after extras.require
    or through extras.module), so that the package without the extra imports and names it in one line."""
    bad = []
    for path in PKG.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            for sub in ast.walk(node) if isinstance(node, (ast.Try, ast.If)) else [node]:
                names = ([a.name for a in sub.names] if isinstance(sub, ast.Import) else
                         [sub.module or ""] if isinstance(sub, ast.ImportFrom) and not sub.level else [])
                bad += [f"{path.relative_to(PKG)}: {n}" for n in names if n.split(".")[0] in OPTIONAL]
    assert not bad, bad
