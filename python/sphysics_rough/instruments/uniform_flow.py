"""Uniform open-channel flow: steadiness, total shear stress, time-averaged velocity profile,
and the reference laws they are compared with (pandas/numpy, no loops over particles).

Total shear stress at the datum from the momentum balance of the water above it (per unit bed
area, the reach being periodic): tau_0 / rho = g S h - h dU/dt, so u*_total = sqrt(g S h - h dU/dt);
in steady uniform flow it equals sqrt(g h S).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..core import io
from ..model.config import CaseConfig
from .reference import C_ROUGH, FLUME_WIDTH, KAPPA, rough_log_law  # noqa: F401  (the laws live in reference)


def uniform_shear_velocity(cfg: CaseConfig) -> float:
    """sqrt(g h S) of the case."""
    g = float(np.linalg.norm(cfg.gravity_vector))
    return float(np.sqrt(g * cfg.geometry.fill_depth * cfg.physics.slope))


# The one steadiness rule (summary.json, report.md/json, the console line, docs): a window of the run
# is steady when the least-squares line through the bulk velocity over it changes U by less than
# STEADY_CHANGE (relative) from its start to its end, and u*_total over it is within STEADY_USTAR of
# sqrt(g h S). "Steady since t0": every window from an output time t >= t0 to the end is steady
# (windows shorter than MIN_WINDOW s are not judged).
STEADY_CHANGE = 0.01
STEADY_USTAR = 0.05
MIN_WINDOW = 2.0


def window_trend(time, bulk_u) -> tuple[float, float]:
    """dU/dt of the least-squares line through (time, bulk_u) and the change it makes across the
    window relative to the window's mean U."""
    t = np.asarray(time, dtype=float)
    u = np.asarray(bulk_u, dtype=float)
    if len(t) < 3 or t[-1] - t[0] <= 0:
        return float("nan"), float("nan")
    slope = float(np.polyfit(t - t[-1], u, 1)[0])
    return slope, slope * float(t[-1] - t[0]) / max(abs(float(np.mean(u))), 1e-12)


def steadiness(diag: pd.DataFrame, cfg: CaseConfig, window: float = MIN_WINDOW,
               tolerance: float = STEADY_CHANGE) -> pd.DataFrame:
    """Per output time t: the window from t to the end of the run, its trend dU/dt, the relative
    change of U across it, u*_total = sqrt(g S h - h dU/dt), and whether it is steady (None where
    less than ``window`` s remain). A least-squares line over the whole window rather than point
    differences: outputs 0.25 s apart turn 1 mm/s of bulk-velocity noise into a 10 % swing of
    u*_total, and a run that drifts slowly passes every short window while the averaging window
    as a whole is not steady."""
    t = diag.time.to_numpy()
    u = diag.bulk_u.to_numpy()
    h, s = cfg.geometry.fill_depth, cfg.physics.slope
    g = float(np.linalg.norm(cfg.gravity_vector))
    ustar0 = uniform_shear_velocity(cfg)
    dudt = np.full(len(t), np.nan)
    change = np.full(len(t), np.nan)
    steady = np.full(len(t), None, dtype=object)
    for k in range(len(t)):
        if len(t) and t[-1] - t[k] >= window - 1e-9:
            dudt[k], change[k] = window_trend(t[k:], u[k:])
            if not np.isfinite(change[k]):
                continue   # too few outputs in the window for a trend: not judged
            ustar = np.sqrt(max(g * s * h - h * dudt[k], 0.0))
            steady[k] = bool(abs(change[k]) < tolerance and abs(ustar / ustar0 - 1.0) < STEADY_USTAR)
    ustar_total = np.sqrt(np.clip(g * s * h - h * dudt, 0.0, None))
    return pd.DataFrame({"time": t, "bulk_u": u, "dudt": dudt, "change": change,
                         "u_star_total": ustar_total, "steady": steady})


def steady_since(table: pd.DataFrame) -> float | None:
    """The first output time from which every judged window to the end is steady, or None."""
    judged = table[table.steady.notna()]
    if judged.empty or not judged.steady.iloc[-1]:
        return None
    flags = judged.steady.to_numpy(dtype=bool)
    unsteady = np.flatnonzero(~flags)
    return float(judged.time.iloc[unsteady[-1] + 1]) if len(unsteady) else float(judged.time.iloc[0])


