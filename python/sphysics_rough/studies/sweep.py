"""Parameter sweeps on Dask distributed: a grid over any case parameters, resumable, with a
results table and figures.

    python -m sphysics_rough.studies.sweep condition8 --set bed.drag_cd=0.3,0.5,0.76,1.0
    python -m sphysics_rough.studies.sweep condition8 --quick --until 2 --set bed.drag_cd=0.5,1 --set geometry.dx=0.01,0.02
    python -m sphysics_rough.studies.sweep --file my_sweep.toml --scheduler tcp://head:8786
    python -m sphysics_rough.studies.sweep condition8 --members 4 --set bed.drag_cd=0.3,0.76   # ensembles

Parameters are the dotted names of the case file (``bed.drag_cd``, ``physics.sps_blend``,
``geometry.dx``, ...; ``roughness.cd`` is accepted for ``bed.drag_cd``); the key ``case`` sweeps
over cases (``--set case=condition2,condition8``). Each run is identified by a hash of its full
resolved configuration and writes into ``OUT/runs/HASH/`` (case.toml, HDF5 snapshots and
diagnostics, result.json). A re-run skips every run whose result.json is there: finished runs
always, failed ones unless ``retry_failed``; a run killed midway goes on from the checkpoint it
left (every time.checkpoint_every wall seconds). A run that fails (SimulationError, a value out of
range, a crashed worker) is a row with status "failed" and its error message; the others go on.
Every row records the code that made it (package ``version`` and git ``commit``): a re-run after
the code changed keeps the recorded rows and says how many other code made
(``--rerun-changed``: runs them again).

Runs execute as Dask tasks: on a LocalCluster of worker *processes* (the Fortran core holds
state, so one run per process at a time) sized so that workers x OpenMP threads per run = cores,
or on an existing cluster (``scheduler=ADDRESS``; its workers must see OUT at the same path and
should run one thread each). Results are bitwise independent of where a run executes.

A turbulent run is one realisation of a chaotic flow: ``--members N`` runs each point N times,
from initial states that differ by 1e-9 m/s (``flow.realisation``), and adds
``OUT/TABLE_ensemble.parquet|csv`` (mean, sd and standard error of each metric per point).

Outputs: ``OUT/TABLE.parquet`` and ``OUT/TABLE.csv`` (one row per run: parameters, hash, status,
error, wall time, particle-steps/s, the metrics of :mod:`sphysics_rough.instruments.metrics`, version and
commit), rewritten
atomically after every finished run, and ``OUT/figures/METRIC_vs_PARAM.png|pdf``.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import io as _stdio
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import cli, extras
from ..core import io, resources
from ..instruments import metrics
from . import engine as studies
from .ensembles import MEMBER_AXIS, ensemble_frame
from ..model.cases import load_case
from ..model import key_names
from ..model.config import CaseConfig, check_overrides_apply

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

# names used in the issue tracker and the literature for the case file's real names (valid
# wherever a parameter is named: model/key_names.py)
ALIASES = key_names.ALIASES
SECTIONS = ("geometry", "physics", "time", "bed", "flow")
TOP_LEVEL = ("name", "description", "dim")
RESULT_FILE = studies.RESULT_FILE
NAN = float("nan")


# -- parameter names and values -----------------------------------------------------------------
def parameter_names() -> list[str]:
    """Every settable dotted parameter name of a case."""
    names = list(TOP_LEVEL)
    for sec in SECTIONS:
        cls = type(getattr(CaseConfig(), sec))
        names += [f"{sec}.{f.name}" for f in dataclasses.fields(cls)]
    return names


def resolve_name(name: str) -> str:
    """The case file's dotted name for ``name`` (aliases resolved); ValueError listing the valid
    names if there is none."""
    name = key_names.canonical(name.strip())
    valid = parameter_names()
    if name in valid or name == "case":
        return name
    section = name.split(".")[0]
    hint = key_names.did_you_mean(name, valid + ["case"])
    if section in SECTIONS:
        inside = [v.split(".", 1)[1] for v in valid if v.startswith(section + ".")]
        raise ValueError(f"unknown parameter {name!r}: {hint}valid names in [{section}] are {', '.join(inside)}")
    raise ValueError(f"unknown parameter {name!r}: {hint}valid names are 'case', {', '.join(valid)} "
                     f"(aliases: {', '.join(f'{a} = {b}' for a, b in ALIASES.items())})")


def split_values(text: str) -> list:
    """'0.3,0.5,[0,-9.81]' -> [0.3, 0.5, [0, -9.81]]: the values of a grid axis (TOML; commas inside
    brackets or quotes do not split)."""
    return cli.parse_values(text)


def _float_fields() -> set[str]:
    out = set()
    for sec in SECTIONS:
        cls = type(getattr(CaseConfig(), sec))
        out |= {f"{sec}.{f.name}" for f in dataclasses.fields(cls) if f.type == "float"}
    return out


def _canonical(name: str, value, float_fields=None):
    """An int given for a float parameter is the same run as the float (1 == 1.0, one hash)."""
    float_fields = _float_fields() if float_fields is None else float_fields
    if name in float_fields and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _apply_raw(data: dict, overrides: dict) -> dict:
    """Dotted overrides applied to a configuration dictionary, without validation."""
    data = json.loads(json.dumps(data))
    for key, value in overrides.items():
        *path, last = key.split(".")
        target = data
        for p in path:
            target = target[p]
        target[last] = value
    return data


# parameters added after sweeps were first recorded, with the value that means "as before": left out
# of the hash at that value, so that the runs recorded before them keep their hashes (and are not rerun)
_HASH_OMITS_AT = {("flow", "realisation"): 0, ("physics", "sps_resolved_time"): 0.0, ("flow", "warm_start"): ""}


def _run_dict(data: dict) -> dict:
    """The part of a configuration dictionary that determines a run (not [quick] or [presets])."""
    return {k: data[k] for k in TOP_LEVEL + SECTIONS}


def _hashed_dict(data: dict) -> dict:
    run = json.loads(json.dumps(_run_dict(data)))
    for (section, key), neutral in _HASH_OMITS_AT.items():
        if run.get(section, {}).get(key, neutral) == neutral:
            run.get(section, {}).pop(key, None)
    return run


def config_hash(data: dict | CaseConfig) -> str:
    """16 hex digits of the SHA-256 of the canonical JSON of a full configuration."""
    if isinstance(data, CaseConfig):
        data = data.to_dict()
    text = json.dumps(_hashed_dict(data), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- the plan -------------------------------------------------------------------------------------
@dataclasses.dataclass
class Run:
    """One point of the grid: its parameters, resolved configuration (None if invalid), hash."""

    params: dict
    config: dict
    hash: str
    error: str = ""          # a validation error: the run is recorded failed without running
    case: str = ""


def plan(case: str | CaseConfig | None, grid: dict[str, list], fixed: dict | None = None, *,
         quick: bool = False, preset: str | None = None, dim: int | None = None) -> list[Run]:
    """The runs of a grid (every combination, in the order given) over a base case.

    ``grid`` maps dotted names to lists of values (``case`` to case names); ``fixed`` holds
    overrides applied to every run (``time.end_time`` etc.). Unknown names raise ValueError;
    values out of range give runs with ``error`` set."""
    grid = {resolve_name(k): list(v) for k, v in grid.items()}
    fixed = {resolve_name(k): v for k, v in (fixed or {}).items()}
    if "case" in fixed:
        raise ValueError("'case' can only be swept (a grid axis), not fixed: pass it as the case argument")
    for k, values in grid.items():
        if not values:
            raise ValueError(f"parameter {k!r} has no values to sweep")
    if "case" not in grid and case is None:
        raise ValueError("no case: give a case name (or a 'case' grid axis)")
    case_axis = "case" in grid
    cases = grid.pop("case") if case_axis else [case]
    floats = _float_fields()
    bases: dict[Any, CaseConfig] = {}
    runs = []
    names = list(grid)
    for case_value in cases:
        key = case_value if isinstance(case_value, str) else id(case_value)
        if key not in bases:
            bases[key] = (load_case(case_value, quick=quick, preset=preset, dim=dim)
                          if isinstance(case_value, str) else case_value)
        base = bases[key].to_dict()
        for combo in itertools.product(*(grid[n] for n in names)):
            params = {n: _canonical(n, v, floats) for n, v in zip(names, combo)}
            overrides = {**{k: _canonical(k, v, floats) for k, v in fixed.items()}, **params}
            raw = _apply_raw(base, overrides)
            error = ""
            try:   # (a key the point's geometry ignores would be recorded as if it had been used)
                check_overrides_apply(raw["geometry"].get("type"), raw.get("dim"), overrides)
                data = CaseConfig.from_dict(raw).to_dict()
            except ValueError as exc:
                data, error = raw, str(exc)
            row_params = {"case": case_value, **params} if case_axis else params
            runs.append(Run(params=row_params, config=data, hash=config_hash(data), error=error,
                            case=data.get("name", "")))
    seen = {}
    for r in runs:
        if r.hash in seen:
            raise ValueError(f"parameters {seen[r.hash]} and {r.params} give the same configuration "
                             f"(hash {r.hash}): remove the duplicate")
        seen[r.hash] = r.params
    return runs


# -- the engine (sphysics_rough.studies.engine) runs each point: here only the plan and the table --------


def sweep(case: str | CaseConfig | None, grid: dict[str, list], *, fixed: dict | None = None,
          out: str | Path = "runs/sweep", quick: bool = False, preset: str | None = None,
          dim: int | None = None, until: float | None = None, output_every: float | None = None,
          threads: int = 1, workers: int | None = None, scheduler: str | None = None, client=None,
          retry_failed: bool = False, average_fraction: float = 0.5, table: str = "results",
          figures: bool = True, progress: bool = True, members: int | None = None,
          refresh_metrics: bool = False, ranks: int = 1, rerun_changed: bool = False) -> pd.DataFrame:
    """Runs every combination of ``grid`` over ``case`` and returns the results table (one row
    per run, in grid order; also written to OUT/TABLE.parquet and .csv).

    ``until``/``output_every`` set time.end_time/time.output_every of every run; ``threads`` is
    the OpenMP threads per run (per rank where ``ranks`` > 1: each run then its own mpirun of
    ``ranks`` processes, split as docs/parallel.md describes); metrics average over the last (1 - average_fraction) of each run.
    Runs execute on ``client``, else on the cluster at ``scheduler``, else on a LocalCluster of
    ``workers`` processes. The frame's ``attrs["submitted"]`` is the number of runs executed.

    ``refresh_metrics`` computes the metrics of the recorded runs again from their folders (a
    metric registered after they ran gets its column) without running them again.

    ``members = N`` runs every point as an ensemble of N realisations (``flow.realisation`` 0 ..
    N-1: round-off-sized perturbations of the initial velocity, which a turbulent flow grows into
    different realisations); the table then also has OUT/TABLE_ensemble.parquet|csv (mean,
    standard deviation and standard error of every metric over the members of each point, see
    :func:`ensemble_frame`) and the figures show the members' mean +- one standard deviation.

    Every row records the code that made it (``version``, ``commit``). A recorded row that other
    code made is kept, and the sweep says so (one line on stderr, ``attrs["other_code"]`` its
    count), unless ``rerun_changed``: then such runs are run again with this code."""
    extras.require("sweep", "a sweep (its tables are Parquet, its runs Dask tasks)")
    if not (0.0 <= average_fraction < 1.0):
        raise ValueError(f"average_fraction = {average_fraction!r} is out of range: must be in [0, 1)")
    if threads < 1:
        raise ValueError(f"threads = {threads!r} is out of range: must be >= 1")
    if isinstance(ranks, bool) or not isinstance(ranks, int) or ranks < 1:
        raise ValueError(f"ranks = {ranks!r} is out of range: must be an integer >= 1 (MPI ranks per run)")
    if client is None and scheduler is None:   # (a cluster's workers check their own cores as they run)
        resources.check_threads(threads)
    fixed = dict(fixed or {})
    grid = dict(grid)
    if members is not None:
        if isinstance(members, bool) or not isinstance(members, int) or members < 1:
            raise ValueError(f"members = {members!r} is out of range: must be an integer >= 1 "
                             f"(the realisations of each point)")
        if any(resolve_name(k) == MEMBER_AXIS for k in list(grid) + list(fixed)):
            raise ValueError(f"give either members or a {MEMBER_AXIS} axis, not both")
        grid[MEMBER_AXIS] = list(range(members))
    if until is not None:
        fixed["time.end_time"] = until
    if output_every is not None:
        fixed["time.output_every"] = output_every
    runs = plan(case, grid, fixed, quick=quick, preset=preset, dim=dim)
    out = Path(out).resolve()
    runs_dir = out / "runs"
    param_names = list(dict.fromkeys(k for r in runs for k in r.params))
    jobs = [studies.Job(label=r.hash, hash=r.hash, config=_run_dict(r.config), run_dir=str(runs_dir / r.hash),
                        threads=threads, ranks=ranks, average_fraction=average_fraction, error=r.error) for r in runs]
    if refresh_metrics:   # a mistyped folder must not start the whole sweep in a new one
        if not runs_dir.is_dir():
            raise ValueError(f"refresh_metrics (--refresh-metrics): {out} holds no recorded sweep (no folder "
                             f"{runs_dir}): nothing to refresh; out (--out) must be the folder of the sweep "
                             f"that recorded the runs")
        if not studies.recorded(jobs, lambda job, row: True):
            raise ValueError(f"refresh_metrics (--refresh-metrics): none of the {len(jobs)} runs of this grid is "
                             f"recorded in {runs_dir}: nothing to refresh; give the case, grid and out (--out) of "
                             f"the sweep that recorded them")
    runs_dir.mkdir(parents=True, exist_ok=True)
    for r, job in zip(runs, jobs):
        if r.error:   # what the invalid point was, beside its failed row
            Path(job.run_dir).mkdir(parents=True, exist_ok=True)
            io.write_json(Path(job.run_dir) / "case.json", r.config, indent=1)
    rows: dict[str, dict] = {}
    # a recorded row stands if it succeeded, or failed and the sweep does not retry failures
    accepted = (lambda job, row: (row.get("status") == "ok" or not retry_failed)
                and (not rerun_changed or studies.same_code(row)))
    done_before = studies.recorded(jobs, accepted)
    other_code = studies.code_change_note(done_before.values())
    if other_code:
        print(f"sweep: {other_code} (--rerun-changed runs them again)", file=sys.stderr, flush=True)
    if refresh_metrics:
        done_before = {k: studies.refresh_metrics(jobs[k], row) for k, row in done_before.items()}
    todo = {job.hash for k, job in enumerate(jobs) if k not in done_before}

    def write_table():
        frame = results_frame(runs, rows, param_names, run_dir_root=runs_dir)
        write_table_files(frame, out / table)
        return frame

    def on_row(job, row):
        rows[job.hash] = row
        if job.hash in todo:
            write_table()

    rows.update({jobs[k].hash: row for k, row in done_before.items()})   # on disk at once, not "pending"
    for h in todo:
        rows[h] = {"hash": h, "status": "pending", "error": ""}
    write_table()
    if progress:
        invalid = sum(1 for r in runs if r.error)
        print(f"sweep: {len(runs)} runs: {len(todo)} to run, {len(runs) - len(todo)} already "
              f"recorded ({invalid} invalid) -> {out}", file=sys.stderr, flush=True)
    studies.run_study(jobs, studies.DaskExecutor(client, scheduler, workers, threads, name="sweep"),
                      done=accepted, on_row=on_row, progress=progress)
    frame = write_table()
    frame.attrs["submitted"] = sum(1 for job in jobs if job.hash in todo and not job.error)
    frame.attrs["other_code"] = sum(1 for row in done_before.values() if not studies.same_code(row))
    if MEMBER_AXIS in param_names:
        write_table_files(ensemble_frame(frame, param_names), out / f"{table}_ensemble")
    if figures:
        plot_sweep(frame, param_names, out / "figures")
    return frame


def results_frame(runs: list[Run], rows: dict, param_names: list[str], run_dir_root: Path) -> pd.DataFrame:
    """One row per run in grid order: parameters, case, hash, status, error, timings, metrics."""
    metric_cols = metrics.metric_columns()
    records = []
    for r in runs:
        res = rows.get(r.hash, {})
        rec = {n: (json.dumps(v) if isinstance(v, (list, dict)) else v) for n, v in r.params.items()}
        rec.update({"case_name": r.case, "hash": r.hash, "status": res.get("status", "pending"),
                    "error": res.get("error", "")})
        for c in ("wall_s", "particles", "steps", "simulated_s", "particle_steps_per_s"):
            rec[c] = res.get(c, NAN)
        for c in metric_cols:
            rec[c] = res.get(c, NAN)
        rec["metric_errors"] = res.get("metric_errors", "")
        rec["version"], rec["commit"] = res.get("version", ""), res.get("commit", "")   # the code that ran it
        rec["run_dir"] = str(run_dir_root / r.hash)
        records.append(rec)
    frame = pd.DataFrame.from_records(records)
    for c in ("wall_s", "simulated_s", "particle_steps_per_s", *metric_cols):
        frame[c] = pd.to_numeric(frame[c], errors="coerce").astype(float)
    return frame


def write_table_files(frame: pd.DataFrame, stem: Path) -> list[Path]:
    """The table as STEM.parquet and STEM.csv, each written atomically."""
    buf = _stdio.BytesIO()
    frame.to_parquet(buf, index=False)
    io.atomic_bytes(stem.with_suffix(".parquet"), buf.getvalue())
    io.atomic_text(stem.with_suffix(".csv"), frame.to_csv(index=False))
    return [stem.with_suffix(".parquet"), stem.with_suffix(".csv")]


# -- figures ------------------------------------------------------------------------------------------
def plot_sweep(frame: pd.DataFrame, param_names: list[str], folder: Path) -> list[Path]:
    """Each metric (and the throughput) against each swept parameter; with several swept
    parameters, one line per combination of the others. With an ensemble axis
    (``flow.realisation``) each point is the members' mean +- one standard deviation, the members
    drawn small beside it; an ensemble of one setting is drawn member by member around its mean.
    Failed runs are left out."""
    from ..instruments import plotting

    ok = frame[frame.status == "ok"]
    out = []
    if ok.empty:
        return out
    columns = [c for c in metrics.metric_columns() + ["particle_steps_per_s"]
               if c in ok and ok[c].notna().any() and not c.endswith("_measured")]
    ensemble = MEMBER_AXIS in param_names and ok[MEMBER_AXIS].nunique() > 1
    names = [p for p in param_names if p != MEMBER_AXIS] if ensemble else param_names
    swept = [p for p in names if ok[p].nunique() > 1] or names[:1] or [MEMBER_AXIS]
    for param in swept:
        others = [p for p in names if p != param and ok[p].nunique() > 1]
        numeric = pd.api.types.is_numeric_dtype(ok[param])
        values = sorted(ok[param].unique()) if numeric else list(dict.fromkeys(ok[param]))
        where = {v: (v if numeric else k) for k, v in enumerate(values)}
        groups = ok.groupby(others, sort=False) if others else [((), ok)]
        for col in columns:
            fig, ax = plotting.subplots(figsize=(5.5, 3.8))
            for key, g in groups:
                key = key if isinstance(key, tuple) else (key,)
                label = ", ".join(f"{o} = {v}" for o, v in zip(others, key)) or None
                if ensemble and param != MEMBER_AXIS:
                    stats = g.groupby(param, sort=False)[col].agg(["mean", "std", "count"])
                    stats = stats.loc[[v for v in values if v in stats.index]]
                    x = np.array([where[v] for v in stats.index], dtype=float)
                    bars = ax.errorbar(x, stats["mean"], yerr=stats["std"].fillna(0.0), fmt="o-", capsize=3,
                                       label=(label + ", " if label else "") + "mean +- sd of the members")
                    ax.plot([where[v] for v in g[param]], g[col], ".", color=bars[0].get_color(), alpha=0.35)
                else:   # (members are samples, not a trend: no line between them)
                    g = g.sort_values(param) if numeric else g
                    ax.plot([where[v] for v in g[param]], g[col], "o" if param == MEMBER_AXIS else "o-",
                            label=label)
                if param == MEMBER_AXIS and len(g) > 1:
                    mean, sd = g[col].mean(), g[col].std(ddof=1)
                    ax.axhline(mean, color="0.3", lw=0.8, label=f"mean {mean:.4g}, sd {sd:.2g}")
                    ax.axhspan(mean - sd, mean + sd, color="0.5", alpha=0.15)
            if not numeric:
                ax.set_xticks(np.arange(len(values)), [str(v) for v in values])
            elif param == MEMBER_AXIS:
                ax.set_xticks(values)
            measured = ok.bulk_u_measured.dropna().unique() if "bulk_u_measured" in ok else []
            if col == "bulk_u" and len(measured) == 1:
                ax.axhline(measured[0], color="k", ls="--", lw=0.8, label=f"Table 3.1: U = {measured[0]:g} m/s")
            if col == "bulk_u_error":
                ax.axhline(0.0, color="k", lw=0.6)
            ax.set_xlabel(param + (" (ensemble member)" if param == MEMBER_AXIS else ""))
            ax.set_ylabel(metrics.LABELS.get(col, col))
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
            out += plotting.save_figure(fig, folder / f"{col}_vs_{param.replace('.', '_')}")
    return out


# -- command line ---------------------------------------------------------------------------------------
def _flatten(table: dict, prefix: str = "") -> dict:
    flat = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(_flatten(v, name + "."))
        else:
            flat[name] = v
    return flat


SWEEP_FILE_KEYS = {"case", "quick", "preset", "dim", "until", "output_every", "threads", "ranks", "workers",
                   "out", "scheduler", "average_fraction", "members", "set", "grid"}


# the types of a sweep file's top-level options (TOML: true/false, integers, numbers, strings)
_SWEEP_FILE_TYPES = {
    "quick": ((bool,), "true or false (a TOML boolean, without quotes)"), "preset": ((str,), "a string"),
    "dim": ((int,), "the integer 2 or 3"), "until": ((int, float), "a number [s]"),
    "output_every": ((int, float), "a number [s]"), "threads": ((int,), "an integer"), "ranks": ((int,), "an integer"),
    "workers": ((int,), "an integer"), "members": ((int,), "an integer"), "out": ((str,), "a string (a folder)"),
    "scheduler": ((str,), "a string (an address)"), "average_fraction": ((int, float), "a number in [0, 1)"),
    "case": ((str, list), "a case name or a list of them"),
}


def load_sweep_file(path: str | Path) -> dict:
    """A TOML sweep definition: top-level options (case, quick, preset, dim, until, output_every,
    threads, workers, out, scheduler, average_fraction, members), [grid] (name = [values]) and [set]
    (fixed overrides); names dotted ("bed.drag_cd" = [...]) or as sub-tables ([grid.bed]). A grid
    value is the list of values of its axis (a list parameter takes a list of lists)."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    unknown = sorted(set(data) - SWEEP_FILE_KEYS)
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)} in sweep file {path}: valid are "
                         f"{', '.join(sorted(SWEEP_FILE_KEYS))}")
    for key, (kinds, want) in _SWEEP_FILE_TYPES.items():
        if key in data and (isinstance(data[key], bool) and bool not in kinds or not isinstance(data[key], kinds)):
            raise ValueError(f"sweep file {path}: {key} = {data[key]!r} must be {want}")
    for key in ("threads", "ranks", "workers", "members"):
        if key in data and data[key] < 1:
            raise ValueError(f"sweep file {path}: {key} = {data[key]!r} is out of range: must be an integer >= 1")
    if "dim" in data and data["dim"] not in (2, 3):
        raise ValueError(f"sweep file {path}: dim = {data['dim']!r} is not allowed: must be 2 or 3")
    for key in ("until", "output_every"):
        if key in data and not (math.isfinite(data[key]) and data[key] > 0):
            raise ValueError(f"sweep file {path}: {key} = {data[key]!r} is out of range: must be a finite time > 0 [s]")
    if "average_fraction" in data and not 0 <= data["average_fraction"] < 1:
        raise ValueError(f"sweep file {path}: average_fraction = {data['average_fraction']!r} is out of range: "
                         f"must be in [0, 1)")
    for key in ("grid", "set"):
        if key in data and not isinstance(data[key], dict):
            raise ValueError(f"sweep file {path}: [{key}] must be a table, got {data[key]!r}")
    grid = _flatten(data.get("grid", {}))
    data["grid"] = {k: (v if isinstance(v, list) else [v]) for k, v in grid.items()}
    data["set"] = _flatten(data.get("set", {}))
    return data


