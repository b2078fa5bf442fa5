"""Cost model of a decomposed run: time per step and parallel efficiency from P = 16 to 1024 cores.

usage: python tools/parallel_model.py [--bench CSV] [--markdown]

The time of one step on one rank of a run of N particles over P ranks (one core each) is

    T(P) = n (c + k_own) + g k_ghost + m (alpha + b / beta) + r alpha_r log2(P)
           ^ compute      ^ halo       ^ neighbour messages   ^ reductions

with n = N / P the particles a rank owns, g its halo copies, m the messages per step (refreshes x
neighbours), b their bytes, r the reductions per step. The constants c (compute per particle-step),
k_ghost (a halo copy's share of pack, unpack and per-particle loops) and k_own (the rebuild's
migration and sorting) are fitted to tools/bench_mpi.py on this 2-core machine (--bench, the
measured table); alpha, beta (point-to-point latency and bandwidth) and alpha_r (reduction latency
per tree level) are typical InfiniBand HDR figures, not measured here, and say so in the output.

Halo: a block of a x b x c neighbour cells (side 2h + skin = 2.86 dx) holds g = (a+2)(b+2)(c+2) -
abc cells of copies, one cell on each face where the block has a neighbour. Decompositions: slabs
(x only), xy (x and the lateral y, the depth whole: what sph_parallel does since 2026-12-22) and
xyz (the depth split too: not built; wave probes read whole water columns), the block axes chosen
to keep the blocks closest to cubes.
"""
from __future__ import annotations

import argparse
import math

import pandas as pd

CELL_DX = 2.86            # neighbour-cell side in particle spacings: 2.2 h with h = 1.3 dx
BYTES_PER_COPY = 8 * 70   # a 3D particle record (sph_particles: particles_record_size)
REFRESHES = 2.3           # halo refreshes per step (stage start, wall velocities, the density relaxation)
REDUCTIONS = 8            # allreduces per step (dt, eddy viscosity, shift, rebuild test, checks, row sums)
ALPHA, BETA, ALPHA_R = 2.0e-6, 10.0e9, 1.5e-6   # InfiniBand HDR: latency [s], bandwidth [B/s], per level [s]

# the flume of the source study at finer resolutions (3D, periodic 0.4 m reach, depth and width of
# condition 8; half width with the symmetry plane, or full width)
FLUMES = {
    "dx 5 mm, half width": dict(dx=0.005, length=0.4, width=0.2295, depth=0.14),
    "dx 5 mm, full width": dict(dx=0.005, length=0.4, width=0.459, depth=0.14),
    "dx 2.5 mm, half width": dict(dx=0.0025, length=0.4, width=0.2295, depth=0.14),
    "dx 2.5 mm, full width": dict(dx=0.0025, length=0.4, width=0.459, depth=0.14),
}


def constants(bench: pd.DataFrame | None) -> dict:
    """c, k_ghost, k_own [s per particle-step] from the measured table (or this machine's values
    of 2026-12-22 where none is given)."""
    if bench is None:
        return {"c": 1 / 2.43e5, "k_ghost": 0.24e-6, "k_own": 0.10e-6, "measured": False}
    one = bench[bench.config == "1x1"].iloc[0]
    two = bench[bench.config == "2x1"].iloc[0]
    c = 1.0 / one.particle_steps_per_s
    step = two.ms_per_step * 1e-3
    k_ghost = two.particle_messages_frac * step / two.halo_per_rank
    k_own = two.rebuild_packing_frac * step / two.owned_per_rank
    return {"c": c, "k_ghost": k_ghost, "k_own": k_own, "measured": True}


def cells(flume: dict) -> tuple[int, int, int]:
    side = CELL_DX * flume["dx"]
    return (max(1, int(flume["length"] / side)), max(1, round(flume["width"] / side)),
            max(1, round(flume["depth"] / side)))


