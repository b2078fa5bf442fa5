"""The condition runs side by side: one row per run folder from its summary.json and case.toml.

usage: python tools/condition_table.py RUN_DIR [RUN_DIR ...] [--markdown] [--figure PNG]

Prints (or writes as a Markdown table) the condition, particles, simulated time, the averaging
window, simulated against measured bulk velocity (Table 3.1), u* from the momentum balance against
sqrt(g h S), the change of U across the window by its trend, the steadiness verdict of the
window (sphysics_rough.instruments.uniform_flow.verdict) and when the run became steady; --figure draws simulated against measured U with
the 1:1 line and a +-10 % band. Used for the table and figure in docs/conditions.md.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from sphysics_rough.core import io
from sphysics_rough.model.config import CaseConfig
from sphysics_rough.instruments.uniform_flow import summary


def run_row(run: Path) -> dict:
    """The run's summary recomputed from its diagnostics with the current code (the window and
    particle counts from its summary.json)."""
    saved = json.loads((run / "summary.json").read_text())
    cfg = CaseConfig.from_toml(run / "case.toml", resolved=True)
    s = summary(cfg, io.read_diagnostics(run), saved["average_from_s"])
    steady = s["steady_since_s"]
    return {
        "condition": s["condition"],
        "particles": saved["particles"],
        "simulated_s": round(saved["simulated_s"], 1),
        "average_from_s": round(s["average_from_s"], 1),
        "U_sim": round(s["bulk_u_sim"], 3),
        "U_table": s["bulk_u_measured"],
        "U_error_%": round(100 * s["bulk_u_error"], 1),
        "u*_total": round(s["u_star_total"], 4),
        "sqrt(ghS)": round(s["u_star_uniform"], 4),
        "U_change_%": round(100 * s["window_change"], 1),
        "steady_over_window": "yes" if s["steady"] else "no",
        "steady_since_s": None if steady is None else round(steady, 1),
    }


def markdown(df: pd.DataFrame) -> str:
    rows = [[("" if pd.isna(v) else str(v)) for v in r] for r in df.itertuples(index=False)]
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def figure(df: pd.DataFrame, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    lim = [0.2, 0.55]
    ax.plot(lim, lim, "k-", lw=0.8, label="1:1")
    ax.fill_between(lim, [0.9 * v for v in lim], [1.1 * v for v in lim], color="0.9", label="+-10 %")
    ax.plot(df.U_table, df.U_sim, "o", color="C0")
    for r in df.itertuples(index=False):
        ax.annotate(str(r.condition), (r.U_table, r.U_sim), textcoords="offset points", xytext=(4, -10))
    ax.set(xlim=lim, ylim=lim, xlabel="U measured, Table 3.1 [m/s]", ylabel="U simulated, 2D [m/s]",
           title="Bulk velocity, conditions 1-8")
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--figure", type=Path, help="write the U figure to this file")
    a = ap.parse_args()
    df = pd.DataFrame([run_row(r) for r in a.runs]).sort_values("condition")
    print(markdown(df) if a.markdown else df.to_string(index=False))
    if a.figure:
        figure(df, a.figure)


if __name__ == "__main__":
    main()
