"""Fluid-rigid collision (eq 6 of Zhang et al. 2017, after Ihmsen et al. 2010) and ground friction
(eq 8-9 of Zhang et al. 2017), applied to the accepted PCISPH prediction of each fluid particle, in
one pass, as in Algorithm 2 ("handle lava-rigid collisions, compute ground friction, correct its
position and velocity").

Collision (eq 6). Fluid particle i penetrates boundary particle b when |x*_i - x_b| < r0 (r0: the
particle spacing; x*: predicted position). Of all penetrated boundary particles we average the
normals, n = sum n_b / |sum n_b|. Solid lava counts as rigid too: a solid lava neighbour j closer
than r0 contributes the direction (x*_i - x_j)/|x*_i - x_j| (solid particles carry no normal).
The new velocity is eq 6, v = eps [v*]_t, with one physically motivated change: a normal
component that already points away from the wall (v*.n > 0) is kept, because a particle that is
leaving must not be stopped; eq 6 as printed would zero it. The position is then made consistent
with the velocity change (x = x(t) + dt v, the same semi-implicit Euler as the prediction), and
moved along n by the least distance that puts it r0 away from every penetrated particle (it ends
on the surface of the union of r0-spheres, so it stays in contact). Pushing it instead to r0 from
the penetrated particles' layer, measured along n, lifts it off the bumps between boundary
particles: it falls freely again, gains tangential speed in flight, and creeps down inclines
that should hold it (measured: up to r0 in 0.5 s at 30 deg, lambda = 0.6).

Friction (eq 8-9). The collision force is the momentum change over the step, eq 8,
F_col = m (v(t+dt) - v(t)) / dt, with v(t) the velocity at the start of the step (so F_col is the
total force of the step). Eq 9 as printed, F_fri = -lambda ((m g - F_col).n) v/|v|, has the sign of a
driving force when n is the outward normal; its physically intended reading (Fig 3 draws n into
the ground) is Coulomb friction with the normal load N = (F_col - m g).n = the non-gravitational
normal force that held the particle up. We use
    N = max(0, (F_col - m g).n),   |dv_fri| = lambda N dt / m, opposite the tangential velocity,
and friction never reverses the tangential velocity: if lambda N dt / m exceeds |v_t| the particle
stops (static friction), so a particle at rest on an incline with lambda >= tan(theta) stays at
rest. For a particle on an incline this gives a = g (sin theta - lambda cos theta)
(validation/friction_slowdown.py). Note what eq 8 implies for a lava layer: each contact particle
carries its own weight as normal load, not the weight of the fluid above it (that weight reaches
the wall through the boundary pressure, not through a contact particle's own momentum change), so
lambda acts as an effective friction factor for thick flows.

Units: x, r0 [m]; v [m/s]; g [m/s^2]; dt [s]; eps, lambda [-].
"""
import math

import numba

from ..neighbors import cell_range, min_image, wrap_cell
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f

SOLID = 1


@numba.njit(cache=True)  # called from collide_i; numba-cuda retargets njit functions to the GPU
def exit_along(d0, d1, d2, n0, n1, n2, r2):
    """Smallest s >= 0 with |d + s n| >= r0 (d: offset from a rigid particle [m], n: unit normal,
    r2 = r0^2): the move along n that ends the penetration, 0 if there is none."""
    dd = d0 * d0 + d1 * d1 + d2 * d2
    if dd >= r2:
        return 0.0
    dn = d0 * n0 + d1 * n1 + d2 * n2
    return -dn + math.sqrt(dn * dn + r2 - dd)


