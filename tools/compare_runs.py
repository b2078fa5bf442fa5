"""Side by side, the numbers a hydraulician compares for finished channel runs (2D or 3D): a
markdown table for the docs, one column per run.

usage: python tools/compare_runs.py RUN [RUN ...] --from T [--to T2] [--labels A B ...] [--csv FILE]
                                   [--figure PATH]

For each run, averaged over t = T .. T2 (default: to the end of the run): U of the fluid above
the datum (the momentum balance's U) and its steadiness verdict, u*_total, the centreline probe
profile's U, the profile RMSE against the rough log law (metrics registry), the log-law fit, the
secondary cells from the cross-section (3D) and the cost (particles, h/dx, steps per simulated
second, M particle-steps/s over the whole run, wall time). --figure draws U(t) of the runs and
their mean velocity profiles over the window against the rough log law (PATH.png and PATH.pdf).
"""
from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from sphysics_rough.core import io
from sphysics_rough.instruments import metrics, report, uniform_flow
from sphysics_rough.model.config import CaseConfig
from sphysics_rough.instruments.plotting import frame_bulk_u_and_profiles, save_figure, subplots

ROWS = [
    ("dim", "dimension", "{:.0f}"),
    ("h_over_dx", "h / dx", "{:.2f}"),
    ("particles", "particles", "{:,.0f}"),
    ("u_bulk_particles", "U, fluid above the datum [m/s]", "{:.4f}"),
    ("u_error", "U vs Table 3.1", "{:+.1%}"),
    ("trend_mm_s2", "trend of U over the window [mm/s per s]", "{:+.2f}"),
    ("steady", "steady over the window (strict verdict)", "{}"),
    ("u_star_total", "u*_total, momentum balance [m/s]", "{:.4f}"),
    ("u_bulk", "U, centreline probe profile [m/s]", "{:.4f}"),
    ("profile_rmse_rel", "profile RMSE vs rough log law / U", "{:.1%}"),
    ("profile_rmse_core_rel", "the same over 0.1-0.9 h", "{:.1%}"),
    ("u_star_fit", "u*, log-law fit [m/s]", "{:.4f}"),
    ("ks_fit", "ks, log-law fit [mm]", "{:.1f}"),
    ("umax_height_rel", "height of the velocity maximum / h", "{:.2f}"),
    ("secondary_cells_velocity", "secondary cells across the width (v, w)", "{:.2g}"),
    ("secondary_max_rel", "largest |(v, w)| / largest u", "{:.1%}"),
    ("steps_per_sim_s", "steps per simulated second", "{:,.0f}"),
    ("particle_steps_per_s", "M particle-steps/s (whole run)", "{:.3f}"),
    ("wall_min", "wall time of the run [min]", "{:.1f}"),
]


def one_run(run: Path, t_from: float, t_to: float | None) -> dict:
    cfg = CaseConfig.from_toml(run / "case.toml", resolved=True)
    diag = io.read_diagnostics(run)
    if t_to is not None:
        diag = diag[diag.time <= t_to + 1e-9]
    summ = uniform_flow.summary(cfg, diag, t_from)
    ctx = metrics.RunContext(cfg, run, diag, average_from=t_from, average_to=t_to)
    met = metrics.compute_metrics(ctx)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep, _ = report.analyse(run, t_from, t_to)
    fl = cfg.flow
    steps = float(diag.step.iloc[-1] - diag.step.iloc[0])
    sim_s = float(diag.time.iloc[-1] - diag.time.iloc[0])
    wall = float(diag.wall_time.iloc[-1] - diag.wall_time.iloc[0]) if "wall_time" in diag else math.nan
    n = int(io.read_snapshot(io.list_snapshots(run).path.iloc[-1]).shape[0])
    return {
        "dim": cfg.dim, "h_over_dx": cfg.h / cfg.geometry.dx, "particles": n,
        "u_bulk_particles": summ["bulk_u_sim"], "u_error": summ["bulk_u_error"],
        "trend_mm_s2": 1000 * summ["trend_m_s2"], "steady": "yes" if summ["steady"] else "no",
        "u_star_total": summ["u_star_total"], "u_bulk": rep.get("u_bulk", math.nan),
        "profile_rmse_rel": met.get("profile_rmse_rel", math.nan),
        "profile_rmse_core_rel": met.get("profile_rmse_core_rel", math.nan),
        "u_star_fit": rep.get("u_star_fit", math.nan), "ks_fit": 1000 * rep.get("ks_fit", math.nan),
        "umax_height_rel": rep.get("umax_height", math.nan) / cfg.geometry.fill_depth,
        "secondary_cells_velocity": rep.get("secondary_cells_velocity", math.nan),
        "secondary_max_rel": rep.get("secondary_max_rel", math.nan),
        "steps_per_sim_s": steps / sim_s if sim_s > 0 else math.nan,
        "particle_steps_per_s": n * steps / wall / 1e6 if wall > 0 else math.nan,
        "wall_min": wall / 60.0, "measured_u": fl.measured_u,
    }


def figure(runs: list[Path], labels: list[str], t_from: float, t_to: float | None, path: Path) -> list[Path]:
    fig, (a1, a2) = subplots(1, 2, figsize=(11, 4.2))
    cfg = None
    for run, lab in zip(runs, labels):
        cfg = CaseConfig.from_toml(run / "case.toml", resolved=True)
        diag = io.read_diagnostics(run)
        if t_to is not None:
            diag = diag[diag.time <= t_to + 1e-9]
        a1.plot(diag.time, diag.bulk_u, label=lab)
        prof = uniform_flow.mean_velocity_profile(run, cfg, t_from, t_to=t_to)
        prof = prof[(prof.y > 0) & (prof.y <= cfg.geometry.fill_depth)]
        a2.plot(prof.u, 1000 * prof.y, "o-", ms=3, label=lab)
    frame_bulk_u_and_profiles(a1, a2, cfg, t_from, t_to)
    fig.suptitle(f"{cfg.name}: window t = {t_from:g}-{t_to if t_to is not None else 'end'} s", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--from", dest="t_from", type=float, required=True, help="start of the averaging window [s]")
    ap.add_argument("--to", dest="t_to", type=float, default=None, help="end of the window [s] (default: run end)")
    ap.add_argument("--labels", nargs="+", default=None)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--figure", type=Path, default=None, help="U(t) and the profiles (PATH.png, PATH.pdf)")
    args = ap.parse_args(argv)
    labels = args.labels or [r.name for r in args.runs]
    if len(labels) != len(args.runs):
        ap.error(f"--labels: {len(labels)} labels for {len(args.runs)} runs")
    data = {lab: one_run(run, args.t_from, args.t_to) for lab, run in zip(labels, args.runs)}
    table = pd.DataFrame(data)
    lines = ["| quantity | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for key, name, fmt in ROWS:
        cells = []
        for lab in labels:
            v = data[lab][key]
            cells.append("n/a" if isinstance(v, float) and not np.isfinite(v) else fmt.format(v))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    print("\n".join(lines))
    if args.csv:
        table.to_csv(args.csv)
    if args.figure:
        figure(args.runs, labels, args.t_from, args.t_to, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
