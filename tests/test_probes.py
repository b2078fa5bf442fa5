"""Virtual instruments sampled in the core: velocity probes, wave probes, the probe file,
and that sampling leaves the solution bitwise unchanged."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough import geometry
from sphysics_rough.case import load_case
from sphysics_rough.config import CaseConfig
from sphysics_rough.probes import read_probes


def _still_water(**probes):
    overrides = {"geometry.dx": 0.02}
    overrides.update({f"probes.{k}": v for k, v in probes.items()})
    return load_case("still_water", overrides=overrides)


def test_velocity_probe_returns_uniform_field():
    """Shepard interpolation reproduces a constant field: 1e-10 inside the fluid, and the same
    where the sampling volume straddles the free surface (the nodes above it are left out,
    coverage < 1); a volume entirely above the surface gives NaN with coverage 0."""
    depth = 0.8
    points = [[0.5, 0.4], [0.13, 0.2], [0.5, depth - 0.002], [0.5, depth + 0.1]]
    cfg = _still_water(velocity=points, volume_diameter=0.03, volume_height=0.03)
    sim = sr.Simulation(cfg, threads=1)
    vel = sim.view("vel")
    fluid = sim.view("kind") == geometry.FLUID
    vel[0, fluid] = 0.37
    vel[1, fluid] = -0.11
    sim.sample_probes_now()
    d = sim.probes.data()
    u, w, cov = d.velocity["u"][0], d.velocity["w"][0], d.coverage[0]
    assert np.all(np.abs(u[:2] - 0.37) < 1e-10) and np.all(np.abs(w[:2] + 0.11) < 1e-10)
    assert np.all(cov[:2] == 1.0)
    assert abs(u[2] - 0.37) < 1e-10 and abs(w[2] + 0.11) < 1e-10 and 0.0 < cov[2] < 1.0
    assert np.isnan(u[3]) and cov[3] == 0.0


def test_velocity_probe_uniform_field_3d_symmetry_plane():
    """3D, a probe on the symmetry plane: the mirror images carry the reflected normal
    velocity, so a uniform field with zero normal component is returned exactly."""
    cfg = load_case("poiseuille3d", quick=True)
    g = cfg.geometry
    cfg = cfg.with_overrides({"geometry.symmetry_y": True, "geometry.periodic_y": False,
                              "probes.velocity": [[0.5 * g.length, 0.25 * g.width, 0.5 * g.fill_depth]],
                              "probes.wave": []})
    sim = sr.Simulation(cfg, threads=1)
    ymax = sim.initial.domain_max[1]
    cfg = cfg.with_overrides({"probes.velocity": [[0.5 * g.length, ymax, 0.5 * g.fill_depth],
                                                  [0.5 * g.length, 0.5 * ymax, 0.5 * g.fill_depth]]})
    sim = sr.Simulation(cfg, threads=1)
    vel = sim.view("vel")
    fluid = sim.view("kind") == geometry.FLUID
    vel[0, fluid], vel[1, fluid], vel[2, fluid] = 0.2, 0.0, 0.05
    sim.sample_probes_now()
    d = sim.probes.data()
    for name, value in (("u", 0.2), ("v", 0.0), ("w", 0.05)):
        assert np.all(np.abs(d.velocity[name][0] - value) < 1e-10), name


def test_column_elevation_still_water():
    """The still-water depth, within 0.5 dx, at columns away from the walls."""
    cfg = _still_water(wave=[0.2, 0.35, 0.5, 0.77])
    sim = sr.Simulation(cfg, threads=1)
    sim.sample_probes_now()
    eta = sim.probes.data().eta[0]
    dx = cfg.geometry.dx
    assert np.all(np.abs(eta - cfg.geometry.fill_depth) < 0.5 * dx), eta


def test_column_elevation_sinusoidal_surface():
    """Particles filling z < d + a sin(2 pi x / L) in a periodic channel: the wave probes
    follow the prescribed surface within 1 dx (a = 3 dx, L = 40 dx)."""
    dx, depth, amp, length = 0.01, 0.2, 0.03, 0.4
    cfg = CaseConfig.from_dict({
        "name": "sine", "dim": 2,
        "geometry": {"type": "periodic_channel", "dx": dx, "length": length, "fill_depth": depth + amp,
                     "headroom": 0.1},
        "physics": {"c0": 10.0}, "time": {"dt": 1e-4}})
    ps = geometry.generate(cfg)
    surface = depth + amp * np.sin(2 * np.pi * ps.pos[:, 0] / length)
    keep = (ps.kind != geometry.FLUID) | (ps.pos[:, 1] < surface)
    ps = dataclasses.replace(ps, pos=ps.pos[keep], vel=ps.vel[keep], rho=ps.rho[keep], mass=ps.mass[keep],
                             kind=ps.kind[keep])
    xs = np.linspace(0.0, length, 9)[:-1] + 0.013
    cfg = cfg.with_overrides({"probes.wave": xs.tolist()})
    sim = sr.Simulation(cfg, threads=1, particles=ps)
    sim.sample_probes_now()
    eta = sim.probes.data().eta[0]
    exact = depth + amp * np.sin(2 * np.pi * xs / length)
    assert np.all(np.abs(eta - exact) < dx), eta - exact


def test_free_surface_flags_top_rows_of_still_water():
    """div r is about dim inside and below the threshold on the free surface."""
    cfg = _still_water()
    sim = sr.Simulation(cfg, threads=1)
    divr = sim._core.free_surface_divergence()
    pos, kind = sim.view("pos"), sim.view("kind")
    fluid = kind == geometry.FLUID
    top = fluid & (pos[1] > cfg.geometry.fill_depth - 0.5 * cfg.geometry.dx)
    inner = fluid & (pos[1] < 0.6) & (pos[1] > 0.2) & (pos[0] > 0.2) & (pos[0] < 0.8)
    assert np.all(divr[top] < 1.5)
    assert np.all(np.abs(divr[inner] - 2.0) < 0.1)   # 1.95 on this lattice (discretisation)


def test_probes_do_not_change_the_solution():
    """A moving rough-channel flow, with 20 probes at 100 Hz and without: bitwise identical."""
    base = load_case("condition8", quick=True, overrides={"probes.velocity": [], "probes.wave": []})
    sim0 = sr.Simulation(base, threads=1)
    sim0.run(until=0.15, output_every=0.15, progress=False)
    probes = {"probes.velocity": [[0.2, 0.03 + 0.005 * k] for k in range(12)],
              "probes.wave": [0.02 + 0.045 * k for k in range(8)], "probes.interval": 0.01}
    sim1 = sr.Simulation(base.with_overrides(probes), threads=1)
    sim1.run(until=0.15, output_every=0.15, progress=False)
    d = sim1.probes.data()
    assert len(d.time) >= 14 and np.all(np.isfinite(d.eta))
    assert np.all(np.diff(d.time) > 0) and np.all(d.time[1:] - d.time[:-1] < 0.01 + 2 * sim1.dt)
    assert sim0.step == sim1.step
    s0, s1 = sim0.state(), sim1.state()
    for key in s0:
        assert np.array_equal(s0[key], s1[key]), key


def test_probe_file_survives_a_killed_run(tmp_path):
    """The run process dies without closing probes.h5: every flushed sample stays readable."""
    script = textwrap.dedent(f"""
        import os
        import sphysics_rough as sr
        from sphysics_rough.case import load_case
        cfg = load_case("still_water", quick=True, overrides={{"probes.wave": [0.5], "probes.interval": 0.002,
                        "probes.velocity": [[0.5, 0.3]]}})
        sim = sr.Simulation(cfg, threads=1)
        sim.run(until=0.02, output_every=0.01, output_dir={str(tmp_path)!r}, progress=False)
        print(sim.probes.data().time.size)
        os._exit(3)
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 3, res.stderr
    n = int(res.stdout.strip().splitlines()[-1])
    d = read_probes(tmp_path)
    assert n >= 9 and len(d.time) == n
    assert np.all(np.isfinite(d.eta)) and np.all(np.isfinite(d.velocity["u"]))


