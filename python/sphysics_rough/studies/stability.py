"""Stability at the edges of the parameter space: one parameter at a time is pushed to an edge
of its allowed range on a tiny 2D rough channel (condition 8 over the drag bed, an 8 D reach),
and the run must either complete (density inside its window, no particle lost, bounded
kinetic energy) or be rejected before it starts with a message naming the limit.

``EDGES`` declares every edge with its expected outcome; tests/test_extremes.py asserts it,
and tools/stability_table.py writes the table of measured outcomes to docs/stability.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


#: The tiny base case: condition 8 (h = 0.1 m, S = 0.002, log-law start) on a short reach.
BASE_CASE = "condition8"
# no probes: the case's instruments sit at its own depth and reach, which the edges change
BASE_OVERRIDES = {"geometry.dx": 0.01, "geometry.length": 0.2, "time.output_every": 0.05,
                  "time.end_time": 0.5, "probes.velocity": [], "probes.wave": []}
#: simulated time and step budget of one edge run (whichever ends first)
RUN_TIME = 0.4
MAX_STEPS = 1500
#: kinetic energy is bounded when the largest speed stays below this multiple of the
#: scale u0_max + sqrt(g H) (initial largest speed plus the gravity-wave speed)
SPEED_BOUND = 3.0


@dataclass(frozen=True)
class Edge:
    """One run: ``parameter`` (dotted name) set to ``value`` on the base case."""

    parameter: str
    value: object
    expect: str                 # "stable" or "rejected"
    match: str = ""             # a rejection must name this (the parameter and its limit)
    extra: dict = field(default_factory=dict)   # further overrides the edge needs
    note: str = ""

    @property
    def label(self) -> str:
        tag = {"predictor_corrector": "[predictor_corrector]"}.get(self.extra.get("time.integrator"), "")
        tag = "[verlet_sync]" if self.extra.get("time.verlet_sync") else tag
        return f"{self.parameter}={self.value}{tag}"


#: the synchronised Verlet step (one force evaluation per step; the condition cases' default
#: since 2026-12-16), and the predictor-corrector, whose limits differ
VERLET_SYNC = {"time.integrator": "verlet", "time.verlet_sync": True}
PREDICTOR_CORRECTOR = {"time.integrator": "predictor_corrector", "time.verlet_sync": False}

#: every edge: the ends of each swept range and the first values beyond them
EDGES = [
    Edge("time.cfl", 0.02, "stable", note="small CFL (the step budget ends the run)"),
    Edge("time.cfl", 0.5, "stable", extra=PREDICTOR_CORRECTOR, note="largest CFL of the predictor-corrector"),
    Edge("time.cfl", 0.51, "rejected", "time.cfl", extra=PREDICTOR_CORRECTOR),
    Edge("time.cfl", 1.0, "rejected", "time.cfl", extra=PREDICTOR_CORRECTOR, note="was allowed: blew up at t = 0.82 s"),
    Edge("time.cfl", 0.25, "stable", extra=VERLET_SYNC, note="largest CFL of the synchronised Verlet step"),
    Edge("time.cfl", 0.26, "rejected", "time.cfl", extra=VERLET_SYNC, note="blew up from 0.3 on"),
    Edge("physics.sound_speed_coefficient", 5.0, "stable", extra={"physics.c0": 0.0},
         note="c0 = coefficient sqrt(g h_swl) = 5.8 m/s"),
    Edge("physics.sound_speed_coefficient", 500.0, "stable", extra={"physics.c0": 0.0}),
    Edge("physics.sound_speed_coefficient", 4.0, "rejected", "physics.c0", extra={"physics.c0": 0.0}),
    Edge("physics.sound_speed_coefficient", 2.0, "rejected", "physics.c0", extra={"physics.c0": 0.0},
         note="was allowed: ran, but compressed the water by 16 %"),
    Edge("physics.sound_speed_coefficient", 501.0, "rejected", "physics.sound_speed_coefficient",
         extra={"physics.c0": 0.0}),
    Edge("physics.c0", 5.5, "stable", note="explicit c0 just above 10 x the largest initial speed"),
    Edge("physics.c0", 5.3, "rejected", "physics.c0"),
    Edge("physics.h_coefficient", 0.7, "stable", note="smallest allowed h/dx"),
    Edge("physics.h_coefficient", 1.5, "stable"),
    Edge("physics.h_coefficient", 0.69, "rejected", "physics.h_coefficient",
         note="0.5 was allowed: 4 neighbours, kernel gradient sum off by 44 %"),
    Edge("physics.h_coefficient", 1.51, "rejected", "physics.h_coefficient"),
    Edge("bed.drag_cd", 0.0, "stable"),
    Edge("bed.drag_cd", 10.0, "stable"),
    Edge("bed.drag_cd", 10.5, "rejected", "bed.drag_cd"),
    Edge("bed.drag_cd", -0.1, "rejected", "bed.drag_cd"),
    Edge("physics.slope", 0.0005, "stable"),
    Edge("physics.slope", 0.02, "stable", extra={"physics.c0": 18.0},
         note="supercritical start (Froude number about 1.5), c0 raised with the speed"),
    Edge("physics.slope", 0.02, "rejected", "physics.c0", note="with the case's c0 = 6.02 m/s"),
    Edge("physics.slope", 0.5, "stable", extra={"physics.c0": 90.0}, note="largest allowed slope"),
    Edge("physics.slope", 0.0, "rejected", "physics.slope"),
    Edge("physics.slope", 0.51, "rejected", "physics.slope"),
    Edge("geometry.fill_depth", 0.016, "stable", extra={"geometry.dx": 0.004},
         note="surface 2.4 dx above the sphere crests"),
    Edge("geometry.fill_depth", 0.0155, "rejected", "geometry.fill_depth", extra={"geometry.dx": 0.004}),
    Edge("geometry.fill_depth", 0.2, "stable", extra={"physics.c0": 9.0}, note="8 sphere diameters"),
    Edge("geometry.fill_depth", 0.2, "rejected", "physics.c0", note="with the case's c0 = 6.02 m/s"),
    Edge("geometry.dx", 0.025, "stable", note="coarsest: 4 particles over the depth"),
    Edge("geometry.dx", 0.0025, "stable", note="the accurate preset's spacing"),
    Edge("geometry.dx", 0.03, "rejected", "geometry.dx"),
    Edge("geometry.dx", 1e-5, "rejected", "geometry.dx", note="was allowed: 2.8e8 particles"),
    Edge("physics.nu0", 1e-6, "stable", note="water"),
    Edge("physics.nu0", 1e-3, "stable"),
    Edge("physics.nu0", 1.0, "stable", extra=PREDICTOR_CORRECTOR, note="largest allowed (predictor-corrector)"),
    Edge("physics.nu0", 1.0, "stable", extra=VERLET_SYNC,
         note="leap-frog: blew up with nu dt/h^2 = 0.125, stable with the Verlet limit 0.02"),
    Edge("physics.nu0", 0.0, "rejected", "physics.nu0", note="SPS needs a molecular viscosity"),
    Edge("physics.nu0", 1.1, "rejected", "physics.nu0"),
]


@dataclass
class Outcome:
    edge: Edge
    status: str               # "stable", "rejected", "blow-up", "particles lost", "unbounded"
    message: str = ""
    particles: int = 0
    steps: int = 0
    time: float = 0.0
    rho_min: float = math.nan
    rho_max: float = math.nan
    speed_ratio: float = math.nan   # largest speed / (u0_max + sqrt(g H))
    wall: float = 0.0

    @property
    def as_expected(self) -> bool:
        if self.status != self.edge.expect:
            return False
        return self.status != "rejected" or self.edge.match in self.message


def edge_config(edge: Edge):
    """The base case with the edge's overrides (raises ValueError where the edge is rejected)."""
    from ..model.cases import load_case
    overrides = dict(BASE_OVERRIDES)
    overrides.update(edge.extra)
    overrides[edge.parameter] = edge.value
    return load_case(BASE_CASE, overrides=overrides)


