"""Particle output for ParaView and VisIt: an XDMF time series over a run's HDF5 snapshots.

    python -m sphysics_rough.core.export RUN          # writes RUN/particles.xdmf
    python -m sphysics_rough.core.export RUN --vtk    # and RUN/vtk/*.vtu with RUN/particles.pvd (meshio)

``RUN/particles.xdmf`` is a small XML file that points into the existing ``snapshots/snap_*.h5``
datasets: one grid per snapshot at its time, the particles as a poly-vertex topology (the
connectivity is the particle id, = row), positions XYZ, and the attributes velocity (a vector),
pressure, density, mass, kind (0 fluid, 1 boundary), particle (the id) and, in snapshots of runs
that wrote them, eddy_viscosity (SPS nu_t), div_r and free_surface (1 on free-surface particles):
the arrays of the VTU files, under the same names. A 2D run lies in the x-z plane as in the VTU
files (z up, y = 0): its (x, 0, z) positions and (u, 0, w) velocities, which the snapshots do not
hold, are written beside them in ``RUN/xdmf/snap_*.h5`` (rewritten when a snapshot is newer).
Every item is a plain HDF5 dataset of the declared shape (no hyperslabs or functions, which
not every reader takes: Xdmf3 dropped the hyperslab components, meshio reads neither). The file
says Version 3.0, which meshio's time-series reader needs, in the element names that Xdmf2
readers know too (tests/test_export.py reads it with VTK's Xdmf2 reader, ParaView's "XDMF
Reader", and with meshio, against the VTU files). Paths are relative, so the run folder can be
moved. Open it in ParaView with an XDMF reader, apply, and colour by any attribute; the time
controls step through the snapshots. A run of the command line writes it at the end.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py

from .. import cli, extras
from . import io

XDMF_NAME = "particles.xdmf"
PVD_NAME = "particles.pvd"
PLANE_DIR = "xdmf"   # a 2D run's (x, 0, z) points and (u, 0, w) velocities for the XDMF
OPTIONAL_FIELDS = ("nu_t", "div_r", "free_surface")
ATTRIBUTE_NAMES = {"nu_t": "eddy_viscosity"}


def _hdf_item(ref: str, dims: str, dtype=None) -> str:
    """A DataItem for an HDF5 dataset of the given shape (float64 unless `dtype` says otherwise)."""
    kind, size = ("Int", dtype.itemsize) if dtype is not None and dtype.kind in "iu" else ("Float", 8)
    return f'<DataItem Dimensions="{dims}" NumberType="{kind}" Precision="{size}" Format="HDF">{ref}</DataItem>'


def _attribute(name: str, kind: str, item: str) -> str:
    return f'<Attribute Name={quoteattr(name)} AttributeType="{kind}" Center="Node">{item}</Attribute>'


def _in_plane(pos, vel):
    """2D (x, z) positions and (u, w) velocities as the 3D (x, 0, z) and (u, 0, w) of the x-z plane."""
    import numpy as np
    zero = np.zeros(len(pos))
    return (np.stack([pos[:, 0], zero, pos[:, 1]], axis=1), np.stack([vel[:, 0], zero, vel[:, 1]], axis=1))


def _plane_file(run_dir: Path, path: Path, fh: h5py.File) -> Path:
    """RUN/xdmf/<snapshot>.h5: a 2D snapshot's points and velocities in the x-z plane (what the
    XDMF cannot make of the snapshot's own (n, 2) datasets in every reader), written when missing
    or older than the snapshot."""
    out = run_dir / PLANE_DIR / path.name
    if out.is_file() and out.stat().st_mtime >= path.stat().st_mtime:
        return out
    points, velocity = _in_plane(fh["pos"][()], fh["vel"][()])
    # (built in memory and written by Python: a full disk fails a plain write, never inside HDF5,
    # whose state after a failed write crashes the process at exit)
    with io.atomic_h5(out, size_hint=points.nbytes + velocity.nbytes + 256 * 1024) as dst:
        dst.attrs.update(snapshot=path.relative_to(run_dir).as_posix(), time=float(fh.attrs["time"]),
                         step=int(fh.attrs["step"]))
        io.stamp(dst)
        for name, data, (units, long_name) in (
                ("points", points, ("m", "particle position in the x-z plane (x, 0, z; z up)")),
                ("velocity", velocity, ("m s-1", "particle velocity in the x-z plane (u, 0, w)"))):
            io.label(dst.create_dataset(name, data=data, compression="gzip", compression_opts=1, shuffle=True),
                     units, long_name)
    return out


def _grid(run_dir: Path, path: Path) -> str:
    with h5py.File(path, "r") as fh:
        n, dim = fh["pos"].shape
        time = float(fh.attrs["time"])
        dtypes = {name: fh[name].dtype for name in ("kind", "particle") + OPTIONAL_FIELDS if name in fh}
        plane = _plane_file(run_dir, path, fh) if dim == 2 else None
    rel = path.relative_to(run_dir).as_posix()
    ref = lambda name: f"{rel}:/{name}"   # noqa: E731
    if plane is None:
        points, velocity = ref("pos"), ref("vel")
    else:
        side = plane.relative_to(run_dir).as_posix()
        points, velocity = f"{side}:/points", f"{side}:/velocity"
    # the connectivity of the poly-vertices is the particle id (= row); an implicit one in
    # snapshots from before the id was written
    topology = f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"'
    topology += (f'>{_hdf_item(ref("particle"), f"{n}", dtypes["particle"])}</Topology>' if "particle" in dtypes
                 else "/>")
    parts = [f'<Grid Name={quoteattr(path.stem)} GridType="Uniform">',
             f'<Time Value="{time!r}"/>', topology,
             f'<Geometry GeometryType="XYZ">{_hdf_item(points, f"{n} 3")}</Geometry>',
             _attribute("velocity", "Vector", _hdf_item(velocity, f"{n} 3"))]
    for name, dataset in (("pressure", "press"), ("density", "rho"), ("mass", "mass")):
        parts.append(_attribute(name, "Scalar", _hdf_item(ref(dataset), f"{n}")))
    for dataset, dtype in dtypes.items():   # kind, particle, and nu_t, div_r, free_surface where written
        parts.append(_attribute(ATTRIBUTE_NAMES.get(dataset, dataset), "Scalar",
                                _hdf_item(ref(dataset), f"{n}", dtype)))
    parts.append("</Grid>")
    return "\n      ".join(parts)


def write_xdmf(run_dir: str | Path) -> Path:
    """Writes RUN/particles.xdmf over the run's snapshots (atomically); returns its path."""
    run_dir = Path(run_dir)
    snaps = io.list_snapshots(run_dir)
    if snaps.empty:
        raise ValueError(f"{run_dir} has no snapshots (snapshots/snap_*.h5): nothing to export")
    grids = [_grid(run_dir, Path(p)) for p in snaps.path if not Path(p).stem.endswith("_failed")]
    text = ('<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n<Xdmf Version="3.0">\n  <Domain>\n'
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n      '
            + "\n      ".join(grids) + "\n    </Grid>\n  </Domain>\n</Xdmf>\n")
    out = run_dir / XDMF_NAME
    io.atomic_text(out, text)
    return out


