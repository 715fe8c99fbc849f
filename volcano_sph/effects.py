"""Registry of effects: scene section (and model) -> effect class, discovered from the physics modules.

An effect is a small class in the physics module named after its paper: ``key`` (its
[effects.<key>] section), ``model`` (when a section has several methods, the one it implements),
``Params`` (its parameter dataclass, volcano_sph/params.py: unit, meaning and bounds per key; the
scene loader builds it from the section and rejects keys of another model), ``stage`` (its place in
Algorithm 2 of Zhang et al. 2017: its timer's name and, unless the class names another ``slot`` of
STAGE_ORDER to run in, its slot), ``fields`` (extra per-particle fields:
name -> (components, dtype, unit, long name)), ``apply(solver)`` and ``dt_limit(solver)`` [s].
A physics module lists its effect classes in ``EFFECTS``. An effect the scene does not name is
never built, allocated or timed.
"""
import importlib
import pkgutil

#: Algorithm 2 order of the stages that effects plug into (after neighbour search and density).
STAGE_ORDER = ("heat", "cooling", "state_transition", "viscosity", "xsph", "smoke", "pressure", "collision")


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
    return next(c for c in models.values() if getattr(c, "default", False))


def effect_class(key, params):
    models = SECTIONS[key]
    return models.get(getattr(params, "model", None), None) or section_default(key)


def build_effects(scene):
    """Instantiate the effects named in the scene, in Algorithm 2 order."""
    out = []
    for key in SECTIONS:
        params = getattr(scene.effects, key)
        cls = effect_class(key, params) if params is not None else None
        if cls is None or getattr(cls, "part_of", None):  # not named, or computed by another effect
            continue
        out.append(cls(scene, params))
    out.sort(key=lambda e: STAGE_ORDER.index(getattr(e, "slot", e.stage)))  # stable: module order within a slot
    return out
