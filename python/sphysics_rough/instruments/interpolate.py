"""Kernel (Shepard) interpolation of particle fields at arbitrary points, from a snapshot.

A post-processing tool (numpy, vectorised over particles): the value at x is
sum_j f_j V_j W(x - x_j) / sum_j V_j W(x - x_j) over fluid particles j, V_j = m_j / rho_j.
The Shepard normalisation keeps it unbiased next to walls and the free surface, where the
kernel support is truncated.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..core._binding import kernel_eval
from ..core.io import AXIS_NAMES


def shepard(df: pd.DataFrame, points, field: str, h: float, kernel: str = "wendland") -> np.ndarray:
    """``field`` of the fluid particles of ``df`` interpolated at ``points`` (k, dim);
    NaN where no fluid particle lies within 2h."""
    dim = 3 if "y" in df.columns else 2
    fluid = df[df.kind == 0]
    xs = fluid[list(AXIS_NAMES[dim])].to_numpy()
    vol = (fluid.mass / fluid.rho).to_numpy()
    values = fluid[field].to_numpy()
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if points.shape[1] != dim:
        raise ValueError(f"points must have {dim} columns (the snapshot's dimension), got {points.shape[1]}")
    out = np.full(len(points), np.nan)
    for k, pt in enumerate(points):
        r = np.linalg.norm(xs - pt, axis=1)
        near = r < 2.0 * h
        if not near.any():
            continue
        w, _ = kernel_eval(kernel, dim, h, r[near])
        den = np.sum(vol[near] * w)
        if den > 0:
            out[k] = np.sum(values[near] * vol[near] * w) / den
    return out
