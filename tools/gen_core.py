"""The core's one generated build step: the options module and the loop specialisations.

usage: gen_core.py OPTION_TABLE RELATIONS SPECIALISATION_TABLE OUTDIR OUTPUT [OUTPUT ...] [--depfile FILE]

Writes OUTDIR/sph_options.f90 from the option table (tools/gen_options.py) and the specialised
loop routines from the specialisation table (tools/gen_specialisations.py), whose kernel axis
takes its values from the option table's kernel choices. meson runs it as one custom_target;
--depfile lists the sources read (the pair terms among them) so that an edit to one reruns it.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gen_options           # noqa: E402
import gen_specialisations   # noqa: E402


def main() -> None:
    args = sys.argv[1:]
    depfile = []
    if "--depfile" in args:
        k = args.index("--depfile")
        depfile, args = ["--depfile", args[k + 1]], args[:k] + args[k + 2:]
    if len(args) < 5:
        sys.exit(__doc__.split("\n\n")[1])
    options, relations, spec, outdir = (Path(a) for a in args[0:4])
    outputs = args[4:]
    gen_options.write(options, relations, outdir / "sph_options.f90")
    sys.argv = ["gen_specialisations.py", str(spec), str(outdir)] + \
        [o for o in outputs if Path(o).name != "sph_options.f90"] + ["--options", str(options)] + depfile
    gen_specialisations.main()


if __name__ == "__main__":
    main()