def collide_i(i, x, x_pred, v_pred, v, xnd, bcell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, phase,
              use_phase, nb_start, nb_idx, bnb_start, r0, h, eps, lam, g0, g1, g2, dt, contact):
    """Collision (eq 6) and friction (eq 8-9) for fluid particle i; writes x_pred, v_pred in place.

    ``xnd``: boundary rows (x, y, z, nx, ny, nz, depth) sorted into the static cell table
    (``bcell_start``, volcano_sph/neighbors.py; grid origin ox.. [m], 1/cell size [1/m], cell counts nx..); ``phase`` /
    ``use_phase``: solid lava neighbours are rigid too; ``contact[i]`` = 1 if i touched a rigid
    particle this step.

    Swept test: the path x(t) -> x* is probed every r0/2, and the first probe point that lies
    within r0 of a rigid particle is the contact point, so a particle cannot tunnel through a thin
    wall however far it moves in one step (the grid is queried at each probe, no fixed list).

    Far from the rock (``bnb_start``: this step's boundary lists, built at x with support h [m]): a
    particle with no boundary particle within h of x whose path is shorter than h - r0 cannot come
    within r0 of one at any probe point (triangle inequality; the 1 % margin keeps rounding out), so
    its probes skip the boundary grid. The result is the same to the bit; at paper scale most lava
    stands on lava, and the 27-cell query per probe was ~0.3 us of its ~3.4 us per particle-step."""
    contact[i] = 0
    if use_phase != 0:
        if phase[i] == SOLID:
            return
    r2 = r0 * r0
    s0 = x_pred[i, 0] - x[i, 0]
    s1 = x_pred[i, 1] - x[i, 1]
    s2 = x_pred[i, 2] - x[i, 2]
    ss = s0 * s0 + s1 * s1 + s2 * s2
    reach = 0.99 * (h - r0)
    near = bnb_start[i + 1] > bnb_start[i] or ss >= reach * reach or reach <= 0.0
    nsub = int(math.ceil(math.sqrt(ss) / (0.5 * r0)))
    if nsub < 1:
        nsub = 1
    if nsub > 256:
        nsub = 256
    n0 = 0.0
    n1 = 0.0
    n2 = 0.0
    cnt = 0
    for sub in range(1, nsub + 1):
        f = sub / nsub
        q0 = x[i, 0] + f * s0
        q1 = x[i, 1] + f * s1
        q2 = x[i, 2] + f * s2
        cx = min(max(int(math.floor((q0 - ox) * inv_cs)), 0), nx - 1)
        cy = min(max(int(math.floor((q1 - oy) * inv_cs)), 0), ny - 1)
        cz = min(max(int(math.floor((q2 - oz) * inv_cs)), 0), nz - 1)
        for dz in range(-1, 2):
            if not near:
                break
            zc = wrap_cell(cz + dz, nz, p2)
            if zc < 0:
                continue
            for dy in range(-1, 2):
                yc = wrap_cell(cy + dy, ny, p1)
                if yc < 0:
                    continue
                row = (zc * ny + yc) * nx
                for dx in range(-1, 2):
                    xc = wrap_cell(cx + dx, nx, p0)
                    if xc < 0:
                        continue
                    bb, be = cell_range(row + xc, bcell_start)
                    for b in range(bb, be):
                        d0 = min_image(q0 - xnd[b, 0], p0)
                        d1 = min_image(q1 - xnd[b, 1], p1)
                        d2 = min_image(q2 - xnd[b, 2], p2)
                        if d0 * d0 + d1 * d1 + d2 * d2 < r2:
                            n0 += xnd[b, 3]
                            n1 += xnd[b, 4]
                            n2 += xnd[b, 5]
                            cnt += 1
        if use_phase != 0:
            for k in range(nb_start[i], nb_start[i + 1]):
                j = nb_idx[k]
                if phase[j] != SOLID:
                    continue
                d0 = min_image(q0 - x[j, 0], p0)
                d1 = min_image(q1 - x[j, 1], p1)
                d2 = min_image(q2 - x[j, 2], p2)
                dd = d0 * d0 + d1 * d1 + d2 * d2
                if dd < r2 and dd > 1e-24 * r2:
                    dn = math.sqrt(dd)
                    n0 += d0 / dn
                    n1 += d1 / dn
                    n2 += d2 / dn
                    cnt += 1
        if cnt > 0:
            break
    if cnt == 0:
        return
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if nn < 1e-12:  # opposite walls cancel (a particle squeezed in a gap): nothing to project on
        return
    n0 /= nn
    n1 /= nn
    n2 /= nn
    contact[i] = 1
    # eq 6: tangential part scaled by eps; an inward normal part removed, an outward one kept
    vs0 = v_pred[i, 0]
    vs1 = v_pred[i, 1]
    vs2 = v_pred[i, 2]
    vn = vs0 * n0 + vs1 * n1 + vs2 * n2
    t0 = (vs0 - vn * n0) * eps
    t1 = (vs1 - vn * n1) * eps
    t2 = (vs2 - vn * n2) * eps
    keep_n = vn if vn > 0.0 else 0.0
    if lam > 0.0:
        # eq 8-9 (module docstring): normal load per unit mass from the momentum change of the step
        a0 = (t0 + keep_n * n0 - v[i, 0]) / dt - g0
        a1 = (t1 + keep_n * n1 - v[i, 1]) / dt - g1
        a2 = (t2 + keep_n * n2 - v[i, 2]) / dt - g2
        load = a0 * n0 + a1 * n1 + a2 * n2
        if load > 0.0:
            vt = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            dv = lam * load * dt
            sc = 0.0 if dv >= vt else 1.0 - dv / vt
            t0 *= sc
            t1 *= sc
            t2 *= sc
    w0 = t0 + keep_n * n0
    w1 = t1 + keep_n * n1
    w2 = t2 + keep_n * n2
    # position consistent with the new velocity (x = x(t) + dt v), then out of every rigid particle
    # within r0 along n by the least distance
    e0 = x[i, 0] + dt * w0
    e1 = x[i, 1] + dt * w1
    e2 = x[i, 2] + dt * w2
    depth = 0.0
    cx = min(max(int(math.floor((e0 - ox) * inv_cs)), 0), nx - 1)
    cy = min(max(int(math.floor((e1 - oy) * inv_cs)), 0), ny - 1)
    cz = min(max(int(math.floor((e2 - oz) * inv_cs)), 0), nz - 1)
    for dz in range(-1, 2):
        zc = wrap_cell(cz + dz, nz, p2)
        if zc < 0:
            continue
        for dy in range(-1, 2):
            yc = wrap_cell(cy + dy, ny, p1)
            if yc < 0:
                continue
            row = (zc * ny + yc) * nx
            for dx in range(-1, 2):
                xc = wrap_cell(cx + dx, nx, p0)
                if xc < 0:
                    continue
                bb, be = cell_range(row + xc, bcell_start)
                for b in range(bb, be):
                    sb = exit_along(min_image(e0 - xnd[b, 0], p0), min_image(e1 - xnd[b, 1], p1),
                                    min_image(e2 - xnd[b, 2], p2), n0, n1, n2, r2)
                    if sb > depth:
                        depth = sb
    if use_phase != 0:
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_idx[k]
            if phase[j] != SOLID:
                continue
            d0 = min_image(e0 - x[j, 0], p0)
            d1 = min_image(e1 - x[j, 1], p1)
            d2 = min_image(e2 - x[j, 2], p2)
            if d0 * d0 + d1 * d1 + d2 * d2 > 1e-24 * r2:
                sb = exit_along(d0, d1, d2, n0, n1, n2, r2)
                if sb > depth:
                    depth = sb
    x_pred[i, 0] = e0 + depth * n0
    x_pred[i, 1] = e1 + depth * n1
    x_pred[i, 2] = e2 + depth * n2
    v_pred[i, 0] = w0
    v_pred[i, 1] = w1
    v_pred[i, 2] = w2


