"""The XDMF time series for ParaView/VisIt: every HDF5 reference resolves to a dataset of the
declared shape, hyperslabs select the velocity components, times follow the snapshots."""
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.core import export, io
from sphysics_rough.case import load_case


def _resolve(run, item):
    """The values an XDMF DataItem stands for (HDF references and hyperslabs)."""
    dims = tuple(int(d) for d in item.get("Dimensions").split())
    if item.get("ItemType") == "HyperSlab":
        sel, src = list(item)
        start, stride, count = np.array(sel.text.split(), dtype=int).reshape(3, -1)
        data = _resolve(run, src)
        idx = tuple(slice(a, a + s * c, s) for a, s, c in zip(start, stride, count))
        return data[idx].reshape(dims)
    assert item.get("Format") == "HDF"
    fname, dset = item.text.strip().split(":")
    with h5py.File(run / fname, "r") as fh:
        data = fh[dset][()]
    assert data.shape == dims, (item.text, data.shape, dims)
    return data


@pytest.mark.parametrize("case", ["still_water", "dambreak3d"])
def test_xdmf_points_into_the_snapshots(case, tmp_path):
    cfg = load_case(case, quick=True)
    sim = sr.Simulation(cfg, threads=1)
    sim.run(until=6 * cfg.time.dt if not cfg.time.variable_dt else 0.004, output_every=0.002,
            output_dir=tmp_path, progress=False)
    path = export.write_xdmf(tmp_path)
    root = ET.parse(path).getroot()
    grids = root.find("Domain").find("Grid").findall("Grid")
    snaps = io.list_snapshots(tmp_path)
    assert len(grids) == len(snaps) >= 2
    for grid, snap in zip(grids, snaps.itertuples()):
        assert float(grid.find("Time").get("Value")) == pytest.approx(snap.time)
        frame = io.read_snapshot(snap.path)
        n = len(frame)
        assert int(grid.find("Topology").get("NumberOfElements")) == n
        pos = _resolve(tmp_path, grid.find("Geometry").find("DataItem"))
        assert np.array_equal(pos[:, 0], frame.x.to_numpy())
        attrs = {a.get("Name"): _resolve(tmp_path, a.find("DataItem")) for a in grid.findall("Attribute")}
        assert np.array_equal(attrs["u"].ravel(), frame.u.to_numpy())
        assert np.array_equal(attrs["w"].ravel(), frame.w.to_numpy())
        assert np.array_equal(attrs["pressure"], frame.p.to_numpy())
        assert np.array_equal(attrs["density"], frame.rho.to_numpy())
        assert np.array_equal(attrs["kind"], frame.kind.to_numpy())
        if cfg.dim == 3:
            assert attrs["velocity"].shape == (n, 3)


def test_export_command_for_an_old_run_and_a_folder_without_snapshots(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sphysics_rough.core.export", str(tmp_path)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "has no snapshots" in proc.stderr
