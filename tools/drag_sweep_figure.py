"""What the drag coefficient changes: time-averaged velocity profiles of condition runs that differ
only in bed.drag_cd, the in-canopy velocity, the near-bed profile and the bulk velocity.

usage: python tools/drag_sweep_figure.py RUN [RUN ...] --out docs/drag_sweep.png [--markdown]

Each RUN is a rough-channel run folder (velocity_profile.csv, summary.json, case.toml): the
profile is the one the run wrote (layers of one dx, averaged over the second half). Left: u(y)
from the canopy to the surface against the rough log law of Table 3.1; right: the canopy and
the first 30 mm above the datum on a linear axis. The table gives per run C_D, U, the mean
velocity inside the canopy (between the floor and the datum), u at 5 mm and 20 mm above the
datum and the profile RMSE against the log law over 0.1-0.9 h.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from sphysics_rough.model.config import CaseConfig
from sphysics_rough.instruments.plotting import subplots
from sphysics_rough.instruments.reference import rough_log_law


def row(run: Path) -> tuple[dict, pd.DataFrame]:
    cfg = CaseConfig.from_toml(run / "case.toml", resolved=True)
    prof = pd.read_csv(run / "velocity_profile.csv")
    summ = json.loads((run / "summary.json").read_text())
    fl, h = cfg.flow, cfg.geometry.fill_depth
    canopy = prof[prof.y < 0]
    band = prof[(prof.y >= 0.1 * h) & (prof.y <= 0.9 * h)]
    law = rough_log_law(band.y.to_numpy(), fl.measured_u_star, fl.measured_ks)
    return {"C_D": cfg.bed.drag_cd, "U": summ["bulk_u_sim"], "U_error_%": 100 * summ["bulk_u_error"],
            "u_canopy": float(canopy.u.mean()) if len(canopy) else float("nan"),
            "u_5mm": float(np.interp(0.005, prof.y, prof.u)), "u_20mm": float(np.interp(0.020, prof.y, prof.u)),
            "rmse_log_law": float(np.sqrt(np.mean((band.u.to_numpy() - law) ** 2))),
            "steady": summ.get("steady")}, prof


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="figure (PNG)")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    args = ap.parse_args()
    rows, profs = zip(*(row(r) for r in args.runs))
    table = pd.DataFrame(rows).sort_values("C_D")
    cfg = CaseConfig.from_toml(args.runs[0] / "case.toml", resolved=True)
    fl, h = cfg.flow, cfg.geometry.fill_depth
    fig, (a1, a2) = subplots(1, 2, figsize=(11, 4.5))
    for r, prof in sorted(zip(rows, profs), key=lambda t: t[0]["C_D"]):
        label = f"C_D = {r['C_D']:g} (U = {r['U']:.3f} m/s)"
        a1.plot(prof.u, 1000 * prof.y, "-", label=label)
        near = prof[prof.y < 0.03]
        a2.plot(near.u, 1000 * near.y, "o-", ms=3, label=label)
    y = np.geomspace(1e-3, h, 60)
    for a in (a1, a2):
        a.plot(rough_log_law(y, fl.measured_u_star, fl.measured_ks), 1000 * y, "k--", lw=1,
               label=f"rough log law, Table 3.1 (u* = {fl.measured_u_star:g}, ks = {1000 * fl.measured_ks:g} mm)")
        a.axhline(0.0, color="0.5", lw=0.8)
        a.set_xlabel("u [m/s]")
        a.set_ylabel("height above the datum [mm] (below 0: the canopy)")
        a.grid(alpha=0.3)
    a2.set_ylim(-cfg.datum * 1000, 30)
    a2.set_xlim(left=0)
    a1.legend(fontsize=7)
    fig.suptitle(f"{cfg.name}: the drag coefficient, 2D, dx = {1000 * cfg.geometry.dx:g} mm, "
                 f"profiles averaged over the second half of each run")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    t = table.round(4)
    if args.markdown:
        print("| " + " | ".join(t.columns) + " |\n|" + "---|" * len(t.columns))
        for r in t.itertuples(index=False):
            print("| " + " | ".join(str(v) for v in r) + " |")
    else:
        print(t.to_string(index=False))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
