"""Smoke vorticity (curl v) and vorticity confinement against analytic flows (issue 12, section 1).

omega = curl v is +2 Omega for a rigid rotation with angular velocity Omega, and vorticity
confinement (Fedkiw et al. 2001) must feed a vortex: a_vc = eps N x omega points along the swirl,
so its power sum m a.v is positive. Both fail with the cross product in the wrong order.
"""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from volcano_sph.backends import get_backend
from volcano_sph.kernels import KERNELS

R0 = 0.05
H = 2.0 * R0
M = 1.0 * R0 ** 3  # rest density 1 kg/m^3 on the lattice (the ratio matters, not the value)


def _lattice(n):
    g = (np.arange(n) - (n - 1) / 2) * R0
    return np.ascontiguousarray(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3))


def _csr(x):
    pairs = cKDTree(x).query_ball_point(x, H)
    start = np.zeros(len(x) + 1, np.int64)
    start[1:] = np.cumsum([len(p) for p in pairs])
    idx = np.concatenate([np.asarray(p, np.int64) for p in pairs])
    return start, idx


def _density(x, start, idx):
    W = KERNELS["cubic_spline"][0]
    rho = np.zeros(len(x))
    for i in range(len(x)):
        for j in idx[start[i]:start[i + 1]]:
            rho[i] += M * W(float(np.linalg.norm(x[i] - x[j])), H)
    return rho


@pytest.fixture(scope="module")
def block():
    x = _lattice(14)
    start, idx = _csr(x)
    return x, start, idx, _density(x, start, idx)


@pytest.mark.parametrize("omega", [3.0, -3.0])
def test_vorticity_of_a_rigid_rotation_is_twice_the_angular_velocity(block, omega):
    x, start, idx, rho = block
    b = get_backend("cpu", "cubic_spline")
    v = np.ascontiguousarray(np.cross(np.array([0.0, 0.0, omega]), x))
    om = np.zeros_like(x)
    b.smoke_vorticity(x, v, rho, M, (start, idx), H, om)
    inner = np.all(np.abs(x) < np.abs(x).max() - H, axis=1)  # full kernel support
    assert inner.sum() > 100
    wz = om[inner, 2]
    assert np.all(np.abs(wz - 2.0 * omega) <= 0.05 * abs(2.0 * omega)), (wz.min(), wz.max())
    assert np.abs(om[inner, :2]).max() <= 1e-9 * abs(omega)


def test_vorticity_confinement_feeds_a_vortex(block):
    """A Lamb-Oseen vortex column along z: the confinement force does positive work on it."""
    x, start, idx, rho = block
    b = get_backend("cpu", "cubic_spline")
    gam, rc = 0.2, 3.0 * R0  # circulation [m^2/s], core radius [m]
    r2 = x[:, 0] ** 2 + x[:, 1] ** 2
    vt_over_r = gam / (2 * np.pi) * (1.0 - np.exp(-r2 / rc ** 2)) / np.maximum(r2, 1e-30)
    v = np.ascontiguousarray(np.stack([-x[:, 1] * vt_over_r, x[:, 0] * vt_over_r, np.zeros(len(x))], 1))
    om = np.zeros_like(x)
    b.smoke_vorticity(x, v, rho, M, (start, idx), H, om)
    a = np.zeros_like(x)
    # no pressure (c2 = 0), no drag, no buoyancy: confinement alone
    b.smoke_accel(x, v, rho, om, M, 1.0, 0.0, 0.05, 0.0, (0.0, 0.0, 0.0), (start, idx), H, a)
    inner = np.all(np.abs(x) < np.abs(x).max() - 2 * H, axis=1)
    power = float(np.sum(M * np.einsum("ij,ij->i", a[inner], v[inner])))
    swirl = np.einsum("ij,ij->i", a[inner], v[inner]) / np.maximum(np.linalg.norm(v[inner], axis=1), 1e-30)
    assert power > 0.0
    # along the swirl almost everywhere in the core region, not only on average
    core = np.hypot(x[inner, 0], x[inner, 1]) < 2.5 * rc
    assert np.mean(swirl[core] > 0) > 0.9
