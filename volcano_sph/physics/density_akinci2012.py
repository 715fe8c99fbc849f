"""SPH density summation with boundary particles, eq (7) of Zhang et al. 2017.

rho_i = sum_j m_j W_ij + sum_b psi_b W_ib  with psi_b = rho0 * V_b and V_b = 1 / sum_k W_bk
(Akinci et al. 2012, ACM TOG 31(4), eq 4-5): the boundary contribution uses the boundary
particle's *volume* so that irregular or multi-layer sampling does not over-count.
Units: m [kg], psi [kg], W [1/m^3] -> rho [kg/m^3].

Multi-layer walls (our choice, documented): Akinci's V_b = 1/sum_k W_bk is derived for a single
sampled layer; with >= 2 layers (needed against leakage) an inner-layer particle misses only the
fluid half-space, so V_b comes out ~1.18 r0^3 on a flat wall and the fluid beside it is over-dense
by several percent, which PCISPH cannot remove and which drives its iteration unstable.
We keep Akinci's volumes (irregular sampling stays handled) and scale psi_b = gamma rho0 V_b with
a gamma calibrated once on a flat wall of the same layer count so that the first fluid layer at
rest spacing has exactly rho0 (``akinci_gamma``); the same idea as the gamma factor of
Band et al. 2018 (MLS pressure boundaries), computed here instead of tuned.
"""
import math

from ..neighbors import min_image
from ..stages import Stage


def density_i(i, x, m, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, W):
    """Density of fluid particle i at positions ``x`` [kg/m^3] (eq 7)."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    rho = m[i] * W(0.0, h)
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        rho += m[j] * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)  # eq (7), fluid term
    for k in range(bnb_start[i], bnb_start[i + 1]):
        b = bnb_idx[k]
        d0 = min_image(xi0 - xb[b, 0], per[0])
        d1 = min_image(xi1 - xb[b, 1], per[1])
        d2 = min_image(xi2 - xb[b, 2], per[2])
        rho += psi_b[b] * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)  # eq (7), boundary term
    return rho


def kernel_sum_i(i, xb, nb_start, nb_idx, h, per, W):
    """sum_k W(x_i - x_k) over the listed neighbours k plus self [1/m^3] (for Akinci volumes)."""
    s = W(0.0, h)
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xb[i, 0] - xb[j, 0], per[0])
        d1 = min_image(xb[i, 1] - xb[j, 1], per[1])
        d2 = min_image(xb[i, 2] - xb[j, 2], per[2])
        s += W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
    return s


def akinci_gamma(r0, h, layers, W_py):
    """Calibration factor gamma [-] for psi_b = gamma rho0 V_b on a flat wall of ``layers`` layers.

    Prototype: an infinite cubic lattice of spacing r0 [m]; fluid at z = (k + 1/2) r0, k >= 0, wall
    at z = -(k + 1/2) r0, k < layers. V_b from Akinci's sum over wall particles; gamma makes the
    density of the first fluid layer equal the full-lattice density.
    """
    import numpy as np
    n = int(np.ceil(h / r0)) + 1
    g = np.arange(-n, n + 1) * r0
    X, Y = np.meshgrid(g, g, indexing="ij")
    X, Y = X.ravel(), Y.ravel()

    def wsum(z0, zs):  # sum of W from a point at (0, 0, z0) to the lattice planes zs
        tot = 0.0
        for z in zs:
            r = np.sqrt(X ** 2 + Y ** 2 + (z - z0) ** 2)
            tot += sum(W_py(rr, h) for rr in r if rr < h)
        return tot

    wall = [-(k + 0.5) * r0 for k in range(layers)]
    fluid = [(k + 0.5) * r0 for k in range(n + 1)]
    full = wsum(0.5 * r0, wall + fluid + [-(k + 0.5) * r0 for k in range(layers, layers + n + 1)])
    V = {z: 1.0 / wsum(z, wall) for z in wall}  # Akinci volume per wall layer
    fluid_part = wsum(0.5 * r0, fluid)
    wall_part = 0.0
    for z in wall:
        r = np.sqrt(X ** 2 + Y ** 2 + (z - 0.5 * r0) ** 2)
        wall_part += V[z] * sum(W_py(rr, h) for rr in r if rr < h)
    # full lattice density (per unit mass) = 1 / r0^3 * (sum W r0^3) -> compare sum-W form
    return (full - fluid_part) * r0 ** 3 / wall_part


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(density_i, over="x", out="rho"), Stage(kernel_sum_i, name="kernel_sums", over="xb", out="out"))
