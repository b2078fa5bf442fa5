"""Round-off ensembles: a turbulent SPH run is one realisation of a chaotic flow, so a number
taken from one run carries a scatter that no single run shows. An ensemble runs the same case
from initial states that differ by 1e-9 m/s (``flow.realisation`` 0 .. N-1, see
:func:`sphysics_rough.model.geometry.perturb_realisation`) and reports each metric as the
members' mean, standard deviation and standard error; two settings differ resolvably where
their means differ by more than Welch's t-test allows at 95 % confidence (about 2.4 standard
errors of the difference with eight and four members, 4.3 with two and two).

    python -m sphysics_rough sweep condition8 --members 4 --out runs/ens-default
    python -m sphysics_rough sweep condition8 --members 4 --fix bed.drag_cd=0.3 --out runs/ens-cd03
    python -m sphysics_rough.studies.ensembles runs/ens-default runs/ens-cd03 --labels default "C_D 0.3" \\
        --figure runs/ens-compare

The comparison prints a markdown table (one column per ensemble point: members, U, its error
against Table 3.1, u*_total, the profile RMSE against the rough log law, each as mean +- sd)
and the difference of each point from the first with its standard error and verdict; the figure
draws every member's U(t) and each point's mean velocity profile +- one standard deviation.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from .. import cli, extras
from ..instruments import metrics

MEMBER_AXIS = "flow.realisation"
NAN = float("nan")
# the metrics that the comparison table shows: (column, label, format of a mean); a scatter or a
# difference is written with two significant digits (in % where the metric is a fraction)
COMPARED = (("bulk_u", "U [m/s]", "{:.4f}"), ("bulk_u_error", "U vs Table 3.1", "{:+.2%}"),
            ("u_star", "u*_total [m/s]", "{:.4f}"), ("profile_rmse_rel", "profile RMSE / U", "{:.2%}"),
            ("profile_rmse_core_rel", "the same over 0.1-0.9 h", "{:.2%}"),
            ("bed_w_rms_rel", "rms w in the bed layer / u*", "{:.3f}"))


def _small(value: float, fmt: str) -> str:
    """A scatter or difference at two significant digits, in % for a fraction-valued metric."""
    return f"{100 * value:.2g} %" if "%" in fmt else f"{value:.2g}"


def _summary_columns(frame: pd.DataFrame) -> list[str]:
    return [c for c in metrics.metric_columns() + ["particle_steps_per_s", "wall_s"] if c in frame]


def _points(frame: pd.DataFrame, names: list[str]):
    """(values of ``names``, rows) for each combination of ``names`` in the frame, in its order
    (one group of everything when ``names`` is empty)."""
    if not names:
        yield (), frame
        return
    for key, g in frame.groupby(names, sort=False, dropna=False):
        yield (key if isinstance(key, tuple) else (key,)), g


def ensemble_frame(frame: pd.DataFrame, param_names: list[str]) -> pd.DataFrame:
    """One row per point of the grid without its member axis (``flow.realisation``): ``members``
    (finished runs), ``failed``, and for every metric METRIC_mean, METRIC_sd (the members' sample
    standard deviation, NaN for one member) and METRIC_sem (sd / sqrt(members): the uncertainty of
    the mean). Whether two points differ resolvably in a metric: :func:`resolved_difference`."""
    others = [p for p in param_names if p != MEMBER_AXIS]
    columns = _summary_columns(frame)
    records = []
    for key, g in _points(frame, others):
        ok = g[g.status == "ok"]
        rec = dict(zip(others, key))
        rec["members"] = len(ok)
        rec["failed"] = int((g.status == "failed").sum())
        for c in columns:
            values = pd.to_numeric(ok[c], errors="coerce").dropna()
            n = len(values)
            sd = float(values.std(ddof=1)) if n > 1 else NAN
            rec[f"{c}_mean"] = float(values.mean()) if n else NAN
            rec[f"{c}_sd"] = sd
            rec[f"{c}_sem"] = sd / math.sqrt(n) if n > 1 else NAN
        records.append(rec)
    return pd.DataFrame.from_records(records)


def resolved_difference(a, b, *, confidence: float = 0.95) -> tuple[float, float, bool]:
    """Mean of ``b`` minus mean of ``a`` (each the values of one metric over an ensemble's
    members), its standard error se = sqrt(sem_a^2 + sem_b^2), and whether it is resolved: Welch's
    t-test, |delta| > t(confidence, nu) se with the Welch-Satterthwaite degrees of freedom nu. With
    few members the threshold is wide (two members on each side: 4.3 se at 95 %; eight and four:
    about 2.4 se), as the scatter itself is then poorly known. Needs two or more members a side."""
    from scipy import stats

    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r} is out of range: must be in (0, 1)")
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"an ensemble difference needs >= 2 members on each side, got {len(a)} and {len(b)}")
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = math.sqrt(va + vb)
    delta = float(b.mean() - a.mean())
    if se == 0.0:   # no scatter on either side: any difference stands
        return delta, 0.0, delta != 0.0
    nu = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    return delta, se, abs(delta) > float(stats.t.ppf(0.5 + 0.5 * confidence, nu)) * se


# -- comparing the ensembles of sweep folders ----------------------------------------------------------
def load_points(sweep_dirs: list[Path], labels: list[str] | None = None, table: str = "results") -> dict:
    """label -> that point's finished members (rows of the sweep table, with run_dir), for every
    point of every sweep folder (a folder with several points gives one label per point)."""
    extras.module("pyarrow", "sweep", "reading a sweep's Parquet table")
    points: dict[str, pd.DataFrame] = {}
    names: list[str] = []
    for folder in sweep_dirs:
        path = Path(folder) / f"{table}.parquet"
        if not path.is_file():
            raise ValueError(f"{folder}: no sweep table {path.name} (run the sweep with --members first)")
        frame = pd.read_parquet(path)
        if MEMBER_AXIS not in frame:
            raise ValueError(f"{folder}: the sweep has no {MEMBER_AXIS} axis (run it with --members N)")
        params = [c for c in frame.columns[:frame.columns.get_loc("case_name")] if c != MEMBER_AXIS]
        for key, g in _points(frame, params):
            name = Path(folder).name + "".join(f", {p} = {v}" for p, v in zip(params, key))
            names.append(name)
            points[name] = g[g.status == "ok"].reset_index(drop=True)
    if labels is not None:
        if len(labels) != len(names):
            raise ValueError(f"--labels: {len(labels)} labels for {len(names)} ensemble points ({'; '.join(names)})")
        points = {lab: points[n] for lab, n in zip(labels, names)}
    return points


def comparison_table(points: dict[str, pd.DataFrame], confidence: float = 0.95) -> str:
    """Markdown: each point's members and metrics as mean +- sd, then each point's difference
    from the first as delta +- its standard error, with the verdict of :func:`resolved_difference`."""
    labels = list(points)
    lines = ["| quantity | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels),
             "| members | " + " | ".join(str(len(points[lab])) for lab in labels) + " |"]
    if all("bed_w_rms_rel" in points[lab] for lab in labels):
        eddies = [int((points[lab].bed_w_rms_rel > metrics.BED_EDDY_THRESHOLD).sum()) for lab in labels]
        lines.append(f"| members with rms w > {metrics.BED_EDDY_THRESHOLD:g} u* in the bed layer "
                     f"(2D: the canopy-top eddies) | " + " | ".join(map(str, eddies)) + " |")
    first = points[labels[0]]
    for col, name, fmt in COMPARED:
        cells = []
        for lab in labels:
            v = pd.to_numeric(points[lab].get(col, pd.Series(dtype=float)), errors="coerce").dropna()
            cells.append("n/a" if v.empty else fmt.format(v.mean()) + (f" +- {_small(v.std(ddof=1), fmt)}"
                                                                          if len(v) > 1 else ""))
        lines.append(f"| {name}, mean +- sd | " + " | ".join(cells) + " |")
    for col, name, fmt in COMPARED:
        cells = ["(reference)"]
        for lab in labels[1:]:
            try:
                delta, se, resolved = resolved_difference(first[col], points[lab][col], confidence=confidence)
                cells.append(f"{_small(delta, fmt)} +- {_small(se, fmt)} "
                             f"({'resolved' if resolved else 'not resolved'})")
            except (ValueError, KeyError):
                cells.append("n/a")
        lines.append(f"| {name}: difference from {labels[0]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(points: dict[str, pd.DataFrame], path: Path, t_from: float | None = None) -> list[Path]:
    """Every member's U(t) (thin, one colour per point) and each point's mean velocity profile
    over the averaging window (from ``t_from``, default half the run) +- one standard deviation
    of the members' profiles, against the rough log law."""
    from ..core import io
    from ..instruments import uniform_flow
    from ..instruments.plotting import frame_bulk_u_and_profiles, save_figure, subplots
    from ..model.config import CaseConfig

    fig, (a1, a2) = subplots(1, 2, figsize=(11, 4.2))
    cfg, window = None, None
    for k, (lab, members) in enumerate(points.items()):
        colour = f"C{k}"
        profiles = []
        for run in members.run_dir:
            cfg = CaseConfig.from_toml(Path(run) / "case.toml", resolved=True)
            diag = io.read_diagnostics(run)
            a1.plot(diag.time, diag.bulk_u, color=colour, lw=0.7, alpha=0.6)
            window = t_from if t_from is not None else 0.5 * float(diag.time.iloc[-1])
            prof = uniform_flow.mean_velocity_profile(run, cfg, window)
            prof = prof[(prof.y > 0) & (prof.y <= cfg.geometry.fill_depth)]
            layer = np.floor((prof.y.to_numpy() + cfg.datum) / cfg.geometry.dx).astype(int)   # the same layers
            profiles.append(pd.DataFrame({"y": prof.y.to_numpy(), "u": prof.u.to_numpy()}, index=layer))
        if not profiles:
            continue
        layers = pd.concat(profiles).groupby(level=0)
        y, mean, sd = layers.y.mean(), layers.u.mean(), layers.u.std(ddof=1).fillna(0.0)
        a1.plot([], [], color=colour, label=f"{lab} ({len(profiles)} members)")
        a2.plot(mean, 1000 * y, "o-", ms=3, color=colour, label=f"{lab}, mean +- sd")
        a2.fill_betweenx(1000 * y, mean - sd, mean + sd, color=colour, alpha=0.2)
    if cfg is None:
        raise ValueError("no finished members to draw")
    frame_bulk_u_and_profiles(a1, a2, cfg, window)
    fig.suptitle(f"{cfg.name}: ensembles, window from t = {window:.3g} s", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line (``ap``: the subparser of ``sphysics-rough ensembles`` to fill)."""
    ap = cli.parser(ap, "python -m sphysics_rough.studies.ensembles",
                    "Compare the ensembles of sweep folders (sweep --members N).")
    cli.add_version(ap)
    ap.add_argument("sweeps", nargs="+", type=Path, help="sweep folders run with --members")
    ap.add_argument("--labels", nargs="+", default=None, help="one label per ensemble point")
    ap.add_argument("--confidence", type=float, default=0.95,
                    help="confidence of Welch's t-test that calls a difference resolved (default 0.95)")
    ap.add_argument("--from", dest="t_from", type=float, default=None,
                    help="start of the figure's profile window [s] (default: half of each run)")
    ap.add_argument("--figure", type=Path, default=None, help="U(t) and the profiles (PATH.png, PATH.pdf)")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    ap = build_parser(parser)
    args = ap.parse_args(argv)
    if not 0.0 < args.confidence < 1.0:
        ap.error(f"--confidence {args.confidence} is out of range: must be in (0, 1)")
    try:
        points = load_points(args.sweeps, args.labels)
        print(comparison_table(points, confidence=args.confidence))
        print(f"\n(resolved: Welch's t-test at {100 * args.confidence:g} % confidence; differences from the "
              f"first column)")
        if args.figure:
            for p in figure(points, args.figure, args.t_from):
                print(f"figure: {p}")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
