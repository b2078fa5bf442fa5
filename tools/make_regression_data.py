"""Copies the compact part of the upstream SPHysics 2D reference runs into
tests/regression/data (developer tool; the tests never read the reference folder).

    python tools/make_regression_data.py /path/to/reference/sphysics2d

Per configuration: INDAT, IPART.xz (lzma), GRAVITY_OVERRIDE if present, and reference.npz
with the step-1 rates of both force evaluations (A, B, C, D), the snapshots the tests use
(x z u w rho, float32 as upstream, float64 for A_fp64) and the global quantities at step 5000
(sphysics_rough.legacy.compare.global_quantities of upstream's snapshot).
"""
from __future__ import annotations

import lzma
import shutil
from pathlib import Path

import numpy as np

from sphysics_rough.legacy.compare import global_quantities

OUT = Path(__file__).resolve().parents[1] / "tests" / "regression" / "data"

#: snapshots stored per configuration (step numbers); step 5000 goes in as global quantities
SNAPSHOTS = {
    "A": [1, 10, 100, 1000], "A_fp64": [1, 10, 100, 1000], "B": [30, 100, 1000], "C": [100, 1000],
    "E": [100, 1000], "F": [40, 41, 100, 1000], "G": [30, 100, 1000], "A15": [15, 100, 1000],
    "D": [1, 10, 100, 1000],
}
RATES = {"A": True, "B": True, "C": True, "D": True}
RATE_FIELDS = ("udot", "wdot", "rdot", "xdot", "zdot")
SPS_FIELDS = ("dudx", "dudz", "dwdx", "dwdz", "tauxx_over_rho", "tauxz_over_rho", "tauzz_over_rho")
POSITIONS_5000 = ("A",)   # for the overlay figure of the report


def main(ref: Path) -> None:
    for cfg, steps in SNAPSHOTS.items():
        src, dst = ref / cfg, OUT / cfg
        dst.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / "INDAT", dst / "INDAT")
        (dst / "IPART.xz").write_bytes(lzma.compress((src / "IPART").read_bytes(), preset=9 | lzma.PRESET_EXTREME))
        if (src / "GRAVITY_OVERRIDE").exists():
            shutil.copyfile(src / "GRAVITY_OVERRIDE", dst / "GRAVITY_OVERRIDE")
        data = {}
        for n in steps:
            s = np.load(src / "snapshots" / f"step_{n:07d}.npz")
            for k in ("x", "z", "u", "w", "rho"):
                data[f"s{n}_{k}"] = s[k]
        if RATES.get(cfg):
            for stage in (1, 2):
                r = np.load(src / f"rates_step1_stage{stage}.npz")
                fields = RATE_FIELDS + (SPS_FIELDS if cfg == "C" else ())
                for k in fields:
                    data[f"r{stage}_{k}"] = r[k]
        s5 = src / "snapshots" / "step_0005000.npz"
        if s5.exists() and cfg == "D":
            # the channel: its mean flow (the dam-break quantities below do not apply)
            s = np.load(s5)
            nb = int(s["nb"])
            data["m5000_umean"] = np.asarray(float(np.mean(s["u"][nb:].astype(float))))
            data["m5000_ekin"] = np.asarray(float(0.5 * np.sum(s["m"][nb:] * (s["u"][nb:].astype(float) ** 2
                                                                            + s["w"][nb:].astype(float) ** 2))))
        elif s5.exists():
            s = np.load(s5)
            g = global_quantities({k: s[k] for k in ("x", "z", "u", "w", "rho", "p", "m")}, int(s["nb"]))
            for k, v in g.items():
                data[f"g5000_{k}"] = np.asarray(v)
            if cfg in POSITIONS_5000:
                data["s5000_x"], data["s5000_z"] = s["x"], s["z"]
        np.savez_compressed(dst / "reference.npz", **data)
        size = sum(f.stat().st_size for f in dst.iterdir())
        print(f"{cfg}: {size / 1024:.0f} kB")


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reference", type=Path, help="folder of upstream SPHysics 2D reference runs (one per configuration)")
    args = ap.parse_args()
    if not args.reference.is_dir():
        ap.error(f"reference folder {args.reference} does not exist")
    main(args.reference)