def add_study_options(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options sweep and calibrate share: the case variant, times, where and how runs execute."""
    cli.add_version(ap)
    cli.add_variant_options(ap)
    ap.add_argument("--until", type=float, default=None, help="simulated end time of every run [s]")
    ap.add_argument("--output-every", type=float, default=None, help="snapshot interval [s]")
    ap.add_argument("--out", type=Path, default=None, help="sweep folder")
    ap.add_argument("--threads", type=int, default=None, help="OpenMP threads per run (default 1)")
    ap.add_argument("--ranks", type=int, default=None, metavar="N",
                    help="MPI ranks per run (default 1): each run its own mpirun -n N (docs/parallel.md)")
    ap.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes "
                    "(default: cores // threads)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="submit to the Dask cluster at ADDRESS (e.g. tcp://host:8786) instead of a LocalCluster")
    ap.add_argument("--retry-failed", action="store_true", help="run again the runs recorded as failed")
    ap.add_argument("--rerun-changed", action="store_true",
                    help="run again the recorded runs that another code version (version or commit) made")
    ap.add_argument("--no-progress", action="store_true", help="no progress lines")
    return ap


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line of a sweep (``ap``: the subparser of ``sphysics-rough sweep`` to fill)."""
    ap = add_study_options(cli.parser(ap, "python -m sphysics_rough.studies.sweep", "Sweep case parameters on Dask."))
    ap.add_argument("case", nargs="?", help="case name or .toml path (or a 'case' grid axis)")
    ap.add_argument("--file", type=Path, default=None, help="a TOML sweep file (options, [grid], [set])")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="a grid axis, e.g. --set bed.drag_cd=0.3,0.5,0.76,1.0 (repeatable: the full grid)")
    ap.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for every run, not a grid axis (repeatable)")
    ap.add_argument("--table", default="results", help="name of the results table files (default results)")
    ap.add_argument("--average-fraction", type=float, default=None,
                    help="metrics average from this fraction of each run's end time (default 0.5)")
    ap.add_argument("--members", type=int, default=None, metavar="N",
                    help="run every point as an ensemble of N realisations (flow.realisation 0..N-1) and "
                         "add the ensemble table (mean, sd, sem of every metric)")
    ap.add_argument("--refresh-metrics", action="store_true",
                    help="compute the metrics of the recorded runs again (a metric added since they ran)")
    ap.add_argument("--no-figures", action="store_true", help="no figures")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    ap = build_parser(parser)
    args = ap.parse_args(argv)
    for flag, value in (("--threads", args.threads), ("--ranks", args.ranks), ("--workers", args.workers),
                        ("--members", args.members)):
        if value is not None and value < 1:
            ap.error(f"{flag} {value} is out of range: must be an integer >= 1")
    if args.threads is not None and args.scheduler is None:   # (a cluster's workers check their own cores)
        try:
            resources.check_threads(args.threads, "--threads ")
        except ValueError as exc:
            ap.error(str(exc))
    out = None
    try:
        spec = load_sweep_file(args.file) if args.file else {"grid": {}, "set": {}}
        grid = dict(spec["grid"])
        for item in args.set:
            key, values = _split_assignment(item)
            grid[key] = split_values(values)
        fixed = dict(spec["set"])
        for item in args.fix:
            key, value = _split_assignment(item)
            fixed[key] = cli.parse_value(value)
        case = args.case or spec.get("case")
        members = args.members if args.members is not None else spec.get("members")
        if not grid and members is None:
            raise ValueError("nothing to sweep: give at least one --set KEY=V1,V2,... (or a [grid] in --file), "
                             "or --members N")
        name = case if isinstance(case, str) else "cases"
        out = args.out or Path(spec.get("out", Path("runs") / f"sweep-{Path(str(name)).stem}"))
        frame = sweep(case, grid, fixed=fixed, out=out,
                      quick=bool(args.quick if args.quick is not None else spec.get("quick", False)),
                      preset=args.preset or spec.get("preset"), dim=args.dim or spec.get("dim"),
                      until=args.until if args.until is not None else spec.get("until"),
                      output_every=args.output_every if args.output_every is not None else spec.get("output_every"),
                      threads=args.threads or spec.get("threads", 1),
                      workers=args.workers or spec.get("workers"),
                      scheduler=args.scheduler or spec.get("scheduler"), retry_failed=args.retry_failed,
                      refresh_metrics=args.refresh_metrics, rerun_changed=args.rerun_changed,
                      average_fraction=(args.average_fraction if args.average_fraction is not None
                                        else spec.get("average_fraction", 0.5)),
                      table=args.table, figures=not args.no_figures, progress=not args.no_progress,
                      members=members, ranks=args.ranks or spec.get("ranks", 1))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:   # a full disk, a quota: one line, not a traceback (the recorded runs stand)
        where = exc.filename or (Path(out).resolve() if out is not None else "the sweep folder")
        print(f"sweep stopped: cannot write its outputs ({exc.strerror or exc}: {where}); the runs recorded so far "
              f"are kept: free some space and run the same command again to go on", file=sys.stderr)
        return 1
    show = list(frame.columns[:frame.columns.get_loc("case_name")])
    show += ["status", "bulk_u", "bulk_u_error", "u_star", "profile_rmse", "wall_s"]
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(frame[show].to_string(index=False))
    for err in frame.loc[frame.status == "failed", ["hash", "error"]].itertuples():
        print(f"failed {err.hash}: {err.error}")
    print(f"table: {Path(out).resolve() / args.table}.parquet|csv")
    if members is not None:
        params = list(frame.columns[:frame.columns.get_loc("case_name")])
        names = [c for c in params if c != MEMBER_AXIS]
        ens = ensemble_frame(frame, params)
        print("ensemble (mean +- sd over the members):")
        for rec in ens.to_dict("records"):
            point = ", ".join(f"{n} = {rec[n]}" for n in names) or "the case"
            stats = ", ".join(f"{c} {rec[c + '_mean']:.4g} +- {rec[c + '_sd']:.2g}"
                              for c in ("bulk_u", "bulk_u_error", "u_star", "profile_rmse") if c + "_mean" in rec)
            print(f"  {point} ({rec['members']} members): {stats}")
        print(f"ensemble table: {Path(out).resolve() / args.table}_ensemble.parquet|csv")
    return 0 if (frame.status == "ok").all() else 1


def _split_assignment(item: str) -> tuple[str, str]:
    return cli.parse_assignment(item)


if __name__ == "__main__":
    # through the package module, so that Dask pickles run_one by reference, not as __main__'s
    from sphysics_rough.studies.sweep import main as _main
    sys.exit(_main())