@pytest.mark.parametrize("key, value, match", [
    ("probes.velocity", [[0.1, 0.2, 0.3]], r"probes.velocity\[0\]"),
    ("probes.wave", [[0.1, 0.2]], r"probes.wave\[0\]"),
    ("probes.lowpass_hz", 60.0, "Nyquist"),
    ("probes.interval", 0.0, "probes.interval"),
    ("probes.surface_threshold", 3.5, "probes.surface_threshold"),
])
def test_probe_config_errors(key, value, match):
    with pytest.raises(ValueError, match=match):
        _still_water(**{key.split(".")[1]: value})


def test_probe_outside_domain_is_refused():
    cfg = _still_water(velocity=[[0.5, 5.0]])
    with pytest.raises(ValueError, match="velocity probe 0 coordinate 2"):
        sr.Simulation(cfg, threads=1)


def test_report_command_writes_figures_and_table(tmp_path):
    """A short rough-channel run with its default probes, then the report command."""
    from sphysics_rough import report
    from sphysics_rough.case import main
    run = tmp_path / "c8"
    assert main(["condition8", "--quick", "--until", "0.3", "--output-every", "0.1", "--out", str(run),
                 "--threads", "1", "--no-progress"]) == 0
    for name in ("probes.h5", "report.md", "instruments_profile.png", "instruments_profile.pdf",
                 "instruments_surface.png"):
        assert (run / name).is_file(), name
    assert report.main([str(run / "probes.h5"), "--from", "0.1", "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    for row in ("U (bulk velocity)", "ks (log-law fit)", "rms surface elevation", "sigma of W(r)", "L0 of W(r)",
                "height of the velocity maximum", "Horoshenkov et al. 2013"):
        assert row in text, row
    data = read_probes(run)
    assert data.velocity["u"].shape == (len(data.time), 20) and data.eta.shape == (len(data.time), 8)
    assert report.main([str(run), "--from", "5.0"]) == 2   # outside the sampled times