def verdict(cfg: CaseConfig, diag: pd.DataFrame, average_from: float, table: pd.DataFrame | None = None) -> dict:
    """The steadiness verdict of the averaging window [average_from, end]: steady when the window
    itself and every later judged window are steady (see steadiness); with the window's trend, its
    change, u*_total, steady_since_s, and one sentence, which every output prints as it is.
    ``table``: steadiness(diag, cfg) where the caller has it already."""
    table = steadiness(diag, cfg) if table is None else table
    since = steady_since(table)
    late = table[table.time >= average_from - 1e-9]
    t_end = float(table.time.iloc[-1]) if len(table) else float("nan")
    dudt, change = window_trend(late.time, late.bulk_u) if len(late) else (float("nan"), float("nan"))
    g = float(np.linalg.norm(cfg.gravity_vector))
    h, s = cfg.geometry.fill_depth, cfg.physics.slope
    ustar0 = uniform_shear_velocity(cfg)
    ustar = float(np.sqrt(max(g * s * h - h * dudt, 0.0))) if np.isfinite(dudt) else float("nan")
    window = f"t = {average_from:.4g}-{t_end:.4g} s"
    out = {"steady": False, "steady_since_s": since, "trend_m_s2": dudt, "window_change": change}
    if not t_end - average_from >= MIN_WINDOW - 1e-9:
        return {**out, "verdict": f"steadiness not judged: the averaging window {window} is shorter than "
                                  f"{MIN_WINDOW:g} s"}
    if not np.isfinite(change):
        return {**out, "verdict": f"steadiness not judged: the averaging window {window} holds {len(late)} "
                                  f"outputs, too few for a trend (output more often)"}
    reasons = []
    if abs(change) >= STEADY_CHANGE:
        reasons.append(f"U changes by {100 * change:+.2f} % across it (trend {1000 * dudt:+.3g} mm/s per s)")
    if abs(ustar / ustar0 - 1.0) >= STEADY_USTAR:
        reasons.append(f"u*_total = {ustar:.4g} m/s is {100 * (ustar / ustar0 - 1.0):+.1f} % from sqrt(g h S)")
    first = float(late.time.iloc[0])   # the window's first output (average_from need not be one)
    if not reasons and (since is None or since > first + 1e-9):
        reasons.append("a later part of it is not steady")
    if not reasons:
        return {**out, "steady": True, "verdict": f"steady over the averaging window {window} (steady since "
                                                  f"t = {since:.4g} s; U changes by {100 * change:+.2f} % across it)"}
    hint = (f"steady from t = {since:.4g} s: average from there, e.g. sphysics-rough report RUN "
            f"--from {since:.4g}" if since is not None
            else "run longer: sphysics-rough run --resume RUN --until T")
    return {**out, "verdict": f"not steady over the averaging window {window}: " + "; ".join(reasons)
                              + f" (steady means < {100 * STEADY_CHANGE:g} % and < {100 * STEADY_USTAR:g} %; {hint})"}


def mean_velocity_profile(run_dir, cfg: CaseConfig, t_from: float, centreline_band: float = 0.05,
                          t_to: float | None = None) -> pd.DataFrame:
    """Time- and reach-averaged u, u_rms, w_rms (and nu_t where the snapshots hold it) in layers
    of one dx over the snapshots from ``t_from`` on (to ``t_to``, default the last); y above the
    datum. In 3D only particles within ``centreline_band`` of the centreline (y = width/2) count."""
    dx, datum = cfg.geometry.dx, cfg.datum
    frames = []
    for t, df in io.snapshot_frames(run_dir):
        if t < t_from - 1e-12 or (t_to is not None and t > t_to + 1e-12):
            continue
        f = df[df.kind == 0]
        if cfg.dim == 3:
            f = f[np.abs(f.y - 0.5 * cfg.geometry.width) < centreline_band]
        frames.append(f[["z", "u", "w"] + (["nu_t"] if "nu_t" in f else [])])
    if not frames:
        raise ValueError(f"t_from = {t_from} is after the last snapshot of {run_dir}")
    allf = pd.concat(frames, ignore_index=True)
    layer = np.floor(allf.z / dx).astype(int)   # particle rows sit at (k + 1/2) dx above the floor
    grouped = allf.groupby(layer)
    prof = pd.DataFrame({"y": (grouped.z.mean() - datum), "u": grouped.u.mean(), "u_rms": grouped.u.std(),
                         "w_rms": grouped.w.std(), "samples": grouped.u.size()})
    if "nu_t" in allf:   # the SPS eddy viscosity (snapshots of runs with an SPS closure)
        prof["nu_t"] = grouped.nu_t.mean()
    return prof[prof.samples > 0].reset_index(drop=True)


