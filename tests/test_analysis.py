"""Instrument analysis on synthetic signals with known answers, and the reference laws."""
from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pytest

from sphysics_rough.instruments import analysis, reference
from sphysics_rough.core.probes import ProbeData


def _probe_data(time, positions, u, w, eta=None, wave_positions=None):
    m = len(time)
    eta = np.zeros((m, 0)) if eta is None else eta
    return ProbeData.from_arrays(dim=2, time=np.asarray(time), step=np.arange(m), velocity_position=np.asarray(positions),
                     wave_position=np.zeros((0, 1)) if wave_positions is None else np.asarray(wave_positions),
                     velocity={"u": u, "w": w}, coverage=np.ones_like(u), eta=eta, eta_lowpass=eta)


@pytest.mark.parametrize("offset", [0.0, 0.004])
def test_log_law_fit_recovers_u_star_ks_and_offset(offset):
    """A rough log-law profile with u* = 0.044 m/s, ks = 22 mm, its origin 4 mm below the
    nominal datum: the fit returns all three within 1 %."""
    y = np.array([0.004, 0.006, 0.008, 0.01, 0.012, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06])
    u = reference.rough_log_law(y + offset, 0.044, 0.022)
    fit = analysis.fit_log_law(y, u, fit_offset=True)
    assert abs(fit["u_star"] / 0.044 - 1) < 0.01
    assert abs(fit["ks"] / 0.022 - 1) < 0.01
    assert abs(fit["offset"] - offset) < 0.01 * max(offset, 0.004)


def test_log_law_fit_without_offset_and_noise():
    rng = np.random.default_rng(3)
    y = np.linspace(0.005, 0.06, 30)
    u = reference.rough_log_law(y, 0.05, 0.03) + rng.normal(0, 1e-4, y.size)
    fit = analysis.fit_log_law(y, u, fit_offset=False)
    assert fit["offset"] == 0.0
    assert abs(fit["u_star"] / 0.05 - 1) < 0.01 and abs(fit["ks"] / 0.03 - 1) < 0.03


def _correlated_surface(positions, sigma, l0, n_modes=400, n_times=6000, dt=0.01, seed=1):
    """eta(x, t) = sum_m cos(k_m x - omega_m t + phi_m) with k_m at the quantiles of
    N(2 pi / L0, 1 / sigma^2): its spatial correlation is E[cos(k r)] = exp(-r^2/(2 sigma^2)) cos(2 pi r / L0)."""
    rng = np.random.default_rng(seed)
    nd = NormalDist(2 * np.pi / l0, 1.0 / sigma)
    k = np.array([nd.inv_cdf((m + 0.5) / n_modes) for m in range(n_modes)])
    omega = rng.uniform(2.0, 60.0, n_modes)
    phase = rng.uniform(0, 2 * np.pi, n_modes)
    t = np.arange(n_times) * dt
    arg = k[None, :, None] * positions[None, None, :] - omega[None, :, None] * t[:, None, None] + phase[None, :, None]
    return t, 1e-3 * np.cos(arg).sum(axis=1) / np.sqrt(n_modes)


def test_correlation_fit_recovers_sigma_and_l0():
    """Synthetic elevation signals at 8 probes with W(r) of sigma = 60 mm, L0 = 80 mm: the pair
    correlations and their fit return sigma and L0 within 5 %."""
    sigma, l0 = 0.06, 0.08
    x = np.array([0.0, 0.01, 0.025, 0.045, 0.07, 0.1, 0.135, 0.175])
    t, eta = _correlated_surface(x, sigma, l0)
    data = _probe_data(t, np.zeros((0, 2)), np.zeros((len(t), 0)), np.zeros((len(t), 0)), eta=eta,
                       wave_positions=x[:, None])
    pairs = analysis.spatial_correlation(data)
    assert len(pairs) == 8 * 7 // 2 + 1
    fit = analysis.fit_correlation(pairs.r, pairs.W)
    assert abs(fit["sigma"] / sigma - 1) < 0.05, fit
    assert abs(fit["L0"] / l0 - 1) < 0.05, fit
    assert "Horoshenkov" in fit["convention"]


def test_correlation_fit_on_exact_points():
    r = np.linspace(0, 0.2, 15)
    fit = analysis.fit_correlation(r, analysis.correlation_model(r, 0.05, 0.12))
    assert abs(fit["sigma"] / 0.05 - 1) < 1e-6 and abs(fit["L0"] / 0.12 - 1) < 1e-6


