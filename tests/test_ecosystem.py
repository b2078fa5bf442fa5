"""Results that other tools open and that agree with each other: labelled HDF5 read by xarray,
VTU through meshio, strict JSON, one steadiness verdict in summary, report and console, the
report's flags, the command-line conventions, and a package that leaves matplotlib alone."""
from __future__ import annotations

import json
import math
import os
import stat
import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
import pytest

from sphysics_rough.instruments import analysis, metrics, report, uniform_flow
from sphysics_rough.model.config import CaseConfig
from sphysics_rough import cli
from sphysics_rough.core import export, io
from sphysics_rough.case import load_case, main as case_main
from sphysics_rough.core.probes import ProbeData

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")


def _strict(text: str):
    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def c8_run(tmp_path_factory):
    """condition 8, quick, 4.2 s with probes: long enough for a judged averaging window (2.1 s)."""
    run = tmp_path_factory.mktemp("c8") / "run"
    old = os.umask(0o022)
    try:
        import contextlib
        import io as stdio
        buf = stdio.StringIO()
        with contextlib.redirect_stdout(buf):
            assert case_main(["condition8", "--quick", "--until", "4.2", "--output-every", "0.2", "--out",
                              str(run), "--no-progress"]) == 0
    finally:
        os.umask(old)
    return run, buf.getvalue()


def test_snapshot_opens_in_xarray_with_named_dimensions_units_and_provenance(c8_run):
    run, _ = c8_run
    snaps = io.list_snapshots(run)
    ds = xr.open_dataset(snaps.path.iloc[-1], engine="h5netcdf")
    n = int(ds.sizes["particle"])
    assert ds["pos"].dims == ("particle", "axis") and list(ds["axis"].values) == ["x", "z"]
    assert ds["rho"].dims == ("particle",) and np.array_equal(ds["particle"].values, np.arange(n))
    for name in ("pos", "vel", "rho", "press", "mass", "kind", "nu_t", "div_r", "free_surface"):
        assert ds[name].attrs["units"] and ds[name].attrs["long_name"], name
    assert ds["vel"].attrs["units"] == "m s-1" and ds["mass"].attrs["units"] == "kg m-1"   # 2D: per width
    assert ds.attrs["sphysics_rough_version"] and ds.attrs["commit"]
    assert 'name = "condition8"' in ds.attrs["case_toml"]
    # the SPS eddy viscosity is there, and positive somewhere in the flow
    frame = io.read_snapshot(snaps.path.iloc[-1])
    fluid = frame[frame.kind == 0]
    assert (fluid.nu_t > 0).mean() > 0.5
    # the free-surface flag marks the top of the water: flagged particles lie in the top dx of
    # the column, and every x-column of the reach has one
    flagged = fluid[fluid.free_surface == 1]
    assert len(flagged) >= 10
    top = fluid.z.max()
    dx = load_case("condition8", quick=True).geometry.dx
    assert flagged.z.min() > top - 4 * dx
    ds.close()


def test_diagnostics_and_probes_open_in_xarray(c8_run):
    run, _ = c8_run
    diag = xr.open_dataset(run / "diagnostics.h5", engine="h5netcdf", group="diagnostics")
    assert diag["bulk_u"].dims == ("time",) and diag["bulk_u"].attrs["units"] == "m s-1"
    assert np.allclose(diag["bulk_u"].values, io.read_diagnostics(run).bulk_u.to_numpy())
    vel = xr.open_dataset(run / "probes.h5", engine="h5netcdf", group="velocity")
    assert vel["u"].dims == ("time", "probe") and vel["u"].attrs["units"] == "m s-1"
    assert vel["position"].dims == ("probe", "axis")
    wave = xr.open_dataset(run / "probes.h5", engine="h5netcdf", group="wave")
    assert wave["eta"].dims == ("time", "probe") and wave["eta"].attrs["units"] == "m"
    root = xr.open_dataset(run / "probes.h5", engine="h5netcdf")
    assert root["time"].attrs["units"] == "s" and root.sizes["time"] == vel.sizes["time"]


