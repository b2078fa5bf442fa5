"""Speed against accuracy: runs a matrix of model choices of a rough-channel case for a fixed
simulated time and tabulates what each costs and how close it gets to the flume data.

    python -m sphysics_rough.studies.tradeoff condition8                       # the default matrix
    python -m sphysics_rough.studies.tradeoff condition8 --dx 0.01 0.005 --closure sps_modified laminar \\
        --kernel wendland cubic --bed drag spheres+drag --dim 2 3 --until 5 --out runs/tradeoff

The matrix is the Cartesian product of the lists given. Every run is its own subprocess on one
OpenMP thread, one after the other, so wall times compare and peak memory is the run's own.
Results are kept per run (OUT/runs/LABEL/result.json): a run already done is not repeated, so
further matrices can be added to the same study. The runs go through the study engine
(sphysics_rough.studies.engine: SubprocessExecutor) and are measured by the metric registry
(sphysics_rough.instruments.metrics), as every other study's. After the runs the tool writes

- ``OUT/tradeoff.csv`` and ``OUT/tradeoff.md``: per run the particle count, steps, wall and CPU
  time (the cost axis: on a shared machine the CPU time of a one-thread run varies much less
  than its wall time), particle-steps per CPU second, peak memory (max RSS of the process) and the accuracy metrics
  (bulk velocity error against Table 3.1 over the second half of the run, RMSE of the
  time-averaged profile against the rough log law with the table's u* and ks, error of
  u*_total from the momentum balance against the table's u*), and the bulk velocity
  convergence on refinement (change between successive spacings of the same model);
- ``OUT/tradeoff_pareto.png|pdf``: error against CPU time, the Pareto front marked.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .. import cli
from ..core import io
from . import engine as studies

#: two successive spacings whose bulk velocities differ by less than this are converged
CONVERGED = 0.02


@dataclass(frozen=True)
class Choice:
    """One cell of the matrix."""

    dx: float
    dim: int = 2
    kernel: str = "wendland"
    closure: str = "sps_modified"
    bed: str = "drag"

    @property
    def label(self) -> str:
        return f"{self.dim}d_dx{self.dx * 1000:g}mm_{self.kernel}_{self.closure}_{self.bed}".replace("+", "-")

    @property
    def model(self) -> str:
        """Everything but the spacing (the refinement series a run belongs to)."""
        return f"{self.dim}D {self.kernel} {self.closure} {self.bed}"


def config_for(case: str, choice: Choice, until: float, output_every: float):
    from ..model.cases import load_case
    from ..model.config import CaseConfig
    base: CaseConfig = load_case(case)
    overrides = {"geometry.dx": choice.dx, "physics.kernel": choice.kernel, "physics.viscosity": choice.closure,
                 "bed.type": choice.bed, "time.end_time": until, "time.output_every": output_every}
    return load_case(case, dim=None if choice.dim == base.dim else choice.dim, overrides=overrides)


def job_for(case: str, choice: Choice, until: float, output_every: float, out: Path) -> studies.Job:
    """One point of the matrix as a job of the study engine (its metrics: the registry's)."""
    cfg = config_for(case, choice, until, output_every)
    return studies.Job(label=choice.label, config=cfg.to_dict(), run_dir=str(out / "runs" / choice.label),
                       threads=1, until=until, output_every=output_every, average_fraction=0.5,
                       columns={"case": case, **asdict(choice), "model": choice.model})


def run_matrix(case: str, choices: list[Choice], until: float, output_every: float, out: Path,
               verbose: bool = True) -> pd.DataFrame:
    """Runs every choice not done yet (to the same ``until``), each in its own one-thread
    process (timings and peak memory per run), then collects all results in ``out``."""
    jobs = [job_for(case, choice, until, output_every, out) for choice in choices]
    if verbose:
        for job in jobs:
            if (row := studies.read_result(job.run_dir)) is not None and row.get("until") == until:
                print(f"{job.label}: done before, kept")
    studies.run_study(jobs, studies.SubprocessExecutor(), done=lambda job, row: row.get("until") == until,
                      progress=verbose)
    return collect(out)


def collect(out: Path) -> pd.DataFrame:
    rows = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*/result.json"))]
    table = pd.DataFrame(rows)
    for col in table.columns:   # strict JSON stores a missing number as null: back to NaN
        if col not in ("status", "model", "case", "kernel", "closure", "bed", "label", "error", "error_type",
                       "metric_errors", "hash"):
            converted = pd.to_numeric(table[col], errors="coerce")
            if converted.notna().sum() == table[col].notna().sum():
                table[col] = converted.astype(float) if converted.dtype == object else converted
    if len(table):
        table["particle_steps_per_cpu_s"] = table.particles * table.steps / table.cpu_s
        table = table.sort_values(["model", "dx"], ascending=[True, False]).reset_index(drop=True)
        table["u_change_on_refinement"] = refinement_change(table)
    return table


def refinement_change(table: pd.DataFrame) -> pd.Series:
    """Relative change of the bulk velocity from each run to the next finer one of its model."""
    change = pd.Series(np.nan, index=table.index)
    done = table[table.status == "ok"] if "status" in table else table   # a blown-up run has no U
    for _, grp in done.groupby("model"):
        grp = grp.sort_values("dx", ascending=False)
        idx = list(grp.index)
        for a, b in zip(idx[:-1], idx[1:]):
            change[a] = table.bulk_u[b] / table.bulk_u[a] - 1.0
    return change


def convergence_statement(table: pd.DataFrame) -> list[str]:
    """Per model: the coarsest spacing from which the bulk velocity changes < 2 % on refinement."""
    lines = []
    done = table[table.status == "ok"] if "status" in table else table
    for model, grp in done.groupby("model"):
        grp = grp.sort_values("dx", ascending=False)
        if len(grp) < 2:
            continue
        ch = grp.u_change_on_refinement.to_numpy()
        dxs = grp.dx.to_numpy()
        converged = [i for i in range(len(ch) - 1) if np.all(np.abs(ch[i:-1]) < CONVERGED)]
        changes = ", ".join(f"{dxs[i] * 1000:g}->{dxs[i + 1] * 1000:g} mm: {100 * ch[i]:+.1f} %"
                            for i in range(len(ch) - 1))
        if converged:
            lines.append(f"{model}: U converged (< 2 % change on refinement) from dx = "
                         f"{dxs[converged[0]] * 1000:g} mm ({changes})")
        else:
            lines.append(f"{model}: U not converged at the finest dx = {dxs[-1] * 1000:g} mm ({changes})")
    return lines


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the runs no other run beats in both cost and error, by increasing cost."""
    order = np.argsort(cost)
    front, best = [], np.inf
    for i in order:
        if error[i] < best:
            front.append(i)
            best = error[i]
    return np.array(front, dtype=int)


def markdown(table: pd.DataFrame) -> str:
    cols = [("label", "run", "{}"), ("particles", "particles", "{:d}"), ("steps", "steps", "{:d}"),
            ("wall_s", "wall [s]", "{:.1f}"), ("cpu_s", "CPU [s]", "{:.1f}"),
            ("particle_steps_per_cpu_s", "M particle-steps/CPU-s", "{:.2f}"),
            ("peak_rss_mb", "peak RSS [MB]", "{:.0f}"), ("bulk_u", "U [m/s]", "{:.4f}"),
            ("bulk_u_error", "U error", "{:+.1%}"), ("u_change_on_refinement", "U change on refinement", "{:+.1%}"),
            ("profile_rmse", "profile RMSE [m/s]", "{:.4f}"), ("u_star_error", "u* error", "{:+.1%}"),
            ("status", "status", "{}")]
    lines = ["| " + " | ".join(c[1] for c in cols) + " |", "|" + "---|" * len(cols)]
    for _, r in table.iterrows():
        cells = []
        for key, _, fmt in cols:
            v = r.get(key, math.nan)
            if key == "particle_steps_per_cpu_s":
                v = v / 1e6
            if isinstance(v, float) and math.isnan(v):
                cells.append("")
            else:
                cells.append(fmt.format(int(v) if fmt == "{:d}" else v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_pareto(table: pd.DataFrame, stem: Path) -> list[Path]:
    from ..instruments.plotting import subplots

    ok = table[table.status == "ok"].reset_index(drop=True)
    fig, axes = subplots(1, 2, figsize=(11, 5.5))
    for ax, key, name in ((axes[0], "bulk_u_error", "|bulk velocity error| against Table 3.1 [%]"),
                          (axes[1], "profile_rmse_rel", "profile RMSE against the rough log law / U [%]")):
        err = 100 * np.abs(ok[key].to_numpy())
        cost = ok.cpu_s.to_numpy()
        for model, grp in ok.groupby("model"):
            e = 100 * np.abs(grp[key].to_numpy())
            ax.plot(grp.cpu_s, e, "o-", label=model, alpha=0.8)
            for (_, r), ei in zip(grp.iterrows(), e):
                ax.annotate(f"{r.dx * 1000:g}", (r.cpu_s, ei), textcoords="offset points", xytext=(4, 4),
                            fontsize=7)
        front = pareto_front(cost, err)
        ax.step(cost[front], err[front], where="post", color="k", lw=2, alpha=0.35, label="Pareto front")
        ax.plot(cost[front], err[front], "ks", mfc="none", ms=10)
        ax.set_xscale("log")
        ax.set_xlabel("CPU time of the run, one thread [s]")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8)
    until = float(ok.until.iloc[0]) if len(ok) else math.nan
    fig.suptitle(f"{ok.case.iloc[0] if len(ok) else ''}: error against cost, {until:g} s simulated "
                 f"(labels: dx in mm)")
    fig.tight_layout(rect=(0, 0.035 * (1 + len(labels) // 3), 1, 1))
    paths = []
    for ext in ("png", "pdf"):
        p = stem.with_suffix("." + ext)
        tmp = p.with_name("." + p.name + ".tmp")
        fig.savefig(tmp, dpi=100, format=ext)
        os.replace(tmp, p)
        paths.append(p)
    return paths


def write_report(table: pd.DataFrame, out: Path) -> list[Path]:
    io.atomic_text(out / "tradeoff.csv", table.to_csv(index=False))
    text = markdown(table) + "\n" + "\n".join(f"- {line}" for line in convergence_statement(table)) + "\n"
    io.atomic_text(out / "tradeoff.md", text)
    return [out / "tradeoff.csv", out / "tradeoff.md"] + plot_pareto(table, out / "tradeoff_pareto")


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line (``ap``: the subparser of ``sphysics-rough tradeoff`` to fill)."""
    ap = cli.parser(ap, "python -m sphysics_rough.studies.tradeoff",
                    "Speed against accuracy: runs the Cartesian product of the model choices given, each its own "
                    "one-thread subprocess, and writes OUT/tradeoff.csv|md and the Pareto figure "
                    "OUT/tradeoff_pareto.png|pdf.", formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    cli.add_version(ap)
    ap.add_argument("case", help="a rough-channel case (e.g. condition8)")
    ap.add_argument("--dx", type=float, nargs="+", default=[0.01, 0.008, 0.00625, 0.005],
                    help="particle spacings [m]; each must divide the reach (0.4 m for the condition cases)")
    ap.add_argument("--dim", type=int, nargs="+", default=[2], choices=(2, 3), help="dimensions")
    ap.add_argument("--kernel", nargs="+", default=["wendland"], help="kernels (wendland, cubic)")
    ap.add_argument("--closure", nargs="+", default=["sps_modified", "sps", "laminar"],
                    help="turbulence closures (physics.viscosity)")
    ap.add_argument("--bed", nargs="+", default=["drag"], help="bed models (bed.type)")
    ap.add_argument("--until", type=float, default=5.0, help="simulated time of every run [s]")
    ap.add_argument("--output-every", type=float, default=0.25, help="snapshot interval [s]")
    ap.add_argument("--out", type=Path, default=None, help="study folder (default: runs/tradeoff-CASE)")
    ap.add_argument("--report-only", action="store_true", help="only rebuild the table and figure from the runs done")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = build_parser(parser)
    args = ap.parse_args(argv)
    out = args.out or Path("runs") / f"tradeoff-{args.case}"
    choices = [Choice(dx=dx, dim=dim, kernel=k, closure=c, bed=b)
               for dx, dim, k, c, b in itertools.product(args.dx, args.dim, args.kernel, args.closure, args.bed)]
    try:
        from ..model.geometry import generate
        for ch in choices:      # every configuration (and its particles) is checked before the first run
            cfg = config_for(args.case, ch, args.until, args.output_every)
            if cfg.geometry.type != "rough_channel":
                raise ValueError(f"case {args.case!r} is not a rough channel: the study compares against Table 3.1")
            generate(cfg)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = collect(out) if args.report_only else run_matrix(args.case, choices, args.until, args.output_every, out)
    if not len(table):
        print("error: no results yet", file=sys.stderr)
        return 1
    paths = write_report(table, out)
    print(markdown(table))
    for line in convergence_statement(table):
        print(line)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
