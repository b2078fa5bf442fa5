"""Kernel properties in 2D and 3D: normalisation, moments, gradient, compact support."""
import math

import numpy as np
import pytest

import sphysics_rough as sr

EPS = np.finfo(float).eps
CASES = [(k, d) for k in ("cubic", "wendland") for d in (2, 3)]


def radial_integral(kernel, dim, h, power, use_f=False):
    """int over R^dim of W(r) r^power (or F(r) r^power) by Gauss-Legendre on each polynomial piece."""
    x, wq = np.polynomial.legendre.leggauss(20)
    total = 0.0
    for a, b in ((0.0, h), (h, 2 * h)):  # the cubic spline changes branch at r = h
        r = 0.5 * (b - a) * x + 0.5 * (b + a)
        w, f = sr.kernel_eval(kernel, dim, h, r)
        g = f if use_f else w
        shell = 2 * math.pi * r if dim == 2 else 4 * math.pi * r**2
        total += 0.5 * (b - a) * np.sum(wq * g * r**power * shell)
    return total


@pytest.mark.parametrize("kernel,dim", CASES)
def test_normalisation_to_one(kernel, dim):
    h = 0.013
    assert abs(radial_integral(kernel, dim, h, 0) - 1.0) < 1e-10


@pytest.mark.parametrize("kernel,dim", CASES)
def test_gradient_moment_is_minus_identity(kernel, dim):
    # int x_a d_b W dV = -delta_ab; with grad W = F r: int F x_a x_b = -delta_ab, i.e. int F r^2 = -dim
    h = 0.7
    assert abs(radial_integral(kernel, dim, h, 2, use_f=True) + dim) < 1e-10


@pytest.mark.parametrize("kernel,dim", CASES)
def test_first_moment_zero_on_offset_grid(kernel, dim):
    # Cartesian midpoint sum around an off-lattice centre: sum W = 1 and sum (x - x0) W = 0
    h = 1.0
    n = 120 if dim == 2 else 48
    dx = 4.4 * h / n
    axes = [-2.2 * h + (np.arange(n) + 0.5) * dx] * dim
    pts = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    x0 = np.array([0.0123, -0.0311, 0.02][:dim])
    rel = pts - x0
    w, _ = sr.kernel_eval(kernel, dim, h, np.linalg.norm(rel, axis=1))
    vol = dx**dim
    assert abs(np.sum(w) * vol - 1.0) < 2e-3
    assert np.all(np.abs(rel.T @ w * vol) < 1e-6)


@pytest.mark.parametrize("kernel,dim", CASES)
def test_gradient_matches_central_difference(kernel, dim):
    h = 0.5
    r = np.linspace(0.01, 1.99, 397) * h
    step = 1e-6 * h
    wp, _ = sr.kernel_eval(kernel, dim, h, r + step)
    wm, _ = sr.kernel_eval(kernel, dim, h, r - step)
    _, f = sr.kernel_eval(kernel, dim, h, r)
    dwdr = (wp - wm) / (2 * step)
    scale = np.max(np.abs(dwdr))
    assert np.max(np.abs(f * r - dwdr)) < 1e3 * math.sqrt(EPS) * scale


@pytest.mark.parametrize("kernel,dim", CASES)
def test_compact_support_and_positivity(kernel, dim):
    h = 0.3
    r_out = np.array([2.0, 2.0 + 1e-12, 2.5, 10.0]) * h
    w, f = sr.kernel_eval(kernel, dim, h, r_out)
    assert np.all(w == 0.0) and np.all(f == 0.0)
    r_in = np.linspace(0.0, 1.999, 200) * h
    w, f = sr.kernel_eval(kernel, dim, h, r_in)
    assert np.all(w > 0.0)
    assert np.all(f[1:] < 0.0)  # monotonically decreasing


def test_exact_normalisation_constants():
    h = 0.1
    w, _ = sr.kernel_eval("wendland", 2, h, np.array([0.0]))
    assert w[0] == pytest.approx(7 / (4 * math.pi * h**2), rel=100 * EPS)
    w, _ = sr.kernel_eval("wendland", 3, h, np.array([0.0]))
    assert w[0] == pytest.approx(21 / (16 * math.pi * h**3), rel=100 * EPS)
    w, _ = sr.kernel_eval("cubic", 2, h, np.array([0.0]))
    assert w[0] == pytest.approx(10 / (7 * math.pi * h**2), rel=100 * EPS)
    w, _ = sr.kernel_eval("cubic", 3, h, np.array([0.0]))
    assert w[0] == pytest.approx(1 / (math.pi * h**3), rel=100 * EPS)


def test_bad_kernel_arguments_raise():
    with pytest.raises(ValueError, match="kernel"):
        sr.kernel_eval("gaussian", 2, 0.1, np.array([0.0]))
    with pytest.raises(ValueError, match="dim"):
        sr.kernel_eval("wendland", 4, 0.1, np.array([0.0]))
    with pytest.raises(ValueError, match="h"):
        sr.kernel_eval("wendland", 2, -0.1, np.array([0.0]))
