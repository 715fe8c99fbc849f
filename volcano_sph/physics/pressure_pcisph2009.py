"""Predictive-corrective incompressible SPH (Solenthaler & Pajarola 2009, ACM TOG 28(3)).

Per step: non-pressure accelerations a_np are fixed; then, repeatedly,
  1. predict v* = v + dt (a_np + a_p),  x* = x + dt v*                      (predict_i)
  2. predicted density rho*_i at x* (eq 7 of Zhang et al. 2017)            (density_i)
  3. compression error e_i = max(rho*_i - rho0, 0) / rho0                  (pressure_update_i)
  4. p_i <- max(p_i + delta (rho*_i - rho0), 0)   (negative pressure clamped)
  5. a_p from p (symmetric form, Akinci boundary term)                     (pressure_accel_i)
until the compression error is <= eta after at least ``min_iterations`` corrections.
The accepted state is the prediction whose error passed the test, so the reported error is the
error of the committed positions (not of a state one correction earlier).

delta = -1 / (beta (-sum grad W . sum grad W - sum grad W . grad W)),  beta = 2 (dt m / rho0)^2,
evaluated for a prototype particle on a full lattice (``pcisph_delta``) and rescaled as 1/dt^2
whenever dt changes; per particle it is capped by the particle's own stiffness (``delta_i``).

Wall constraint (our addition; scene key solver.wall_pressure). With Akinci's boundary term alone
a fluid particle beside a wall under pressure p is pushed into the wall: its fluid neighbours act
with (p_i + p_j) ~ 2p, the wall only with p_i, and the cubic spline's gradient cannot double
as the particle approaches, so the first layer sinks into the boundary layers and the bottom
pressure of a tank comes out ~50% above rho0 g depth (measured). Mirroring p_b = p_i balances the
wall but is not a constraint force and pumps energy (measured, see ``pressure_accel_i``). Instead
each boundary particle b carries a density constraint of its own, like a frozen fluid particle:
    sum_f m_f W_bf <= sigma_b,   sigma_b = rho0 (1 - r0^3 / V_b)   [kg/m^3],
the fluid part it sees when fluid at rest spacing fills the space its boundary neighbours leave
free (V_b = 1/sum_k W_bk, Akinci 2012 eq 4, so r0^3/V_b is the boundary's share). Its multiplier
is a wall pressure p_b >= 0, iterated with the fluid pressures (``wall_pressure_update_i``), and
the pair force becomes -psi_b (p_i + p_b)/rho0^2 grad W_ib: symmetric like a fluid pair, and still
a pure constraint force (it is -lambda_b grad_i C_b), so it does no work and pumps no energy.

Only the boundary particles with fluid within h this step take part (the wall's active set, built
once per step by the backend's ``wall_active``); every other one carries p_b = 0. A constraint
with no fluid in reach has nothing to hold: its fluid part is 0, and p_b cannot act on any fluid
this step (b is in no fluid particle's boundary list). Iterating p_b there anyway cost, at paper
scale, three passes over all 3.07 M mountain particles in every PCISPH iteration with no lava near.
This is a change of meaning, not an identity: before, a dry p_b kept iterating, each correction
lowering it by delta_proto sigma_b / dt^2 (wall_delta_i's prototype value), so with warm start a
p_b larger than min_iterations times that could survive a dry step, and with sigma_b < 0
(V_b < r0^3) it would grow without bound, to be felt by the first fluid particle to arrive. Every
boundary our samplers build has sigma_b > 0 (min over cases/: 0.07-99 kg/m^3), and on the scenes
``benchmarks.compare_revs --results`` runs the results came out bit-identical on the CPU;
tests/test_pcisph.py compares the active set with iterating every boundary particle. So the
multiplier of an inactive constraint is 0, and the wall work follows the wetted boundary.

Units: p [Pa], rho [kg/m^3], a [m/s^2], delta [m^2/s^2 per kg/m^3 = Pa m^3/kg].
"""
import math