def test_output_files_follow_the_umask(c8_run):
    run, _ = c8_run
    for path in [run / "diagnostics.h5", run / "probes.h5", run / "summary.json", run / "report.json",
                 run / "checkpoint.h5", *sorted((run / "snapshots").glob("*.h5"))[:2]]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path


def test_summary_report_and_console_give_one_verdict(c8_run):
    run, console = c8_run
    summ = _strict((run / "summary.json").read_text())
    rep = _strict((run / "report.json").read_text())
    assert summ["verdict"] == rep["verdict"] and summ["steady"] == rep["steady"]
    assert summ["verdict"] in console
    assert rep["u_star_total"] == pytest.approx(summ["u_star_total"], rel=1e-12)
    assert rep["u_bulk_particles"] == pytest.approx(summ["bulk_u_sim"], rel=1e-12)
    assert rep["average_from_s"] == pytest.approx(summ["average_from_s"])
    assert summ["q_over_bh_measured"] == pytest.approx(0.023 / (0.459 * 0.1))
    # total stress = resolved + modelled + viscous, each shown; the SPS part dominates in 2D
    parts = rep["tau_0_resolved"] + rep["tau_0_modelled"] + rep["tau_0_viscous"]
    assert rep["tau_0_stress"] == pytest.approx(parts, rel=1e-9)
    assert rep["tau_0_modelled"] > abs(rep["tau_0_resolved"])
    text = (run / "report.md").read_text()
    assert f"Steadiness: {summ['verdict']}" in text and "Q/(B h)" in text and "periodic reach 400 mm" in text
    # the bed layer's vertical fluctuation, as the sweeps' metric computes it over the same window
    diag = io.read_diagnostics(run)
    cfg = CaseConfig.from_toml(run / "case.toml", resolved=True)
    bed = metrics.bed_layer_vertical_fluctuation(metrics.RunContext(cfg, run, diag, rep["average_from_s"],
                                                                    rep["average_to_s"]))
    assert rep["bed_w_rms"] == pytest.approx(bed["bed_w_rms"], rel=1e-12) and 0 < rep["bed_w_rms"] < 0.05
    assert rep["bed_w_rms_rel"] == pytest.approx(rep["bed_w_rms"] / 0.044, rel=1e-12)
    row = next(line for line in text.splitlines() if line.startswith("| rms w of the fluid in the bed layer"))
    assert ("no canopy-top eddies" if rep["bed_w_rms_rel"] <= 0.2 else "the canopy-top eddies grew") in row
    assert (run / "instruments_spectra.png").is_file()


def test_vtu_export_reads_back_with_meshio(c8_run, tmp_path):
    meshio = pytest.importorskip("meshio")
    run, _ = c8_run
    assert export.main([str(run), "--vtk"]) == 0
    snaps = io.list_snapshots(run)
    last = io.read_snapshot(snaps.path.iloc[-1])
    mesh = meshio.read(run / "vtk" / (os.path.basename(snaps.path.iloc[-1])[:-3] + ".vtu"))
    assert np.array_equal(mesh.points[:, 0], last.x.to_numpy()) and np.array_equal(mesh.points[:, 2], last.z.to_numpy())
    assert np.array_equal(mesh.point_data["density"], last.rho.to_numpy())
    assert np.array_equal(mesh.point_data["eddy_viscosity"], last.nu_t.to_numpy())
    pvd = (run / "particles.pvd").read_text()
    assert pvd.count("<DataSet ") == len(snaps)


