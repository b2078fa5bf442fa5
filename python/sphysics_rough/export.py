"""Particle output for ParaView and VisIt: an XDMF time series over a run's HDF5 snapshots.

    python -m sphysics_rough.export RUN          # writes RUN/particles.xdmf

``RUN/particles.xdmf`` is a small XML file that points into the existing ``snapshots/snap_*.h5``
datasets (no copy of the data): one grid per snapshot at its time, the particles as a
poly-vertex topology, positions (XY in 2D, XYZ in 3D), and the attributes velocity (a vector in
3D; u and w in 2D, taken from the velocity dataset by hyperslabs), pressure, density, mass and
kind (0 fluid, 1 boundary). Paths are relative, so the run folder can be moved. Open it in
ParaView with the "XDMF Reader" (Xdmf2), apply, and colour by any attribute; the time controls
step through the snapshots. A run of the command line writes it at the end.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import h5py

from . import io

XDMF_NAME = "particles.xdmf"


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
        int_kind = fh["kind"].dtype.kind in "iu"
        kind_bytes = fh["kind"].dtype.itemsize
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
    kind_item = (f'<DataItem Dimensions="{n}" NumberType="Int" Precision="{kind_bytes}" Format="HDF">{ref("kind")}</DataItem>'
                 if int_kind else _hdf_item(ref("kind"), f"{n}"))
    parts.append(_attribute("kind", "Scalar", kind_item))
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sphysics_rough.export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run folder (with snapshots/)")
    args = ap.parse_args(argv)
    try:
        path = write_xdmf(args.run)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"ParaView/VisIt time series: {path} ({len(io.list_snapshots(args.run))} snapshots)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
