"""Pure-Fortran unit tests (ftest/*.f90), compiled against the core sources and run.

They are also meson tests (`meson test -C build/cp311`); here they run with gfortran
directly so they need no build tree."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORE = ["sph_kinds.f90", "sph_options.f90", "sph_kernels.f90"]


@pytest.mark.skipif(shutil.which("gfortran") is None, reason="gfortran is not installed")
@pytest.mark.parametrize("program", sorted(p.name for p in (REPO / "ftest").glob("test_*.f90")))
def test_fortran_unit(program, tmp_path):
    # the kernels' specialised routines are generated, as in the meson build
    subprocess.run([sys.executable, str(REPO / "tools" / "gen_specialisations.py"),
                    str(REPO / "fortran" / "specialisations.toml"), str(tmp_path)], check=True)
    sources = ([str(REPO / "fortran" / s) for s in CORE] + [str(tmp_path / "sph_kernels_specialised.f90")]
               + [str(REPO / "ftest" / program)])
    exe = tmp_path / program.replace(".f90", "")
    subprocess.run(["gfortran", "-std=f2008", "-O2", "-fopenmp", "-J", str(tmp_path), "-I",
                    str(REPO / "fortran"), *sources, "-o", str(exe)], check=True, cwd=tmp_path)
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "integral" in out.stdout