from ..neighbors import min_image

import numpy as np
from ..stages import Stage


def pcisph_delta(spacing, h, mass, rho0, dt, W_np_f):
    """PCISPH scaling factor delta [Pa m^3/kg] for time step dt [s] (Solenthaler 2009, eq 8).

    ``W_np_f`` is the plain-Python gradient factor F(r, h); the prototype is a cubic lattice of
    spacing ``spacing`` [m] around a particle at the origin.
    """
    n = int(math.ceil(h / spacing)) + 1
    g = np.arange(-n, n + 1) * spacing
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    r = np.linalg.norm(pts, axis=1)
    keep = (r < h) & (r > 0)
    pts, r = pts[keep], r[keep]
    grad = np.array([W_np_f(rr, h) for rr in r])[:, None] * pts  # grad_i W(x_i - x_j), x_i = 0
    sum_grad = grad.sum(axis=0)
    beta = 2.0 * (dt * mass / rho0) ** 2
    denom = -np.dot(sum_grad, sum_grad) - np.einsum("ij,ij->", grad, grad)
    return -1.0 / (beta * denom)


def predict_i(i, x, v, a_np, a_p, dt, x_pred, v_pred):
    """Semi-implicit Euler prediction of velocity [m/s] and position [m]."""
    for d in range(3):
        vp = v[i, d] + dt * (a_np[i, d] + a_p[i, d])
        v_pred[i, d] = vp
        x_pred[i, d] = x[i, d] + dt * vp


def delta_i(i, x, m, rho0, nb_start, nb_idx, nb_F, xb, psi_b, bnb_start, bnb_idx, bnb_F, per, dunit_proto):
    """Per-particle PCISPH factor times dt^2, delta_i dt^2 [Pa m^3 s^2/kg], never above the prototype's.

    The density response of particle i to its own pressure p_i is (dt/rho0)^2 (|G|^2 + sum_j
    m_j^2 |grad W_ij|^2) per Pa, with G = sum_j m_j grad W_ij + sum_b psi_b grad W_ib (the gradient
    of rho_i, eq 7, along which the pressure of i pushes). On a full lattice G = 0 and, with the
    factor 2 of Solenthaler's derivation (neighbours at the same pressure), this is the prototype
    delta. Next to walls and in corners |G|^2 > 0 makes the particle stiffer than the prototype and
    the prototype delta overshoots there. We use
    delta_i = min(delta_proto, rho0^2 / (dt^2 (|G|^2 + 2 sum_j m_j^2 |grad W_ij|^2))): the prototype
    where it is safe (interior, free surface: Solenthaler's choice) and the local stiffness where
    the prototype would overshoot (our addition; cf. the per-particle diagonal a_ii of IISPH,
    Ihmsen et al. 2014).
    """
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    s2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        c = m[j] * nb_F[k]  # F(|x_ij|) at the lists' positions (neighbors.pair_kernel_i)
        f0 += c * d0
        f1 += c * d1
        f2 += c * d2
        s2 += c * c * (d0 * d0 + d1 * d1 + d2 * d2)
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    for k in range(bnb_start[i], bnb_start[i + 1]):
        b = bnb_idx[k]
        d0 = min_image(xi0 - xb[b, 0], per[0])
        d1 = min_image(xi1 - xb[b, 1], per[1])
        d2 = min_image(xi2 - xb[b, 2], per[2])
        c = psi_b[b] * bnb_F[k]
        b0 += c * d0
        b1 += c * d1
        b2 += c * d2
    g12 = (f0 + b0) * (f0 + b0) + (f1 + b1) * (f1 + b1) + (f2 + b2) * (f2 + b2)
    den = g12 + 2.0 * s2
    if den <= 0.0:
        return dunit_proto
    d = rho0 * rho0 / den
    return d if d < dunit_proto else dunit_proto