def write_vtk(run_dir: str | Path) -> Path:
    """One VTU file per snapshot in RUN/vtk/ (meshio: points and vertex cells, every field as point
    data, the particle id among them; 2D positions (x, z) as (x, 0, z), z up) and RUN/particles.pvd, the ParaView collection
    that gives each file its time. Needs the optional meshio (pip install 'sphysics_rough[vtk]')."""
    meshio = extras.module("meshio", "vtk", "export --vtk (VTU files)")
    import numpy as np
    run_dir = Path(run_dir)
    snaps = io.list_snapshots(run_dir)
    if snaps.empty:
        raise ValueError(f"{run_dir} has no snapshots (snapshots/snap_*.h5): nothing to export")
    entries = []
    for row in snaps.itertuples():
        path = Path(row.path)
        if path.stem.endswith("_failed"):
            continue
        with h5py.File(path, "r") as fh:
            pos, vel = fh["pos"][()], fh["vel"][()]
            fields = {name: fh[name][()] for name in ("rho", "press", "mass", "kind", "particle") + OPTIONAL_FIELDS
                      if name in fh}
        n, dim = pos.shape
        if dim == 2:
            pos, vel = _in_plane(pos, vel)
        fields.setdefault("particle", np.arange(n))   # (snapshots from before the id was written)
        data = {"velocity": vel, "pressure": fields.pop("press"), "density": fields.pop("rho")}
        data.update({ATTRIBUTE_NAMES.get(k, k): (v.astype(np.int32) if v.dtype.kind in "iu" else v)
                     for k, v in fields.items()})
        out = run_dir / "vtk" / f"{path.stem}.vtu"
        out.parent.mkdir(exist_ok=True)
        mesh = meshio.Mesh(pos, [("vertex", np.arange(n).reshape(-1, 1))], point_data=data)
        with io._replacing(out) as tmp:
            meshio.write(tmp, mesh, file_format="vtu")
        entries.append(f'    <DataSet timestep="{row.time!r}" part="0" file="vtk/{out.name}"/>')
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
            + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
    pvd = run_dir / PVD_NAME
    io.atomic_text(pvd, text)
    return pvd


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line (``ap``: the subparser of ``sphysics-rough export`` to fill)."""
    ap = cli.parser(ap, "python -m sphysics_rough.core.export", __doc__,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_version(ap)
    ap.add_argument("run", type=Path, help="a run folder (with snapshots/)")
    ap.add_argument("--vtk", action="store_true",
                    help="also write VTU files (RUN/vtk/*.vtu) and their collection RUN/particles.pvd (needs meshio)")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    args = build_parser(parser).parse_args(argv)
    try:
        paths = [write_xdmf(args.run)] + ([write_vtk(args.run)] if args.vtk else [])
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"ParaView/VisIt time series ({len(io.list_snapshots(args.run))} snapshots): " + ", ".join(map(str, paths)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
