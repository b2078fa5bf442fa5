"""Runs every upstream SPHysics 2D reference configuration of tests/regression/data with the
sphysics-2.2 profile and writes the comparison table docs/regression.md and the overlay
figure docs/regression_positions.png.

    .venv/bin/python tools/regression_report.py [--quick] [--configs A,B,...]

--quick stops at 1000 steps (no 5000-step global quantities); the full report takes about
8 minutes on one core. Tolerances are those of the test-suite (tests/regression), stated
there with their sources. A further table measures the effect of each mimicked quirk: the
same comparison with the option at this project's default value.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "regression"))

from sphysics_rough.core import io  # noqa: E402
from sphysics_rough.legacy.compare import (global_differences, global_quantities,  # noqa: E402
                                             particle_differences)
from upstream_runs import ref_snapshot, reference, runner  # noqa: E402
from test_rates import DERIVED_TOL, RATE_TOL, stage_rates, relative_error  # noqa: E402
from test_trajectories import ENVELOPE_MARGIN, FP64_TOL  # noqa: E402

CONFIGS = ["A", "A_fp64", "B", "C", "D", "E", "F", "G", "A15"]
GLOBAL_TOL = 0.01
QUIRK_TOGGLES = [
    # (quirk, config, core option at this project's default, what it changes)
    (1, "A", {"kernel_upstream_constants": 0}, "exact Wendland constants 7/(4 pi), 35/(4 pi)"),
    (7, "C", {"wall_no_slip": 1}, "no-slip ghost wall velocity (Adami 2012) instead of walls at rest"),
    (9, "C", {"sps_dl": 0.03, "sps_trace_dim": 0}, "SPS filter width dx and 2D deviator"),
    (10, "B", {"tensile_dp_ratio": 0.0}, "no tensile correction for the cubic spline"),
    (12, "F", {"verlet_first_euler": 1}, "Euler first step instead of v^-1 = v^0"),
    (12, "F", {"boundary_density_clip": 1}, "boundary density clipped at rho0 under Verlet"),
    (23, "D", {"seam_upstream": 0}, "correct minimum-image seam search"),
]


def envelope(step: int) -> dict:
    return particle_differences(ref_snapshot("A_fp64", step), ref_snapshot("A", step), runner("A").nb)


def snapshot_steps(cfg: str) -> list[int]:
    return sorted({int(k[1:].split("_")[0]) for k in reference(cfg).files if k.startswith("s") and k[1].isdigit()})


def fmt(v: float) -> str:
    return f"{v:.2e}"


def rate_rows(rows: list) -> None:
    for cfg in ("A", "B", "C"):
        r1, r2, nb = stage_rates(cfg)
        ref = reference(cfg)
        for stage, ours, fields in ((1, r1, ("udot", "wdot")), (2, r2, ("udot", "wdot", "rdot", "xdot", "zdot"))):
            for name in fields:
                sel = slice(nb, None) if name != "rdot" else slice(None)
                want = ref[f"r{stage}_{name}"][sel].astype(float)
                err = relative_error(ours[name][sel], want)
                rows.append((cfg, f"step 1, stage {stage}", f"{name} (rel. to max)", fmt(err), "-", fmt(RATE_TOL),
                             err < RATE_TOL))
        if cfg == "C":
            for name in ("dwdz", "tauxx_over_rho", "tauzz_over_rho", "tauxz_over_rho"):
                err = relative_error(r2[name][nb:], ref[f"r2_{name}"][nb:].astype(float))
                rows.append((cfg, "step 1, stage 2", f"{name} (rel. to max)", fmt(err), "-", fmt(DERIVED_TOL),
                             err < DERIVED_TOL))


def trajectory_rows(cfg: str, rows: list, full: bool, figure_states: dict, **opts) -> None:
    label = cfg + ("" if not opts else " (" + ", ".join(f"{k}={v}" for k, v in opts.items()) + ")")
    period = 0.5 if cfg == "D" else 0.0
    r = runner(cfg, **opts)
    for step in snapshot_steps(cfg):
        if step == 5000:
            continue   # positions only (figure); compared through global quantities below
        d = particle_differences(r.state(step), ref_snapshot(cfg, step), r.nb, period=period)
        if cfg == "A_fp64":
            tol = FP64_TOL.get(step, 1e-8)
            rows.append((label, f"{step}", "max \\|dr\\| [m]", fmt(d["dr_max"]), fmt(d["dr_rms"]), fmt(tol),
                         d["dr_max"] < tol))
            continue
        if step in (1, 10, 100, 1000):
            env = envelope(step)
            for q, unit in (("dr", "m"), ("dv", "m/s")):
                tol = ENVELOPE_MARGIN * env[f"{q}_max"]
                rows.append((label, f"{step}", f"max \\|{q}\\| [{unit}]", fmt(d[f"{q}_max"]), fmt(d[f"{q}_rms"]),
                             fmt(tol), d[f"{q}_max"] <= tol))
            tol = ENVELOPE_MARGIN * env["drho_max"]
            rows.append((label, f"{step}", "max \\|drho\\| [kg/m3]", fmt(d["drho_max"]), fmt(d["drho_rms"]),
                         fmt(tol), d["drho_max"] <= tol))
        else:
            env = envelope(100)
            rows.append((label, f"{step}", "max \\|drho\\| [kg/m3] (filter/DBC/Euler step)", fmt(d["drho_max"]),
                         fmt(d["drho_rms"]), fmt(env["drho_max"]), d["drho_max"] <= env["drho_max"]))
    if full and "m5000_umean" in reference(cfg).files:
        # the channel after 5000 steps (0.5 s): mean streamwise velocity and kinetic energy
        s5, ref = r.state(5000), reference(cfg)
        umean = float(np.mean(s5["u"][r.nb:]))
        ekin = float(0.5 * np.sum(s5["m"][r.nb:] * (s5["u"][r.nb:] ** 2 + s5["w"][r.nb:] ** 2)))
        for name, ours, want in (("mean u (relative)", umean, float(ref["m5000_umean"])),
                                 ("ekin incl. particle noise (relative)", ekin, float(ref["m5000_ekin"]))):
            v = abs(ours / want - 1.0)
            rows.append((label, "5000", name, fmt(v), "-", fmt(GLOBAL_TOL), v < GLOBAL_TOL))
    if full and "g5000_ekin" in reference(cfg).files:
        ours = global_quantities(r.state(5000), r.nb)
        ref = reference(cfg)
        want = {k: (float(ref[f"g5000_{k}"]) if ref[f"g5000_{k}"].ndim == 0 else ref[f"g5000_{k}"])
                for k in ("ekin", "epot", "front", "pressure_bins")}
        for k, v in global_differences(ours, want).items():
            rows.append((label, "5000", f"{k} (relative)", fmt(v), "-", fmt(GLOBAL_TOL), v < GLOBAL_TOL))
        if cfg == "A":
            figure_states["A"] = (r.state(5000), r.nb)
            s5 = r.state(5000)
            dr = np.hypot(s5["x"][r.nb:] - ref["s5000_x"][r.nb:], s5["z"][r.nb:] - ref["s5000_z"][r.nb:])
            # information: upstream's own float32 vs float64 difference is 2.2e-3 m (reference README)
            rows.append((label, "5000", "max \\|dr\\| [m] (A vs A_fp64 upstream: 2.2e-3)", fmt(dr.max()),
                         fmt(float(np.sqrt(np.mean(dr * dr)))), "-", None))


def quirk_rows() -> list:
    out = []
    for quirk, cfg, opts, what in QUIRK_TOGGLES:
        period = 0.5 if cfg == "D" else 0.0
        base = {"seam_upstream": 1} if cfg == "D" else {}
        res = []
        for o in (base, {**base, **opts}):
            r = runner(cfg, **o)
            d = particle_differences(r.state(100), ref_snapshot(cfg, 100), r.nb, period=period)
            res.append(d)
        out.append((quirk, cfg, what, fmt(res[0]["dr_max"]), fmt(res[1]["dr_max"]), fmt(res[0]["dv_max"]),
                    fmt(res[1]["dv_max"])))
    return out


def figure(states: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ref = reference("A")
    ours, nb = states["A"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [2.2, 1]})
    for ax, (xl, zl) in zip(axes, (((-0.05, 3.0), (-0.05, 1.3)), ((2.2, 2.8), (-0.02, 0.12)))):
        ax.scatter(ref["s5000_x"][nb:], ref["s5000_z"][nb:], s=9, c="tab:blue", label="upstream SPHysics 2D (float32)")
        ax.scatter(ours["x"][nb:], ours["z"][nb:], s=2, c="tab:red", label="sphysics_rough, profile sphysics-2.2")
        ax.scatter(ref["s5000_x"][:nb], ref["s5000_z"][:nb], s=2, c="0.5")
        ax.set_xlim(*xl)
        ax.set_ylim(*zl)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("z [m]")
    axes[0].set_title("dam break A after 5000 steps (t = 0.5 s)")
    axes[1].set_title("surge tongue")
    axes[0].legend(loc="upper right", fontsize=8, markerscale=2)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=130)
    plt.close(fig)
    tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="stop at 1000 steps")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--out", default=str(REPO / "docs"))
    args = ap.parse_args()
    from sphysics_rough.core._binding import set_num_threads
    set_num_threads(1)
    t0 = time.perf_counter()
    rows: list = []
    rate_rows(rows)
    states: dict = {}
    for cfg in args.configs.split(","):
        trajectory_rows(cfg, rows, not args.quick, states)
        if cfg == "D":
            trajectory_rows(cfg, rows, not args.quick, states, seam_upstream=0)
        print(f"{cfg} done, {time.perf_counter() - t0:.0f} s", flush=True)
    quirks = quirk_rows()
    out = Path(args.out)
    lines = ["# Regression against upstream SPHysics 2D v2.2", "",
             "Generated by `tools/regression_report.py` (profile `sphysics-2.2`, one thread, "
             f"{'up to 1000 steps' if args.quick else 'up to 5000 steps'}). Reference runs: upstream built with "
             "gfortran -O3, float32 (A_fp64: every real float64); data in `tests/regression/data`. "
             "Differences are over fluid particles (boundaries included for the density of filter / "
             "boundary-update / Euler steps). Tolerances: step-1 rates 1e-5 of the largest value; A_fp64 "
             "positions 1e-10 m (1, 10 steps), 1e-8 m (100); float32 configurations: upstream's own "
             "single-vs-double difference (A vs A_fp64 at that step) plus 10 %; 5000 steps: 1 % (see "
             "tests/regression for the sources). D is the periodic channel with upstream's seam defect "
             "emulated; `D (seam_upstream=0)` uses the corrected seam search and is expected to leave the "
             "envelope only through the seam particles (tests/regression/test_periodic_channel.py). "
             "Every float32 configuration is held to the A envelope in this table, also in velocity "
             "and density, which the tests do not check (they check positions): the **no** entries are "
             "explained in docs/upstream-differences.md: F (Verlet) and D (channel) by upstream's float32 "
             "positions absorbing small increments (item 24; F agrees to 8e-7 m after 1000 steps when "
             "that rounding is emulated, D is tested through its mean flow), E by the float32 symplectic "
             "density update (item 25; emulated, E is inside the envelope at 100 steps), C at 1000 steps (velocity only) has no float64 upstream run to "
             "size its own envelope.", "",
             "| config | step | quantity | max diff | RMS diff | tolerance | pass |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        verdict = "-" if r[6] is None else ("yes" if r[6] else "**no**")
        lines.append("| " + " | ".join(str(c) for c in r[:6]) + f" | {verdict} |")
    lines += ["", "## Effect of the mimicked quirks (100 steps)", "",
              "Max \\|dr\\| and max \\|dv\\| of the fluid against upstream after 100 steps, with the profile "
              "(mimic) and with the one option set to this project's default (fix).", "",
              "| quirk | config | fixed behaviour | max \\|dr\\| mimic [m] | max \\|dr\\| fixed [m] | "
              "max \\|dv\\| mimic [m/s] | max \\|dv\\| fixed [m/s] |", "|---|---|---|---|---|---|---|"]
    for q in quirks:
        lines.append("| " + " | ".join(str(c) for c in q) + " |")
    if states:
        figure(states, out / "regression_positions.png")
        lines += ["", "![A after 5000 steps: upstream and this code](regression_positions.png)", ""]
    lines.append(f"\nWall time of this report: {time.perf_counter() - t0:.0f} s.")
    io.atomic_text(out / "regression.md", "\n".join(lines) + "\n")
    print(f"wrote {out / 'regression.md'}")


if __name__ == "__main__":
    main()