def pressure_update_i(i, rho_pred, rho0, dunit, inv_dt2, p, err):
    """p_i += delta_i (rho*_i - rho0), delta_i = dunit_i / dt^2, clamped at 0 [Pa]; writes the
    compression error e_i [-]."""
    drho = rho_pred[i] - rho0
    pi = p[i] + dunit[i] * inv_dt2 * drho
    p[i] = pi if pi > 0.0 else 0.0
    err[i] = drho / rho0 if drho > 0.0 else 0.0


def compression_i(i, rho, rho0, err):
    """Compression error e_i = max(rho_i - rho0, 0) / rho0 [-] (signed averages hide it)."""
    drho = rho[i] - rho0
    err[i] = drho / rho0 if drho > 0.0 else 0.0


def wall_density_i(b, xb, x, m, bf_start, bf_idx, h, per, W):
    """Fluid part of the density at boundary particle b, sum_f m_f W_bf [kg/m^3] (positions ``x``)."""
    xb0 = xb[b, 0]
    xb1 = xb[b, 1]
    xb2 = xb[b, 2]
    s = 0.0
    for k in range(bf_start[b], bf_start[b + 1]):
        f = bf_idx[k]
        d0 = min_image(xb0 - x[f, 0], per[0])
        d1 = min_image(xb1 - x[f, 1], per[1])
        d2 = min_image(xb2 - x[f, 2], per[2])
        s += m[f] * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
    return s