def test_velocity_statistics_reynolds_stress_and_bed_shear():
    """Correlated fluctuations u' = a s, w' = -b s + c n: rms and -<u'w'> = a b <s^2> are
    recovered; the bed shear at 12 mm interpolates between probes."""
    rng = np.random.default_rng(5)
    m = 200000
    s, n = rng.standard_normal(m), rng.standard_normal(m)
    heights = np.array([0.008, 0.016, 0.03])
    a, b, c = 0.05, 0.02, 0.01
    scale = np.array([1.0, 0.5, 0.25])          # stress falls with height
    u = 0.3 + a * s[:, None] * scale
    w = (-b * s[:, None] + c * n[:, None]) * scale
    data = _probe_data(np.arange(m) * 0.01, np.c_[np.full(3, 0.2), 0.05 + heights], u, w)
    st = analysis.velocity_statistics(data)
    uw_exact = a * b * scale ** 2
    assert np.allclose(st.uw, uw_exact, rtol=0.02)
    assert np.allclose(st.u_rms, a * scale, rtol=0.01)
    assert np.allclose(st.w_mean, 0.0, atol=5 * b / np.sqrt(m))   # 5 standard errors
    bed = analysis.bed_shear_reynolds(st, datum=0.05, height=0.012)
    expected = 1000 * np.interp(0.012, heights, uw_exact)
    assert len(bed) == 1 and abs(bed.tau_b.iloc[0] / expected - 1) < 0.02


def test_total_stress_extrapolates_linear_profile():
    depth = 0.1
    y = np.linspace(0.01, 0.09, 9)
    prof = {"height": y, "uw": 0.044 ** 2 * (1 - y / depth), "u_mean": np.full_like(y, 0.4)}
    import pandas as pd
    res = analysis.bed_shear_total(pd.DataFrame(prof), depth)
    assert abs(res["u_star"] / 0.044 - 1) < 1e-9


def test_bulk_velocity_and_maximum():
    y = np.linspace(0.0, 0.1, 101)
    u = 0.4 - 20.0 * (y - 0.07) ** 2   # peaks at y = 0.07
    assert abs(analysis.bulk_velocity(y, np.full_like(y, 0.3), 0.1) - 0.3) < 1e-12
    assert abs(analysis.max_velocity_height(y, u) - 0.07) < 1e-12


def test_spectrum_finds_the_wave_frequency_and_parseval():
    t = np.arange(20000) * 0.01
    eta = 1e-3 * np.sin(2 * np.pi * 3.0 * t)[:, None]
    f, psd = analysis.elevation_spectrum(t, eta)
    assert abs(f[np.argmax(psd[:, 0])] - 3.0) < 2 * (f[1] - f[0])
    assert abs(np.trapezoid(psd[:, 0], f) / np.var(eta) - 1) < 0.05


def test_secondary_cells_from_lateral_undulation():
    """tau(y) = tau_0 (1 + 0.3 cos(2 pi y / lambda)) over the half width 0.23 m with lambda = 2 B / 6:
    6 cells across B = 0.459 m."""
    width = 0.459
    y = np.arange(0.0, 0.2301, 0.005)
    lam = 2 * width / 6
    tau = 1.9 * (1 + 0.3 * np.cos(2 * np.pi * y / lam + 0.3))
    res = analysis.secondary_cells(y, tau, width)
    assert abs(res["cells"] - 6) < 1.0
    assert abs(res["amplitude_rel"] - 0.3) < 0.02


def test_reference_laws_and_data():
    table = reference.flume_conditions()
    assert list(table.condition) == list(range(1, 9))
    row = reference.flume_condition(8)
    assert row.depth_mm == 100 and row.shear_velocity_m_s == 0.044
    hor = reference.horoshenkov2013()
    assert len(hor) == 16 and hor.rms_elevation_mm.between(0.1, 1.0).all()
    assert abs(reference.rough_log_law(0.022, 0.044, 0.022) - 8.5 * 0.044) < 1e-15
    assert abs(reference.log_wake_law(0.1, 0.044, 0.022, 0.1) - reference.rough_log_law(0.1, 0.044, 0.022)
               - 0.044 * 2 * 0.2 / 0.41) < 1e-12
    # the flume literature's y is vertical: its vertical intensity v_rms/u* = 1.27 is this package's w
    # (z vertical), its lateral w_rms/u* = 1.63 this package's v
    assert abs(reference.nezu_intensity(0.0, 0.1, 0.05, "w") - 1.27 * 0.05) < 1e-15
    assert abs(reference.nezu_intensity(0.0, 0.1, 0.05, "v") - 1.63 * 0.05) < 1e-15
    assert abs(reference.nezu_intensity(0.0, 0.1, 0.05, "u") - 2.30 * 0.05) < 1e-15
    assert reference.reynolds_stress_linear(0.1, 0.1, 0.05) == 0.0
    xi = np.array([0.01, 0.5, 1.0])
    lm = reference.mixing_length_nezu_rodi(xi * 0.1, 0.1)
    assert abs(lm[0] / (0.41 * 0.001) - 1) < 0.01 and lm[2] == 0.0
    with pytest.raises(ValueError, match="condition"):
        reference.flume_condition(9)


