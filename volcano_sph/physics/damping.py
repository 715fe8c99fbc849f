"""Velocity damping for settling an initial particle state (a numerical relaxation, not physics).

Scenes that start from a sampled lattice (a tank, a lava body on terrain) release it into motion
that has nothing to do with the flow being studied; a common remedy in SPH set-ups is to damp the
velocities for a settling phase and then let the physics run. This effect adds, while t < until,
    a_i += - v_i (1 - exp(-c dt)) / dt           [m/s^2]
to the non-pressure acceleration, c = ``rate`` [1/s]. With the prediction v* = v + dt (a_np + a_p)
this multiplies each velocity by exp(-c dt) per step before the pressure acts: the exact solution
of dv/dt = -c v, so the decay does not depend on the step (no time-step limit) and the total
momentum of a periodic body decays as exp(-c t) exactly (the pair forces conserve it;
tests/test_damping.py). ``until`` = 0 damps for the whole run.

It is off unless a scene names ``[effects.damping]``, and a scene that uses it says so. It runs in
the slot of the non-pressure forces ("xsph" in volcano_sph/effects.py: after viscosity, before the
pressure solve; within the slot in module-name order, so before XSPH), under its own timer "damping".
"""
import math
from dataclasses import dataclass

from ..params import param
from ..stages import Stage


def damping_i(i, v, factor: float, a_np):
    """a_np[i] -= factor * v[i]; factor = (1 - exp(-c dt)) / dt [1/s]."""
    for d in range(3):
        a_np[i, d] -= factor * v[i, d]


@dataclass
class DampingParams:
    rate: float = param(1.0, "1/s", "damping rate c: velocities decay as exp(-c t) while it acts", lo=0.0,
                        lo_open=True, hi=1e6)
    until: float = param(0.0, "s", "damp while t < until (0: the whole run)", lo=0.0, hi=1e9)


class Damping:
    """Effect ``[effects.damping] rate = ...``: velocity damping for a settling phase."""
    key = "damping"
    stage = "damping"
    slot = "xsph"  # Algorithm 2: with the non-pressure forces, before the pressure solve
    Params = DampingParams
    fields = {}
    scratch = {}

    def __init__(self, scene, params):
        self.c, self.until = params.rate, params.until

    def dt_limit(self, ctx):
        return math.inf  # exact decay factor: stable and step-independent at any dt

    def correct_velocity(self, ctx):
        if self.until > 0 and ctx.t >= self.until:
            return
        dt = ctx.dt_next
        ctx.backend.run("damping", ctx.f["v"], -math.expm1(-self.c * dt) / dt, ctx.s["a_np"])


STAGES = (Stage(damping_i, over="v"),)
EFFECTS = (Damping,)
