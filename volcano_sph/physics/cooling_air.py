"""Cooling of the lava to its surroundings: its free surface to the ambient air (convection and
radiation) and, optionally, the fluid touching the ground through a thin resistive substrate to the
same ambient temperature (optional effect, off unless a scene names ``[effects.cooling]``).

Per free-surface particle, heat leaves through one face of area A = r0^2 [m^2]:
    Q_i = A [ h_c (T_i - T_air) + eps sigma (T_i^4 - T_air^4) ]   [W]
    dT_i = - Q_i dt / (m_i c)                                     [K]
with h_c the convective coefficient [W/m^2/K], eps the emissivity [-] and sigma the
Stefan-Boltzmann constant 5.670374419e-8 W/m^2/K^4 (CODATA 2018).

Which particles are free surface (``surface``):
- "cone" (default): the outward normal n_i = -sum_j V_j grad W(x_ij) over the fluid and boundary
  neighbours (V_j = m_j / rho_j, r0^3 for boundary particles) points to where the neighbourhood is
  missing; a particle is free surface when no neighbour lies within 45.6 degrees of n_i (cos =
  CONE_COS = 0.7): a fluid neighbour inside the support h, a boundary particle within 1.5 r0 (the wall
  it touches; a wall rising beside and above a free surface, e.g. a channel's side, does not cover the
  surface's edge particles: it is not over them). Nothing covers it on that side. An isolated
  particle is surface; one whose |n| is below 1e-9 of the sum of the terms' magnitudes (neighbours
  balanced to rounding, as inside a lattice) is interior, so rounding noise never picks a direction.
- "density": its density (eq 7, boundary included) is below ``surface_density`` rho0 (a particle
  missing part of its neighbourhood is under-dense). Measured in validation/garel_bm3.py, this test
  misses most of a flowing current's top: PCISPH with the negative pressure clamped lets the top layer
  settle into the gaps of the one below until its density is ~rho0 (median 0.98-1.0 rho0 on the top
  particles), and ~15-30 % of the top counted as surface; the cone test's surface is 1.05-1.17 of the
  footprint there (the top plus its rim). Kept as an option for comparison.

Ground (``ground_conductance`` G [W/m^2/K] > 0): a fluid particle whose nearest boundary particle is
closer than 1.5 r0 (the first fluid layer on a wall: the second lies ~2 r0 away) loses
A G (T_i - T_air) through its face on the ground. This is a substrate of conductance G = k_s / d (a
layer of conductivity k_s and thickness d without heat capacity over a sink at T_air: the lower-wall
condition of the Garel et al. 2012 benchmark, validation/garel_bm3.py), with the first layer's
temperature (r0 / 2 above the wall) standing for the base temperature. It is an alternative to
conducting into the boundary particles (effects.conduction.boundary_conductivity), which have a heat
capacity and no sink; a scene may use both. G = 0 (default) evaluates nothing.

The update never takes a particle past T_air (the step is limited to T_i - T_air), so a coarse dt
cannot overshoot into unphysical temperatures.

Energy bookkeeping: each step records the heat each particle gave away, split into its convected,
radiated and ground parts (``e_conv``, ``e_rad``, ``e_ground`` [J]; a limited step scales all of them
by the same factor, so their sum is exactly m c (T_old - T_new) up to rounding), and the effect's
diagnostics ``heat_convected``, ``heat_radiated`` (and ``heat_ground`` where G > 0) are their sums over
the fluid [J per step]: the loss terms of a global energy budget (validation/garel_bm3.py). Only the
accepted try of a step is recorded: a rejected try is redone from the start, which overwrites them.
"""

import math

from ..neighbors import min_image
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f

SIGMA = 5.670374419e-8  # W m^-2 K^-4


#: cone test: a neighbour within this cosine of the outward normal (45.6 degrees) covers the particle
CONE_COS = 0.7