def cross_section_flow(run_dir, cfg: CaseConfig, t_from: float, batches: int = 8,
                       cell: float | None = None, t_to: float | None = None) -> pd.DataFrame:
    """The mean flow in the channel's cross-section (3D): the fluid above the datum binned in
    squares of ``cell`` (default 2 dx) across the width (y) and over the height, averaged along
    the reach and over the snapshots from ``t_from`` on (to ``t_to``), split into ``batches`` consecutive groups
    of snapshots (batch means, for the sampling uncertainty). Columns: batch, y (bin centre,
    lateral), height (bin centre above the datum), u, v, w (means), nu_t (the mean SPS eddy
    viscosity, where the snapshots hold it) and samples."""
    if cfg.dim != 3:
        raise ValueError(f"cross_section_flow needs a 3D run (dim = 3), got dim = {cfg.dim}")
    snaps = io.list_snapshots(run_dir)
    snaps = snaps[(snaps.time >= t_from - 1e-12) & ((snaps.time <= t_to + 1e-12) if t_to is not None else True)]
    snaps = snaps.reset_index(drop=True)
    if len(snaps) < 2 * batches:
        raise ValueError(f"cross_section_flow: {len(snaps)} snapshots from t = {t_from:g} s on in {run_dir}; "
                         f"batches = {batches} needs at least {2 * batches}")
    cell = 2.0 * cfg.geometry.dx if cell is None else float(cell)
    group = np.minimum((np.arange(len(snaps)) * batches) // len(snaps), batches - 1)
    parts = []
    for b, row in zip(group, snaps.itertuples()):
        f = io.read_snapshot(row.path)
        f = f[(f.kind == 0) & (f.z > cfg.datum)]
        part = pd.DataFrame({"batch": b, "iy": np.floor(f.y / cell).astype(int),
                             "iz": np.floor((f.z - cfg.datum) / cell).astype(int),
                             "u": f.u, "v": f.v, "w": f.w})
        if "nu_t" in f:
            part["nu_t"] = f.nu_t.to_numpy()
        parts.append(part)
    allp = pd.concat(parts, ignore_index=True)
    grouped = allp.groupby(["batch", "iy", "iz"])
    fields = ["u", "v", "w"] + (["nu_t"] if "nu_t" in allp else [])
    out = grouped[fields].mean()
    out["samples"] = grouped.size()
    out = out.reset_index()
    out["y"] = (out.pop("iy") + 0.5) * cell
    out["height"] = (out.pop("iz") + 0.5) * cell
    return out[["batch", "y", "height"] + fields + ["samples"]]


def coarsen_cross_section(cs: pd.DataFrame, cell: float, factor: int) -> pd.DataFrame:
    """A cross_section_flow table of bins ``cell`` on bins ``factor`` times as large (factor x factor each),
    the means weighted by their samples: the table that cross_section_flow gives with that cell,
    without reading the snapshots again (up to the rounding of the means)."""
    if not (isinstance(factor, int) and factor >= 1):
        raise ValueError(f"factor = {factor!r} is not allowed: must be a whole number >= 1")
    fine = float(cell)
    fields = [c for c in ("u", "v", "w", "nu_t") if c in cs]
    work = cs.assign(iy=np.floor(cs.y / fine).astype(int) // factor,
                     iz=np.floor(cs.height / fine).astype(int) // factor)
    weighted = work[fields].mul(work.samples, axis=0).assign(batch=work.batch, iy=work.iy, iz=work.iz,
                                                             samples=work.samples)
    grouped = weighted.groupby(["batch", "iy", "iz"])
    out = grouped[fields].sum().div(grouped.samples.sum(), axis=0)
    out["samples"] = grouped.samples.sum()
    out = out.reset_index()
    out["y"] = (out.pop("iy") + 0.5) * fine * factor
    out["height"] = (out.pop("iz") + 0.5) * fine * factor
    return out[["batch", "y", "height"] + fields + ["samples"]]


def summary(cfg: CaseConfig, diag: pd.DataFrame, average_from: float) -> dict:
    """Bulk velocity over the averaging window, u*_total, the steadiness verdict (see verdict),
    against Table 3.1; both bulk velocities of the table, U and Q / (B h), are given."""
    table = steadiness(diag, cfg)
    late = table[table.time >= average_from - 1e-9]
    judged = verdict(cfg, diag, average_from, table)
    dudt = judged["trend_m_s2"]
    if not np.isfinite(dudt) and len(table) >= 2 and len(late):   # a window too short for a trend:
        rate = np.gradient(table.bulk_u.to_numpy(), table.time.to_numpy())   # the local rate at its outputs
        dudt = float(np.mean(rate[table.time.to_numpy() >= average_from - 1e-9]))
    g = float(np.linalg.norm(cfg.gravity_vector))
    h, s = cfg.geometry.fill_depth, cfg.physics.slope
    u_sim = float(late.bulk_u.mean()) if len(late) else float("nan")
    fl = cfg.flow
    return {
        "condition": fl.condition, "dim": cfg.dim, "dx": cfg.geometry.dx, "closure": cfg.physics.viscosity,
        "bed": cfg.bed.type, "drag_cd": cfg.bed.drag_cd, "average_from_s": average_from,
        "bulk_u_sim": u_sim, "bulk_u_measured": fl.measured_u,
        "bulk_u_error": (u_sim / fl.measured_u - 1.0) if fl.measured_u > 0 else float("nan"),
        "q_over_bh_measured": fl.measured_q / (FLUME_WIDTH * cfg.geometry.fill_depth) if fl.measured_q > 0 else float("nan"),
        # the momentum balance over the window: tau_0 / rho = g S h - h dU/dt, dU/dt its trend
        "u_star_total": float(np.sqrt(max(g * s * h - h * dudt, 0.0))) if np.isfinite(dudt) else float("nan"),
        "u_star_uniform": uniform_shear_velocity(cfg), "u_star_measured": fl.measured_u_star,
        **judged,
    }
