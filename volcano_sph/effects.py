"""Registry of effects: scene section (and model) -> effect class, discovered from the physics modules.

An effect is a small class in the physics module named after its paper: ``key`` (its
[effects.<key>] section), ``model`` (when a section has several methods, the one it implements),
``Params`` (its parameter dataclass, volcano_sph/params.py: unit, meaning and bounds per key; the
scene loader builds it from the section and rejects keys of another model), ``stage`` (its place in
Algorithm 2 of Zhang et al. 2017: its timer's name and, unless the class names another ``slot`` of
STAGE_ORDER to run in, its slot), ``fields`` (extra per-particle fields:
name -> (components, dtype, unit, long name)), ``apply(ctx)`` (the work of its slot) and
``dt_limit(ctx)`` [s]; optional ``setup(ctx)``, ``after_predict(ctx)`` (inside the PCISPH loop, on
each prediction) and ``diagnostics(ctx)``. ``ctx`` is a StepContext (volcano_sph/context.py).
A physics module lists its effect classes in ``EFFECTS``. An effect the scene does not name is
never built, allocated or timed.
"""
import importlib
import pkgutil

#: The order of the stages, stated once (Algorithm 2 of Zhang et al. 2017; neighbour search and density
#: come first, integration last). An effect's slot before "pressure" runs on every try of a step (a
#: try the pressure solve rejects is undone and redone at dt/2); after "pressure" it runs once, on the
#: accepted prediction. Smoke is listed after "pressure" although Algorithm 2 puts it before: it reads
#: only the lava's start-of-step state and feeds nothing back, so the result is the same and a
#: rejected try never advances the smoke twice (physics/smoke_zhang2017.py).
STAGE_ORDER = ("heat", "cooling", "state_transition", "viscosity", "xsph", "pressure", "smoke", "collision")


def _discover():
    from . import physics
    sections = {}
    for m in sorted(pkgutil.iter_modules(physics.__path__), key=lambda m: m.name):
        mod = importlib.import_module(f"{physics.__name__}.{m.name}")
        for cls in getattr(mod, "EFFECTS", ()):
            models = sections.setdefault(cls.key, {})
            model = cls.__dict__.get("model")  # a class-level model name: the section has several
            if model in models:
                raise ValueError(f"effects.{cls.key}: model {model!r} registered twice")
            models[model] = cls
    return sections


#: section key -> {model name (None for a single-method section): effect class}
SECTIONS = _discover()


def section_default(key):
    """The class a section without ``model`` gets: its single class, or the one marked ``default``."""
    models = SECTIONS[key]
    if len(models) == 1:
        return next(iter(models.values()))
    marked = [c for c in models.values() if getattr(c, "default", False)]
    if len(marked) != 1 or None in models:
        raise ValueError(f"effects.{key}: {len(models)} models ({', '.join(map(str, models))}): each needs a "
                         f"class-level model name and exactly one needs default = True")
    return marked[0]


def effect_class(key, params):
    models = SECTIONS[key]
    return models.get(getattr(params, "model", None), None) or section_default(key)


def before_pressure(effect):
    """True when the effect's slot comes before the pressure solve in STAGE_ORDER."""
    return STAGE_ORDER.index(getattr(effect, "slot", effect.stage)) < STAGE_ORDER.index("pressure")


def build_effects(scene):
    """Instantiate the effects named in the scene, in STAGE_ORDER."""
    out = []
    for key in SECTIONS:
        params = getattr(scene.effects, key)
        cls = effect_class(key, params) if params is not None else None
        if cls is None or getattr(cls, "part_of", None):  # not named, or computed by another effect
            continue
        out.append(cls(scene, params))
    out.sort(key=lambda e: STAGE_ORDER.index(getattr(e, "slot", e.stage)))  # stable: module order within a slot
    return out
