"""Runs every edge of sphysics_rough.studies.stability.EDGES (one thread, one after the other) and
writes the table of outcomes to docs/stability.md (the `sphysics-rough stability` command with
that output file).

    .venv/bin/python tools/stability_table.py [--out docs/stability.md]
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from sphysics_rough.studies import stability  # noqa: E402

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--out" not in argv:
        argv += ["--out", str(Path(__file__).resolve().parents[1] / "docs" / "stability.md")]
    sys.exit(stability.main(argv))
