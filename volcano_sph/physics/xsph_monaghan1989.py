"""XSPH velocity smoothing of Monaghan 1989 (J. Comput. Phys. 82, 1-15), as an acceleration.

XSPH moves each particle with its velocity blended towards the kernel average of its neighbours',
    v_i <- v_i + eps sum_j (m_j / rho_j) (v_j - v_i) W_ij,
which we apply as the non-pressure acceleration a_i = (eps / tau) sum_j (m_j / rho_j) (v_j - v_i) W_ij
with a fixed time scale tau [s] (``time_scale``, default solver.dt_max), so the blend per step is
eps dt / tau and the damping per unit time does not depend on the step the solver takes. (The
per-step form v_i += eps sum ..., as SPlisHSPlasH applies it, and our earlier eps / dt acceleration
damp twice as much per second when the step halves: at adaptive dt the artificial viscosity then
follows the CFL rule instead of the scene; tests/test_dt_limits.py measures both.) A scene running
at dt = dt_max sees the same blend per step as before. dt <= tau keeps the blend per step <= eps.
It is antisymmetric in (i, j) up to the volumes, so
it conserves linear momentum when m_j/rho_j ~ m_i/rho_i, and only removes relative motion.

Why it is here: at water-like physical viscosity a PCISPH tank released on the cubic lattice
rearranges under load and the particle-scale motion this leaves (v_max ~ 0.1 m/s in the 0.3 m
tank) is not damped by the physical term within the run (measured: 10x the viscosity still left
0.09 m/s after 1.2 s). It is an artificial (numerical) viscosity: off unless a scene asks, and a
scene that uses it says so. eps in [0, 1); with eps = 0.05 the 0.3 m tank is below 0.013 m/s after 1.5 s
(tests/test_pcisph.py). Units: m [kg], rho [kg/m^3], v [m/s], dt [s] -> a [m/s^2]; W [1/m^3].
"""
import math

from ..neighbors import min_image
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f


def xsph_i(i, x, v, m, rho, nb_start, nb_idx, h, per, W, coef, a_np):
    """Adds coef * sum_j (m_j/rho_j) (v_j - v_i) W_ij to a_np[i] [m/s^2]; coef = eps / tau [1/s]."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        w = m[j] / rho[j] * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
        a0 += w * (v[j, 0] - v[i, 0])
        a1 += w * (v[j, 1] - v[i, 1])
        a2 += w * (v[j, 2] - v[i, 2])
    a_np[i, 0] += coef * a0
    a_np[i, 1] += coef * a1
    a_np[i, 2] += coef * a2



@dataclass
class XSPHParams:
    epsilon: float = _f(0.05, "-", "XSPH blend per time_scale (Monaghan 1989): an artificial viscosity that damps "
                        "particle-scale relative motion", lo=0.0, hi=1.0, hi_open=True)
    time_scale: float = _f(0.0, "s", "time over which the blend epsilon acts, so the damping per second does not "
                           "depend on the step (0: solver.dt_max; the step is limited to it)", lo=0.0, hi=1e3)


class XSPH:
    """Effect ``[effects.xsph] epsilon = ...``: XSPH velocity smoothing (artificial viscosity).

    Stage "xsph", right after "viscosity" (a non-pressure force of Algorithm 2). Fields: none. Time-step
    limit: dt <= tau (``time_scale``), so a step blends at most the fraction eps of the relative velocity.
    """
    Params = XSPHParams

    key = "xsph"
    stage = "xsph"
    fields = {}
    scratch = {}

    def __init__(self, scene, params):
        self.eps = params.epsilon
        self.tau = params.time_scale if params.time_scale > 0 else scene.solver.dt_max  # [s]

    def dt_limit(self, ctx):
        return self.tau

    def correct_velocity(self, ctx):
        f, s = ctx.f, ctx.s
        ctx.backend.xsph(f["x"], f["v"], f["m"], s["rho"], ctx.nb, ctx.h, self.eps / self.tau, s["a_np"])


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(xsph_i, over="x"),)

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (XSPH,)
