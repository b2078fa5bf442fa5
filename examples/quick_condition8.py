"""The Python API at work: a quick condition-8 run, its results in pandas and xarray, and the
time-averaged velocity profile against the rough log law of Table 3.1.

    python examples/quick_condition8.py                 # 4 s of the quick (dx 10 mm) variant
    python examples/quick_condition8.py --until 2 --out runs/example

Writes OUT/example_profile.png and prints the bulk velocity against Table 3.1.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import sphysics_rough as sr
from sphysics_rough.case import load_case
from sphysics_rough.core import io
from sphysics_rough.instruments import uniform_flow
from sphysics_rough.instruments.plotting import subplots
from sphysics_rough.instruments.reference import rough_log_law


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="A quick condition-8 run through the Python API.")
    ap.add_argument("--until", type=float, default=4.0, help="simulated time [s] (default 4)")
    ap.add_argument("--out", type=Path, default=Path("runs/example"), help="run folder (default runs/example)")
    args = ap.parse_args(argv)

    # 1. the case: packaged condition 8, its quick variant, one parameter changed in code
    cfg = load_case("condition8", quick=True, overrides={"time.output_every": 0.2})
    sim = sr.Simulation(cfg)
    print(f"{cfg.name}: {sim.n_particles} particles, dx = {cfg.geometry.dx} m")

    # 2. run it: snapshots (HDF5), diagnostics and probes go to the run folder
    diag = sim.run(until=args.until, output_dir=args.out, progress=False)

    # 3. the diagnostics are a pandas DataFrame; the snapshots read into DataFrames too
    t_avg = 0.5 * float(diag.time.iloc[-1])
    summary = uniform_flow.summary(cfg, diag, average_from=t_avg)
    print(f"U = {summary['bulk_u_sim']:.3f} m/s (Table 3.1: {summary['bulk_u_measured']} m/s); {summary['verdict']}")
    last = io.read_snapshot(io.list_snapshots(args.out).path.iloc[-1])
    fluid = last[last.kind == 0]
    print(f"last snapshot: {len(fluid)} fluid particles, mean eddy viscosity {fluid.nu_t.mean():.2e} m2/s, "
          f"{int(fluid.free_surface.sum())} on the free surface")

    # 4. the same files as labelled xarray datasets (pip install 'sphysics_rough[xarray]')
    try:
        import xarray as xr
        probes = xr.open_dataset(args.out / "probes.h5", engine="h5netcdf", group="velocity")
        print(f"probes: u {dict(probes['u'].sizes)} [{probes['u'].attrs['units']}]")
        probes.close()
    except ImportError:
        print("xarray or h5netcdf not installed: skipping the xarray view")

    # 5. the time-averaged profile against the rough log law of Table 3.1
    prof = uniform_flow.mean_velocity_profile(args.out, cfg, t_from=t_avg)
    fl = cfg.flow
    y = np.geomspace(2e-3, cfg.geometry.fill_depth, 50)
    fig, ax = subplots(figsize=(4.5, 4))
    ax.plot(prof.u, prof.y * 1000, "o", label=f"SPH, t = {t_avg:g}-{diag.time.iloc[-1]:.3g} s")
    ax.plot(rough_log_law(y, fl.measured_u_star, fl.measured_ks), y * 1000, "k-", label="rough log law, Table 3.1")
    ax.set_xlabel("u [m/s]")
    ax.set_ylabel("height above the datum [mm]")
    ax.legend(fontsize=8)
    path = args.out / "example_profile.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