def cool_i(i, T, rho, m, rho0, cone, thr, area, h_c, eps, T_air, c, dt, x, nb_start, nb_idx, bnb_start, bnb_idx,
           nb_F, bnb_F, xb, Vb, per, G, contact, e_conv, e_rad, e_ground):
    """Applies the heat loss to the air (free surface: the cone test when ``cone`` is 1, boundary cover
    within ``contact`` [m], else density below thr rho0) and to the ground (G > 0, a boundary particle
    within ``contact``) to particle i
    over dt [s] (writes T[i] [K]) and records the heat it gave by convection, radiation and to the ground
    (e_conv[i], e_rad[i], e_ground[i] [J]; 0 where none applies; e_ground only where G > 0, else it may
    be a placeholder). Vb [m^3]: the volume of a boundary particle in the normal's sum. nb_F, bnb_F
    [1/m^5]: the kernel's gradient factor of every listed pair (neighbors.pair_kernel_i, computed at
    the positions the lists were built from, which the cooling stage still sees: the same values this
    function computed itself before, so the result is unchanged to the bit)."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    ground = False
    if G > 0.0:
        c2 = contact * contact
        for kk in range(bnb_start[i], bnb_start[i + 1]):
            b = bnb_idx[kk]
            d0 = min_image(xi0 - xb[b, 0], per[0])
            d1 = min_image(xi1 - xb[b, 1], per[1])
            d2 = min_image(xi2 - xb[b, 2], per[2])
            if d0 * d0 + d1 * d1 + d2 * d2 < c2:
                ground = True
                break
    if cone == 1:
        # outward normal n = -sum_j V_j grad W(x_ij) over fluid and boundary neighbours
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        nsc = 0.0  # the same sum of magnitudes: the scale below which n is rounding noise
        for kk in range(nb_start[i], nb_start[i + 1]):
            j = nb_idx[kk]
            d0 = min_image(xi0 - x[j, 0], per[0])
            d1 = min_image(xi1 - x[j, 1], per[1])
            d2 = min_image(xi2 - x[j, 2], per[2])
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 == 0.0:
                continue
            r = math.sqrt(r2)
            w = m[j] / rho[j] * nb_F[kk]
            n0 -= w * d0
            n1 -= w * d1
            n2 -= w * d2
            nsc += abs(w) * r
        for kk in range(bnb_start[i], bnb_start[i + 1]):
            b = bnb_idx[kk]
            d0 = min_image(xi0 - xb[b, 0], per[0])
            d1 = min_image(xi1 - xb[b, 1], per[1])
            d2 = min_image(xi2 - xb[b, 2], per[2])
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            r = math.sqrt(r2)
            w = Vb * bnb_F[kk]
            n0 -= w * d0
            n1 -= w * d1
            n2 -= w * d2
            nsc += abs(w) * r
        nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        surf = True
        if nn > 1e-9 * nsc:  # covered when a neighbour lies in the cone about n (an isolated particle is surface)
            for kk in range(nb_start[i], nb_start[i + 1]):
                j = nb_idx[kk]
                d0 = min_image(x[j, 0] - xi0, per[0])
                d1 = min_image(x[j, 1] - xi1, per[1])
                d2 = min_image(x[j, 2] - xi2, per[2])
                r2 = d0 * d0 + d1 * d1 + d2 * d2
                if r2 > 0.0 and (d0 * n0 + d1 * n1 + d2 * n2) > CONE_COS * math.sqrt(r2) * nn:
                    surf = False
                    break
            if surf:
                for kk in range(bnb_start[i], bnb_start[i + 1]):
                    b = bnb_idx[kk]
                    d0 = min_image(xb[b, 0] - xi0, per[0])
                    d1 = min_image(xb[b, 1] - xi1, per[1])
                    d2 = min_image(xb[b, 2] - xi2, per[2])
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 < contact * contact and (d0 * n0 + d1 * n1 + d2 * n2) > CONE_COS * math.sqrt(r2) * nn:
                        surf = False
                        break
        elif nb_start[i + 1] - nb_start[i] + bnb_start[i + 1] - bnb_start[i] > 0:
            surf = False  # neighbours all around, balanced to rounding (a lattice interior): interior
    else:
        surf = rho[i] < thr * rho0
    if not surf and not ground:
        e_conv[i] = 0.0
        e_rad[i] = 0.0
        if G > 0.0:
            e_ground[i] = 0.0
        return
    Ti = T[i]
    qc = 0.0
    qr = 0.0
    if surf:
        qc = area * h_c * (Ti - T_air)
        qr = area * eps * SIGMA * (Ti * Ti * Ti * Ti - T_air * T_air * T_air * T_air)
    qg = area * G * (Ti - T_air) if ground else 0.0
    dT = (qc + qr + qg) * dt / (m[i] * c)
    f = 1.0  # the fraction of the step's loss taken (< 1 where the limit at T_air applies)
    if Ti > T_air:
        if dT > Ti - T_air:
            f = (Ti - T_air) / dT
            dT = Ti - T_air
    elif dT < Ti - T_air:  # a particle colder than the air warms up to it at most
        f = (Ti - T_air) / dT
        dT = Ti - T_air
    T[i] = Ti - dT
    e_conv[i] = f * qc * dt
    e_rad[i] = f * qr * dt
    if G > 0.0:
        e_ground[i] = f * qg * dt


@dataclass
class CoolingParams:
    T_air: float = _f(300.0, "K", "ambient air temperature", lo=1.0, hi=1e4)
    h_conv: float = _f(10.0, "W/m^2/K", "convective heat-transfer coefficient to the air", lo=0.0, hi=1e6)
    emissivity: float = _f(0.95, "-", "emissivity of the lava surface for radiation", lo=0.0, hi=1.0)
    surface: str = _f("cone", "-", "free-surface test: 'cone' (no neighbour within 45.6 degrees of the outward "
                      "normal) or 'density' (density below surface_density rho0)", choices=("cone", "density"))
    surface_density: float = _f(0.9, "-", "free surface of the 'density' test: density below this fraction of rho0",
                                lo=0.1, hi=1.0)
    ground_conductance: float = _f(0.0, "W/m^2/K", "heat-transfer coefficient from fluid touching the boundary to "
                                   "T_air through a resistive substrate, k_s / d (0: off)", lo=0.0, hi=1e6)


class AirCooling:
    """Effect ``[effects.cooling]``: T_air [K], h_conv [W/m^2/K], emissivity [-], surface ("cone" |
    "density"), surface_density [-], ground_conductance [W/m^2/K]. Needs ``[effects.conduction]`` (the temperature field) and
    material.heat_capacity. Stage "cooling"."""
    Params = CoolingParams

    key = "cooling"
    stage = "cooling"
    fields = {}
    writes = ("T",)  # undone when the solver redoes a step
    scratch = {"e_conv": (1, "float64", "J", "heat convected to the air in the step"),
               "e_rad": (1, "float64", "J", "heat radiated to the air in the step")}
    diag_names = ("heat_convected", "heat_radiated")
    diag_units = {"heat_convected": ("J", "heat the fluid's free surface convected to the air in the step"),
                  "heat_radiated": ("J", "heat the fluid's free surface radiated to the air in the step"),
                  "heat_ground": ("J", "heat the fluid lost to the ground (ground_conductance) in the step")}

    def __init__(self, scene, params):
        self.model = "air"
        self.T_air, self.h_c, self.eps = params.T_air, params.h_conv, params.emissivity
        self.thr = params.surface_density
        self.cone = 1 if params.surface == "cone" else 0
        self.Vb = scene.solver.particle_spacing ** 3  # m^3: a boundary particle's sampling cell
        self.c = scene.material.heat_capacity
        self.rho0 = scene.material.rest_density
        self.area = scene.solver.particle_spacing ** 2
        self.G = params.ground_conductance
        self.contact = 1.5 * scene.solver.particle_spacing  # m: the first fluid layer on a wall (ground, cone cover)
        if self.G > 0.0:  # the ground term's record and diagnostic exist only where it is on
            self.scratch = dict(self.scratch, e_ground=(1, "float64", "J", "heat lost to the ground in the step"))
            self.diag_names = self.diag_names + ("heat_ground",)

    def dt_limit(self, ctx):
        return float("inf")

    def transfer_heat(self, ctx):
        f, s = ctx.f, ctx.s
        ctx.backend.cool(f["T"], s["rho"], f["m"], self.rho0, self.cone, self.thr, self.area, self.h_c, self.eps,
                         self.T_air, self.c, ctx.dt_next, f["x"], ctx.nb, ctx.bnd, self.Vb, self.G,
                         self.contact, s["e_conv"], s["e_rad"], s["e_ground"] if self.G > 0.0 else s["e_rad"])

    def diagnostics(self, ctx):
        """The step's heat loss [J]: convected and radiated to the air, and to the ground where G > 0 (sums
        of what ``cool_i`` recorded)."""
        names = ("heat_convected", "heat_radiated", "heat_ground")[:len(self.diag_names)]
        if not ctx.n_fluid:
            return dict.fromkeys(names, 0.0)
        b = ctx.backend
        return {n: b.total(ctx.s[a]) for n, a in zip(names, ("e_conv", "e_rad", "e_ground"))}


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(cool_i, over="T"),)

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (AirCooling,)
