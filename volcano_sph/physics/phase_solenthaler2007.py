"""Solid/fluid state transition with an intermediate band, Algorithm 1 of Zhang et al. 2017
(after Solenthaler, Schlaefli & Pajarola 2007, who used T_melt = T_solidify).

Algorithm 1 as printed nests the melting test inside the ``state == FLUID`` branch, where it can
never fire. We implement the intended rule (see shared/REFERENCES.md):
    fluid -> solid  when T <= T_solidify
    solid -> fluid  when T >= T_melt          (T_melt > T_solidify)
    T_solidify < T < T_melt: the particle keeps its state (hysteresis: no flip-flopping),
and the conductivity follows the temperature in every state:
    k = k_solid (T <= T_solidify), k_liquid (T >= T_melt), linear in T in between.

A solid particle stays in the particle arrays but is frozen: its predicted position is its
position and its velocity is zero in every PCISPH prediction, so it neither moves nor takes up
momentum. It keeps contributing to its neighbours' density and carries a pressure from its own
density constraint, so fluid lava sees it exactly as a boundary (density, pressure force, and the
viscous wall friction through v = 0), and it conducts heat like any particle. A melted particle
simply starts moving again.
Units: T [K], k [W/m/K]; phase 0 = fluid, 1 = solid.
"""

from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f

FLUID = 0
SOLID = 1


def phase_update_i(i, T, phase, k, T_sol, T_melt, k_sol, k_liq, melted):
    """Applies the transition rule and the conductivity interpolation to particle i;
    melted[i] = 1 when i turned from solid to fluid in this call (re-melting, counted)."""
    Ti = T[i]
    melted[i] = 0
    if phase[i] == FLUID:
        if Ti <= T_sol:
            phase[i] = SOLID
    elif Ti >= T_melt:
        phase[i] = FLUID
        melted[i] = 1
    if Ti <= T_sol:
        k[i] = k_sol
    elif Ti >= T_melt:
        k[i] = k_liq
    else:
        k[i] = k_sol + (k_liq - k_sol) * (Ti - T_sol) / (T_melt - T_sol)


def freeze_i(i, phase, x, x_pred, v_pred):
    """A solid particle's prediction is its current position at rest."""
    if phase[i] == SOLID:
        for d in range(3):
            x_pred[i, d] = x[i, d]
            v_pred[i, d] = 0.0


def mask_solid_i(i, phase, a):
    """a_i = 0 for solid particles (their viscosity is not a fluid's: it neither limits dt nor adds
    to a fluid neighbour's pair term beyond the neighbour's own mu, i.e. no-slip with mu_i)."""
    if phase[i] == SOLID:
        a[i] = 0.0


def count_phase_i(i, T, phase, T_sol, T_melt, out):
    """out[i] = 1 solid, 2 intermediate band (T_sol < T < T_melt), 0 otherwise (for diagnostics)."""
    Ti = T[i]
    if phase[i] == SOLID:
        out[i] = 1
    elif T_sol < Ti < T_melt:
        out[i] = 2
    else:
        out[i] = 0



@dataclass
class PhaseParams:
    T_solidify: float = _f(1273.0, "K", "fluid lava turns solid at or below this temperature", lo=1.0, hi=1e4)
    T_melt: float = _f(1373.0, "K", "solid lava melts at or above this temperature (> T_solidify)", lo=1.0, hi=1e4)
    k_solid: float = _f(2.5, "W/m/K", "conductivity at and below T_solidify", lo=0.0, hi=1e4)
    k_liquid: float = _f(1.5, "W/m/K", "conductivity at and above T_melt (linear in T in between)", lo=0.0, hi=1e4)


class PhaseTransition:
    """Effect ``[effects.phase]``: Algorithm 1 (intended semantics, module docstring).

    Parameters: ``T_solidify``, ``T_melt`` [K], ``k_solid``, ``k_liquid`` [W/m/K]. Needs
    ``[effects.conduction]``. Stage "state_transition" (after heat transfer, Algorithm 2).
    Fields: phase [-] (0 fluid, 1 solid). Diagnostics per step: n_solid, n_intermediate, n_melted
    (solid particles that melted again this step).
    """
    Params = PhaseParams

    key = "phase"
    stage = "state_transition"
    fields = {"phase": (1, "int8", "1", "state: 0 fluid, 1 solid")}
    kind_field = "phase"  # the particle kind of the output (io.KIND_FLUID 0, io.KIND_SOLID 1 = SOLID)
    writes = ("phase", "k")  # undone when the solver redoes a step
    scratch = {"phase_class": (1, "int32", "1", "1 solid, 2 intermediate band, 0 other"),
               "melted": (1, "int32", "1", "turned from solid to fluid this step")}
    diag_units = {"n_solid": ("1", "solid lava particles"), "n_intermediate": ("1", "lava particles in the intermediate band T_solidify < T < T_melt"), "n_melted": ("1", "solid lava particles that melted again this step")}
    diag_names = tuple(diag_units)

    def __init__(self, scene, params):
        self.model = "solenthaler2007"
        self.T_sol, self.T_melt = params.T_solidify, params.T_melt
        self.k_sol, self.k_liq = params.k_solid, params.k_liquid

    def dt_limit(self, ctx):
        return float("inf")

    def handle_state_transition(self, ctx):
        f = ctx.f
        ctx.backend.phase_update(f["T"], f["phase"], f["k"], self.T_sol, self.T_melt, self.k_sol, self.k_liq,
                                    ctx.s["melted"])

    def after_predict(self, ctx):
        f, s = ctx.f, ctx.s
        ctx.backend.freeze(f["phase"], f["x"], s["x_pred"], s["v_pred"])

    def diagnostics(self, ctx):
        f, s = ctx.f, ctx.s
        b = ctx.backend
        b.count_phase(f["T"], f["phase"], self.T_sol, self.T_melt, s["phase_class"])
        n1, n2 = b.count_values(s["phase_class"])
        return {"n_solid": n1, "n_intermediate": n2, "n_melted": b.count_nonzero(s["melted"])}


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(phase_update_i, over="T"), Stage(freeze_i, over="phase"), Stage(count_phase_i, over="T"),
          Stage(mask_solid_i, over="phase"))

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (PhaseTransition,)
