"""SPH density summation with boundary particles, eq (7) of Zhang et al. 2017.

rho_i = sum_j m_j W_ij + sum_b psi_b W_ib  with psi_b = rho0 * V_b and V_b = 1 / sum_k W_bk
(Akinci et al. 2012, ACM TOG 31(4), eq 4-5): the boundary contribution uses the boundary
particle's *volume* so that irregular or multi-layer sampling does not over-count.
Units: m [kg], psi [kg], W [1/m^3] -> rho [kg/m^3].
"""
import math


def density_i(i, x, m, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, W):
    """Density of fluid particle i at positions ``x`` [kg/m^3] (eq 7)."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    rho = m[i] * W(0.0, h)
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = xi0 - x[j, 0]
        d1 = xi1 - x[j, 1]
        d2 = xi2 - x[j, 2]
        rho += m[j] * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)  # eq (7), fluid term
    for k in range(bnb_start[i], bnb_start[i + 1]):
        b = bnb_idx[k]
        d0 = xi0 - xb[b, 0]
        d1 = xi1 - xb[b, 1]
        d2 = xi2 - xb[b, 2]
        rho += psi_b[b] * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)  # eq (7), boundary term
    return rho


def kernel_sum_i(i, xb, nb_start, nb_idx, h, W):
    """sum_k W(x_i - x_k) over the listed neighbours k plus self [1/m^3] (for Akinci volumes)."""
    s = W(0.0, h)
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = xb[i, 0] - xb[j, 0]
        d1 = xb[i, 1] - xb[j, 1]
        d2 = xb[i, 2] - xb[j, 2]
        s += W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
    return s
