"""Calibration of one case parameter (the drag coefficient by default) on some flow conditions,
then prediction of the others with it.

    python -m sphysics_rough.studies.calibrate --conditions 2,8 --param bed.drag_cd --range 0.2:1.5
    python -m sphysics_rough.studies.calibrate --conditions 2,8 --param bed.drag_cd --range 0.2:1.5 \\
        --points 5 --rounds 2 --metric bulk_u_error --scheduler tcp://head:8786

The objective at a parameter value is the RMS over the calibration conditions of a metric of
their runs (default: the relative bulk-velocity error against Table 3.1). It is minimised by
nested grids: ``points`` values over the range, then ``rounds`` times ``points`` values between
the neighbours of the best value so far, then one run at the vertex of the parabola through
the best value and its neighbours. Each grid is one parallel sweep (:mod:`sphysics_rough.studies.sweep`),
so every run is cached by its configuration hash: a re-run, or a wider range, reuses them. A
value at which any calibration run fails scores +inf. The best value then predicts the other
usable conditions (default 1, 3, 5, 6, 7; condition 4 is not uniform and is never used).

Outputs in OUT (default runs/calibration): runs/HASH/ per run, calibration_runs.csv|parquet
(every calibration run), objective.csv (objective per value), calibration.json (the choice),
predictions.csv|parquet (calibration and predicted conditions at the chosen value) and
objective.png|pdf.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from .. import cli
from ..core import io
from .engine import dask_client
from .sweep import add_study_options, resolve_name, sweep, write_table_files

# Table 3.1: condition 4 is decelerating, not uniform (data/flume_conditions.csv, usable = no)
USABLE_CONDITIONS = (1, 2, 3, 5, 6, 7, 8)
DEFAULT_CALIBRATION = (2, 8)   # the two conditions with detailed measurements (the brief)


def _clean(x: float) -> float:
    """Values rounded to 6 significant digits, so that run hashes and table entries stay tidy."""
    return float(f"{x:.6g}")


def minimise_on_grids(evaluate: Callable[[list[float]], Sequence[float]], lo: float, hi: float,
                      points: int = 5, rounds: int = 2) -> tuple[float, float, dict[float, float]]:
    """Minimises a scalar function on [lo, hi] by nested grids and a final parabolic step.

    ``evaluate`` takes a list of new values and returns their objective values (NaN or inf for
    a failure); it is called once per grid, so each grid can run in parallel. Returns the best
    value, its objective and every evaluated value -> objective."""
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"range = {lo!r}:{hi!r} is not allowed: must be finite with lo < hi")
    if points < 3:
        raise ValueError(f"points = {points!r} is out of range: must be >= 3")
    if rounds < 0:
        raise ValueError(f"rounds = {rounds!r} is out of range: must be >= 0")
    seen: dict[float, float] = {}

    def run(values):
        new = sorted({_clean(v) for v in values} - set(seen))
        if new:
            for v, f in zip(new, evaluate(new)):
                f = float(f)
                seen[v] = f if math.isfinite(f) else math.inf
        return new

    def bracket():
        xs = sorted(seen)
        i = min(range(len(xs)), key=lambda k: (seen[xs[k]], xs[k]))
        return xs, i

    run(np.linspace(lo, hi, points))
    for _ in range(rounds):
        xs, i = bracket()
        a, b = xs[max(i - 1, 0)], xs[min(i + 1, len(xs) - 1)]
        if not run(np.linspace(a, b, points)):
            break   # the grid cannot be refined further at 6 digits
    xs, i = bracket()
    if 0 < i < len(xs) - 1:
        vertex = _parabola_vertex(*(xs[k] for k in (i - 1, i, i + 1)), *(seen[xs[k]] for k in (i - 1, i, i + 1)))
        if vertex is not None and xs[i - 1] < vertex < xs[i + 1]:
            run([vertex])
    xs, i = bracket()
    return xs[i], seen[xs[i]], dict(sorted(seen.items()))


def _parabola_vertex(x0, x1, x2, f0, f1, f2) -> float | None:
    if not all(math.isfinite(f) for f in (f0, f1, f2)):
        return None
    d = (x1 - x0) * (f1 - f2) - (x1 - x2) * (f1 - f0)
    if d == 0:
        return None
    n = (x1 - x0) ** 2 * (f1 - f2) - (x1 - x2) ** 2 * (f1 - f0)
    curvature = (f0 - f1) / (x0 - x1) - (f2 - f1) / (x2 - x1)
    if not curvature < 0:   # with x0 < x1 < x2 a minimum needs the slopes to increase
        return None
    return x1 - 0.5 * n / d


def objective_table(runs: pd.DataFrame, param: str, metric: str) -> pd.DataFrame:
    """Per value of ``param``: the RMS of ``metric`` over the runs at that value (+inf if any of
    them failed or has no metric), and how many runs it covers."""
    if metric not in runs:
        raise ValueError(f"metric = {metric!r} is not a column of the results: choose one of "
                         f"{', '.join(c for c in runs.columns if runs[c].dtype.kind == 'f')}")
    rows = []
    for value, g in runs.groupby(param, sort=True):
        vals = g[metric].to_numpy(dtype=float)
        bad = (g.status != "ok").any() or not np.all(np.isfinite(vals))
        rows.append({param: value, "objective": math.inf if bad else float(np.sqrt(np.mean(vals ** 2))),
                     "runs": len(g), "failed": int((g.status != "ok").sum())})
    return pd.DataFrame(rows)


def condition_cases(conditions: Sequence[int], what: str) -> list[str]:
    for c in conditions:
        if c not in USABLE_CONDITIONS:
            raise ValueError(f"{what} = {c!r} is not allowed: must be one of "
                             f"{', '.join(map(str, USABLE_CONDITIONS))} (condition 4 is not uniform, "
                             f"so it is excluded)")
    return [f"condition{c}" for c in conditions]


def calibrate(conditions: Sequence[int] = DEFAULT_CALIBRATION, param: str = "bed.drag_cd",
              lo: float = 0.2, hi: float = 1.5, *, predict: Sequence[int] | None = None,
              metric: str = "bulk_u_error", points: int = 5, rounds: int = 2,
              out: str | Path = "runs/calibration", fixed: dict | None = None, quick: bool = False,
              preset: str | None = None, dim: int | None = None, until: float | None = None,
              output_every: float | None = None, threads: int = 1, workers: int | None = None,
              scheduler: str | None = None, client=None, retry_failed: bool = False,
              progress: bool = True, rerun_changed: bool = False) -> dict:
    """Chooses ``param`` on [lo, hi] minimising the RMS of ``metric`` over ``conditions``, then
    runs ``predict`` (default: the other usable conditions) with it. Runs execute on ``client``,
    else as in :func:`sphysics_rough.studies.sweep.sweep`. Returns a dict with the choice, the objective
    table and the prediction table (also written to OUT)."""
    param = resolve_name(param)
    if param == "case":
        raise ValueError("param = 'case' cannot be calibrated: choose a numeric case parameter")
    conditions = list(dict.fromkeys(conditions))
    if not conditions:
        raise ValueError("conditions is empty: give at least one condition to calibrate on")
    cal_cases = condition_cases(conditions, "conditions")
    if predict is None:
        predict = [c for c in USABLE_CONDITIONS if c not in conditions]
    pred_cases = condition_cases(list(dict.fromkeys(predict)), "predict")
    out = Path(out)
    common = dict(fixed=fixed, out=out, quick=quick, preset=preset, dim=dim, until=until,
                  output_every=output_every, threads=threads, retry_failed=retry_failed,
                  rerun_changed=rerun_changed, progress=progress, figures=False)
    tables: list[pd.DataFrame] = []
    with (contextlib.nullcontext(client) if client is not None else dask_client(scheduler, workers, threads)) \
            as client:
        def evaluate(values):
            t = sweep(None, {"case": cal_cases, param: list(values)}, client=client,
                      table=f"calibration_round{len(tables) + 1}", **common)
            tables.append(t)
            obj = objective_table(t, param, metric).set_index(param)["objective"]
            return [obj.get(v, math.inf) for v in values]

        best, best_obj, seen = minimise_on_grids(evaluate, lo, hi, points=points, rounds=rounds)
        all_runs = pd.concat(tables, ignore_index=True)
        write_table_files(all_runs, out / "calibration_runs")
        objective = objective_table(all_runs, param, metric)
        io.atomic_text(out / "objective.csv", objective.to_csv(index=False))
        cases = cal_cases + [c for c in pred_cases if c not in cal_cases]
        preds = sweep(None, {"case": cases, param: [best]}, client=client, table="prediction_runs", **common)
    preds.insert(0, "role", ["calibration" if c in cal_cases else "prediction" for c in preds["case"]])
    keep = ["role", "case", param, "status", "error", "bulk_u", "bulk_u_measured", "bulk_u_error", "u_star",
            "u_star_measured", "profile_rmse", "profile_rmse_rel", "wall_s", "hash"]
    predictions = preds[[c for c in keep if c in preds]]
    write_table_files(predictions, out / "predictions")
    choice = {"param": param, "value": best, "objective": best_obj, "metric": metric,
              "objective_definition": f"RMS of {metric} over conditions {conditions}",
              "calibration_conditions": conditions, "predicted_conditions": list(predict),
              "range": [lo, hi], "points": points, "rounds": rounds,
              "evaluated": {str(k): v for k, v in seen.items()}, "at_range_edge": best in (_clean(lo), _clean(hi))}
    io.write_json(out / "calibration.json", choice, indent=1)
    _plot_objective(objective, param, best, metric, out / "objective")
    return {"choice": choice, "objective": objective, "predictions": predictions}


def _plot_objective(objective: pd.DataFrame, param: str, best: float, metric: str, path: Path) -> None:
    from ..instruments import plotting

    fig, ax = plotting.subplots(figsize=(5.5, 3.8))
    ok = objective[np.isfinite(objective.objective)]
    ax.plot(ok[param], ok.objective, "o-", label="evaluated")
    failed = objective[~np.isfinite(objective.objective)]
    for x in failed[param]:
        ax.axvline(x, color="r", lw=0.6, ls=":")
    ax.axvline(best, color="k", ls="--", lw=0.8, label=f"chosen {param} = {best:g}")
    ax.set_xlabel(param)
    ax.set_ylabel(f"RMS {metric}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    plotting.save_figure(fig, path)


def _parse_range(text: str) -> tuple[float, float]:
    parts = text.replace(",", ":").split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--range = {text!r} is not allowed: give LO:HI, e.g. 0.2:1.5") from None
    return lo, hi


def _parse_conditions(text: str, what: str) -> list[int]:
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"{what} = {text!r} is not allowed: give condition numbers, e.g. 2,8") from None


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line of a calibration (``ap``: the subparser of ``sphysics-rough calibrate``)."""
    ap = add_study_options(cli.parser(ap, "python -m sphysics_rough.studies.calibrate",
                                      "Calibrate a case parameter on some Table 3.1 conditions and predict the "
                                      "others."))
    ap.add_argument("--conditions", default="2,8", help="conditions to calibrate on (default 2,8)")
    ap.add_argument("--predict", default=None, help="conditions to predict (default: the other usable ones)")
    ap.add_argument("--param", default="bed.drag_cd", help="the parameter (dotted name, default bed.drag_cd)")
    ap.add_argument("--range", default="0.2:1.5", help="LO:HI of the parameter (default 0.2:1.5)")
    ap.add_argument("--points", type=int, default=5, help="values per grid (default 5)")
    ap.add_argument("--rounds", type=int, default=2, help="refinement grids (default 2)")
    ap.add_argument("--metric", default="bulk_u_error", help="metric whose RMS is minimised (default bulk_u_error)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for every run (repeatable)")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    ap = build_parser(parser)
    args = ap.parse_args(argv)
    for flag, value in (("--threads", args.threads), ("--workers", args.workers), ("--points", args.points),
                        ("--rounds", args.rounds)):
        if value is not None and value < 1:
            ap.error(f"{flag} {value} is out of range: must be an integer >= 1")
    try:
        lo, hi = _parse_range(args.range)
        fixed = cli.parse_overrides(args.set)
        result = calibrate(
            _parse_conditions(args.conditions, "--conditions"), args.param, lo, hi,
            predict=_parse_conditions(args.predict, "--predict") if args.predict else None,
            metric=args.metric, points=args.points, rounds=args.rounds,
            out=args.out or Path("runs/calibration"), fixed=fixed, quick=bool(args.quick), preset=args.preset,
            dim=args.dim, until=args.until, output_every=args.output_every, threads=args.threads or 1,
            workers=args.workers, scheduler=args.scheduler, retry_failed=args.retry_failed,
            rerun_changed=args.rerun_changed, progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    ch = result["choice"]
    print(result["objective"].to_string(index=False))
    edge = " (at the edge of the range: widen it)" if ch["at_range_edge"] else ""
    print(f"chosen {ch['param']} = {ch['value']:g}, RMS {ch['metric']} = {ch['objective']:.4g}{edge}")
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(result["predictions"].drop(columns=["error", "hash"]).to_string(index=False))
    out = args.out or Path("runs/calibration")
    print(f"tables: {out / 'predictions.csv'}, {out / 'calibration_runs.csv'}, {out / 'calibration.json'}")
    return 0 if (result["predictions"].status == "ok").all() else 1


if __name__ == "__main__":
    # through the package module, so that Dask pickles the sweep's functions by reference
    from sphysics_rough.studies.calibrate import main as _main
    sys.exit(_main())
