"""Matplotlib figures of runs: particle snapshots and diagnostics time series."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

GRAVITY = 9.81


def subplots(*args, **kwargs):
    """(figure, axes) like pyplot.subplots, on a bare Figure: figures are written to files, so
    the package never creates pyplot state or switches the user's matplotlib backend."""
    figure_keys = ("figsize", "dpi", "layout", "constrained_layout", "tight_layout")
    fig = Figure(**{k: kwargs.pop(k) for k in figure_keys if k in kwargs})
    return fig, fig.subplots(*args, **kwargs)


def save_figure(fig, path: str | Path) -> list[Path]:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".png", ".pdf"):
        p = path.with_suffix(suffix)
        fig.savefig(p, dpi=150, bbox_inches="tight")
        out.append(p)
    return out


def plot_snapshot(df: pd.DataFrame, path: str | Path, color: str = "speed", title: str = "") -> list[Path]:
    """Particles of one snapshot (2D: x-z; 3D: the x-z projection), fluid coloured by
    ``color`` ("speed", "p" or "rho"), boundary particles grey. Writes PNG and PDF."""
    fluid = df[df.kind == 0]
    wall = df[df.kind == 1]
    vel_cols = [c for c in ("u", "v", "w") if c in df]
    values = np.sqrt(sum(fluid[c] ** 2 for c in vel_cols)) if color == "speed" else fluid[color]
    label = {"speed": "|u| [m/s]", "p": "p [Pa]", "rho": "rho [kg/m3]"}[color]
    span_x = df.x.max() - df.x.min()
    span_z = df.z.max() - df.z.min()
    fig, ax = subplots(figsize=(8, max(2.5, 8 * span_z / max(span_x, 1e-9))))
    size = max(0.5, 3000.0 / max(len(df), 1))
    ax.scatter(wall.x, wall.z, s=size, c="0.6", linewidths=0, label="boundary")
    sc = ax.scatter(fluid.x, fluid.z, s=size, c=values, cmap="viridis", linewidths=0)
    fig.colorbar(sc, ax=ax, label=label, shrink=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    t = df.attrs.get("time")
    ax.set_title(title or (f"t = {t:.3f} s" if t is not None else ""))
    return save_figure(fig, path)


def plot_diagnostics(diag: pd.DataFrame, path: str | Path, title: str = "") -> list[Path]:
    """Energies, density range and maximum speed against time."""
    fig, axes = subplots(1, 3, figsize=(13, 3.5))
    t = diag.time
    e0 = diag.kinetic_energy + diag.potential_energy
    axes[0].plot(t, diag.kinetic_energy - diag.kinetic_energy.iloc[0], label="kinetic")
    axes[0].plot(t, diag.potential_energy - diag.potential_energy.iloc[0], label="potential")
    axes[0].plot(t, e0 - e0.iloc[0], "k--", label="total (dissipated by viscosity)")
    axes[0].set_ylabel("energy change [J (per m in 2D)]")
    axes[0].legend(fontsize=8)
    axes[1].plot(t, diag.rho_min, label="min")
    axes[1].plot(t, diag.rho_max, label="max")
    axes[1].set_ylabel("fluid density [kg/m3]")
    axes[1].legend(fontsize=8)
    axes[2].plot(t, diag.max_speed)
    axes[2].set_ylabel("max speed [m/s]")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_dambreak_front(diag: pd.DataFrame, column_length: float, column_height: float, tank_length: float,
                        path: str | Path, title: str = "") -> list[Path]:
    """Surge-front position against time, dimensionless as Martin & Moyce (1952):
    x/a against t sqrt(2 g / a), with the ideal-fluid front of Ritter (1892),
    x = a + 2 t sqrt(g H), as the inviscid upper bound."""
    a, height = column_length, column_height
    tt = diag.time * math.sqrt(2 * GRAVITY / a)
    fig, ax = subplots(figsize=(6, 4))
    ax.plot(tt, diag.fluid_x_max / a, "o-", ms=3, label="sphysics_rough (front = max fluid x)")
    tr = np.linspace(0, tt.max(), 50)
    ritter = (a + 2 * (tr / math.sqrt(2 * GRAVITY / a)) * math.sqrt(GRAVITY * height)) / a
    ax.plot(tr, np.minimum(ritter, tank_length / a), "k--", label="Ritter (1892), ideal fluid")
    ax.axhline(tank_length / a, color="0.5", lw=0.8)
    ax.text(0.02, tank_length / a, " far wall", va="bottom", fontsize=8, color="0.4")
    ax.set_xlabel("t sqrt(2g/a)")
    ax.set_ylabel("x_front / a")
    ax.set_title(title or "dam-break surge front")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_uniform_flow(profile: pd.DataFrame, diag: pd.DataFrame, cfg, path: str | Path,
                      average_from: float) -> list[Path]:
    """Left: time-averaged velocity profile against the rough log law with the measured u*
    and ks (Table 3.1). Right: bulk velocity against time with the measured U."""
    from .uniform_flow import rough_log_law

    fl = cfg.flow
    budget = "force_drag" in diag
    fig, axes = subplots(1, 3 if budget else 2, figsize=(16 if budget else 11, 4.2))
    ax1, ax2 = axes[0], axes[1]
    ax1.plot(profile.u, profile.y * 1000, "o", ms=4, label=f"sphysics_rough ({cfg.dim}D, t >= {average_from:g} s)")
    if fl.measured_u_star > 0 and fl.measured_ks > 0:
        y = np.geomspace(max(0.1 * fl.measured_ks, 1e-4), cfg.geometry.fill_depth, 60)
        ax1.plot(rough_log_law(y, fl.measured_u_star, fl.measured_ks), y * 1000, "k-",
                 label=f"rough log law, u* = {fl.measured_u_star:g} m/s, ks = {fl.measured_ks * 1000:g} mm")
    ax1.set_yscale("log")
    ax1.set_xlabel("u [m/s]")
    ax1.set_ylabel("y above datum [mm]")
    ax1.set_ylim(max(1.0, float(profile.y[profile.y > 0].min()) * 1000 * 0.8), cfg.geometry.fill_depth * 1000 * 1.1)
    ax1.legend(fontsize=8, loc="upper left")
    ax1.grid(alpha=0.3, which="both")
    ax2.plot(diag.time, diag.bulk_u, "-", label="simulated bulk velocity (above datum)")
    if fl.measured_u > 0:
        ax2.axhline(fl.measured_u, color="k", ls="--", label=f"measured U = {fl.measured_u:g} m/s (Table 3.1)")
    ax2.axvspan(average_from, diag.time.max(), color="0.9", label="averaging window")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("U [m/s]")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    if budget:
        ax3 = axes[2]
        ax3.plot(diag.time, diag.force_gravity, "k-", label="gravity (g S x water per bed area)")
        ax3.plot(diag.time, -diag.force_drag, label="bed drag")
        ax3.plot(diag.time, -diag.force_boundary, label="boundary particles (floor, spheres, walls)")
        ax3.set_xlabel("t [s]")
        ax3.set_ylabel("streamwise force / (rho x bed area) [m2/s2]")
        ax3.set_title("momentum budget (resistances positive)", fontsize=9)
        ax3.legend(fontsize=8)
        ax3.grid(alpha=0.3)
    title = cfg.name + (f" (Table 3.1 condition {fl.condition})" if fl.condition else "")
    fig.suptitle(f"{title}: bed {cfg.bed.type}, C_D = {cfg.bed.drag_cd:g}, closure {cfg.physics.viscosity}, "
                 f"dx = {cfg.geometry.dx:g} m; datum {cfg.bed.datum_below_crest:g} D below the crest")
    fig.tight_layout()
    return save_figure(fig, path)


def frame_bulk_u_and_profiles(a_time, a_profile, cfg, t_from: float, t_to: float | None = None) -> None:
    """The common frame of the "U(t) | mean velocity profile" figures (tools/compare_runs.py,
    studies.ensembles), drawn after the runs' lines: Table 3.1's U and the averaging window on the
    left, the rough log law with Table 3.1's u* and ks (else the case's) on the right, labels,
    grids and legends."""
    from . import uniform_flow

    fl = cfg.flow
    if fl.measured_u > 0:
        a_time.axhline(fl.measured_u, color="k", ls="--", lw=0.8, label=f"Table 3.1 U = {fl.measured_u:g} m/s")
    right = a_time.get_xlim()[1]
    a_time.axvspan(t_from, t_to if t_to is not None else right, color="0.9", zorder=0)
    a_time.set_xlim(right=right)
    a_time.set_xlabel("t [s]")
    a_time.set_ylabel("U of the fluid above the datum [m/s]")
    y = np.linspace(0.002, cfg.geometry.fill_depth, 60)
    u_star = fl.measured_u_star if fl.measured_u_star > 0 else uniform_flow.uniform_shear_velocity(cfg)
    ks = fl.measured_ks if fl.measured_ks > 0 else fl.ks
    a_profile.plot(uniform_flow.rough_log_law(y, u_star, ks), 1000 * y, "k-", lw=1,
                   label=f"rough log law, u* = {u_star:.3g} m/s, ks = {1000 * ks:g} mm")
    a_profile.set_xlabel("mean u over the window (centreline band in 3D) [m/s]")
    a_profile.set_ylabel("height above the datum [mm]")
    for ax in (a_time, a_profile):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
