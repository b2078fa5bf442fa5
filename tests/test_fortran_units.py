"""Pure-Fortran unit tests (ftest/*.f90), registered with meson (suite "fortran"): this test runs
`meson test` in the package's build tree (the editable install's build/), which builds them
against the core library. Without a build tree (an installed wheel) the kernel test is compiled
with gfortran directly."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _build_dir() -> Path | None:
    trees = sorted(p.parent for p in (REPO / "build").glob("*/build.ninja")) if (REPO / "build").is_dir() else []
    return trees[0] if trees else None


def _meson() -> str | None:
    local = Path(sys.executable).parent / "meson"
    return str(local) if local.is_file() else shutil.which("meson")


@pytest.mark.skipif(_build_dir() is None or _meson() is None, reason="no meson build tree (not an editable install)")
def test_fortran_units_through_meson():
    import sphysics_rough  # noqa: F401  (an import brings the editable build up to date first)
    env = dict(os.environ, PATH=str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))
    proc = subprocess.run([_meson(), "test", "-C", str(_build_dir()), "--suite", "fortran", "--print-errorlogs"],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    log = (_build_dir() / "meson-logs" / "testlog.txt").read_text()
    assert "integral" in log and "all core unit checks passed" in log


@pytest.mark.skipif(shutil.which("gfortran") is None, reason="gfortran is not installed")
def test_kernel_normalisation_compiled_directly(tmp_path):
    # the options module and the kernels' specialised routines are generated, as in the meson build
    subprocess.run([sys.executable, str(REPO / "tools" / "gen_core.py"),
                    str(REPO / "python" / "sphysics_rough" / "model" / "core_options.toml"),
                    str(REPO / "fortran" / "sph_options_relations.inc"),
                    str(REPO / "fortran" / "specialisations.toml"), str(tmp_path), "sph_options.f90"], check=True)
    # and the core manifest's module, which sph_kinds uses
    subprocess.run([sys.executable, str(REPO / "tools" / "gen_manifest.py"),
                    str(REPO / "python" / "sphysics_rough" / "model" / "core_manifest.toml"),
                    str(tmp_path / "sph_manifest.f90")], check=True)
    sources = ([str(tmp_path / "sph_manifest.f90"), str(REPO / "fortran" / "sph_kinds.f90"), str(tmp_path / "sph_options.f90"),
                str(REPO / "fortran" / "sph_kernels.f90"), str(tmp_path / "sph_kernels_specialised.f90"),
                str(REPO / "ftest" / "test_kernels.f90")])
    exe = tmp_path / "test_kernels"
    subprocess.run(["gfortran", "-std=f2008", "-O2", "-fopenmp", "-J", str(tmp_path), "-I",
                    str(REPO / "fortran"), *sources, "-o", str(exe)], check=True, cwd=tmp_path)
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "integral" in out.stdout