def edge_job(edge: Edge, cfg, run_time: float = RUN_TIME, max_steps: int = MAX_STEPS):
    """The edge as a job of the study engine: no folder, diagnostics at 8 times, a step cap. ``cfg``:
    its configuration, or the ValueError the validation raised (a job with that error, which
    run_edge calls rejected)."""
    from .engine import Job
    config, error = ({}, str(cfg)) if isinstance(cfg, ValueError) else (cfg.to_dict(), "")
    return Job(label=edge.label, config=config, threads=1, until=run_time, max_steps=max_steps, chunks=8,
               error=error)


def classify(edge: Edge, cfg, row: dict) -> Outcome:
    """The reducer: an engine row (with its diagnostics) of the edge's configuration -> its outcome."""
    if row["failure"] == "input":
        return Outcome(edge, "rejected", row["error"], wall=0.0 if math.isnan(row["wall_s"]) else row["wall_s"])
    diag = row["diagnostics"]
    first = diag.iloc[0]
    gmag = math.sqrt(sum(c * c for c in cfg.gravity_vector))
    scale = first["max_speed"] + math.sqrt(gmag * cfg.h_swl)
    out = Outcome(edge, "stable", particles=row["particles"], steps=row["steps"], time=row["simulated_s"])
    out.rho_min, out.rho_max = float(diag.rho_min.min()), float(diag.rho_max.max())
    out.speed_ratio = float(diag.max_speed.max()) / scale
    status, message = "stable", ""
    if row["status"] != "ok":
        status, message = ("blow-up", row["error"]) if row["failure"] == "simulation" else ("error", row["error"])
    elif (diag.n_fluid != first["n_fluid"]).any():
        status, message = "particles lost", "the fluid particle count changed"
    elif not out.speed_ratio < SPEED_BOUND or not np.all(np.isfinite(diag.kinetic_energy)):
        status, message = "unbounded", f"largest speed {out.speed_ratio:.2f} x (u0_max + sqrt(g H))"
    out.status, out.message = status, message
    out.wall = row["wall_s"]
    return out


