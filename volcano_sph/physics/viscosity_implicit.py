"""Implicit viscosity: backward Euler of the Morris 1997 operator, solved matrix-free by conjugate
gradients (the approach of Weiler, Koschier, Brand & Bender 2018, Comput. Graph. Forum 37(2), here
with the Morris operator the explicit solver uses, so both integrate the same physics).

    (I - dt L) u = v + dt a_np,     (L u)_i = sum_j c_ij (u_i - u_j) + sum_b c_ib u_i,
    c_ij = m_j (mu_i + mu_j) / (rho_i rho_j) x_ij . grad W_ij / (|x_ij|^2 + 0.01 h^2)   (<= 0)
    c_ib = psi_b (mu_i + mu_b) / (rho_i rho0) (...)  (no-slip boundary at rest, if ``wall``)
m_i c_ij is symmetric, so A = I - dt L is self-adjoint and positive definite in the mass-weighted
inner product <a, b>_M = sum_i m_i a_i . b_i; CG runs in that inner product with the Jacobi
preconditioner diag(A). Unconditionally stable: mu may vary by many orders of magnitude in one
scene without shrinking dt (the explicit form needs dt <= 0.125 rho (h/2)^2 / mu_max).
The geometric part of every pair coefficient (x_ij . grad W_ij / (|x_ij|^2 + 0.01 h^2), times the
wall factor beta for boundary pairs, see viscosity_morris1997.py) does not change during a solve,
so ``visc_lap_i`` computes it once per step into one value per neighbour-list slot and every CG
iteration reads it back: no kernel evaluation or position load inside the iterations (measured on
cases/stress_viscosity_contrast.toml, 52 CG iterations per step: see the commit).
Units: u, v [m/s], a [m/s^2], mu [Pa s], dt [s].
"""
import math

import numpy as np

from ..neighbors import min_image
from ..stages import Stage


