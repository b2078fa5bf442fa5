"""Particle output for ParaView and VisIt: an XDMF time series over a run's HDF5 snapshots.

    python -m sphysics_rough.core.export RUN          # writes RUN/particles.xdmf
    python -m sphysics_rough.core.export RUN --vtk    # and RUN/vtk/*.vtu with RUN/particles.pvd (meshio)

``RUN/particles.xdmf`` is a small XML file that points into the existing ``snapshots/snap_*.h5``
datasets (no copy of the data): one grid per snapshot at its time, the particles as a
poly-vertex topology, positions (XY in 2D, XYZ in 3D), and the attributes velocity (a vector in
3D; u and w in 2D, taken from the velocity dataset by hyperslabs), pressure, density, mass,
kind (0 fluid, 1 boundary) and, in snapshots of runs that wrote them, eddy_viscosity (SPS nu_t),
div_r and free_surface (1 on free-surface particles). Paths are relative, so the run folder can be moved. Open it in
ParaView with the "XDMF Reader" (Xdmf2), apply, and colour by any attribute; the time controls
step through the snapshots. A run of the command line writes it at the end.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py

from .. import cli
from . import io

XDMF_NAME = "particles.xdmf"
PVD_NAME = "particles.pvd"
OPTIONAL_FIELDS = ("nu_t", "div_r", "free_surface")
ATTRIBUTE_NAMES = {"nu_t": "eddy_viscosity"}


def _hdf_item(ref: str, dims: str) -> str:
    return f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" Format="HDF">{ref}</DataItem>'


def _column(ref: str, n: int, dim: int, col: int) -> str:
    """Column `col` of an (n, dim) dataset, as an XDMF hyperslab (start, stride, count)."""
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{n} 1">'
            f'<DataItem Dimensions="3 2" Format="XML">0 {col} 1 1 {n} 1</DataItem>'
            f'{_hdf_item(ref, f"{n} {dim}")}</DataItem>')


def _attribute(name: str, kind: str, item: str) -> str:
    return f'<Attribute Name={quoteattr(name)} AttributeType="{kind}" Center="Node">{item}</Attribute>'


def _grid(run_dir: Path, path: Path) -> str:
    with h5py.File(path, "r") as fh:
        n, dim = fh["pos"].shape
        time = float(fh.attrs["time"])
        dtypes = {name: fh[name].dtype for name in ("kind",) + OPTIONAL_FIELDS if name in fh}
    rel = path.relative_to(run_dir).as_posix()
    ref = lambda name: f"{rel}:/{name}"   # noqa: E731
    parts = [f'<Grid Name={quoteattr(path.stem)} GridType="Uniform">',
             f'<Time Value="{time!r}"/>',
             f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>',
             f'<Geometry GeometryType="{"XYZ" if dim == 3 else "XY"}">{_hdf_item(ref("pos"), f"{n} {dim}")}</Geometry>']
    if dim == 3:
        parts.append(_attribute("velocity", "Vector", _hdf_item(ref("vel"), f"{n} 3")))
    for col, name in enumerate(io.VELOCITY_NAMES[dim]):
        parts.append(_attribute(name, "Scalar", _column(ref("vel"), n, dim, col)))
    for name, dataset in (("pressure", "press"), ("density", "rho"), ("mass", "mass")):
        parts.append(_attribute(name, "Scalar", _hdf_item(ref(dataset), f"{n}")))
    for dataset, dtype in dtypes.items():   # kind, and nu_t, div_r, free_surface where written
        item = (f'<DataItem Dimensions="{n}" NumberType="Int" Precision="{dtype.itemsize}" Format="HDF">'
                f'{ref(dataset)}</DataItem>' if dtype.kind in "iu" else _hdf_item(ref(dataset), f"{n}"))
        parts.append(_attribute(ATTRIBUTE_NAMES.get(dataset, dataset), "Scalar", item))
    parts.append("</Grid>")
    return "\n      ".join(parts)


def write_xdmf(run_dir: str | Path) -> Path:
    """Writes RUN/particles.xdmf over the run's snapshots (atomically); returns its path."""
    run_dir = Path(run_dir)
    snaps = io.list_snapshots(run_dir)
    if snaps.empty:
        raise ValueError(f"{run_dir} has no snapshots (snapshots/snap_*.h5): nothing to export")
    grids = [_grid(run_dir, Path(p)) for p in snaps.path if not Path(p).stem.endswith("_failed")]
    text = ('<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n<Xdmf Version="2.0">\n  <Domain>\n'
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n      '
            + "\n      ".join(grids) + "\n    </Grid>\n  </Domain>\n</Xdmf>\n")
    out = run_dir / XDMF_NAME
    io.atomic_text(out, text)
    return out


def write_vtk(run_dir: str | Path) -> Path:
    """One VTU file per snapshot in RUN/vtk/ (meshio: points and vertex cells, every field as point
    data; 2D positions (x, z) as (x, 0, z), z up) and RUN/particles.pvd, the ParaView collection
    that gives each file its time. Needs the optional meshio (pip install 'sphysics_rough[vtk]')."""
    try:
        import meshio
    except ImportError:
        raise ValueError("--vtk needs meshio, an optional extra: pip install 'sphysics_rough[vtk]'") from None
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
            fields = {name: fh[name][()] for name in ("rho", "press", "mass", "kind") + OPTIONAL_FIELDS if name in fh}
        n, dim = pos.shape
        if dim == 2:
            pos = np.stack([pos[:, 0], np.zeros(n), pos[:, 1]], axis=1)
            vel = np.stack([vel[:, 0], np.zeros(n), vel[:, 1]], axis=1)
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sphysics_rough.core.export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_version(ap)
    ap.add_argument("run", type=Path, help="a run folder (with snapshots/)")
    ap.add_argument("--vtk", action="store_true",
                    help="also write VTU files (RUN/vtk/*.vtu) and their collection RUN/particles.pvd (needs meshio)")
    args = ap.parse_args(argv)
    try:
        paths = [write_xdmf(args.run)] + ([write_vtk(args.run)] if args.vtk else [])
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"ParaView/VisIt time series ({len(io.list_snapshots(args.run))} snapshots): " + ", ".join(map(str, paths)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