def run_edge(edge: Edge, run_time: float = RUN_TIME, max_steps: int = MAX_STEPS) -> Outcome:
    """Runs one edge on one thread (the study engine, in this process) and classifies the result."""
    from .engine import InlineExecutor, run_study
    try:
        cfg = edge_config(edge)
    except ValueError as exc:
        cfg = exc
    row = run_study([edge_job(edge, cfg, run_time, max_steps)], InlineExecutor())[0]
    return classify(edge, cfg, row)


def markdown_table(outcomes: list[Outcome]) -> str:
    lines = ["| parameter | value | expected | outcome | particles | steps | t [s] | rho_min/rho0 | "
             "rho_max/rho0 | max speed / (u0+sqrt(gH)) | message / note |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for o in outcomes:
        e = o.edge
        ok = "" if o.as_expected else " **(unexpected)**"
        if o.status == "rejected":
            cells = ["", "", "", "", "", ""]
            text = o.message.replace("|", "\\|")
        else:
            cells = [str(o.particles), str(o.steps), f"{o.time:.3f}", f"{o.rho_min / 1000:.4f}",
                     f"{o.rho_max / 1000:.4f}", f"{o.speed_ratio:.2f}"]
            text = (o.message + " " + e.note).strip()
        lines.append(f"| `{e.parameter}` | {e.value:g} | {e.expect} | {o.status}{ok} | " + " | ".join(cells)
                     + f" | {text} |")
    return "\n".join(lines) + "\n"


# -- the command line: the table of every edge ------------------------------------------------------
TABLE_HEADER = """# Stability at the extremes

Generated by `tools/stability_table.py` (`sphysics-rough stability`; do not edit by hand); the same edges are asserted by
`tests/test_extremes.py` (marker `extremes`).

Base case: `{case}` with {overrides}, 2D, drag bed, modified SPS, log-law start, one thread.
Each row changes one parameter (plus the listed companions) and runs {run_time:g} s of simulated
time or {max_steps} steps, whichever comes first. **stable** means the run completed with every
density inside the window [0.8, 1.25] rho0, no fluid particle lost and the largest speed below
{bound:g} x (u0_max + sqrt(g H)), the initial largest speed plus the gravity-wave speed (bounded
kinetic energy). **rejected** means the configuration raised `ValueError` before anything ran; the
message is quoted. No edge ended in NaN or in a blow-up.

Limits changed after this sweep (`python/sphysics_rough/model/config.py`):

- `time.cfl` at most 0.5 (was 1.0): CFL 1.0 blew up (density window) at t = 0.82 s; 0.6 and
  0.5 held for 3 s.
- `physics.h_coefficient` at least 0.7 (was 0.5): on a 2D lattice, h = 0.5 sqrt(2) dx leaves 4
  neighbours; the kernel sum is 1.24 instead of 1 and the gradient normalisation sum_j x_j^2 F_j
  V_j is 0.56 instead of 1 (0.6: 0.84; 0.7: 0.974; 0.92: 0.974). The run was "stable" but wrong.
- A rough channel with a log-law start needs c0 >= 10 x its largest initial speed (Mach <= 0.1):
  `sound_speed_coefficient` 2 ran but compressed the water by 16 %; slope 0.02 or depth 8 D at
  the case's c0 = 6.02 m/s are now rejected with the c0 they need.
- At most 5e7 fluid particles (geometry.dx): dx = 1e-5 m was allowed and would have tried to
  allocate 2.8e8 particles.

Companion overrides (`extra`) keep the other limits satisfied, e.g. c0 raised with the slope.

"""


def build_parser(ap=None):
    """The command line (``ap``: the subparser of ``sphysics-rough stability`` to fill)."""
    from pathlib import Path

    from .. import cli
    ap = cli.parser(ap, "python -m sphysics_rough.studies.stability", "Runs every stability edge (extreme "
                    "parameter values) and writes the table of outcomes.")
    cli.add_version(ap)
    ap.add_argument("--out", type=Path, default=Path("stability.md"), help="the table (markdown)")
    return ap


def main(argv=None, parser=None) -> int:
    """``sphysics-rough stability [--out FILE]``: every edge, one after the other, on one thread;
    prints each outcome and writes the table (tools/stability_table.py writes docs/stability.md)."""
    import platform
    import time

    from ..core import io
    args = build_parser(parser).parse_args(argv)
    outcomes = []
    t0 = time.perf_counter()
    for edge in EDGES:
        out = run_edge(edge)
        outcomes.append(out)
        flag = "ok" if out.as_expected else "UNEXPECTED"
        print(f"{edge.label:45s} {out.status:10s} {flag} {out.wall:6.1f} s {out.message[:90]}", flush=True)
    overrides = ", ".join(f"`{k} = {v}`" for k, v in BASE_OVERRIDES.items())
    text = TABLE_HEADER.format(case=BASE_CASE, overrides=overrides, run_time=RUN_TIME,
                         max_steps=MAX_STEPS, bound=SPEED_BOUND)
    text += markdown_table(outcomes)
    extras = [o for o in outcomes if o.edge.extra]
    text += "\nCompanions: " + "; ".join(f"{o.edge.label}: " + ", ".join(f"{k} = {v}" for k, v in o.edge.extra.items())
                                       for o in extras) + ".\n"
    text += (f"\nSweep wall time {time.perf_counter() - t0:.0f} s on {platform.machine()} "
             f"(Python {platform.python_version()}, one OpenMP thread, shared machine).\n")
    io.atomic_text(args.out, text)
    print(f"wrote {args.out}")
    return 0 if all(o.as_expected for o in outcomes) else 1


if __name__ == "__main__":
    import sys
    sys.exit(main())