def split(nc: tuple[int, int, int], ranks: int, how: str) -> tuple[int, int, int] | None:
    """Ranks per axis: slabs (x only), xy (x and y, z whole: the code since 2026-12-22) or xyz,
    the most cube-like blocks; None where no split fits."""
    if how == "slabs":
        return (ranks, 1, 1) if ranks <= nc[0] else None
    best, best_score = None, math.inf
    for px in range(1, ranks + 1):
        if ranks % px:
            continue
        for py in range(1, ranks // px + 1):
            if (ranks // px) % py:
                continue
            pz = ranks // (px * py)
            if px > nc[0] or py > nc[1] or pz > nc[2] or (how == "xy" and pz > 1):
                continue
            a, b, c = nc[0] / px, nc[1] / py, nc[2] / pz
            score = max(a, b, c) / min(a, b, c)
            if score < best_score:
                best, best_score = (px, py, pz), score
    return best


def step_time(flume: dict, ranks: int, how: str, k: dict) -> dict | None:
    nc = cells(flume)
    per_axis = split(nc, ranks, how)
    if per_axis is None:
        return None
    n_total = flume["length"] * flume["width"] * flume["depth"] / flume["dx"] ** 3 * 1.25   # + walls and bed
    n = n_total / ranks
    a, b, c = (nc[d] / per_axis[d] for d in range(3))
    faces = [(per_axis[d] > 1) for d in range(3)]
    grown = [(a, b, c)[d] + (2 if faces[d] else 0) for d in range(3)]
    ghost_cells = grown[0] * grown[1] * grown[2] - a * b * c
    g = n * ghost_cells / (a * b * c)
    neighbours = 2 * sum(faces) + (4 if sum(faces) >= 2 else 0)   # faces, and edge blocks where two split
    messages = REFRESHES * neighbours
    t = (n * (k["c"] + k["k_own"]) + g * k["k_ghost"] + messages * ALPHA + REFRESHES * g * BYTES_PER_COPY / BETA
         + REDUCTIONS * ALPHA_R * math.log2(max(2, ranks)))
    return {"particles": n_total, "per_rank": n, "halo_per_rank": g, "step_s": t}


def table(k: dict, how: str) -> pd.DataFrame:
    rows = []
    for name, flume in FLUMES.items():
        one = step_time(flume, 1, "slabs", k)["step_s"]
        for ranks in (16, 64, 256, 1024):
            r = step_time(flume, ranks, how, k)
            if r is None:
                rows.append({"flume": name, "ranks": ranks, "decomposition": how,
                             "particles": None, "per_rank": None, "step_ms": None, "efficiency": None})
                continue
            rows.append({"flume": name, "ranks": ranks, "decomposition": how,
                         "particles": r["particles"], "per_rank": r["per_rank"], "halo_ratio": r["halo_per_rank"] / r["per_rank"],
                         "step_ms": 1e3 * r["step_s"], "efficiency": one / (ranks * r["step_s"])})
    return pd.DataFrame(rows)


def weak(k: dict, per_rank: float = 1.0e5) -> pd.DataFrame:
    """Weak scaling at per_rank particles per rank: blocks of the xy decomposition through the
    whole depth of the dx 2.5 mm flume (square in plan), halo on their four sides."""
    rows = []
    one = per_rank * (k["c"] + k["k_own"])
    depth_cells = cells(FLUMES["dx 2.5 mm, full width"])[2]
    side = math.sqrt(per_rank / (1.25 * CELL_DX ** 3) / depth_cells)   # block side in cells
    for ranks in (16, 64, 256, 1024):
        g = per_rank * ((side + 2) ** 2 - side ** 2) / side ** 2
        t = (one + g * k["k_ghost"] + REFRESHES * 8 * ALPHA + REFRESHES * g * BYTES_PER_COPY / BETA
             + REDUCTIONS * ALPHA_R * math.log2(ranks))
        rows.append({"ranks": ranks, "per_rank": per_rank, "halo_ratio": g / per_rank, "step_ms": 1e3 * t,
                     "efficiency": one / t})
    return pd.DataFrame(rows)


def markdown(df: pd.DataFrame) -> str:
    def cell(v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "-"
        return f"{v:.3g}" if isinstance(v, float) else str(v)
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", default=None, help="tools/bench_mpi.py --csv output (1x1 and 2x1 rows)")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    k = constants(pd.read_csv(args.bench) if args.bench else None)
    print(f"constants ({'fitted to ' + args.bench if k['measured'] else 'this machine, 2026-12-22'}): "
          f"c = {k['c'] * 1e6:.2f} us, k_ghost = {k['k_ghost'] * 1e6:.3f} us, k_own = {k['k_own'] * 1e6:.3f} us "
          f"per particle-step; network (assumed, InfiniBand HDR): latency {ALPHA * 1e6:.1f} us, "
          f"{BETA / 1e9:.0f} GB/s, reductions {ALPHA_R * 1e6:.1f} us per tree level")
    out = pd.concat([table(k, how) for how in ("slabs", "xy", "xyz")])
    fmt = markdown if args.markdown else (lambda df: df.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(fmt(out))
    print("weak scaling, 1e5 particles per rank, xy blocks through the depth (dx 2.5 mm):")
    print(fmt(weak(k)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
