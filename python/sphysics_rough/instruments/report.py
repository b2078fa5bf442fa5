"""Instrument report of a run: figures and a Markdown table, measured against simulated.

    python -m sphysics_rough.instruments.report RUN            # RUN: a run folder or its probes.h5
    python -m sphysics_rough.instruments.report RUN --from 10  # average from t = 10 s (default: the second half)

Writes next to the run (RUN/): ``instruments_profile.png|pdf`` (mean velocity against the rough
log law fit and the Table 3.1 law, turbulence intensities against Nezu's curves, Reynolds stress
against the linear line), ``instruments_surface.png|pdf`` (elevation time series, rms per probe,
W(r) with its fit), in 3D with a lateral line ``instruments_bed_shear.png|pdf``, and
``report.md`` / ``report.json`` with U, u*, ks, the height of the velocity maximum, the rms
elevation, sigma and L0, measured (Table 3.1, the source's text, Horoshenkov et al. 2013) and
simulated.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from . import analysis, metrics, reference, uniform_flow
from .. import cli
from ..core import io
from ..model.geometry import half_width
from ..model.config import CaseConfig
from .plotting import save_figure, subplots
from ..core.probes import ProbeData, probes_path, read_probes

# the source's lateral measurements (physics brief section 3): cells across the flume
MEASURED_CELLS = {2: 10, 8: 6}
MEASURED_UMAX_HEIGHT = 0.7   # y/h of the velocity maximum (brief section 3)
LOG_FIT_RANGE = 0.3          # log-law fit over y <= 0.3 h (the inner region)


#: probe kinds with their own analysis above (profiles, stresses, surface statistics)
ANALYSED_KINDS = ("velocity", "wave")


#: the fewest probe samples an averaging window may hold: one sample is no average (and no rms)
MIN_SAMPLES = 2
#: the fewest for a steadiness verdict on the probe profile's trend (uniform_flow.window_trend's)
MIN_TREND_SAMPLES = 3


def _nan(x) -> float:
    return float(x) if x is not None and np.isfinite(x) else float("nan")


def _run_dir(run: str | Path) -> Path:
    run = Path(run)
    return run.parent if run.suffix == ".h5" else run


def analyse(run: str | Path, t_from: float | None = None, t_to: float | None = None) -> tuple[dict, dict]:
    """The report's numbers (a flat dict) and the tables behind the figures, averaged over
    t_from .. t_to (default: the second half of the samples, to the last)."""
    run_dir = _run_dir(run)
    cfg = CaseConfig.from_toml(run_dir / "case.toml", resolved=True)
    data = read_probes(probes_path(run))
    t_from, t_end, late = _averaging_window(run, data, t_from, t_to)
    fl = cfg.flow
    out = {"case": cfg.name, "condition": fl.condition, "dim": cfg.dim, "dx": cfg.geometry.dx,
           "datum_z": cfg.datum, "datum_below_crest_D": cfg.bed.datum_below_crest, "depth": cfg.geometry.fill_depth,
           "average_from_s": t_from, "average_to_s": t_end, "samples": int(len(late.time)),
           "correlation_convention": reference.CORRELATION_CONVENTION}
    tables: dict = {"data": late, "cfg": cfg, "probe_means": late.table()}
    # the kinds without an analysis of their own are reported by their declared values
    # (sphysics_rough.model.probe_kinds): a new kind shows up here with no change to the report
    means = tables["probe_means"]
    out["probe_means"] = means[~means.kind.isin(ANALYSED_KINDS)].to_dict(orient="records")
    _analyse_velocity(out, tables, run_dir, cfg, t_from, t_to)
    _analyse_surface(out, tables, late)
    _analyse_steadiness(out, tables, run_dir, cfg, t_from, t_end, t_to)
    _analyse_outer_laws(out, tables, cfg)
    out["flags"] = _flags(out, cfg)
    return out, tables


def _averaging_window(run: str | Path, data: ProbeData, t_from: float | None,
                      t_to: float | None) -> tuple[float, float, ProbeData]:
    """The averaging window t_from .. t_end of the probe record (t_from default: half of t_end)
    and the samples in it; ValueError naming --from where it holds fewer than MIN_SAMPLES."""
    if len(data.time) < 2:
        raise ValueError(f"{probes_path(run)} holds {len(data.time)} samples: too few for a report")
    t_end = float(data.time[-1]) if t_to is None else min(float(t_to), float(data.time[-1]))
    if t_from is None:
        t_from = 0.5 * t_end
    if not (float(data.time[0]) <= t_from < t_end):
        raise ValueError(f"--from = {t_from!r} is out of range: must lie in [{data.time[0]:g}, {t_end:g}) s, "
                         f"the sampled times")
    late = data.between(t_from, t_end + 1e-9)
    if len(late.time) < MIN_SAMPLES:   # a single sample averages to numbers that mean nothing
        sampled = np.asarray(data.time)[np.asarray(data.time) <= t_end + 1e-9]
        allowed = f"the run holds only {len(sampled)} samples: run longer"
        if len(sampled) >= MIN_SAMPLES:
            latest = float(sampled[-MIN_SAMPLES])
            shown = f"{latest:g}" if float(f"{latest:g}") <= latest else repr(latest)   # (never rounded up)
            allowed = f"must be <= {shown} s (allowed: [{sampled[0]:g}, {shown}] s)"
        raise ValueError(f"--from = {t_from!r} leaves {len(late.time)} probe sample(s) in the averaging window "
                         f"t = {t_from:g}-{t_end:g} s of {probes_path(run)}: a report needs at least {MIN_SAMPLES}; "
                         f"{allowed}")
    return t_from, t_end, late


def _analyse_velocity(out: dict, tables: dict, run_dir: Path, cfg: CaseConfig, t_from: float,
                      t_to: float | None) -> None:
    """The velocity probes: the profile of the vertical with the most probes (the centreline one in
    the cases) with its log-law fit and total stress, the Reynolds bed shear, in 3D the secondary
    cells; into ``out`` and ``tables``."""
    late, datum = tables["data"], cfg.datum
    # fluctuations about a linear trend: a run that still drifts does not count its drift as turbulence
    stats = analysis.velocity_statistics(late, detrend=True)
    tables["stats"] = stats
    verts = analysis.verticals(stats, datum) if len(stats) else {}
    profile = max(verts.values(), key=len) if verts else None
    out.update(u_bulk=float("nan"), u_star_fit=float("nan"), ks_fit=float("nan"), offset_fit=float("nan"),
               umax_height=float("nan"), u_star_reynolds=float("nan"), u_star_stress=float("nan"),
               u_star_total=float("nan"))
    snap_prof = _snapshot_profile(run_dir, cfg, t_from, t_to)
    if profile is not None and len(profile) >= 2:
        prof = profile[profile.coverage > 0.99]   # volumes wholly inside the fluid
        tables["profile"] = prof
        if len(prof) >= 2:
            _analyse_profile(out, tables, prof, snap_prof, cfg)
    _analyse_bed_shear(out, tables, stats, run_dir, cfg, t_from, t_to)


def _analyse_profile(out: dict, tables: dict, prof: pd.DataFrame, snap_prof: pd.DataFrame | None,
                     cfg: CaseConfig) -> None:
    """U, the height of its maximum, the log-law fit over the inner region and the total stress
    profile (with the snapshots' eddy viscosity where they hold it) of the probe profile."""
    depth, rho, nu = cfg.geometry.fill_depth, cfg.physics.rho0, cfg.physics.nu0
    out["u_bulk"] = analysis.bulk_velocity(prof.height, prof.u_mean, depth)
    out["umax_height"] = analysis.max_velocity_height(prof.height, prof.u_mean)
    out["u_drift"] = float(np.average(prof.u_drift))
    inner = prof[(prof.height > 0) & (prof.height <= LOG_FIT_RANGE * depth)]
    try:
        fit = analysis.fit_log_law(inner.height, inner.u_mean, fit_offset=len(inner) >= 4)
        out.update(u_star_fit=fit["u_star"], ks_fit=fit["ks"], offset_fit=fit["offset"],
                   log_fit_points=fit["points"])
        tables["log_fit"] = fit
    except ValueError as exc:
        out["log_fit_note"] = str(exc)
    nu_t = None   # the SPS eddy viscosity at the probe heights, from the snapshots
    if snap_prof is not None and "nu_t" in snap_prof:
        nu_t = np.interp(prof.height, snap_prof.y, snap_prof.nu_t)
    try:
        tot = analysis.bed_shear_total(prof, depth, nu=nu, rho=rho, nu_t=nu_t)
        out.update(u_star_stress=tot["u_star"], tau_0_stress=tot["tau_0"],
                   **{f"tau_0_{k}": v for k, v in tot["parts"].items()},
                   modelled_stress_included=nu_t is not None)
        tables["stress"] = tot["table"]
    except ValueError as exc:
        out["total_stress_note"] = str(exc)


def _analyse_bed_shear(out: dict, tables: dict, stats: pd.DataFrame, run_dir: Path, cfg: CaseConfig,
                       t_from: float, t_to: float | None) -> None:
    """u* from the resolved Reynolds bed shear at 12 mm (the centreline probe); in 3D the secondary
    cells from its lateral pattern and from the snapshots' cross-section."""
    late, datum, rho = tables["data"], cfg.datum, cfg.physics.rho0
    bed = analysis.bed_shear_reynolds(stats, datum, height=0.012, rho=rho) if len(stats) else pd.DataFrame()
    tables["bed_shear"] = bed
    if len(bed):
        centre = bed.iloc[[int(np.argmax(bed.y))]] if "y" in bed else bed
        out["u_star_reynolds"] = float(np.sqrt(max(float(centre.tau_b.mean()), 0.0) / rho))
    if cfg.dim == 3 and len(bed) >= 3:
        tables["bed_shear_noise"] = analysis.bed_shear_noise(late, datum, blocks=PROBE_BATCHES, height=0.012, rho=rho)
        out.update(_secondary_cells(bed, tables["bed_shear_noise"], cfg))
    if cfg.dim == 3:
        out.update(_secondary_flow(run_dir, cfg, t_from, tables, t_to))


def _analyse_surface(out: dict, tables: dict, late: ProbeData) -> None:
    """The wave probes: mean, rms and drift of the elevation, and the fit of W(r) to the spatial
    correlation of every probe pair (3 probes or more, none at rest)."""
    out.update(eta_mean=float("nan"), eta_rms=float("nan"), sigma=float("nan"), L0=float("nan"))
    if late.eta.shape[1] == 0:
        return
    surf = analysis.surface_statistics(late, detrend=True)
    tables["surface"] = surf
    out["eta_mean"] = float(np.nanmean(surf["mean"]))
    out["eta_rms"] = float(np.nanmean(surf["rms"]))
    out["eta_drift"] = float(np.nanmean(surf["drift"]))
    if late.eta.shape[1] >= 3 and np.all(surf["rms"] > 0):
        pairs = analysis.spatial_correlation(late, detrend=True)
        tables["pairs"] = pairs
        out["max_separation"] = float(pairs.r.max())
        try:
            fit = analysis.fit_correlation(pairs.r, pairs.W)
            out.update(sigma=fit["sigma"], L0=fit["L0"], correlation_rmse=fit["rmse"])
            tables["corr_fit"] = fit
            if fit["bounded"]:
                out["correlation_note"] = (f"W(r) fit: {' and '.join(fit['bounded'])} at the bound of the search "
                                           f"range (not resolved by the probe separations)")
        except ValueError as exc:
            out["correlation_note"] = str(exc)


def _analyse_steadiness(out: dict, tables: dict, run_dir: Path, cfg: CaseConfig, t_from: float, t_end: float,
                        t_to: float | None) -> None:
    """The steadiness verdict: the run's diagnostics over the window where they exist (a rough
    channel), else the same rule on the probe profile's trend, "not judged" for a window too short."""
    late = tables["data"]
    if (run_dir / "diagnostics.h5").is_file() and cfg.geometry.type == "rough_channel":
        _analyse_diagnostics(out, tables, run_dir, cfg, t_from, t_end, t_to)
    elif np.isfinite(out["u_bulk"]) and (t_end - t_from < uniform_flow.MIN_WINDOW - 1e-9
                                         or len(late.time) < MIN_TREND_SAMPLES):
        # as the diagnostics' rule: a window this short is not judged (a trend over it means nothing)
        short = (f"is shorter than {uniform_flow.MIN_WINDOW:g} s" if t_end - t_from < uniform_flow.MIN_WINDOW - 1e-9
                 else f"holds {len(late.time)} samples, too few for a trend (at least {MIN_TREND_SAMPLES})")
        out.update(steady=False, trend_m_s2=float("nan"), window_change=float("nan"),
                   verdict=f"steadiness not judged: the averaging window t = {t_from:g}-{t_end:g} s {short}")
    elif np.isfinite(out["u_bulk"]):   # a probe file alone: the same rule on the probe profile's trend
        change = out.get("u_drift", 0.0) * (t_end - t_from) / out["u_bulk"]
        steady = abs(change) < uniform_flow.STEADY_CHANGE
        out.update(steady=bool(steady), trend_m_s2=out.get("u_drift", float("nan")), window_change=change,
                   verdict=f"{'steady' if steady else 'not steady'} over the averaging window t = {t_from:g}-"
                           f"{t_end:g} s by the probe profile: U changes by {100 * change:+.2f} % across it")


def _analyse_diagnostics(out: dict, tables: dict, run_dir: Path, cfg: CaseConfig, t_from: float, t_end: float,
                         t_to: float | None) -> None:
    """The run's diagnostics over the same window: U of all particles above the datum, u*_total from
    the momentum balance and the steadiness verdict, as summary.json and the console give them; the
    bed layer's rms w (whether the canopy-top eddies grew) from the snapshots."""
    diag = io.read_diagnostics(run_dir)
    if t_to is not None:
        diag = diag[diag.time <= t_end + 1e-9]
    tables["diag"] = diag
    summ = uniform_flow.summary(cfg, diag, t_from)
    out.update(u_bulk_particles=summ["bulk_u_sim"], u_star_total=summ["u_star_total"],
               q_over_bh_measured=summ["q_over_bh_measured"],
               **{k: summ[k] for k in ("steady", "steady_since_s", "trend_m_s2", "window_change", "verdict")})
    try:   # whether the canopy-top eddies grew (from the snapshots; docs/ensembles.md)
        bed = metrics.bed_layer_vertical_fluctuation(metrics.RunContext(cfg, run_dir, diag, t_from, t_end))
        out.update(bed_w_rms=bed["bed_w_rms"], bed_w_rms_rel=bed["bed_w_rms_rel"])
    except ValueError as exc:
        out["bed_w_rms_note"] = str(exc)


def _analyse_outer_laws(out: dict, tables: dict, cfg: CaseConfig) -> None:
    """The outer laws over 0.2-0.8 h, scaled with Table 3.1's u* (else the momentum balance's): the
    intensities against Nezu's and the total stress against the linear line."""
    depth, fl = cfg.geometry.fill_depth, cfg.flow
    u_scale = fl.measured_u_star if fl.measured_u_star > 0 else out.get("u_star_total", float("nan"))
    out["u_star_scale"] = float(u_scale)
    if u_scale > 0 and tables.get("profile") is not None and len(tables["profile"]):
        prof = tables["profile"]
        if cfg.dim == 3 and cfg.geometry.symmetry_y and "y" in prof and "v_rms" in prof:
            plane = _half_width(cfg)
            if float(np.max(np.abs(prof.y - plane))) < cfg.h:
                # the lateral velocity of the mirror is zero on the symmetry plane: no v intensity there
                prof = prof.drop(columns="v_rms")
                out["intensity_v_note"] = (f"v_rms is not compared: the profile lies on the symmetry plane "
                                           f"(y = {plane:g} m), where the mirror holds v at zero")
        nezu = analysis.intensities_against_nezu(prof, depth, u_scale)
        tables["nezu"] = nezu
        for r in nezu.itertuples():
            out[f"intensity_{r.component}_ratio"] = r.mean_ratio
            out[f"intensity_{r.component}_max_deviation"] = r.max_deviation
    if u_scale > 0 and tables.get("stress") is not None:
        lin = analysis.stress_against_linear(tables["stress"], depth, u_scale)
        out.update(stress_ratio=lin["mean_ratio"], stress_max_deviation=lin["max_deviation"],
                   stress_points=lin["points"])


def _snapshot_profile(run_dir: Path, cfg: CaseConfig, t_from: float, t_to: float | None = None) -> pd.DataFrame | None:
    """The particles' mean profile over the window (with nu_t where the snapshots hold it)."""
    if cfg.geometry.type != "rough_channel" or not (run_dir / "snapshots").is_dir():
        return None
    try:
        return uniform_flow.mean_velocity_profile(run_dir, cfg, t_from, t_to=t_to)
    except ValueError:
        return None


# sub-windows of the probe record for the bed shear's noise. Not more: each sub-window's covariance
# is taken about its own trend, so shorter ones leave out the slow motions and understate the
# scatter (a 4 s 3D run from the lattice start: 10 x smaller standard errors with 8 than with 4)
PROBE_BATCHES = 4
# the resolved (probe) bed shear must carry at least this share of rho u*^2 for its lateral
# pattern to be counted: a model that resolves almost no turbulence has a pattern of nothing
RESOLVED_SHARE_MIN = 0.1


def _secondary_cells(bed: pd.DataFrame, noise: pd.DataFrame, cfg: CaseConfig) -> dict:
    """The count of secondary cells from the probes' lateral Reynolds bed shear at 12 mm, by the
    rule of the other two methods (analysis.bed_shear_cells): a sign change of tau_b - mean counts
    only between runs of probes that stand out of their own noise (batch means over PROBE_BATCHES
    sub-windows, analysis.bed_shear_noise), beyond 2 dx from the side wall; a noise-only profile
    is "not resolved", and so is a resolved stress below RESOLVED_SHARE_MIN of rho u*^2 (u* of
    the uniform flow, sqrt(g h S)). The count is scaled from the probes' span to the flume's width."""
    nan = float("nan")
    tau = bed.copy()
    if len(noise) == len(bed):
        tau["tau_b_se"] = noise.tau_b_se.to_numpy()
    else:
        tau["tau_b_se"] = nan
    # one value per lateral position (a probe grid with several x: their mean, and its s.e.)
    tau = tau.groupby("y", as_index=False).agg(tau_b=("tau_b", "mean"), tau_b_se=("tau_b_se", "mean"),
                                               n=("tau_b", "size"))
    tau["tau_b_se"] /= np.sqrt(tau.n)
    tau = tau[np.isfinite(tau.tau_b)].sort_values("y")
    y = tau.y.to_numpy()
    mean = abs(float(tau.tau_b.mean())) or nan
    out = {"secondary_cells": nan, "secondary_cells_resolved": False,
           "bed_shear_undulation": float(np.std(tau.tau_b.to_numpy())) / mean,
           "bed_shear_noise": float(np.nanmean(tau.tau_b_se.to_numpy())) / mean if len(tau) else nan,
           "secondary_sign_changes_probes": 0,
           "bed_shear_resolved_share": float(tau.tau_b.mean()) / (cfg.physics.rho0 * uniform_flow.uniform_shear_velocity(cfg) ** 2)}
    # the probes from 2 dx on (1.5 dx: a probe placed at 2 dx stays in despite round-off)
    wall = 1.5 * cfg.geometry.dx
    if not np.isfinite(tau.tau_b_se).all() or np.count_nonzero(y >= wall) < 3 \
            or not out["bed_shear_resolved_share"] >= RESOLVED_SHARE_MIN:
        return out
    span = float(y[-1] - y[y >= wall][0])
    cells = analysis.bed_shear_cells(tau, cfg.geometry.width, span, batches=PROBE_BATCHES, wall_layer=wall)
    out.update(secondary_cells=cells["cells_full_width"], secondary_cells_resolved=cells["resolved"],
               secondary_sign_changes_probes=cells["sign_changes"],
               bed_shear_undulation=cells["undulation"], bed_shear_noise=cells["noise"])
    return out


def _probe_cells_not_resolved(out: dict) -> str:
    """Why the probes' lateral bed shear gives no cell count (the report's table cell; its flag
    prefixes "secondary cells: ")."""
    share = out.get("bed_shear_resolved_share", float("nan"))
    if not share >= RESOLVED_SHARE_MIN:
        return (f"not counted from the probes (the resolved bed shear is {100 * share:.2g} % of "
                f"rho u*^2, below {100 * RESOLVED_SHARE_MIN:.0f} %: the modelled bed shear applies)")
    return (f"not resolved (the lateral bed shear varies by +-{100 * out['bed_shear_undulation']:.0f} "
            f"% rms; no two neighbouring probes stand out of their noise, +-{100 * out['bed_shear_noise']:.0f} %, at 99 %)")


def _half_width(cfg: CaseConfig) -> float:
    """The symmetry plane's y (half_width), without its rounding warning: reported when the run started."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return half_width(cfg)


def _secondary_flow(run_dir: Path, cfg: CaseConfig, t_from: float, tables: dict, t_to: float | None = None) -> dict:
    """The secondary currents of the cross-section from the snapshots (analysis.secondary_flow):
    their cell count from the mid-depth vertical velocity, and their strength; with nu_t in the
    snapshots also the modelled bed shear across the width. The snapshots are read once, in bins of
    one dx (dU/dz at 12 mm), coarsened to 2 dx for the secondary currents."""
    if cfg.geometry.type != "rough_channel" or not (run_dir / "snapshots").is_dir():
        return {}
    try:
        g = cfg.geometry
        fine = uniform_flow.cross_section_flow(run_dir, cfg, t_from, t_to=t_to, cell=g.dx)
        cs = uniform_flow.coarsen_cross_section(fine, g.dx, 2)
        span = _half_width(cfg) if g.symmetry_y else g.width
        sec = analysis.secondary_flow(cs, g.fill_depth, g.width, span=span)
    except ValueError as exc:
        return {"secondary_flow_note": str(exc)}
    tables["secondary"] = sec
    half = cfg.geometry.symmetry_y
    out = {"secondary_cells_velocity": sec["cells_full_width"], "secondary_cells_velocity_resolved": sec["resolved"],
           "secondary_sign_changes": sec["sign_changes"], "secondary_span": sec["span"],
           "secondary_half_width": bool(half), "secondary_max_rel": sec["secondary_max_rel"],
           "secondary_batches": sec["batches"]}
    # the modelled bed shear across the width (the bins of one dx over the height for dU/dz at 12 mm)
    if "nu_t" in fine:
        try:
            tau = analysis.bed_shear_across_width(fine, height=0.012, nu=cfg.physics.nu0, rho=cfg.physics.rho0)
        except ValueError as exc:
            out["modelled_bed_shear_note"] = str(exc)
            return out
        tables["bed_shear_modelled"] = tau
        # the first two rows of bins from the side wall hold the wall's own layer, not a cell
        cells = analysis.bed_shear_cells(tau, g.width, span, tau.attrs["batches"], wall_layer=2.0 * g.dx)
        out.update(modelled_secondary_cells=cells["cells_full_width"], modelled_secondary_cells_resolved=cells["resolved"],
                   modelled_secondary_sign_changes=cells["sign_changes"], modelled_bed_shear_undulation=cells["undulation"],
                   modelled_bed_shear_noise=cells["noise"], modelled_tau_b_mean=cells["mean"])
    return out


def _flags(out: dict, cfg: CaseConfig) -> list[str]:
    """Fitted or counted quantities outside their physical bounds, one sentence each."""
    depth, reach = cfg.geometry.fill_depth, cfg.geometry.length
    ustar0 = uniform_flow.uniform_shear_velocity(cfg)
    flags = []
    ks, us = out.get("ks_fit", float("nan")), out.get("u_star_fit", float("nan"))
    if np.isfinite(ks) and ks > depth:
        flags.append(f"log-law fit: ks = {1000 * ks:.3g} mm is larger than the flow depth ({1000 * depth:g} mm): "
                     "no physical roughness height; the near-bed profile is not logarithmic")
    if np.isfinite(us) and not 0.5 < us / ustar0 < 2.0:
        flags.append(f"log-law fit: u* = {us:.4g} m/s is outside 0.5-2 x sqrt(g h S) = {ustar0:.4g} m/s")
    if not np.isfinite(out.get("u_star_stress", float("nan"))) and "tau_0_stress" in out:
        flags.append("total stress profile: it extrapolates to tau_0 <= 0 at the datum")
    l0 = out.get("L0", float("nan"))
    if np.isfinite(l0) and l0 > 0.5 * reach:
        flags.append(f"W(r) fit: L0 = {1000 * l0:.3g} mm exceeds half the periodic reach ({500 * reach:g} mm): "
                     "the domain, not the flow, sets it")
    if out.get("secondary_cells_resolved") is False:
        flags.append("secondary cells: " + _probe_cells_not_resolved(out))
    return flags


def _measured(cfg: CaseConfig) -> dict:
    fl = cfg.flow
    hor = reference.horoshenkov2013()
    return {"U": fl.measured_u or float("nan"), "u_star": fl.measured_u_star or float("nan"),
            "ks": fl.measured_ks or float("nan"), "umax_height": MEASURED_UMAX_HEIGHT * cfg.geometry.fill_depth,
            "eta_rms_range": (float(hor.rms_elevation_mm.min()) / 1000, float(hor.rms_elevation_mm.max()) / 1000),
            "cells": MEASURED_CELLS.get(fl.condition)}


def _mm(x) -> str:
    """A length in mm (3 digits); n/a where it is not finite."""
    return f"{1000 * x:.3g} mm" if np.isfinite(x) else "n/a"


def _ms(x) -> str:
    """A speed in m/s (4 digits); n/a where it is not finite."""
    return f"{x:.4g} m/s" if np.isfinite(x) else "n/a"


def markdown(out: dict, cfg: CaseConfig) -> str:
    """report.md: the table of ``out`` (analyse) against the measured values, then the
    conventions and methods, the other instruments, the notes and the flags."""
    m = _measured(cfg)
    rows = _flow_rows(out, cfg, m) + _bed_layer_rows(out, cfg) + _outer_law_rows(out) + _secondary_rows(out, m)
    lines = _header_lines(out)
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    lines += _method_lines(out)
    lines += _probe_means_lines(out)
    lines += _note_lines(out)
    return "\n".join(lines) + "\n"


def _flow_rows(out: dict, cfg: CaseConfig, m: dict) -> list[tuple[str, str, str]]:
    """The rows of the mean flow and the surface: U, u* four ways, ks, the height of the velocity
    maximum, the rms elevation, sigma and L0 of W(r) (a flagged fit says so)."""
    flagged = " (flagged, see the notes)"
    ks_flag = any(f.startswith("log-law fit: ks") for f in out["flags"])
    us_flag = any(f.startswith("log-law fit: u*") for f in out["flags"])
    l0_flag = any(f.startswith("W(r) fit: L0") for f in out["flags"])
    parts = ""
    if "tau_0_stress" in out:
        parts = (f" (tau_0 = {out['tau_0_stress']:.3g} Pa = resolved {out['tau_0_resolved']:.3g} + modelled "
                 f"{out['tau_0_modelled']:.3g}" + ("" if out.get("modelled_stress_included") else " (no nu_t in the "
                 "snapshots)") + f" + viscous {out['tau_0_viscous']:.2g})")
    reach = cfg.geometry.length
    rmax = out.get("max_separation", float("nan"))
    rows = [
        ("U (bulk velocity)", _ms(m["U"]) + " (Table 3.1 U)" +
         (f"; Q/(B h) = {out['q_over_bh_measured']:.4g} m/s from its flow rate" if np.isfinite(
             out.get("q_over_bh_measured", float("nan"))) else ""),
         _ms(out["u_bulk"]) + " (probe profile)" + (f"; {out['u_bulk_particles']:.4g} m/s (all particles above "
                                                    f"the datum)" if "u_bulk_particles" in out else "")),
        ("u* (log-law fit)", _ms(m["u_star"]) + " (Table 3.1)", _ms(out["u_star_fit"]) + (flagged if us_flag else "")),
        ("u* (Reynolds stress at 12 mm, resolved)", _ms(m["u_star"]), _ms(out["u_star_reynolds"])),
        ("u* (momentum balance, tau_0 = rho (g S h - h dU/dt))", _ms(m["u_star"]), _ms(out["u_star_total"])),
        ("u* (total stress profile extrapolated to the datum)", _ms(m["u_star"]), _ms(out["u_star_stress"]) + parts),
        ("ks (log-law fit)", _mm(m["ks"]) + " (Table 3.1)", _mm(out["ks_fit"]) +
         (f", datum offset {_mm(out['offset_fit'])}" if np.isfinite(out["offset_fit"]) else "") +
         (flagged if ks_flag else "")),
        ("height of the velocity maximum", f"~{_mm(m['umax_height'])} (y/h ~ 0.7, source text, 3D flume)",
         _mm(out["umax_height"])),
        ("rms surface elevation", f"{_mm(m['eta_rms_range'][0])} - {_mm(m['eta_rms_range'][1])} (Horoshenkov et al. "
         f"2013, gravel bed, other flume: a scale)", _mm(out["eta_rms"])),
        ("sigma of W(r)", "not in the available source text", _mm(out["sigma"])),
        ("L0 of W(r)", "not in the available source text", _mm(out["L0"]) +
         f" (periodic reach {1000 * reach:g} mm" + (f", probe separations up to {_mm(rmax)}" if np.isfinite(rmax) else "")
         + ")" + (flagged if l0_flag else "")),
    ]
    return rows


def _bed_layer_rows(out: dict, cfg: CaseConfig) -> list[tuple[str, str, str]]:
    """The rms w of the bed layer (whether the canopy-top eddies grew), where the snapshots gave it."""
    if "bed_w_rms" not in out:
        return []
    eddies = out["bed_w_rms_rel"] > metrics.BED_EDDY_THRESHOLD
    return [(f"rms w of the fluid in the bed layer (0-{metrics.BED_LAYER:g} h above the datum)",
             "not in the available source text",
             f"{out['bed_w_rms']:.3g} m/s = {out['bed_w_rms_rel']:.2g} u*" + (
                 ("; the canopy-top eddies grew" if eddies else "; no canopy-top eddies") +
                 " (2D condition 8: 0.44 u* with them, U -4.8 %; 0.05 u* without, U -1.5 %: "
                 "docs/ensembles.md)" if cfg.dim == 2 else ""))]


def _outer_law_rows(out: dict) -> list[tuple[str, str, str]]:
    """The outer laws: the intensities against Nezu's and the total stress against the linear line."""
    rows = []
    comps = [c for c in ("u", "v", "w") if f"intensity_{c}_ratio" in out]
    if comps:
        band = f"{analysis.OUTER_BAND[0]:g}-{analysis.OUTER_BAND[1]:g} h"
        rows.append((f"intensities against Nezu (1977), {band}",
                     "D exp(-y/h) u*, D = " + " / ".join(f"{reference.NEZU_INTENSITY[c]:.2f} ({c})" for c in comps),
                     ", ".join(f"{c} {out[f'intensity_{c}_ratio']:.2g} x (largest deviation "
                               f"{100 * out[f'intensity_{c}_max_deviation']:.0f} %)" for c in comps)
                     + f", scaled with u* = {out['u_star_scale']:.4g} m/s"))
    if "stress_ratio" in out:
        rows.append((f"total shear stress against rho u*^2 (1 - y/h), {analysis.OUTER_BAND[0]:g}-"
                     f"{analysis.OUTER_BAND[1]:g} h", "1 (uniform flow)",
                     f"{out['stress_ratio']:.3g} x on average, largest deviation {100 * out['stress_max_deviation']:.0f} % "
                     f"({out['stress_points']} probes)" if np.isfinite(out["stress_ratio"]) else "n/a"))
    return rows


def _secondary_rows(out: dict, m: dict) -> list[tuple[str, str, str]]:
    """The secondary cells (3D): from the probes' lateral bed shear, from the cross-section's
    v, w and from the modelled bed shear, and the largest secondary velocity."""
    rows = []
    if "secondary_cells_resolved" in out:
        sim = (f"{out['secondary_cells']:.3g} ({out['secondary_sign_changes_probes']} significant sign changes; "
               f"bed shear undulation +-{100 * out['bed_shear_undulation']:.0f} %, noise "
               f"+-{100 * out['bed_shear_noise']:.0f} %)" if out["secondary_cells_resolved"] else
               _probe_cells_not_resolved(out))
        rows.append(("secondary cells across the width", str(m["cells"] or "n/a") + " (source, conditions 2 and 8)", sim))
    if "secondary_cells_velocity_resolved" in out:
        span = (f"wall to the symmetry plane ({1000 * out['secondary_span']:.0f} mm), scaled to the flume's width"
                if out["secondary_half_width"] else f"over {1000 * out['secondary_span']:.0f} mm, scaled to the flume's width")
        sim = (f"{out['secondary_cells_velocity']:.3g} ({out['secondary_sign_changes']} sign changes of the mid-depth "
               f"vertical velocity, {span})" if out["secondary_cells_velocity_resolved"] else
               "no cells resolved (the mid-depth vertical velocity nowhere differs from zero at 99 % over "
               f"{out['secondary_batches']} batches)")
        rows.append(("secondary cells, from the cross-section's v, w", str(m["cells"] or "n/a"), sim))
        if "modelled_secondary_cells_resolved" in out:
            sim = (f"{out['modelled_secondary_cells']:.3g} ({out['modelled_secondary_sign_changes']} significant sign "
                   f"changes; " if out["modelled_secondary_cells_resolved"] else "no cells resolved (") + (
                f"mean {out['modelled_tau_b_mean']:.3g} Pa, undulation +-{100 * out['modelled_bed_shear_undulation']:.0f} "
                f"%, noise +-{100 * out['modelled_bed_shear_noise']:.0f} %; 2 dx from the wall left out)")
            rows.append(("secondary cells, from the modelled bed shear rho (nu_t + nu) dU/dz at 12 mm across the width",
                         str(m["cells"] or "n/a"), sim))
        rows.append(("largest secondary velocity |(v, w)| / largest u", "a few % (Nezu & Nakagawa 1993, open channels)",
                     f"{100 * out['secondary_max_rel']:.2g} %"))
    return rows


def _header_lines(out: dict) -> list[str]:
    """The title, the run's resolution, window and datum, the steadiness verdict, the table's head."""
    return [f"# Instrument report: {out['case']}", "",
            f"{out['dim']}D, dx = {out['dx']:g} m, Table 3.1 condition {out['condition'] or 'none'}; "
            f"averaged over t = {out['average_from_s']:g}-{out['average_to_s']:g} s ({out['samples']} probe samples). "
            f"Heights are above the zero datum z = {out['datum_z']:.4g} m ({out['datum_below_crest_D']:g} D below the "
            f"sphere crests); flow depth h = {1000 * out['depth']:g} mm.", "",
            f"Steadiness: {out.get('verdict', 'not judged')}.", "",
            "| quantity | measured | simulated |", "|---|---|---|"]


def _method_lines(out: dict) -> list[str]:
    """The water level's drift, then the conventions and methods of the table's numbers."""
    drift_eta = out.get("eta_drift", float("nan"))
    lines = ["", f"Water level drift over the window: {drift_eta * 1000:.3g} mm/s (linear trends are removed "
             "from every fluctuation below)."]
    lines += ["", "Conventions and methods:", "",
              f"- Spatial correlation of the surface elevation: {out['correlation_convention']}, fitted to the "
              "correlation coefficients of every wave-probe pair (separation r) and W(0) = 1.",
              "- Reynolds shear stress -<u'w'> (x streamwise, z vertical; the flume literature's -<u'v'>), from the "
              "volume-averaged probe velocities: the resolved fluctuations. The modelled (SPS) stress is "
              "estimated as <nu_t> dU/dz from the snapshots' eddy viscosity, the viscous as nu dU/dz.",
              f"- Log-law fit: U = (u*/{reference.KAPPA:g}) ln((y + d)/ks) + {reference.C_ROUGH:g} u* over "
              f"y <= {LOG_FIT_RANGE:g} h, d the datum offset.",
              "- Total stress rho(-<u'w'> + nu_t dU/dz + nu dU/dz), each part fitted linearly over 0.2-0.9 h and "
              "extrapolated to the datum; the momentum balance gives u* independently of the probes.",
              f"- Steadiness (sphysics_rough.instruments.uniform_flow): the least-squares trend of U over the window changes it by "
              f"< {100 * uniform_flow.STEADY_CHANGE:g} %, and u*_total is within {100 * uniform_flow.STEADY_USTAR:g} % of "
              "sqrt(g h S).",
              "- Probe methods: " + str(cfg_methods()), ""]
    return lines


def _probe_means_lines(out: dict) -> list[str]:
    """The table of the other instruments (the kinds without an analysis of their own)."""
    if not out.get("probe_means"):
        return []
    lines = ["", "Other instruments (time means over the window; NaN: outside the fluid):", "",
             "| kind | probe | position [m] | value | mean | std | units | samples |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['kind']} | {r['probe']} | {r['position']} | {r['value']} | {r['mean']:.5g} | {r['std']:.3g} "
              f"| {r['units']} | {r['samples']} |" for r in out["probe_means"]]
    lines.append("")
    return lines


def _note_lines(out: dict) -> list[str]:
    """The notes (why a quantity is missing or not compared) and the flags."""
    lines = []
    for k in ("log_fit_note", "total_stress_note", "correlation_note", "secondary_flow_note", "modelled_bed_shear_note",
              "intensity_v_note"):
        if k in out:
            lines.append(f"- Note: {out[k]}")
    for flag in out["flags"]:
        lines.append(f"- Flagged: {flag}")
    return lines


def cfg_methods() -> str:
    from ..core.probes import METHODS
    return METHODS


# -- figures -------------------------------------------------------------------------------------


def plot_profile(out: dict, tables: dict, path: Path) -> list[Path]:
    cfg: CaseConfig = tables["cfg"]
    prof = tables.get("profile")
    fl, depth = cfg.flow, cfg.geometry.fill_depth
    u_star = fl.measured_u_star if fl.measured_u_star > 0 else out["u_star_fit"]
    fig, (a1, a2, a3) = subplots(1, 3, figsize=(15, 4.5))
    if prof is not None and len(prof):
        a1.plot(prof.u_mean, prof.height * 1000, "o", ms=4, label="probes (time-averaged)")
        y = np.geomspace(max(1e-4, 0.5 * prof.height[prof.height > 0].min()), depth, 80)
        if "log_fit" in tables:
            f = tables["log_fit"]
            a1.plot(reference.rough_log_law(y + f["offset"], f["u_star"], f["ks"]), y * 1000, "C1-",
                    label=f"fit: u* = {f['u_star']:.4f} m/s, ks = {1000 * f['ks']:.3g} mm, d = {1000 * f['offset']:.2g} mm")
        if fl.measured_u_star > 0 and fl.measured_ks > 0:
            a1.plot(reference.rough_log_law(y, fl.measured_u_star, fl.measured_ks), y * 1000, "k-",
                    label=f"rough log law, Table 3.1 (u* = {fl.measured_u_star:g}, ks = {1000 * fl.measured_ks:g} mm)")
            a1.plot(reference.log_wake_law(y, fl.measured_u_star, fl.measured_ks, depth), y * 1000, "k:",
                    label="log-wake, Pi = 0.2")
        if fl.measured_u > 0:
            a1.axvline(fl.measured_u, color="0.5", ls="--", label=f"measured U = {fl.measured_u:g} m/s")
        a1.set_yscale("log")
        eta = prof.height / depth
        # (no v on the symmetry plane, where the mirror holds it at zero: see analyse)
        names = [c for c in ("u", "v", "w") if f"{c}_rms" in prof and not (c == "v" and "intensity_v_note" in out)]
        for k, c in enumerate(names):
            a2.plot(prof[f"{c}_rms"] / u_star, eta, "o", color=f"C{k}", ms=4, label=f"{c}_rms / u*")
            xi = np.linspace(0, 1, 50)
            a2.plot(reference.nezu_intensity(xi * depth, depth, 1.0, c), xi, "-", color=f"C{k}",
                    label=f"Nezu (1977) {c}")
        stress = tables.get("stress")
        if stress is not None:
            se = stress.height / depth
            a3.plot(stress.total / u_star ** 2, se, "ko", ms=5, label="total")
            a3.plot(stress.resolved / u_star ** 2, se, "o", ms=4, label="resolved -<u'w'>")
            a3.plot(stress.modelled / u_star ** 2, se, "s", ms=4, label="modelled nu_t dU/dz (SPS)")
            a3.plot(stress.viscous / u_star ** 2, se, "^", ms=4, label="viscous nu dU/dz")
        else:
            a3.plot(prof.uw / u_star ** 2, eta, "o", ms=4, label="-<u'w'> / u*^2 (resolved)")
        xi = np.linspace(0, 1, 20)
        a3.plot(reference.reynolds_stress_linear(xi * depth, depth, 1.0), xi, "k-", label="1 - y/h")
    a1.set_xlabel("U [m/s]")
    a1.set_ylabel("y above datum [mm]")
    a2.set_xlabel("rms / u*")
    a2.set_ylabel("y / h")
    a3.set_xlabel("shear stress / (rho u*^2)")
    a3.set_ylabel("y / h")
    for a in (a1, a2, a3):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.suptitle(f"{cfg.name}: velocity probes, t = {out['average_from_s']:g}-{out['average_to_s']:g} s, "
                 f"u* = {u_star:.4g} m/s for the scaling; datum {cfg.bed.datum_below_crest:g} D below the crest")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_surface(out: dict, tables: dict, path: Path) -> list[Path]:
    data: ProbeData = tables["data"]
    surf = tables.get("surface")
    fig, (a1, a2, a3) = subplots(1, 3, figsize=(15, 4.2))
    if surf is not None:
        for k in range(min(2, data.eta.shape[1])):
            a1.plot(data.time, 1000 * (data.eta[:, k] - surf["mean"].iloc[k]), lw=0.5, color=f"C{k}", alpha=0.5,
                    label=f"probe {k} raw")
            a1.plot(data.time, 1000 * (data.eta_lowpass[:, k] - surf["mean"].iloc[k]), lw=1.0, color=f"C{k}",
                    label=f"probe {k} low-passed ({data.attrs.get('lowpass_hz', 0):g} Hz)")
        a2.plot(surf.iloc[:, 0], 1000 * surf["rms"], "o-", label="simulated")
        lo, hi = _measured(tables["cfg"])["eta_rms_range"]
        a2.axhspan(1000 * lo, 1000 * hi, color="0.9", label="Horoshenkov et al. 2013 (gravel bed)")
        if "pairs" in tables:
            pairs = tables["pairs"]
            a3.plot(1000 * pairs.r, pairs.W, "o", ms=4, label="probe pairs")
            if "corr_fit" in tables:
                f = tables["corr_fit"]
                r = np.linspace(0, pairs.r.max(), 200)
                a3.plot(1000 * r, analysis.correlation_model(r, f["sigma"], f["L0"]), "k-",
                        label=f"fit: sigma = {1000 * f['sigma']:.3g} mm, L0 = {1000 * f['L0']:.3g} mm")
    a1.set_xlabel("t [s]")
    a1.set_ylabel("eta - mean [mm]")
    a2.set_xlabel(f"{'x' if data.dim == 2 else 'x (first column)'} [m]")
    a2.set_ylabel("rms elevation about the linear trend [mm]")
    a3.set_xlabel("separation r [mm]")
    a3.set_ylabel("W(r)")
    a3.set_title(reference.CORRELATION_CONVENTION, fontsize=8)
    for a in (a1, a2, a3):
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"{tables['cfg'].name}: wave probes, t = {out['average_from_s']:g}-{out['average_to_s']:g} s")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_bed_shear(out: dict, tables: dict, path: Path) -> list[Path]:
    cfg: CaseConfig = tables["cfg"]
    bed = tables["bed_shear"]
    fl = cfg.flow
    tau0 = cfg.physics.rho0 * (fl.measured_u_star ** 2 if fl.measured_u_star > 0 else out["u_star_reynolds"] ** 2)
    fig, ax = subplots(figsize=(7, 4))
    ax.plot(bed.y / cfg.geometry.fill_depth, bed.tau_b / tau0, "o-", label="-rho <u'w'> at 12 mm (probes)")
    ax.axhline(1.0, color="k", lw=0.8, label="tau_0 = rho u*^2 (Table 3.1)")
    ax.set_xlabel("y / h (from the side wall)")
    ax.set_ylabel("tau_b / tau_0")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    noise = tables.get("bed_shear_noise", pd.DataFrame())
    if len(noise) == len(bed):
        ax.errorbar(bed.y / cfg.geometry.fill_depth, bed.tau_b / tau0, yerr=2 * noise.tau_b_se / tau0, fmt="none",
                    ecolor="C0", alpha=0.5, label="+-2 standard errors (batch means)")
    mod = tables.get("bed_shear_modelled")
    if mod is not None and len(mod):
        ax.errorbar(mod.y / cfg.geometry.fill_depth, mod.tau_b / tau0, yerr=2 * mod.tau_b_se / tau0, fmt="s-",
                    color="C1", ms=4, capsize=2, label="rho (nu_t + nu) dU/dz at 12 mm (snapshots), +-2 s.e.")
        ax.legend(fontsize=8)
    counted = (f"{out['secondary_cells']:.3g} secondary cells across the width" if out.get("secondary_cells_resolved")
               else "secondary cells not resolved (undulation within the noise)")
    if "modelled_secondary_cells_resolved" in out:
        counted += (f"; modelled: {out['modelled_secondary_cells']:.3g}" if out["modelled_secondary_cells_resolved"]
                    else "; modelled: not resolved")
    ax.set_title(f"{cfg.name}: lateral bed shear stress; {counted} (measured "
                 f"{MEASURED_CELLS.get(fl.condition, 'n/a')})", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_secondary(out: dict, tables: dict, path: Path) -> list[Path]:
    """The cross-section: mean u (colour) with the secondary velocity (v, w) as arrows, and the
    mid-depth vertical velocity across the width with its uncertainty."""
    cfg: CaseConfig = tables["cfg"]
    sec = tables["secondary"]
    mean, mid = sec["mean"], sec["mid_depth"]
    h = cfg.geometry.fill_depth
    fig, (a1, a2) = subplots(2, 1, figsize=(8, 7), gridspec_kw={"height_ratios": [1.4, 1]})
    grid = mean.pivot(index="height", columns="y", values="u")
    pc = a1.pcolormesh(grid.columns / h, grid.index / h, grid.to_numpy(), shading="nearest", cmap="viridis")
    fig.colorbar(pc, ax=a1, label="mean u [m/s]")
    scale = float(np.sqrt(mean.v ** 2 + mean.w ** 2).max()) or 1.0
    a1.quiver(mean.y / h, mean.height / h, mean.v / scale, mean.w / scale, color="w", scale=12, width=0.004)
    a1.set_xlabel("y / h (from the side wall)")
    a1.set_ylabel("height above the datum / h")
    a1.set_title(f"{cfg.name}: cross-section, arrows (v, w) scaled to their largest "
                 f"{1000 * scale:.2g} mm/s ({100 * sec['secondary_max_rel']:.2g} % of the largest u)", fontsize=9)
    crit = float(analysis.stats.t.ppf(0.5 + 0.5 * sec["confidence"], sec["batches"] - 1))
    a2.errorbar(mid.y / h, 1000 * mid.w, yerr=1000 * crit * mid.w_se, fmt="o-", ms=3,
                label=f"mid-depth w, +-{100 * sec['confidence']:g} % interval ({sec['batches']} batches)")
    sig = mid.significant.to_numpy(dtype=bool)
    a2.plot(mid.y.to_numpy()[sig] / h, 1000 * mid.w.to_numpy()[sig], "o", color="C3", ms=5, zorder=3,
            label="differs from zero")
    a2.axhline(0.0, color="k", lw=0.8)
    a2.set_xlabel("y / h (from the side wall)")
    a2.set_ylabel("w [mm/s]")
    counted = (f"{sec['cells_full_width']:.3g} cells across the flume's width ({sec['sign_changes']} sign changes)"
               if sec["resolved"] else "no cells resolved")
    a2.set_title(f"{counted}; measured {MEASURED_CELLS.get(cfg.flow.condition, 'n/a')}", fontsize=9)
    a2.grid(alpha=0.3)
    a2.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_spectra(out: dict, tables: dict, path: Path) -> list[Path]:
    """Welch spectra of the streamwise velocity at three heights of the profile and of the
    surface elevation (mean over the wave probes), with the -5/3 slope for reference."""
    data: ProbeData = tables["data"]
    prof = tables.get("profile")
    fig, (a1, a2) = subplots(1, 2, figsize=(11, 4.2))
    if prof is not None and len(prof) and len(data.time) >= 16:
        picks = sorted({int(k) for k in np.linspace(0, len(prof) - 1, 3).round()})
        for k in picks:
            probe = int(prof["probe"].iloc[k])
            series = data.velocity["u"][:, probe]
            if np.all(np.isfinite(series)):
                f, psd = analysis.elevation_spectrum(data.time, series[:, None])
                a1.loglog(f[1:], psd[1:, 0], label=f"u at y = {1000 * prof.height.iloc[k]:.3g} mm")
    if data.eta.shape[1] and len(data.time) >= 16 and np.all(np.isfinite(data.eta)):
        f, psd = analysis.elevation_spectrum(data.time, data.eta)
        a2.loglog(f[1:], psd[1:].mean(axis=1), label="surface elevation, raw (mean over the probes)")
        f, psd = analysis.elevation_spectrum(data.time, data.eta_lowpass)
        a2.loglog(f[1:], psd[1:].mean(axis=1), label=f"low-passed ({data.attrs.get('lowpass_hz', 0):g} Hz)")
    for a, unit in ((a1, "(m/s)^2/Hz"), (a2, "m^2/Hz")):
        lines = a.get_lines()
        if lines:
            f0 = lines[0].get_xdata()
            ref = lines[0].get_ydata()
            fr = np.array([f0[len(f0) // 4], f0[-1]])
            a.loglog(fr, ref[len(f0) // 4] * (fr / fr[0]) ** (-5.0 / 3.0), "k--", lw=0.8, label="-5/3 slope")
        a.set_xlabel("frequency [Hz]")
        a.set_ylabel(f"power spectral density [{unit}]")
        a.grid(alpha=0.3, which="both")
        if lines:
            a.legend(fontsize=7)
        else:
            a.text(0.5, 0.5, "too few samples for a spectrum", transform=a.transAxes, ha="center")
    fig.suptitle(f"{tables['cfg'].name}: spectra (Welch, scipy.signal), t = {out['average_from_s']:g}-"
                 f"{out['average_to_s']:g} s")
    fig.tight_layout()
    return save_figure(fig, path)


def has_enough_samples(run: str | Path) -> bool:
    """True when the run's probe file holds enough samples for a report (at least 4)."""
    try:
        return len(read_probes(probes_path(run)).time) >= 4
    except FileNotFoundError:
        return False


def write_report(run: str | Path, t_from: float | None = None, out_dir: str | Path | None = None) -> list[Path]:
    """Writes the figures, report.md and report.json; returns the files written."""
    out, tables = analyse(run, t_from)
    target = Path(out_dir) if out_dir is not None else _run_dir(run)
    files = plot_profile(out, tables, target / "instruments_profile")
    files += plot_surface(out, tables, target / "instruments_surface")
    files += plot_spectra(out, tables, target / "instruments_spectra")
    if tables["cfg"].dim == 3 and len(tables["bed_shear"]) >= 3:
        files += plot_bed_shear(out, tables, target / "instruments_bed_shear")
    if "secondary" in tables:
        files += plot_secondary(out, tables, target / "instruments_secondary")
    io.atomic_text(target / "report.md", markdown(out, tables["cfg"]))
    io.atomic_text(target / "probe_means.csv", tables["probe_means"].to_csv(index=False))
    io.write_json(target / "report.json", out)
    return files + [target / "report.md", target / "report.json", target / "probe_means.csv"]


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line (``ap``: the subparser of ``sphysics-rough report`` to fill)."""
    ap = cli.parser(ap, "python -m sphysics_rough.instruments.report",
                    "Instrument figures and a measured-vs-simulated table of a run.")
    cli.add_version(ap)
    ap.add_argument("run", type=Path, help="run folder (with case.toml and probes.h5) or its probes.h5")
    ap.add_argument("--from", dest="t_from", type=float, default=None,
                    help="average from this time [s] (default: the second half of the samples)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the outputs (default: the run folder)")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    args = build_parser(parser).parse_args(argv)
    try:
        files = write_report(args.run, args.t_from, args.out)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(Path(files[-2]).read_text())
    print("wrote: " + ", ".join(str(p) for p in files if p.suffix in (".png", ".md", ".json")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