def test_verdict_of_a_drifting_window_and_of_a_settled_one():
    cfg = load_case("condition8")
    t = np.arange(0.0, 20.0 + 1e-9, 0.25)
    # -1.4 mm/s per s over the 10 s window: every 2 s window changes U by 0.7 %, the window by 3.4 %
    drifting = pd.DataFrame({"time": t, "bulk_u": 0.42 - 0.0014 * t})
    v = uniform_flow.verdict(cfg, drifting, 10.0)
    assert not v["steady"] and "not steady over the averaging window" in v["verdict"]
    assert v["window_change"] == pytest.approx(-0.0014 * 10 / np.mean(0.42 - 0.0014 * t[t >= 10]), rel=1e-6)
    flat = pd.DataFrame({"time": t, "bulk_u": 0.43 + 0.0005 * np.sin(3 * t)})
    v = uniform_flow.verdict(cfg, flat, 10.0)
    assert v["steady"] and v["steady_since_s"] <= 10.0
    assert uniform_flow.summary(cfg, flat, 10.0)["verdict"] == v["verdict"]
    short = uniform_flow.verdict(cfg, flat[flat.time <= 11.0], 10.0)
    assert not short["steady"] and "not judged" in short["verdict"]


def test_fits_outside_physical_bounds_are_flagged():
    cfg = load_case("condition8")
    out = {"ks_fit": 0.126, "u_star_fit": 0.068, "L0": 0.7, "u_star_stress": 0.04}
    flags = report._flags(out, cfg)
    assert any("larger than the flow depth" in f for f in flags)
    assert any("half the periodic reach" in f for f in flags)
    assert not any(f.startswith("log-law fit: u*") for f in flags)   # 0.068 is within 0.5-2 x 0.0443
    assert report._flags({"ks_fit": 0.02, "u_star_fit": 0.045}, cfg) == []


def _lateral_probes(tau_shape, seed=0, samples=4000, amplitude=0.03):
    """A 3D lateral line of probes at 12 mm with -<u'w'> = amplitude^2 sqrt(tau_shape(y)) + noise
    (rho <u'w'> about 0.5 Pa, a quarter of condition 8's rho u*^2, with the default amplitude)."""
    cfg = load_case("condition8", dim=3)
    rng = np.random.default_rng(seed)
    y = np.arange(0.01, 0.23, 0.01)
    pos = np.stack([np.full_like(y, 0.2), y, np.full_like(y, cfg.datum + 0.012)], axis=1)
    a = rng.standard_normal((samples, len(y)))
    b = rng.standard_normal((samples, len(y)))
    c = np.sqrt(np.clip(tau_shape(y), 0, 1))
    u, w = amplitude * a, -amplitude * (c * a + np.sqrt(1 - c ** 2) * b)
    data = ProbeData.from_arrays(3, np.arange(samples) * 0.01, np.arange(samples), pos, np.zeros((0, 2)),
                     {"u": 0.4 + u, "v": 0.0 * u, "w": w}, np.ones_like(u), np.zeros((samples, 0)),
                     np.zeros((samples, 0)))
    stats = analysis.velocity_statistics(data, detrend=True)
    bed = analysis.bed_shear_reynolds(stats, cfg.datum, height=0.012, rho=1000.0)
    noise = analysis.bed_shear_noise(data, cfg.datum, blocks=report.PROBE_BATCHES, height=0.012, rho=1000.0)
    return report._secondary_cells(bed, noise, cfg)


def test_secondary_cells_from_noise_are_not_counted():
    noise = _lateral_probes(lambda y: 0.3 + 0.0 * y)
    assert not noise["secondary_cells_resolved"] and math.isnan(noise["secondary_cells"])
    wavy = _lateral_probes(lambda y: 0.3 + 0.25 * np.cos(2 * np.pi * y / 0.153), samples=16000)
    # the cosine changes sign at y = 38, 115 and 191 mm (the probes from 2 dx = 20 mm count)
    assert wavy["secondary_cells_resolved"] and wavy["secondary_sign_changes_probes"] == 3
    assert wavy["secondary_cells"] == pytest.approx(3 * 0.459 / 0.2, rel=0.01)
    # a lateral trend: its noisy middle crosses the mean many times, but only one change lies
    # between probes that stand out of the noise
    trend = _lateral_probes(lambda y: 0.1 + 2.0 * y, seed=1, samples=16000)
    assert trend["secondary_cells_resolved"] and trend["secondary_sign_changes_probes"] == 1
    # the same wave in a resolved stress of 0.2 % of rho u*^2 (a model that resolves no turbulence)
    faint = _lateral_probes(lambda y: 0.3 + 0.25 * np.cos(2 * np.pi * y / 0.153), samples=16000, amplitude=0.003)
    assert faint["bed_shear_resolved_share"] < report.RESOLVED_SHARE_MIN and not faint["secondary_cells_resolved"]
    assert "below 10 %" in report._probe_cells_not_resolved(faint)


