"""Uniform open-channel flow: steadiness, total shear stress, time-averaged velocity profile,
and the reference laws they are compared with (pandas/numpy, no loops over particles).

Total shear stress at the datum from the momentum balance of the water above it (per unit bed
area, the reach being periodic): tau_0 / rho = g S h - h dU/dt, so u*_total = sqrt(g S h - h dU/dt);
in steady uniform flow it equals sqrt(g h S).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from . import io
from .config import CaseConfig
from .reference import C_ROUGH, KAPPA, rough_log_law  # noqa: F401  (the laws live in reference)


def uniform_shear_velocity(cfg: CaseConfig) -> float:
    """sqrt(g h S) of the case."""
    g = float(np.linalg.norm(cfg.gravity_vector))
    return float(np.sqrt(g * cfg.geometry.fill_depth * cfg.physics.slope))


def steadiness(diag: pd.DataFrame, cfg: CaseConfig, window: float = 2.0, tolerance: float = 0.01) -> pd.DataFrame:
    """Per output: bulk velocity, its rate, u*_total, and whether the run is steady there, i.e.
    the bulk velocity changed by less than ``tolerance`` (relative) over the last ``window`` s
    and u*_total is within 5 % of sqrt(g h S). The change and dU/dt come from a least-squares
    line through the outputs of that window: point differences of outputs 0.25 s apart turn
    bulk-velocity noise of 1 mm/s into a 10 % swing of u*_total and into false alarms. Before a
    full window has passed, dU/dt is the local difference."""
    t = diag.time.to_numpy()
    u = diag.bulk_u.to_numpy()
    h, s = cfg.geometry.fill_depth, cfg.physics.slope
    g = float(np.linalg.norm(cfg.gravity_vector))
    dudt = np.gradient(u, t) if len(t) > 2 else np.zeros_like(u)
    drift = np.full(len(t), np.inf)
    for k in range(len(t)):
        back = np.searchsorted(t, t[k] - window - 1e-9)
        if t[k] - t[0] >= window and back < k:
            slope = np.polyfit(t[back:k + 1] - t[k], u[back:k + 1], 1)[0]
            dudt[k] = slope
            drift[k] = abs(slope) * window / max(abs(float(np.mean(u[back:k + 1]))), 1e-12)
    ustar_total = np.sqrt(np.clip(g * s * h - h * dudt, 0.0, None))
    ustar0 = uniform_shear_velocity(cfg)
    steady = (drift < tolerance) & (np.abs(ustar_total / ustar0 - 1.0) < 0.05)
    return pd.DataFrame({"time": t, "bulk_u": u, "dudt": dudt, "u_star_total": ustar_total,
                         "drift": drift, "steady": steady})


def steady_since(table: pd.DataFrame) -> float | None:
    """The first time from which every later output is steady, or None."""
    if not table.steady.iloc[-1]:
        return None
    unsteady = np.flatnonzero(~table.steady.to_numpy())
    return float(table.time.iloc[unsteady[-1] + 1]) if len(unsteady) else float(table.time.iloc[0])


def mean_velocity_profile(run_dir, cfg: CaseConfig, t_from: float, centreline_band: float = 0.05) -> pd.DataFrame:
    """Time- and reach-averaged u, u_rms, w_rms in layers of one dx over the snapshots from
    ``t_from`` on; y above the datum. In 3D only particles within ``centreline_band`` of the
    centreline (y = width/2) count."""
    dx, datum = cfg.geometry.dx, cfg.datum
    frames = []
    for t, df in io.snapshot_frames(run_dir):
        if t < t_from - 1e-12:
            continue
        f = df[df.kind == 0]
        if cfg.dim == 3:
            f = f[np.abs(f.y - 0.5 * cfg.geometry.width) < centreline_band]
        frames.append(f[["z", "u", "w"]])
    if not frames:
        raise ValueError(f"t_from = {t_from} is after the last snapshot of {run_dir}")
    allf = pd.concat(frames, ignore_index=True)
    layer = np.floor(allf.z / dx).astype(int)   # particle rows sit at (k + 1/2) dx above the floor
    grouped = allf.groupby(layer)
    prof = pd.DataFrame({"y": (grouped.z.mean() - datum), "u": grouped.u.mean(), "u_rms": grouped.u.std(),
                         "w_rms": grouped.w.std(), "samples": grouped.u.size()})
    return prof[prof.samples > 0].reset_index(drop=True)


def summary(cfg: CaseConfig, diag: pd.DataFrame, average_from: float) -> dict:
    """Bulk velocity over the averaging window, u*_total, steadiness, against Table 3.1."""
    table = steadiness(diag, cfg)
    late = table[table.time >= average_from]
    u_sim = float(late.bulk_u.mean()) if len(late) else float("nan")
    fl = cfg.flow
    return {
        "condition": fl.condition, "dim": cfg.dim, "dx": cfg.geometry.dx, "closure": cfg.physics.viscosity,
        "bed": cfg.bed.type, "drag_cd": cfg.bed.drag_cd, "average_from_s": average_from,
        "bulk_u_sim": u_sim, "bulk_u_measured": fl.measured_u,
        "bulk_u_error": (u_sim / fl.measured_u - 1.0) if fl.measured_u > 0 else float("nan"),
        "q_over_bh_measured": fl.measured_q / (0.459 * cfg.geometry.fill_depth) if fl.measured_q > 0 else float("nan"),
        "u_star_total": float(late.u_star_total.mean()) if len(late) else float("nan"),
        "u_star_uniform": uniform_shear_velocity(cfg), "u_star_measured": fl.measured_u_star,
        "steady_since_s": steady_since(table),
    }
