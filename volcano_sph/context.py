"""The narrow view of the solver that effects and stages receive: ``StepContext``.

An effect's hooks (``setup``, ``setup_boundary``, ``dt_limit``, the method of its slot,
``after_predict``, ``diagnostics``, ``checkpoint``;
volcano_sph/effects.py) get a StepContext, not the Solver. It reads through to
the solver for the names in ``StepContext.READ`` only and cannot set anything: an effect keeps its
own state on itself, and the only solver data it changes are the particle arrays it is handed
(fields ``f``, scratch ``s``, boundary arrays ``bnd``). Asking for another name fails with the
list of what there is, so the interface between the solver and the physics is this list.
"""


class StepContext:
    READ = frozenset({
        # backend and arrays
        "backend", "f", "s", "bnd", "n_fluid", "n_boundary",
        # neighbour lists: fluid-fluid/fluid-boundary (nb), boundary-fluid (bf), the grid and the
        # boundary particles' cell offsets
        "nb", "bf", "grid", "bcell_start",
        # constants of the run [SI]: support h, spacing r0, rest density, gravity, domain box
        "scene", "h", "r0", "rho0", "g", "lo", "hi", "gravity_factor",
        # the pressure stage's wall constraint (physics/pressure_pcisph2009.py)
        "use_wall", "wall", "delta_unit",
        # time: t [s] at the start of the step, the step being tried dt_next [s], the step count
        "t", "dt_next", "step_count",
        # the state the run started from (effect set-up reads its own fields from it)
        "state0",
    })
    __slots__ = ("_solver",)

    def __init__(self, solver):
        object.__setattr__(self, "_solver", solver)

    def __getattr__(self, name):
        if name in StepContext.READ:
            return getattr(self._solver, name)
        raise AttributeError(f"StepContext has no {name!r}; an effect sees: {', '.join(sorted(StepContext.READ))}")

    def __setattr__(self, name, value):
        raise AttributeError(f"StepContext is read-only (tried to set {name!r}): keep an effect's state on the effect")