def test_detrended_fluctuations_remove_a_drift():
    """A sine of amplitude a on a linear drift: with detrend the rms is a / sqrt(2) and the drift
    rate is returned; without, the drift inflates the rms."""
    t = np.arange(0, 10, 0.01)
    eta = (0.1 - 6e-4 * t + 5e-4 * np.sin(2 * np.pi * 2.0 * t))[:, None] * np.ones((1, 3))
    data = _probe_data(t, np.zeros((0, 2)), np.zeros((len(t), 0)), np.zeros((len(t), 0)), eta=eta,
                       wave_positions=np.array([[0.0], [0.01], [0.02]]))
    flat = analysis.surface_statistics(data, detrend=True)
    assert np.allclose(flat.rms, 5e-4 / np.sqrt(2), rtol=0.01) and np.allclose(flat.drift, -6e-4, rtol=0.01)
    raw = analysis.surface_statistics(data)
    assert np.all(raw.rms > 3 * flat.rms)


def test_table_3_1_rows_against_the_rough_log_law():
    """The depth mean of the rough log law with a row's u* and ks (y above the zero datum, from
    the datum to the surface) against the row's U: condition 8 is consistent (within 1 %), the
    shallow conditions 1 and 2 are not (their log law gives 10-12 % less than U), so no profile can
    match both their U and their log law; docs/three-d.md (the 2D profile shape). This pins the
    mapping: heights above the datum, ks and h in metres, U the depth mean."""
    from sphysics_rough.case import load_case
    from sphysics_rough.instruments.reference import rough_log_law

    def implied(cond):
        cfg = load_case(f"condition{cond}")
        fl, h = cfg.flow, cfg.geometry.fill_depth
        y = np.linspace(1e-6, h, 40001)
        u = np.maximum(rough_log_law(y, fl.measured_u_star, fl.measured_ks), 0.0)
        return float(u.mean()) / fl.measured_u - 1.0

    assert abs(implied(8)) < 0.01
    assert implied(2) < -0.10 and implied(1) < -0.08


def test_intensities_against_nezu_score_the_outer_band_only():
    import pandas as pd
    depth, u_star = 0.1, 0.044
    y = np.linspace(0.005, 0.095, 19)
    law = {c: reference.NEZU_INTENSITY[c] * np.exp(-y / depth) * u_star for c in ("u", "w")}
    # u on the law in the band and far off outside it; w 20 % low everywhere
    inside = (y >= 0.02 - 1e-12) & (y <= 0.08 + 1e-12)   # 0.2-0.8 h: 13 of the 19 probes
    u = np.where(inside, law["u"], 5.0 * law["u"])
    prof = pd.DataFrame({"height": y, "u_rms": u, "w_rms": 0.8 * law["w"]})
    res = analysis.intensities_against_nezu(prof, depth, u_star).set_index("component")
    assert list(res.index) == ["u", "w"]
    assert res.loc["u", "max_deviation"] < 1e-12 and abs(res.loc["u", "mean_ratio"] - 1) < 1e-12
    assert abs(res.loc["w", "mean_ratio"] - 0.8) < 1e-12 and abs(res.loc["w", "max_deviation"] - 0.2) < 1e-12
    assert res.loc["u", "points"] == 13 == inside.sum()
    with pytest.raises(ValueError, match="u_star"):
        analysis.intensities_against_nezu(prof, depth, 0.0)
    with pytest.raises(ValueError, match="band"):
        analysis.intensities_against_nezu(prof, depth, u_star, band=(0.8, 0.2))


def test_stress_against_linear_gives_the_largest_relative_deviation():
    import pandas as pd
    depth, u_star = 0.1, 0.044
    y = np.linspace(0.01, 0.09, 9)
    exact = u_star ** 2 * (1 - y / depth)
    bump = np.where(np.isclose(y, 0.05), 1.1, 1.0)   # +10 % at mid-depth only
    res = analysis.stress_against_linear(pd.DataFrame({"height": y, "total": exact * bump}), depth, u_star)
    assert res["points"] == 7 and abs(res["max_deviation"] - 0.1) < 1e-12
    assert abs(res["mean_ratio"] - (1 + 0.1 / 7)) < 1e-12
