#!/usr/bin/env bash
# Sets up sphysics_rough on a fresh Debian machine: gfortran, OpenMPI and Python headers (apt,
# only if missing), a virtual environment in .venv, the build tools and the package itself
# (editable, so Fortran edits rebuild on the next import). Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v gfortran >/dev/null 2>&1 || missing+=(gfortran)
# OpenMPI: the core builds with MPI where meson finds it (one run over several processes,
# docs/parallel.md); without it the build is the one-process one
command -v mpif90 >/dev/null 2>&1 || missing+=(libopenmpi-dev openmpi-bin)
python3 -c "import ensurepip, venv" >/dev/null 2>&1 || missing+=(python3-venv)
python3 - <<'PY' || missing+=(python3-dev)
import os, sys, sysconfig
sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")) else 1)
PY
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  echo "installing with apt: ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# pip, minus this machine's harmless "Location ... is ignored" warnings; failures still fail
pip_install() { .venv/bin/python -m pip install -q "$@" 2>&1 | { grep -v "is ignored" || true; }; }

[ -x .venv/bin/python ] || python3 -m venv .venv
export PATH="$PWD/.venv/bin:$PATH"   # meson-python finds meson and ninja on PATH
pip_install --upgrade pip
pip_install meson-python meson ninja "numpy>=2.0" "f90wrap==0.3.0"
# the local build is tuned for this CPU (-march=native, bitwise as the portable one; the project's
# benchmarks use it); a wheel (pip wheel ., python -m build) is portable unless -Dnative=true asks
pip_install --no-build-isolation -Csetup-args=-Dnative=true -e ".[test]"
.venv/bin/python -c "import sphysics_rough; print('sphysics_rough', sphysics_rough.__version__, 'ready')"