def wall_delta_i(b, xb, x, m, psi_b, rho0, bf_start, bf_idx, h, per, F, dunit_proto):
    """PCISPH factor times dt^2 for the wall constraint of boundary particle b [Pa m^3 s^2/kg].

    The fluid part of rho_b responds to p_b by -(dt/rho0)^2 psi_b sum_f m_f |grad W_bf|^2 per Pa;
    with Solenthaler's factor 2 for neighbours at the same pressure, capped by the prototype's.
    """
    xb0 = xb[b, 0]
    xb1 = xb[b, 1]
    xb2 = xb[b, 2]
    s2 = 0.0
    for k in range(bf_start[b], bf_start[b + 1]):
        f = bf_idx[k]
        d0 = min_image(xb0 - x[f, 0], per[0])
        d1 = min_image(xb1 - x[f, 1], per[1])
        d2 = min_image(xb2 - x[f, 2], per[2])
        c = F(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
        s2 += m[f] * c * c * (d0 * d0 + d1 * d1 + d2 * d2)
    den = 2.0 * psi_b[b] * s2
    if den <= 0.0:
        return dunit_proto
    d = rho0 * rho0 / den
    return d if d < dunit_proto else dunit_proto


def wall_pressure_update_i(b, rho_w, sigma, dunitb, inv_dt2, pb):
    """p_b <- max(p_b + delta_b (sum_f m_f W_bf - sigma_b), 0) [Pa]: the wall pushes only when the
    fluid is packed closer to it than at rest."""
    v = pb[b] + dunitb[b] * inv_dt2 * (rho_w[b] - sigma[b])
    pb[b] = v if v > 0.0 else 0.0


def wall_reset_i(b, pb):
    """p_b = 0 [Pa] (a pressure solve that starts from 0; run over the wall's active set)."""
    pb[b] = 0.0


def pressure_accel_i(i, x, m, p, rho0, nb_start, nb_idx, nb_F, xb, psi_b, pb, bnb_start, bnb_idx, bnb_F, per, a_p):
    """Pressure acceleration [m/s^2] at positions ``x``, the positions the lists were built from: the
    kernel gradient factor of each pair is read from nb_F / bnb_F (``neighbors.pair_kernel_i``).

    Fluid pairs: -sum_j m_j (p_i + p_j) / rho0^2 grad W_ij (symmetric, momentum conserving; rho0 in
    the denominator is the linearisation PCISPH's delta is derived with). Boundary:
    -sum_b psi_b (p_i + p_b) / rho0^2 grad W_ib: the p_i part is Akinci 2012 eq 10, the p_b part is
    the wall constraint (module docstring); p_b = 0 everywhere gives Akinci's boundary exactly.

    Why not the mirrored boundary pressure (p_b = p_i, i.e. 2 p_i in the boundary term), which
    balances a flat wall exactly? We measured it (closed tank, no viscosity): the total energy grows
    without bound (x2 in 0.6 s at dt = 2 ms and faster at dt = 0.5 ms). With the single p_i term the
    force on every particle is -sum_k lambda_k grad_i rho_k, a constraint force of the density
    constraints of eq 7, which does no work along the constraint manifold; the mirrored force is not
    of that form and pumps energy into the flow. Factors between 1 and 2 pump less but still pump.
    """
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    inv_r02 = 1.0 / (rho0 * rho0)
    pi = p[i]
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        f = -m[j] * (pi + p[j]) * inv_r02 * nb_F[k]
        a0 += f * d0
        a1 += f * d1
        a2 += f * d2
    for k in range(bnb_start[i], bnb_start[i + 1]):
        b = bnb_idx[k]
        pp = pi + pb[b]
        if pp > 0.0:
            d0 = min_image(xi0 - xb[b, 0], per[0])
            d1 = min_image(xi1 - xb[b, 1], per[1])
            d2 = min_image(xi2 - xb[b, 2], per[2])
            f = -psi_b[b] * pp * inv_r02 * bnb_F[k]
            a0 += f * d0
            a1 += f * d1
            a2 += f * d2
    a_p[i, 0] = a0
    a_p[i, 1] = a1
    a_p[i, 2] = a2


def integrate_i(i, x, v, x_pred, v_pred, lo0, lo1, lo2, hi0, hi1, hi2, per, clamped):
    """Commit the accepted prediction; clamp into the domain box [m], zeroing the outward velocity.

    ``clamped[i]`` is set to 1 when particle i had to be clamped (reported, never silent). Along a
    periodic axis (``per[d]`` > 0, the period [m]) the position is wrapped into [lo, hi) instead,
    and the velocity is kept.
    """
    c = 0
    for d in range(3):
        xd = x_pred[i, d]
        vd = v_pred[i, d]
        lo = lo0 if d == 0 else (lo1 if d == 1 else lo2)
        hi = hi0 if d == 0 else (hi1 if d == 1 else hi2)
        p = per[d]
        if p > 0.0:
            if xd < lo or xd >= hi:
                t = xd - lo
                t -= p * math.floor(t / p)
                if t >= p:  # round-off of the floor at t = -tiny
                    t = 0.0
                xd = lo + t
        elif xd < lo:
            xd = lo
            if vd < 0.0:
                vd = 0.0
            c = 1
        elif xd > hi:
            xd = hi
            if vd > 0.0:
                vd = 0.0
            c = 1
        x[i, d] = xd
        v[i, d] = vd
    clamped[i] = c


class PCISPH:
    """The pressure stage of Algorithm 2 (density and the PCISPH loop), run by the solver like an
    effect's stage on a StepContext (volcano_sph/context.py). Its parameters are the scene's
    [solver] keys (max_density_error, min/max_iterations, error_norm, warm_start, local_delta,
    wall_pressure); ``after_predict`` are the effects that correct each prediction (solid lava)."""
    stage = "pressure"

    def __init__(self, scene, after_predict=()):
        self.sv = scene.solver
        self.after_predict = list(after_predict)

    def density(self, ctx, rec):
        """Density at the start of the step (eq 7), its compression error, and the per-particle
        stiffness delta_i dt^2 the corrections use."""
        b, f, s, sv = ctx.backend, ctx.f, ctx.s, self.sv
        b.density(f["x"], f["m"], ctx.nb, ctx.bnd, ctx.h, s["rho"])
        b.compression(s["rho"], ctx.rho0, s["err"])
        rec["rho_err_mean"], rec["rho_err_max"] = b.mean_max(s["err"])
        if sv.local_delta:
            b.local_delta(f["x"], f["m"], ctx.rho0, ctx.nb, ctx.bnd, ctx.h, ctx.delta_unit, s["dunit"])
        else:
            b.fill_scalar(s["dunit"], ctx.delta_unit)
        if ctx.use_wall:  # the wall's active set for this step's lists; every other p_b set to 0
            w = ctx.wall
            b.wall_active(ctx.bf, ctx.bnd["pb"], w["act"], w["cnt"])
            b.wall_delta(ctx.bnd, f["x"], f["m"], ctx.rho0, ctx.bf, ctx.h, ctx.delta_unit, w["dunit"], w["act"],
                         w["cnt"])

    def solve(self, ctx, dt, restart):
        """The PCISPH loop at step dt [s] on the fixed a_np. Returns (error tested against eta, mean,
        max, corrections). ``restart``: start the pressure from 0 (a redone step), warm_start or not."""
        b, f, s, sv = ctx.backend, ctx.f, ctx.s, self.sv
        rho0, nb, bnd, h, wall, use_wall = ctx.rho0, ctx.nb, ctx.bnd, ctx.h, ctx.wall, ctx.use_wall
        inv_dt2 = 1.0 / (dt * dt)  # delta depends on dt: delta_i = dunit_i / dt^2, rescaled every step
        if sv.warm_start and not restart:
            b.pressure_accel(f["x"], f["m"], f["p"], rho0, nb, bnd, h, s["a_p"])
        else:
            b.fill_vec(s["a_p"], (0.0, 0.0, 0.0))
            b.fill_scalar(f["p"], 0.0)
            if use_wall:  # inactive p_b are 0 already (wall_active)
                b.run("wall_reset", wall["act"], wall["cnt"], bnd["pb"])
        it = 0
        while True:
            b.predict(f["x"], f["v"], s["a_np"], s["a_p"], dt, s["x_pred"], s["v_pred"])
            for e in self.after_predict:  # e.g. solid lava stays where it is
                e.after_predict(ctx)
            b.density(s["x_pred"], f["m"], nb, bnd, h, s["rho_pred"])
            if use_wall:
                b.wall_density(bnd, s["x_pred"], f["m"], ctx.bf, h, wall["rho"], wall["act"], wall["cnt"])
            if it >= sv.min_iterations:  # (min <= max) before that the error is not needed: no
                # reduction and, on a GPU, no readback in the first min_iterations corrections
                b.compression(s["rho_pred"], rho0, s["err"])
                e_mean, e_max = b.mean_max(s["err"])
                e = e_mean if sv.error_norm == "mean" else e_max
                if e <= sv.max_density_error or it >= sv.max_iterations:
                    return e, e_mean, e_max, it
            b.pressure_update(s["rho_pred"], rho0, s["dunit"], inv_dt2, f["p"], s["err"])
            if use_wall:
                b.wall_pressure_update(wall["rho"], wall["sigma"], wall["dunit"], inv_dt2, bnd["pb"], wall["act"],
                                       wall["cnt"])
            b.pressure_accel(f["x"], f["m"], f["p"], rho0, nb, bnd, h, s["a_p"])
            it += 1


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(predict_i, over="x"), Stage(pressure_update_i, over="p"),
          Stage(delta_i, name="local_delta", over="x", out="dunit"), Stage(compression_i, over="rho"),
          Stage(pressure_accel_i, over="x"), Stage(integrate_i, over="x"),
          # the wall constraint runs over its active set only: act[:cnt[0]] (module docstring)
          Stage(wall_density_i, over="act", count="cnt", index="act", out="rho_w"),
          Stage(wall_delta_i, over="act", count="cnt", index="act", out="dunitb"),
          Stage(wall_pressure_update_i, over="act", count="cnt", index="act"),
          Stage(wall_reset_i, over="act", count="cnt", index="act"))