def test_strict_json_writes_null_for_nan(tmp_path):
    io.write_json(tmp_path / "x.json", {"a": float("nan"), "b": [np.float64(1.5), float("inf")], "c": np.int64(3)})
    assert _strict((tmp_path / "x.json").read_text()) == {"a": None, "b": [1.5, None], "c": 3}


@pytest.mark.parametrize("text, value", [
    ("0.02", 0.02), ("3", 3), ("true", True), ("False", False), ("[0.0, -9.81]", [0.0, -9.81]),
    ('"a, b"', "a, b"), ("wendland", "wendland"), ("[[0.2, 0.05], [0.2, 0.06]]", [[0.2, 0.05], [0.2, 0.06]]),
    ('"quote \\" inside"', 'quote " inside')])
def test_set_values_are_toml(text, value):
    assert cli.parse_value(text) == value


def test_sweep_values_split_like_a_toml_array():
    assert cli.parse_values("0.3,0.5,[0,-9.81]") == [0.3, 0.5, [0, -9.81]]
    assert cli.parse_values('"a,b",c') == ["a,b", "c"]
    assert cli.parse_values("wendland,cubic") == ["wendland", "cubic"]
    with pytest.raises(ValueError, match="empty value"):
        cli.parse_values("0.3,,0.5")
    with pytest.raises(ValueError, match="not a valid TOML value"):
        cli.parse_value("[1, 2")


@pytest.mark.parametrize("module", ["case", "instruments.report", "core.export", "studies.sweep", "studies.calibrate",
                                    "studies.tradeoff", "studies.stability", "describe"])
def test_every_entry_point_has_version(module, capsys):
    mod = __import__(f"sphysics_rough.{module}", fromlist=["main"])
    with pytest.raises(SystemExit) as exc:
        mod.main(["--version"])
    assert exc.value.code == 0
    import sphysics_rough
    assert f"sphysics_rough {sphysics_rough.__version__}" in capsys.readouterr().out


