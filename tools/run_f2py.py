"""Run f90wrap's f2py step for meson, then take out its SIGINT handler.

usage: run_f2py.py OUTDIR -- F2PY_F90WRAP_ARGS...

f90wrap (0.3.0) wraps every Fortran call in a SIGINT handler that longjmps out of the running
routine, leaving the solver half-way through a time step. Without it, Ctrl-C reaches Python's
own handler, which only sets a flag: the core finishes its current advance call (a step
boundary) and Python then raises KeyboardInterrupt, or the run loop writes a checkpoint
(sphysics_rough.core.checkpoint.StopSignals). f90wrap's abort path (setjmp) stays.
"""
import subprocess
import sys
from pathlib import Path

INSTALL = "_npy_sig_save = PyOS_setsig(SIGINT, f90wrap_abort_int_handler);"
RESTORE = "PyOS_setsig(SIGINT, _npy_sig_save);"


def main() -> None:
    argv = sys.argv[1:]
    split = argv.index("--")
    outdir, args = Path(argv[0]), argv[split + 1:]
    subprocess.run([sys.executable, "-m", "f90wrap", "--f2py-f90wrap", *args], check=True)
    module_c = outdir / "_coremodule.c"
    text = module_c.read_text(encoding="utf-8")
    if INSTALL not in text:
        sys.exit(f"run_f2py: {module_c} has no f90wrap SIGINT handler to remove (f90wrap changed?)")
    text = text.replace(INSTALL, "_npy_sig_save = NULL; (void)_npy_sig_save;  /* sphysics_rough: no SIGINT jump */")
    text = text.replace(RESTORE, "/* (no SIGINT handler to restore) */")
    module_c.write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()
