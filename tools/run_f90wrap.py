"""Run f90wrap inside OUTDIR (it has no output-directory option) for meson.

usage: run_f90wrap.py OUTDIR OUTPUT [OUTPUT ...] -- F90WRAP_ARGS...

File arguments are made absolute before changing directory; any expected shim that
f90wrap did not write (a file without wrappable content) is created empty so that
meson's fixed output list is always satisfied.
"""
import os
import sys


def main() -> None:
    argv = sys.argv[1:]
    split = argv.index("--")
    outdir, outputs, args = argv[0], argv[1:split], argv[split + 1:]
    args = [os.path.abspath(a) if os.path.exists(a) else a for a in args]
    os.makedirs(outdir, exist_ok=True)
    os.chdir(outdir)
    from f90wrap.scripts.main import main as f90wrap_main

    sys.argv = ["f90wrap"] + args
    status = f90wrap_main()
    for out in outputs:
        name = os.path.basename(out)
        if not os.path.exists(name):
            with open(name, "w", encoding="utf-8") as fh:
                fh.write("! no wrappers generated for this file\n")
    sys.exit(status or 0)


if __name__ == "__main__":
    main()
