"""Quantities for comparing a run with upstream SPHysics 2D output (tests/regression,
tools/regression_report.py): the state in upstream's particle order, particle-by-particle
differences, and global quantities that stay comparable once particle paths diverge
(energies as upstream's ENERGY file, surge front, binned pressure field)."""
from __future__ import annotations

import numpy as np

__all__ = ["upstream_state", "particle_differences", "global_quantities", "global_differences",
           "PRESSURE_BINS", "MIN_BIN_COUNT"]

#: bins of the pressure field of the dam break [m]: x 0..4 and z 0..2 in 0.25 m squares
PRESSURE_BINS = (np.linspace(0.0, 4.0, 17), np.linspace(0.0, 2.0, 9))
#: a bin's mean pressure counts only with this many particles: a bin holding one splashed
#: particle measures that particle's pressure, which float32 and float64 upstream runs give
#: 2.2 kPa apart after 5000 steps (reference README), not the field
MIN_BIN_COUNT = 10


def upstream_state(sim) -> dict[str, np.ndarray]:
    """The particle state of a 2D Simulation as upstream's arrays x z u w rho p m, in input
    (IPART) order."""
    st = sim.state()
    return {"x": st["pos"][:, 0], "z": st["pos"][:, -1], "u": st["vel"][:, 0], "w": st["vel"][:, -1],
            "rho": st["rho"], "p": st["press"], "m": st["mass"]}


def particle_differences(ours: dict, ref: dict, nb: int, period: float = 0.0) -> dict[str, float]:
    """Fluid particles (index >= nb): max and rms of |dr|, max |dv|, max |d rho|, max |dp|.
    ``period`` > 0: x differences taken modulo the period (x-periodic cases)."""
    f = slice(nb, None)
    dx = np.asarray(ours["x"][f], float) - np.asarray(ref["x"][f], float)
    if period > 0:
        dx -= period * np.round(dx / period)
    dr = np.hypot(dx, np.asarray(ours["z"][f], float) - np.asarray(ref["z"][f], float))
    dv = np.hypot(np.asarray(ours["u"][f], float) - ref["u"][f], np.asarray(ours["w"][f], float) - ref["w"][f])
    out = {"dr_max": float(dr.max()), "dr_rms": float(np.sqrt(np.mean(dr * dr))), "dv_max": float(dv.max()),
           "dv_rms": float(np.sqrt(np.mean(dv * dv)))}
    if "rho" in ref:
        drho = np.abs(np.asarray(ours["rho"][f], float) - ref["rho"][f])
        out.update(drho_max=float(drho.max()), drho_rms=float(np.sqrt(np.mean(drho * drho))))
    if "p" in ref:
        out["dp_max"] = float(np.abs(np.asarray(ours["p"][f], float) - ref["p"][f]).max())
    return out


def global_quantities(s: dict, nb: int) -> dict[str, np.ndarray | float]:
    """Fluid kinetic and potential energy as upstream's ENERGY file (E_pot = 9.81 m z per
    unit width), surge front (largest fluid x) and the mean pressure in PRESSURE_BINS
    (NaN where a bin holds no particle)."""
    f = slice(nb, None)
    x, z = np.asarray(s["x"][f], float), np.asarray(s["z"][f], float)
    m, p = np.asarray(s["m"][f], float), np.asarray(s["p"][f], float)
    ekin = float(0.5 * np.sum(m * (np.asarray(s["u"][f], float) ** 2 + np.asarray(s["w"][f], float) ** 2)))
    epot = float(np.sum(9.81 * m * z))
    count, _, _ = np.histogram2d(x, z, bins=PRESSURE_BINS)
    psum, _, _ = np.histogram2d(x, z, bins=PRESSURE_BINS, weights=p)
    with np.errstate(invalid="ignore", divide="ignore"):
        pbin = np.where(count >= MIN_BIN_COUNT, psum / np.maximum(count, 1), np.nan)
    return {"ekin": ekin, "epot": epot, "front": float(x.max()), "pressure_bins": pbin}


def global_differences(ours: dict, ref: dict) -> dict[str, float]:
    """Relative differences of the global quantities: energies and front relative to
    upstream's value; the binned pressure as the L2 norm of the difference over the bins
    occupied in both, relative to the L2 norm of upstream's field there."""
    both = np.isfinite(ours["pressure_bins"]) & np.isfinite(ref["pressure_bins"])
    dp = ours["pressure_bins"][both] - ref["pressure_bins"][both]
    return {
        "ekin": abs(ours["ekin"] - ref["ekin"]) / abs(ref["ekin"]),
        "epot": abs(ours["epot"] - ref["epot"]) / abs(ref["epot"]),
        "front": abs(ours["front"] - ref["front"]) / abs(ref["front"]),
        "pressure_bins": float(np.linalg.norm(dp) / np.linalg.norm(ref["pressure_bins"][both])),
    }