def test_list_shows_presets_and_dims(capsys):
    assert case_main(["--list"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert "2,3" in lines["condition8"] and "accurate, 3d" in lines["condition8"] and "--quick" in lines["condition8"]


def test_resume_without_the_case_name(tmp_path, capsys):
    run = tmp_path / "d"
    assert case_main(["dambreak", "--quick", "--until", "0.01", "--output-every", "0.005", "--out", str(run),
                      "--no-progress"]) == 0
    assert case_main(["--resume", str(run), "--until", "0.02", "--no-progress"]) == 0
    assert "resuming" in capsys.readouterr().out
    assert io.read_diagnostics(run).time.iloc[-1] == pytest.approx(0.02, abs=1e-3)
    assert case_main(["still_water", "--resume", str(run), "--until", "0.03", "--no-progress"]) == 2


def test_tools_parse_their_arguments():
    for tool in ("make_condition_cases.py", "make_regression_data.py", "condition_table.py", "gen_specialisations.py",
                 "gen_case_reference.py"):
        proc = subprocess.run([sys.executable, f"tools/{tool}", "--help"], capture_output=True, text=True,
                              cwd=os.path.dirname(os.path.dirname(__file__)), timeout=60)
        assert proc.returncode == 0 and proc.stdout.startswith("usage:"), (tool, proc.stderr[-300:])


def test_importing_the_package_leaves_the_matplotlib_backend_alone():
    code = ("import matplotlib, sys; matplotlib.use('svg');"
            "import sphysics_rough, sphysics_rough.instruments.plotting, sphysics_rough.instruments.report, sphysics_rough.case,"
            " sphysics_rough.studies.sweep, sphysics_rough.studies.tradeoff, sphysics_rough.studies.calibrate;"
            "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["svg", "False"], out.stderr[-500:]


def test_probe_file_truncation_keeps_labels(c8_run, tmp_path):
    import shutil
    from sphysics_rough.core.probes import truncate_after
    src, _ = c8_run
    dst = tmp_path / "probes.h5"
    shutil.copy(src / "probes.h5", dst)
    truncate_after(dst, 200)
    with h5py.File(dst, "r") as fh:
        assert fh["velocity/u"].attrs["units"] == "m s-1"
    vel = xr.open_dataset(dst, engine="h5netcdf", group="velocity")
    assert vel["u"].dims == ("time", "probe")


def test_example_script_runs(tmp_path):
    """examples/quick_condition8.py, shortened: the API, pandas, xarray and the figure."""
    root = os.path.dirname(os.path.dirname(__file__))
    proc = subprocess.run([sys.executable, os.path.join(root, "examples", "quick_condition8.py"), "--until", "0.6",
                           "--out", str(tmp_path / "ex")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-1000:]
    assert "U = " in proc.stdout and "probes: u" in proc.stdout
    assert (tmp_path / "ex" / "example_profile.png").is_file()


def test_xdmf_carries_eddy_viscosity_and_free_surface(c8_run):
    import xml.etree.ElementTree as ET
    run, _ = c8_run
    root = ET.parse(run / export.XDMF_NAME).getroot()
    grid = root.find("Domain").find("Grid").findall("Grid")[-1]
    names = {a.get("Name") for a in grid.findall("Attribute")}
    assert {"eddy_viscosity", "free_surface", "div_r", "pressure", "density", "velocity", "kind", "particle"} <= names


def test_verdict_with_sparse_outputs_and_a_window_off_the_output_times():
    cfg = load_case("condition8")
    t = np.arange(0.0, 30.0 + 1e-9, 2.5)
    flat = pd.DataFrame({"time": t, "bulk_u": 0.43 + 0.0002 * np.sin(t)})
    v = uniform_flow.verdict(cfg, flat, 14.0)   # (14 s is not an output time)
    assert v["steady"], v["verdict"]
    few = uniform_flow.verdict(cfg, flat[flat.time <= 20.0], 17.0)   # 2 outputs in 17-20 s
    assert not few["steady"] and "too few for a trend" in few["verdict"]


@pytest.mark.parametrize("text, value", [(".5", 0.5), ("5.", 5.0), ("007", 7), ("1e-3", 1e-3), ("-2", -2)])
def test_set_numbers_beyond_toml(text, value):
    assert cli.parse_value(text) == value


def test_resume_of_a_run_from_before_the_side_wall_limit_keeps_its_physics():
    from sphysics_rough.core import checkpoint
    cfg = load_case("condition8", dim=3)
    old_toml = cfg.to_toml().replace("sps_side_walls = true\n", "")
    assert checkpoint.config_of({"case_toml": old_toml}).physics.sps_side_walls is False
    assert checkpoint.config_of({"case_toml": cfg.to_toml()}).physics.sps_side_walls is True


def _cross_section(w_of_y, seed=0, batches=8, noise=1e-3, offset=0.0):
    """A synthetic cross-section table (uniform_flow.cross_section_flow's columns): bins of 20 mm
    across a span of 0.22 m and over 0.09 m of depth, w = offset + w_of_y(y) at mid-depth
    (fading to zero at the bed and the surface) plus noise in every batch."""
    rng = np.random.default_rng(seed)
    y = np.arange(0.01, 0.22, 0.02)
    z = np.arange(0.005, 0.09, 0.01)
    rows = []
    for b in range(batches):
        for yy in y:
            for zz in z:
                shape = np.sin(np.pi * zz / 0.09)
                rows.append({"batch": b, "y": yy, "height": zz, "u": 0.4, "v": 0.0,
                             "w": offset + shape * w_of_y(yy) + noise * rng.standard_normal(), "samples": 50})
    return pd.DataFrame(rows)


def test_secondary_flow_from_noise_reports_no_cells():
    for seed in range(5):
        res = analysis.secondary_flow(_cross_section(lambda y: 0.0, seed=seed), 0.09, 0.459, span=0.22)
        assert not res["resolved"] and math.isnan(res["cells_full_width"]) and res["sign_changes"] == 0


def test_secondary_flow_counts_cells_from_the_vertical_velocity():
    # up-flow at the wall, down-flow in the middle, up-flow at the symmetry plane: 2 sign changes
    # over the half width, 4 cells across the full width
    res = analysis.secondary_flow(_cross_section(lambda y: 0.01 * np.cos(2 * np.pi * y / 0.22)), 0.09, 0.459,
                                  span=0.22)
    assert res["resolved"] and res["sign_changes"] == 2
    assert res["cells_full_width"] == pytest.approx(2 * 0.459 / 0.22)
    # a uniform settling of the column is not a current: the same count with an offset of 5 mm/s
    moved = analysis.secondary_flow(_cross_section(lambda y: 0.01 * np.cos(2 * np.pi * y / 0.22), offset=-0.005),
                                    0.09, 0.459, span=0.22)
    assert moved["sign_changes"] == 2
    # three changes: cos(3 pi y / L)
    three = analysis.secondary_flow(_cross_section(lambda y: 0.01 * np.cos(3 * np.pi * y / 0.22)), 0.09, 0.459,
                                    span=0.22)
    assert three["sign_changes"] == 3
    assert three["secondary_max_rel"] == pytest.approx(0.025, rel=0.3)   # ~0.01 m/s against u = 0.4 m/s


def test_one_console_command_dispatches_to_each_job(capsys):
    from sphysics_rough import command
    assert command.main(["--help"]) == 0
    text = capsys.readouterr().out
    assert all(name in text for name in command.SUBCOMMANDS)
    for name in command.SUBCOMMANDS:          # every subcommand is its module's command line
        with pytest.raises(SystemExit) as exc:
            command.main([name, "--help"])
        assert exc.value.code == 0
        assert "usage:" in capsys.readouterr().out
    # a case name alone is `run CASE`: the case runner's --list
    assert command.main(["--list"]) == 0 and "condition8" in capsys.readouterr().out
    assert command.main(["run", "--list"]) == 0 and "condition8" in capsys.readouterr().out


def test_bed_shear_across_width_from_the_modelled_stress():
    """rho (nu_t + nu) dU/dz at 12 mm from bins of u and nu_t: exact for u linear in the height,
    the lateral undulation of dU/dz carried through, the batches' scatter as the uncertainty."""
    rng = np.random.default_rng(3)
    rows = []
    for b in range(6):
        for y in np.arange(0.005, 0.23, 0.01):
            slope = 10.0 * (1 + 0.2 * np.cos(2 * np.pi * y / 0.115))     # dU/dz [1/s], 2 wavelengths
            for z in np.arange(0.005, 0.1, 0.01):
                rows.append({"batch": b, "y": y, "height": z, "u": 0.1 + slope * z + 1e-4 * rng.standard_normal(),
                             "v": 0.0, "w": 0.0, "nu_t": 2e-4 + 1e-3 * z, "samples": 40})
    cs = pd.DataFrame(rows)
    tau = analysis.bed_shear_across_width(cs, height=0.012, nu=1e-6, rho=1000.0)
    y = tau.y.to_numpy()
    want = 1000.0 * (1e-6 + 2e-4 + 1e-3 * 0.012) * 10.0 * (1 + 0.2 * np.cos(2 * np.pi * y / 0.115))
    assert len(tau) == 23 and np.allclose(tau.tau_b, want, rtol=0.01)
    assert np.all(tau.tau_b_se > 0) and np.all(tau.tau_b_se < 0.01 * want)
    cells = analysis.secondary_cells(tau.y, tau.tau_b, 0.459)
    assert cells["crossings"] == 4          # two wavelengths over the span
    with pytest.raises(ValueError, match="nu_t"):
        analysis.bed_shear_across_width(cs.drop(columns="nu_t"))
    with pytest.raises(ValueError, match="both sides"):
        analysis.bed_shear_across_width(cs, height=0.2)


def test_bed_shear_cells_count_only_an_undulation_above_its_noise():
    y = np.arange(0.005, 0.23, 0.01)
    se = np.full(len(y), 0.01)

    def profile(t):
        return pd.DataFrame({"y": y, "tau_b": t, "tau_b_se": se})

    rng = np.random.default_rng(7)
    for _ in range(5):   # noise of the size of its own standard error: no cells
        res = analysis.bed_shear_cells(profile(2.0 + 0.01 * rng.standard_normal(len(y))), 0.459, 0.23, batches=8)
        assert not res["resolved"] and math.isnan(res["cells_full_width"])
    # two wavelengths over the half width, 10 % against 0.5 % noise: 4 changes, 4 x 0.459 / 0.23 cells
    wave = 2.0 * (1 + 0.1 * np.cos(2 * np.pi * y / 0.115))
    res = analysis.bed_shear_cells(profile(wave), 0.459, 0.23, batches=8)
    assert res["resolved"] and res["sign_changes"] == 4
    assert res["cells_full_width"] == pytest.approx(4 * 0.459 / 0.23)
    # the side wall's layer is not a cell: a low first bin alone counts once without the exclusion
    wall = np.where(y < 0.01, 0.5, 2.0) + 0.01 * rng.standard_normal(len(y))
    assert analysis.bed_shear_cells(profile(wall), 0.459, 0.23, batches=8, min_run=1)["sign_changes"] >= 1
    assert not analysis.bed_shear_cells(profile(wall), 0.459, 0.23, batches=8, wall_layer=0.02)["resolved"]


def test_secondary_flow_ignores_a_bin_that_stray_particles_visit():
    cs = _cross_section(lambda y: 0.01 * np.cos(2 * np.pi * y / 0.22))
    base = analysis.secondary_flow(cs, 0.09, 0.459, span=0.22)
    stray = pd.DataFrame([{"batch": b, "y": -0.01, "height": 0.085, "u": 0.3, "v": 0.2, "w": 0.2, "samples": 1}
                          for b in range(8)])
    res = analysis.secondary_flow(pd.concat([cs, stray], ignore_index=True), 0.09, 0.459, span=0.22)
    assert res["secondary_max_rel"] == pytest.approx(base["secondary_max_rel"])
    assert res["sign_changes"] == base["sign_changes"] == 2


def test_coarsened_cross_section_weights_the_fine_bins_by_their_samples():
    from sphysics_rough.instruments import uniform_flow
    cell = 0.01
    rows = [{"batch": b, "y": (iy + 0.5) * cell, "height": (iz + 0.5) * cell, "u": 0.1 * iy + 0.01 * iz + b,
             "v": 0.0, "w": float(iy - iz), "nu_t": 1e-4 * (1 + iz), "samples": 1 + iy + 2 * iz}
            for b in range(2) for iy in range(4) for iz in range(4)]
    fine = pd.DataFrame(rows)
    coarse = uniform_flow.coarsen_cross_section(fine, cell, 2)
    assert len(coarse) == 2 * 2 * 2 and list(coarse.columns) == list(fine.columns)
    one = coarse[(coarse.batch == 1) & np.isclose(coarse.y, 0.03) & np.isclose(coarse.height, 0.01)].iloc[0]
    part = fine[(fine.batch == 1) & (fine.y > 0.02) & (fine.height < 0.02)]
    assert one.samples == part.samples.sum()
    for c in ("u", "w", "nu_t"):
        assert one[c] == pytest.approx(np.average(part[c], weights=part.samples), rel=1e-12)
    with pytest.raises(ValueError, match="factor"):
        uniform_flow.coarsen_cross_section(fine, cell, 0)
