"""Kernels against references that do not come from the kernel's own symmetry: normalisation by
quadrature, the gradient factor F against finite differences of W (pointwise and summed over a
lattice), the first-moment condition -sum_j V x_j (x) grad W = I that makes the SPH gradient of a
linear field right, the sign of F, compact support, for every kernel."""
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

# Lattice quadrature error of the first moment M = -sum_j V x_j (x) x_j F(r_j) against I (continuum:
# -int x (x) grad W dV = I int W dV = I). Measured on the lattice: cubic 2.00e-2 / 1.01e-2 / 4.9e-5,
# Wendland 1.77e-2 / 6.2e-4 / 5.9e-4 at h = 2 / 3 / 4 r0; the bounds are ~1.3x that. A 1 % error
# in the scale of F (a wrong prefactor) of either sign fails h = 4 r0 for both kernels; at h = 3 r0
# the cubic spline's lattice bias (+1.01e-2) hides F x 0.99 (and only F x 1.01 fails there).
LINEAR_TOL = {("cubic_spline", 2.0): 0.026, ("cubic_spline", 3.0): 0.013, ("cubic_spline", 4.0): 1e-4,
              ("wendland_c2", 2.0): 0.023, ("wendland_c2", 3.0): 1e-3, ("wendland_c2", 4.0): 1e-3}


def first_moment(F, pts, h, V):
    """M_ab = -sum_j V x_ja x_jb F(|x_j|): the SPH gradient of f = a . x at the origin is M a."""
    r = np.linalg.norm(pts, axis=1)
    Fv = np.array([F(rr, h) for rr in r])
    return -np.einsum("j,ja,jb->ab", Fv * V, pts, pts)


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
@pytest.mark.parametrize("factor", [2.0, 3.0, 4.0])
def test_partition_of_unity_and_gradient_of_a_linear_field_on_lattice(name, factor):
    W, F = KERNELS[name]
    r0 = 0.01
    h = factor * r0
    pts = lattice(r0, h)
    r = np.linalg.norm(pts, axis=1)
    V = r0 ** 3
    s = sum(W(rr, h) for rr in r) * V
    assert abs(s - 1.0) < UNITY_TOL[(name, factor)], (name, factor, s)
    # the SPH gradient sum_j V f_j grad W(0 - x_j) of f = a . x must return a: this needs F scaled
    # right against W (a symmetric lattice makes only the constant part vanish, not this one)
    M = first_moment(F, pts, h, V)
    err = np.abs(M - np.eye(3)).max()
    assert err < LINEAR_TOL[(name, factor)], (name, factor, err)
    a = np.array([0.3, -1.2, 2.0])
    grad = sum(F(rr, h) * (a @ p) * (-p) for rr, p in zip(r, pts)) * V
    assert np.allclose(grad, a, rtol=0, atol=LINEAR_TOL[(name, factor)] * np.abs(a).sum())


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
def test_summed_gradient_off_lattice_is_the_derivative_of_the_summed_kernel(name):
    # between lattice sites grad_x sum_j W(x - x_j) V is not zero; it must equal the central
    # difference of the sum itself (sign and direction of x_ij = x_i - x_j included); measured
    # agreement 1e-9 relative, bound 1e-6
    W, F = KERNELS[name]
    r0, h = 0.01, 0.03
    pts = lattice(r0, h)
    V = r0 ** 3

    def s(x):
        return sum(W(rr, h) for rr in np.linalg.norm(x - pts, axis=1)) * V

    for frac in ([0.3, 0.1, -0.2], [0.45, 0.45, 0.45], [0.45, 0.0, 0.0]):
        x0 = np.asarray(frac) * r0
        d = x0 - pts
        g = sum(F(rr, h) * dd for rr, dd in zip(np.linalg.norm(d, axis=1), d)) * V
        eps = 1e-6 * h
        fd = np.array([(s(x0 + eps * e) - s(x0 - eps * e)) / (2 * eps) for e in np.eye(3)])
        assert np.linalg.norm(fd) * h > 1e-3  # really off the symmetric points
        assert np.abs(g - fd).max() <= 1e-6 * np.linalg.norm(fd), (name, frac, g, fd)


@pytest.mark.parametrize("name", sorted(PY_KERNELS))
def test_moments_off_lattice_with_many_neighbours(name):
    # a point between lattice sites: the moments are only approximate, and good with h = 4 r0
    # (measured: unity 1.2e-6 / 8.7e-5, first moment 2.8e-4 / 3.2e-4 for cubic / Wendland)
    W, F = KERNELS[name]
    r0, h = 0.01, 0.04
    pts = lattice(r0, h, (0.3 * r0, 0.1 * r0, -0.2 * r0))
    r = np.linalg.norm(pts, axis=1)
    s = sum(W(rr, h) for rr in r) * r0 ** 3
    assert abs(s - 1.0) < 2e-4
    assert np.abs(first_moment(F, pts, h, r0 ** 3) - np.eye(3)).max() < 1e-3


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
def test_positive_compact_decreasing_and_gradient_is_dW_dr(name):
    W, F = KERNELS[name]
    h = 0.05
    rng = np.random.default_rng(1)
    for _ in range(200):
        x = rng.uniform(-1.2 * h, 1.2 * h, 3)
        r = np.linalg.norm(x)
        assert W(r, h) >= 0.0
        if r >= h:
            assert W(r, h) == 0.0 and F(r, h) == 0.0
    # W falls monotonically to 0 at the support: F < 0 inside, so grad_i W = F x_ij points from i
    # towards j (up the kernel), and W is continuous at the support edge
    rs = np.linspace(0.0, h * (1 - 1e-9), 2001)
    assert all(F(r, h) < 0.0 for r in rs)
    ws = np.array([W(r, h) for r in rs])
    assert np.all(np.diff(ws) < 0.0) and ws[-1] < 1e-12 * ws[0]
    # gradient factor equals the numerical derivative of W
    for r in np.linspace(0.01 * h, 0.99 * h, 50):
        d = (W(r + 1e-7 * h, h) - W(r - 1e-7 * h, h)) / (2e-7 * h)
        assert np.isclose(F(r, h) * r, d, rtol=1e-5, atol=1e-6 * abs(W(0, h)) / h)
