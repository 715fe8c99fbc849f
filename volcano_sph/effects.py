"""Registry of effects: scene name (section, model) -> effect class.

An effect is a small object: ``key`` (its [effects.<key>] section), ``model`` (the method, named
after its paper), ``stage`` (its place in Algorithm 2 of Zhang et al. 2017), ``fields`` (extra
per-particle fields it needs: name -> (components, dtype, unit, long name)), ``apply(solver)`` and
``dt_limit(solver)`` [s]. An effect the scene does not name is never built, allocated or timed.
"""
from .physics.collision_ihmsen2010 import Collision
from .physics.conduction_cleary1999 import Conduction
from .physics.cooling_air import AirCooling
from .physics.phase_solenthaler2007 import PhaseTransition
from .physics.smoke_zhang2017 import Smoke
from .physics.viscosity_morris1997 import Morris1997Viscosity
from .physics.viscosity_seeton2006 import Seeton2006Viscosity
from .physics.xsph_monaghan1989 import XSPH

REGISTRY = {
    ("viscosity", "morris1997"): Morris1997Viscosity,
    ("viscosity", "seeton2006"): Seeton2006Viscosity,
    ("conduction", None): Conduction,
    ("phase", None): PhaseTransition,
    ("cooling", None): AirCooling,
    ("collision", None): Collision,
    ("smoke", None): Smoke,
    ("xsph", None): XSPH,
}

#: Algorithm 2 order of the stages that effects plug into (after neighbour search and density).
STAGE_ORDER = ("heat", "cooling", "state_transition", "viscosity", "xsph", "smoke", "pressure", "collision")


def build_effects(scene):
    """Instantiate the effects named in the scene, in Algorithm 2 order."""
    out = []
    for key in ("conduction", "cooling", "phase", "viscosity", "xsph", "smoke", "collision"):  # friction: part of collision
        params = getattr(scene.effects, key)
        if params is None:
            continue
        cls = REGISTRY[(key, getattr(params, "model", None))]
        out.append(cls(scene, params))
    out.sort(key=lambda e: STAGE_ORDER.index(e.stage))
    return out