def coulomb_incline_acceleration(theta, lam, g=9.81):
    """Coulomb reference (shared/REFERENCES.md): acceleration [m/s^2] along an incline of angle
    theta [rad] with friction factor lam, for a particle starting at rest: g (sin - lam cos), or 0
    once lam >= tan(theta)."""
    a = g * (math.sin(theta) - lam * math.cos(theta))
    return a if a > 0.0 else 0.0



@dataclass
class CollisionParams:
    epsilon: float = _f(1.0, "-", "eq 6: factor on the tangential velocity after a collision (1: keep it; "
                        "friction belongs to effects.friction)", lo=0.0, hi=1.0)


@dataclass
class FrictionParams:
    coefficient: float = _f(0.3, "-", "lambda of eq 9: Coulomb ground friction factor (0: none); a particle at rest "
                            "on an incline of angle theta stays at rest when lambda >= tan(theta)", lo=0.0, hi=10.0)


class Friction:
    """Section [effects.friction]: ground friction (eq 8-9), computed by the collision effect below
    in the same pass; not an effect of its own (never built, no stage)."""
    key = "friction"
    Params = FrictionParams
    part_of = "collision"


class Collision:
    """Effect ``[effects.collision]`` (eq 6, Ihmsen et al. 2010), with ground friction (eq 8-9) when
    the scene also has ``[effects.friction]``. Stage "collision", after the pressure solve
    (Algorithm 2). Parameters: ``epsilon`` [-] (tangential velocity factor of eq 6; 1 keeps the
    tangential velocity), friction ``lambda`` [-]. Applies to mountain (boundary) particles and,
    with ``[effects.phase]``, to solid lava. Diagnostics per step: n_contact.
    """
    Params = CollisionParams

    key = "collision"
    stage = "collision"
    fields = {}
    scratch = {"contact": (1, "int32", "1", "touched a rigid particle this step")}
    diag_units = {"n_contact": ("1", "lava particles in contact with a rigid particle (eq 6) this step")}
    diag_names = tuple(diag_units)

    def __init__(self, scene, params):
        self.model = "ihmsen2010"
        self.eps = params.epsilon
        fr = scene.effects.friction
        self.lam = fr.coefficient if fr is not None else 0.0
        self.use_phase = scene.effects.phase is not None
        self.r0 = scene.solver.particle_spacing

    def dt_limit(self, ctx):
        return float("inf")

    def handle_collision(self, ctx):
        f, s = ctx.f, ctx.s
        g = ctx.g * ctx.gravity_factor(ctx.t)
        phase = f["phase"] if self.use_phase else s["contact"]
        ctx.backend.collide(f["x"], s["x_pred"], s["v_pred"], f["v"], ctx.bnd, ctx.bcell_start, ctx.grid,
                            ctx.nb, phase, self.use_phase, self.r0, self.eps, self.lam, g, ctx.dt_next,
                            s["contact"], h=ctx.h)

    def diagnostics(self, ctx):
        return {"n_contact": ctx.backend.count_nonzero(ctx.s["contact"])}


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(collide_i, over="x"),)

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (Collision, Friction,)
