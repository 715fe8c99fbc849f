"""Particle counts a scene will build, without running it (``volcano-sph plan SCENE [--scale NAME]``).

Fluid blocks and boundaries are sampled exactly as the solver samples them; the lava that vents
will inject is counted from their schedule (disc particles x layers per eruption x eruptions, each
eruption injecting speed * duration / r0 layers plus the one at its start; a blocked vent injects
fewer). Smoke counts depend on the flow and are not predicted (the cap effects.smoke.max_particles
is reported)."""
from __future__ import annotations

import math

import numpy as np


def plan(scene):
    from .backends import get_backend
    from .emitter import disc_template
    from .solver import initial_state
    st = initial_state(scene)  # every load-time check of run: size, memory, geometry
    get_backend(scene.solver.backend, scene.solver.kernel)  # the backend exists here
    r0 = scene.solver.particle_spacing
    lava_vents = 0
    for e in scene.emitter:
        R = math.sqrt(e.rate / (math.pi * e.speed)) if e.rate > 0 else e.radius
        k = len(disc_template(R, r0, e.direction))
        n_erupt = e.count if e.count > 0 else max(0, int(math.ceil((scene.solver.end_time - e.start) / e.period)))
        layers = int(math.floor(e.speed * e.duration / r0)) + 1
        lava_vents += k * layers * n_erupt
    sm = scene.effects.smoke
    from .checks import estimate
    return {"memory_bytes": estimate(scene)["bytes"],"lava_initial": st.n_fluid, "lava_from_vents": lava_vents, "lava_total": st.n_fluid + lava_vents,
            "mountain": st.n_boundary, "smoke_cap": sm.max_particles if sm is not None else 0,
            "grid_cells": int(np.prod(np.ceil((np.asarray(scene.domain.upper) - np.asarray(scene.domain.lower))
                                              / scene.h))),
            "particle_spacing_m": r0}