def visc_lap_i(i, x, nb_start, nb_idx, xb, bnb_start, bnb_idx, h, per, F, wall, lapf, lapb):
    """Per-slot geometric factors of particle i's pairs [1/m^5]: lapf[k] = x_ij . grad W_ij /
    (|x_ij|^2 + 0.01 h^2) for fluid slot k, lapb[k] = beta_ib times the same for boundary slot k
    (``wall`` != 0 only); beta as in viscosity_morris1997.py."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    h2 = h * h
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        lapf[k] = F(math.sqrt(r2), h) * r2 / (r2 + 0.01 * h2)
    if wall != 0:
        for k in range(bnb_start[i], bnb_start[i + 1]):
            b = bnb_idx[k]
            d0 = min_image(xi0 - xb[b, 0], per[0])
            d1 = min_image(xi1 - xb[b, 1], per[1])
            d2 = min_image(xi2 - xb[b, 2], per[2])
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            dn = d0 * xb[b, 3] + d1 * xb[b, 4] + d2 * xb[b, 5] - xb[b, 6]  # fluid distance to the wall face
            beta = 2.0  # cap, see viscosity_morris1997.py
            if dn > 0.0:
                beta = 1.0 + xb[b, 6] / dn
                if beta > 2.0:
                    beta = 2.0
            lapb[k] = beta * F(math.sqrt(r2), h) * r2 / (r2 + 0.01 * h2)


def visc_apply_i(i, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt, u,
                 out):
    """out_i = (A u)_i = u_i - dt (L u)_i [m/s], with the slot factors of ``visc_lap_i``."""
    rho_i = rho[i]
    mui = mu[i]
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        c = m[j] * (mui + mu[j]) / (rho_i * rho[j]) * lapf[k]
        a0 += c * (u[i, 0] - u[j, 0])
        a1 += c * (u[i, 1] - u[j, 1])
        a2 += c * (u[i, 2] - u[j, 2])
    if wall != 0:
        for k in range(bnb_start[i], bnb_start[i + 1]):
            c = psi_b[bnb_idx[k]] * (mui + mu_b) / (rho_i * rho0) * lapb[k]
            a0 += c * u[i, 0]
            a1 += c * u[i, 1]
            a2 += c * u[i, 2]
    out[i, 0] = u[i, 0] - dt * a0
    out[i, 1] = u[i, 1] - dt * a1
    out[i, 2] = u[i, 2] - dt * a2


def visc_diag_i(i, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt):
    """Diagonal of A at particle i [-] (>= 1): the Jacobi preconditioner."""
    rho_i = rho[i]
    mui = mu[i]
    s = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        s += m[j] * (mui + mu[j]) / (rho_i * rho[j]) * lapf[k]
    if wall != 0:
        for k in range(bnb_start[i], bnb_start[i + 1]):
            s += psi_b[bnb_idx[k]] * (mui + mu_b) / (rho_i * rho0) * lapb[k]
    return 1.0 - dt * s


def mdot_i(i, m, a, b, out):
    """out_i = m_i a_i . b_i (the terms of the mass-weighted inner product) [kg m^2/s^2]."""
    out[i] = m[i] * (a[i, 0] * b[i, 0] + a[i, 1] * b[i, 1] + a[i, 2] * b[i, 2])


def axpy_i(i, alpha, xv, y):
    """y_i += alpha x_i."""
    for d in range(3):
        y[i, d] += alpha * xv[i, d]


def precond_i(i, r, diag, z):
    """z_i = r_i / diag_i."""
    for d in range(3):
        z[i, d] = r[i, d] / diag[i]


def xpby_i(i, z, beta, p):
    """p_i = z_i + beta p_i."""
    for d in range(3):
        p[i, d] = z[i, d] + beta * p[i, d]


def rhs_i(i, v, a_np, dt, u):
    """u_i = v_i + dt a_np_i [m/s] (right-hand side and first guess)."""
    for d in range(3):
        u[i, d] = v[i, d] + dt * a_np[i, d]


def accel_from_i(i, v, u, dt, a_np):
    """a_np_i = (u_i - v_i) / dt [m/s^2]: the solved velocity as the non-pressure acceleration."""
    for d in range(3):
        a_np[i, d] = (u[i, d] - v[i, d]) / dt


def solve(ctx, mu, mu_b, wall, tol, max_iter, work=None, incremental=False):
    """Backward-Euler viscosity step on the current state (a StepContext); overwrites s["a_np"].
    ``work``: a dict the calling effect owns, holding the per-pair slot factors between steps
    (None: allocated for this call only). ``incremental``: the pressure of the previous step enters the
    solve (see ``INCREMENTAL`` below). Returns (CG iterations, relative M-norm residual)."""
    b, f, s = ctx.backend, ctx.f, ctx.s
    work = {} if work is None else work
    dt = ctx.dt_next
    if incremental:  # a_p of the last pressure field at the current positions, into the right-hand side
        b.pressure_accel(f["x"], f["m"], f["p"], ctx.rho0, ctx.nb, ctx.bnd, ctx.h, s["a_p"])
        b.axpy(1.0, s["a_p"], s["a_np"])
    nf, nbd = ctx.nb[1].shape[0], ctx.nb[3].shape[0]
    lap = work.get("lap")  # slot factors, grown with the neighbour lists
    if lap is None or lap[0].shape[0] < nf or lap[1].shape[0] < nbd:
        lap = (b.zeros(max(nf, 1), np.float64), b.zeros(max(nbd, 1), np.float64))
        work["lap"] = lap
    b.visc_lap(f["x"], ctx.nb, ctx.bnd, ctx.h, wall, lap)
    args = (f["m"], s["rho"], mu, mu_b, wall, ctx.rho0, ctx.nb, ctx.bnd, lap, dt)
    u, r, z, p, Ap, diag, w = (s["cg_u"], s["cg_r"], s["cg_z"], s["cg_p"], s["cg_Ap"], s["cg_diag"], s["cg_w"])
    b.cg_rhs(f["v"], s["a_np"], dt, u)  # u = v + dt a_np, the first guess
    b.cg_copy(u, r)  # r = b - A u, with b = rhs = u0
    b.visc_apply(*args, u, Ap)
    b.axpy(-1.0, Ap, r)
    b.visc_diag(*args, diag)
    bnorm = math.sqrt(max(b.mdot(f["m"], u, u, w), 1e-300))
    b.precond(r, diag, z)
    b.cg_copy(z, p)
    rz = b.mdot(f["m"], r, z, w)
    it = 0
    res = math.sqrt(max(b.mdot(f["m"], r, r, w), 0.0)) / bnorm
    while res > tol and it < max_iter:
        b.visc_apply(*args, p, Ap)
        alpha = rz / b.mdot(f["m"], p, Ap, w)
        b.axpy(alpha, p, u)
        b.axpy(-alpha, Ap, r)
        res = math.sqrt(max(b.mdot(f["m"], r, r, w), 0.0)) / bnorm
        it += 1
        if res <= tol:
            break
        b.precond(r, diag, z)
        rz_new = b.mdot(f["m"], r, z, w)
        b.xpby(z, rz_new / rz, p)
        rz = rz_new
    b.cg_accel(f["v"], u, dt, s["a_np"])
    if incremental:  # the pressure stage adds this step's whole a_p: hand on the increment only
        b.axpy(-1.0, s["a_p"], s["a_np"])
    return it, res


INCREMENTAL = """Why ``pressure_coupling = "incremental"`` (the effect's key): with the split order of
Algorithm 2 the implicit solve sees gravity and the other non-pressure forces, and PCISPH then adds
its whole pressure acceleration a_p undamped: v_n+1 = (I - dt L)^-1 (v_n + dt a_np) + dt a_p. The
velocity so carries a kick dt a_p that no viscous solve has seen, and where the pressure drives a
creeping flow (a spreading current: the pressure gradient of the sloping free surface) that kick
is of the order of the flow itself times nu dt / H^2 (H the thickness), so the result depends on dt
(measured: a viscous dam break moved 1.3-1.4 % when dt was halved from 8 or 4 ms,
tests/test_viscosity.py and validation/huppert_bm1.py). The incremental form (the idea of
incremental pressure-correction projection methods, Goda 1979, J. Comput. Phys. 30; van Kan 1986,
SIAM J. Sci. Stat. Comput. 7) puts the previous step's pressure acceleration into the solve,
(I - dt L) u = v + dt (a_np + a_p_old), and hands on a_np = (u - v) / dt - a_p_old; PCISPH adds the
new a_p as before, so only a_p - a_p_old goes undamped: small where the pressure changes slowly,
and limited by how tightly PCISPH converges (its tolerance eta), not zero (measured: 0.2 % between
8 and 4 ms). a_p_old is the last accepted step's pressure (persistent field p, boundary pressure pb;
a redone step gets them back, Seeton2006Viscosity declares them) at the current positions; PCISPH
still solves its pressure from zero (or warm-started), so the density constraint is unchanged."""


SCRATCH = {"cg_u": (3, "float64", "m s-1", "CG: solution"), "cg_r": (3, "float64", "m s-1", "CG: residual"),
           "cg_z": (3, "float64", "m s-1", "CG: preconditioned residual"),
           "cg_p": (3, "float64", "m s-1", "CG: direction"), "cg_Ap": (3, "float64", "m s-1", "CG: A p"),
           "cg_diag": (1, "float64", "1", "CG: Jacobi diagonal"), "cg_w": (1, "float64", "kg m2 s-2", "CG: dot terms")}


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(visc_lap_i, over="x"), Stage(visc_apply_i, over="m"), Stage(visc_diag_i, over="m", out="out"),
          Stage(mdot_i, name="mdot_terms", over="m"), Stage(axpy_i, over="y"), Stage(precond_i, over="r"),
          Stage(xpby_i, over="z"), Stage(rhs_i, name="cg_rhs", over="v"), Stage(accel_from_i, name="cg_accel", over="v"))
