"""Kernel moments on lattices, symmetry, positivity and compact support, for every kernel."""
import numpy as np
import pytest

from volcano_sph.backends.cpu import KERNELS
from volcano_sph.kernels import KERNELS as PY_KERNELS


def lattice(r0, h, offset=(0.0, 0.0, 0.0)):
    n = int(np.ceil(h / r0)) + 2
    g = np.arange(-n, n + 1) * r0
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1) + np.asarray(offset)


# Lattice quadrature error of sum_j W V_j - 1 for a particle on the lattice (measured, stated here as
# the bound): Wendland C2 needs more neighbours than the cubic spline at h = 2 r0.
UNITY_TOL = {("cubic_spline", 2.0): 1e-4, ("cubic_spline", 3.0): 3e-3, ("cubic_spline", 4.0): 2e-4,
             ("wendland_c2", 2.0): 0.04, ("wendland_c2", 3.0): 4e-3, ("wendland_c2", 4.0): 1e-3}


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
@pytest.mark.parametrize("factor", [2.0, 3.0, 4.0])
def test_partition_of_unity_and_zero_gradient_on_lattice(name, factor):
    W, F = KERNELS[name]
    r0 = 0.01
    h = factor * r0
    pts = lattice(r0, h)
    r = np.linalg.norm(pts, axis=1)
    V = r0 ** 3
    s = sum(W(rr, h) for rr in r) * V
    g = sum(F(rr, h) * p for rr, p in zip(r, -pts)) * V  # grad_x sum_j W(x - x_j) V at x = 0
    assert abs(s - 1.0) < UNITY_TOL[(name, factor)], (name, factor, s)
    assert np.linalg.norm(g) * h < 1e-12


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
def test_moments_off_lattice_with_many_neighbours(name):
    # a point between lattice sites: the moments are only approximate, and good with h = 4 r0
    W, F = KERNELS[name]
    r0, h = 0.01, 0.04
    pts = lattice(r0, h, (0.3 * r0, 0.1 * r0, -0.2 * r0))
    r = np.linalg.norm(pts, axis=1)
    s = sum(W(rr, h) for rr in r) * r0 ** 3
    g = sum(F(rr, h) * p for rr, p in zip(r, -pts)) * r0 ** 3
    assert abs(s - 1.0) < 1e-3
    assert np.linalg.norm(g) * h < 6e-3


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
def test_normalised_integral(name):
    # radial integral of W over the ball = 1 to quadrature accuracy (independent of any lattice)
    W, _ = KERNELS[name]
    h = 1.0
    r = np.linspace(0, h, 20001)
    w = np.array([W(rr, h) for rr in r])
    integral = np.trapezoid(4 * np.pi * r ** 2 * w, r)
    assert abs(integral - 1.0) < 1e-6


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
def test_positive_compact_antisymmetric_gradient(name):
    W, F = KERNELS[name]
    h = 0.05
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = rng.uniform(-1.2 * h, 1.2 * h, 3)
        r = np.linalg.norm(x)
        assert W(r, h) >= 0.0
        if r >= h:
            assert W(r, h) == 0.0 and F(r, h) == 0.0
        # grad_i W(x_i - x_j) = F x_ij = -grad_j: antisymmetric by construction; check F is finite
        gi, gj = F(r, h) * x, F(r, h) * (-x)
        assert np.allclose(gi, -gj) and np.all(np.isfinite(gi))
    # gradient factor equals the numerical derivative of W
    for r in np.linspace(0.01 * h, 0.99 * h, 50):
        d = (W(r + 1e-7 * h, h) - W(r - 1e-7 * h, h)) / (2e-7 * h)
        assert np.isclose(F(r, h) * r, d, rtol=1e-5, atol=1e-6 * abs(W(0, h)) / h)
