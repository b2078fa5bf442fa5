"""Developed states to start a run from (``flow.warm_start``), and the packaged library of them.

A turbulent channel run spends its first 20-40 s of flow (2D) growing from the lattice into its
developed state; a 3D run at dx 10 mm costs an hour of that on two cores. A warm start is one
developed particle state (positions, velocities, densities, masses and kinds, in particle-id
order) of a case's geometry: a run with ``flow.warm_start`` generates the case's particles as
usual, checks that the state is of the same particles (count, kinds, masses, domain) and takes
its positions, velocities and densities. The physics may differ from the run that made it (the
state is a flow, not a model), as with tools/branch_run.py; the clock starts at 0 again.

- ``flow.warm_start = "library"``: the packaged state of this case, dimension and dx (folder
  ``warmstarts/`` beside the package; ``sphysics-rough warmstarts`` lists it), an error if it has none;
- ``flow.warm_start = "auto"`` (the condition cases' default): the same where the library has the
  state, else the lattice, which the runner says;
- ``flow.warm_start = "PATH.h5"``: a file written by :func:`write` (tools/make_warm_start.py makes
  one from any run's checkpoint).

Every file holds, beside the arrays, the case it was made with (``case_toml``), the time it had
reached, the code version and commit, the command that made it and a description; a run records
its warm start in case.toml and prints where it came from.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
from pathlib import Path

import h5py
import numpy as np

FORMAT = "sphysics_rough warm start 1"
ARRAYS = ("pos", "vel", "rho", "mass", "kind")
LIBRARY = "library"
#: the packaged cases' default: the library's state where it has one for the case, dim and dx, else
#: the lattice (announced by the runner, recorded in summary.json), so that a changed dx still runs
AUTO = "auto"


def library_dir() -> Path:
    """The packaged warm starts (installed beside the package, or the checkout's warmstarts/)."""
    here = Path(__file__).resolve().parents[1]
    for candidate in (here / "warmstarts", here.parents[1] / "warmstarts"):
        if candidate.is_dir():
            return candidate
    return here.parents[1] / "warmstarts"


def library_key(case_name: str, dim: int, dx: float) -> str:
    """File stem of the library state of a case: condition8_2d_dx5mm."""
    return f"{case_name}_{dim}d_dx{dx * 1000:g}mm"


def library_entries() -> list[dict]:
    """One dict per packaged state: key, file, bytes and its attributes."""
    out = []
    for path in sorted(library_dir().glob("*.h5")):
        info = read_info(path)
        info.update(key=path.stem, file=path, bytes=path.stat().st_size)
        out.append(info)
    return out


def read_info(path: Path) -> dict:
    """The attributes of a warm-start file (no arrays)."""
    try:
        with h5py.File(path, "r") as fh:
            if fh.attrs.get("format") != FORMAT:
                raise ValueError(f"{path} is not a warm-start file (format attribute {fh.attrs.get('format')!r}, "
                                 f"expected {FORMAT!r})")
            return {k: _plain(v) for k, v in fh.attrs.items()}
    except OSError as exc:
        raise ValueError(f"warm start {path} cannot be read (HDF5: {exc})") from None


def _plain(value):
    """An HDF5 attribute as a plain Python value (str, float, int or list)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value.item() if hasattr(value, "item") else value


def resolve(warm_start: str, case_name: str, dim: int, dx: float) -> Path | None:
    """The file of a flow.warm_start value for a case: None for '' and for 'auto' where the library
    has no state of the case; ValueError naming the parameter for 'library' without one or a
    missing file."""
    if not warm_start:
        return None
    if warm_start in (LIBRARY, AUTO):
        key = library_key(case_name, dim, dx)
        path = library_dir() / f"{key}.h5"
        if not path.is_file() and warm_start == AUTO:
            return None
        if not path.is_file():
            have = ", ".join(p.stem for p in sorted(library_dir().glob("*.h5"))) or "none"
            raise ValueError(f"flow.warm_start = 'library': the library has no state {key!r} (case {case_name!r}, "
                             f"{dim}D, geometry.dx = {dx:g} m); it has: {have}. Make one from a developed run "
                             f"with tools/make_warm_start.py, or set flow.warm_start = '' (start from the lattice)")
        return path
    path = Path(warm_start).expanduser()
    if not path.is_file():
        raise ValueError(f"flow.warm_start = {warm_start!r} is neither 'library', 'auto', '' nor an existing "
                         f"warm-start file (.h5 written by tools/make_warm_start.py)")
    return path


def apply(ps, path: Path):
    """The generated particles ``ps`` (a geometry.ParticleSet) with the positions, velocities and densities of the state in
    ``path``; ValueError if the state is of other particles."""
    try:
        with h5py.File(path, "r") as fh:
            if fh.attrs.get("format") != FORMAT:
                raise ValueError(f"{path} is not a warm-start file")
            data = {name: fh[name][()] for name in ARRAYS}
            dmin, dmax = fh.attrs["domain_min"], fh.attrs["domain_max"]
    except (OSError, KeyError) as exc:
        raise ValueError(f"warm start {path} cannot be read or is incomplete ({exc})") from None
    if data["pos"].shape != ps.pos.shape:
        raise ValueError(f"warm start {path} holds {data['pos'].shape[0]} particles in {data['pos'].shape[1]}D, "
                         f"the case {ps.n} in {ps.pos.shape[1]}D: it was made for another geometry "
                         f"(geometry.dx, length, depth or bed)")
    if not (np.array_equal(data["kind"], ps.kind) and np.allclose(data["mass"], ps.mass, rtol=1e-12)
            and np.allclose(dmin, ps.domain_min, rtol=0, atol=1e-9)
            and np.allclose(dmax, ps.domain_max, rtol=0, atol=1e-9)):
        raise ValueError(f"warm start {path}: its particles' kinds, masses or domain differ from the case's: it "
                         f"was made for another geometry")
    return dataclasses.replace(ps, pos=np.array(data["pos"]), vel=np.array(data["vel"]), rho=np.array(data["rho"]))


def write(path: Path, arrays: dict, *, case_toml: str, case_name: str, dim: int, dx: float, time: float,
          domain_min, domain_max, version: str, commit: str, made_by: str, description: str) -> Path:
    """A warm-start file from particle arrays in particle-id order ((n, dim) vectors), atomically
    (a temporary name, then rename) and compressed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w", libver=("earliest", "v110")) as fh:
        for name in ARRAYS:
            a = np.ascontiguousarray(arrays[name])
            fh.create_dataset(name, data=a, compression="gzip", compression_opts=9, shuffle=True)
        fh.attrs.update(format=FORMAT, case_toml=case_toml, case=case_name, dim=int(dim), dx=float(dx),
                        time=float(time), domain_min=np.asarray(domain_min, float),
                        domain_max=np.asarray(domain_max, float), version=version, commit=commit,
                        made_by=made_by, description=description,
                        created=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"))
    tmp.replace(path)
    return path


def describe(cfg) -> str:
    """One line on a case's warm start: file, the state's time, how it was made (or, for 'auto'
    without a state, that the run starts from the lattice)."""
    path = resolve(cfg.flow.warm_start, cfg.name, cfg.dim, cfg.geometry.dx)
    if path is None:
        return (f"warm start: the library has no state {library_key(cfg.name, cfg.dim, cfg.geometry.dx)!r}: "
                f"starting from the lattice (flow.warm_start = {cfg.flow.warm_start!r})")
    info = read_info(path)
    return (f"warm start: {path.name} ({info.get('description', '')}; developed to t = {info.get('time', 0.0):g} s, "
            f"code {info.get('version', '?')} {info.get('commit', '') or ''}); the clock starts at 0")


def build_parser(ap=None):
    """The command line (``ap``: the subparser of ``sphysics-rough warmstarts`` to fill)."""
    from .. import cli
    ap = cli.parser(ap, "python -m sphysics_rough.model.warmstart", "List the packaged warm starts (developed "
                    "states; flow.warm_start = 'library' or --warm-start picks the one of a run's case, dim and dx).")
    ap.add_argument("--verbose", action="store_true", help="also the command that made each and its case")
    return ap


def main(argv: list[str] | None = None, parser=None) -> int:
    """`sphysics-rough warmstarts`: the packaged states, one line each."""
    args = build_parser(parser).parse_args(argv)
    entries = library_entries()
    if not entries:
        print(f"no warm starts in {library_dir()}")
        return 0
    print(f"{'key':28s} {'t [s]':>6s} {'KiB':>6s}  description")
    for e in entries:
        print(f"{e['key']:28s} {e.get('time', 0.0):6.1f} {e['bytes'] / 1024:6.0f}  {e.get('description', '')}")
        if args.verbose:
            print(f"{'':28s} made by: {e.get('made_by', '')}\n{'':28s} code {e.get('version', '')} "
                  f"{e.get('commit', '')}, {e.get('created', '')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
