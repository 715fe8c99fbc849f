"""Laminar viscosity of Morris, Fox & Zhu 1997 (J. Comput. Phys. 136, eq 8).

a_i = sum_j m_j (mu_i + mu_j) / (rho_i rho_j) * (x_ij . grad W_ij) / (|x_ij|^2 + 0.01 h^2) * v_ij
Boundary particles (at rest, mu_b given) enter with m_b -> psi_b = rho0 V_b and rho_b -> rho0,
in pairs with mu_i + mu_b when the scene sets ``[effects.viscosity] wall = "no_slip"`` (for every viscosity
model; "free_slip" leaves the wall term out, so no viscous drag acts on the ground: the scene then
says what does, e.g. collision and friction). No-slip is imposed at the
wall *face*, not at the boundary particles (which sit d_b = (k + 1/2) r0 inside the wall): as in
Morris 1997 (sec 3.3) the boundary particle takes the extrapolated velocity v_b = -(d_b / d_i) v_i,
so the pair sees v_i - v_b = beta v_i with beta = min(beta_max, 1 + d_b / d_i), d_i the fluid
particle's distance to the face. Morris caps beta at 1.5; on our layered walls the nearest pair sits
at d_b = d_i = r0/2, where the exact extrapolation is beta = 2, so we cap at 2 (it only limits
particles pushed closer to the face than r0/2). Measured on transient Poiseuille
(validation/poiseuille_morris1997.py, t = 0.5 s): no correction 10.5 % error at L/20 (the no-slip
plane sat r0/2 inside each wall: exactly (1 + r0/L)^2 too fast), cap 1.5 4.0 %, cap 2 0.83 %. The boundary array handed to the viscous
terms is (n_b, 7): position, unit normal into the fluid, depth d_b [m].
Units: mu [Pa s], rho [kg/m^3], m [kg], v [m/s] -> a [m/s^2].
The explicit form needs dt <= 0.125 l^2 rho / mu (Morris 1997, eq 23) with l the smoothing length;
our h is the support radius, l = h / 2. Enforced by the solver.
"""
import math

from ..neighbors import min_image
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f


def viscosity_i(i, x, v, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, nb_F, xb, psi_b, bnb_start, bnb_idx,
                    bnb_F, h, per, a_np):
    """Adds the Morris viscous acceleration with per-particle mu [Pa s] to a_np[i] [m/s^2];
    ``wall`` != 0 adds the no-slip wall term with (mu_i + mu_b). The one pair force of every viscosity
    model: constant mu (this module) passes a filled array, Seeton passes mu(T). ``x`` are the positions
    the lists were built from: each pair's kernel gradient factor is read from nb_F / bnb_F
    (neighbors.pair_kernel_i)."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    h2 = h * h
    rho_i = rho[i]
    mui = mu[i]
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        xgw = nb_F[k] * r2  # F(|x_ij|) at the lists' positions (neighbors.pair_kernel_i)
        c = m[j] * (mui + mu[j]) / (rho_i * rho[j]) * xgw / (r2 + 0.01 * h2)
        a0 += c * (v[i, 0] - v[j, 0])
        a1 += c * (v[i, 1] - v[j, 1])
        a2 += c * (v[i, 2] - v[j, 2])
    if wall != 0:
        for k in range(bnb_start[i], bnb_start[i + 1]):
            b = bnb_idx[k]
            d0 = min_image(xi0 - xb[b, 0], per[0])
            d1 = min_image(xi1 - xb[b, 1], per[1])
            d2 = min_image(xi2 - xb[b, 2], per[2])
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            xgw = bnb_F[k] * r2
            dn = d0 * xb[b, 3] + d1 * xb[b, 4] + d2 * xb[b, 5] - xb[b, 6]  # fluid distance to the wall face
            beta = 2.0  # cap, see viscosity_morris1997.py
            if dn > 0.0:
                beta = 1.0 + xb[b, 6] / dn
                if beta > 2.0:
                    beta = 2.0
            c = beta * psi_b[b] * (mui + mu_b) / (rho_i * rho0) * xgw / (r2 + 0.01 * h2)
            a0 += c * v[i, 0]
            a1 += c * v[i, 1]
            a2 += c * v[i, 2]
    a_np[i, 0] += a0
    a_np[i, 1] += a1
    a_np[i, 2] += a2



@dataclass
class Morris1997Params:
    """[effects.viscosity] with model = "morris1997"."""
    model: str = _f("morris1997", "-", "viscosity model: constant mu (morris1997) or mu(T) by eq 3 (seeton2006)",
                    choices=("morris1997", "seeton2006"))
    wall: str = _f("", "-", "viscous wall term, required for every model: no_slip (fluid-boundary pairs with "
                   "mu_i + material.boundary_viscosity, Morris 1997) or free_slip (none: the ground then acts only "
                   "through collision and friction, where the scene has them)", choices=("no_slip", "free_slip"))


class Morris1997Viscosity:
    """Effect ``[effects.viscosity] model = "morris1997"``: constant mu = material.viscosity [Pa s].

    Stage: "viscosity" (Algorithm 2: "obtain viscosity coefficient", then the non-pressure force).
    Fields: none persistent; scratch mu_const (the constant filled once, so the one variable-mu pair
    force serves). Time-step limit: dt <= 0.125 (h/2)^2 rho0 / mu.
    """
    Params = Morris1997Params
    default = True  # the model of a [effects.viscosity] section that names none

    key = "viscosity"
    model = "morris1997"
    stage = "viscosity"
    fields = {}
    scratch = {"mu_const": (1, "float64", "Pa s", "dynamic viscosity (constant)")}

    def __init__(self, scene, params):
        self.mu = scene.material.viscosity
        self.mu_b = scene.material.boundary_viscosity
        self.rho0 = scene.material.rest_density
        self.wall = 1 if params.wall == "no_slip" else 0  # an explicit scene choice (effects.viscosity.wall)
        self._filled = -1

    def dt_limit(self, ctx):
        mu = max(self.mu, self.mu_b) if self.wall else self.mu
        return 0.125 * (0.5 * ctx.h) ** 2 * self.rho0 / mu if mu > 0 else float("inf")

    def obtain_viscosity(self, ctx):
        f, s = ctx.f, ctx.s
        if self._filled != ctx.n_fluid:  # refilled when emission or deletion changed the count
            ctx.backend.fill_scalar(s["mu_const"], self.mu)
            self._filled = ctx.n_fluid
        ctx.backend.viscosity_var(f["x"], f["v"], f["m"], s["rho"], s["mu_const"], self.mu_b,
                                     self.wall, self.rho0, ctx.nb, ctx.bnd, ctx.h,
                                     s["a_np"])


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(viscosity_i, name="viscosity_var", over="x"),)

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (Morris1997Viscosity,)
