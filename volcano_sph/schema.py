"""JSON Schema (draft 2020-12) of scene files, from the same dataclass metadata the loader checks.

``volcano-sph schema > scene.schema.json`` and point an editor at it (Taplo / Even Better TOML:
``#:schema ./scene.schema.json`` on a scene's first line, or ``[[schema]]`` in .taplo.toml) for
completion, units and ranges in the hover text, and red marks on unknown keys and out-of-range
values. An [effects.<key>] section with several models validates against exactly one of them,
so a key of another model is marked too. The loader (scene.py) stays the authority: it also
checks what a schema cannot say (geometry inside the domain, T_melt > T_solidify, ...).

Why not pydantic: the typed parameters already live in dataclasses whose metadata carries unit,
meaning and bounds, the loader's one-line errors (key path, allowed range, value) are tested, and
the GPU machine's image has no pydantic (it would travel as a wheel); this module gives the schema
export, the part pydantic would have added, in ~100 lines without a new dependency.

What the schema cannot say and only the loader checks: finiteness (TOML has nan and inf, JSON
Schema bounds do not exclude them), integer versus float (JSON Schema counts 3.0 as an integer; the
loader wants an integer literal), and every cross-field rule.
"""
from __future__ import annotations

import dataclasses
import json

from . import scene as sc


def _number(tp, m):
    out = {"type": "integer" if tp is int else "number"}
    if m.get("lo") is not None:
        out["exclusiveMinimum" if m.get("lo_open") else "minimum"] = m["lo"]
    if m.get("hi") is not None:
        out["exclusiveMaximum" if m.get("hi_open") else "maximum"] = m["hi"]
    return out


def _field(tp, f):
    m = f.metadata
    if "vec" in m:
        out = {"type": "array", "items": {"type": "number"}, "minItems": m["vec"], "maxItems": m["vec"]}
    elif "bvec" in m:
        out = {"type": "array", "items": {"type": "boolean"}, "minItems": m["bvec"], "maxItems": m["bvec"]}
    elif "items" in m:
        out = {"type": "array", "items": {"enum": list(m["items"])}}
    elif "item" in m:  # [[fluid]] ...: an array of tables (the loader also takes one table)
        one = _object(m["item"])
        return {"anyOf": [{"type": "array", "items": one}, one]}
    elif tp is bool:
        out = {"type": "boolean"}
    elif tp is str:
        out = {"type": "string"}
        if m.get("choices"):
            out["enum"] = list(m["choices"])
    elif tp in (int, float):
        out = _number(tp, m)
    else:  # pragma: no cover - a field type the loader does not know either
        raise TypeError(f"{f.name}: no schema for {tp}")
    unit = m.get("unit", "")
    out["description"] = m.get("doc", "") + (f" [{unit}]" if unit and unit != "-" else "")
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    if not _required(f):
        out["default"] = default
    return out


def _required(f):
    """A choice whose default is not one of its choices must be given (e.g. effects.viscosity.wall)."""
    ch = f.metadata.get("choices")
    return bool(ch) and f.default not in ch


def _object(cls, const_model=None, require_model=False):
    props = {}
    for f, tp in sc.public_fields(cls, vars(sc)):
        if "effect" in f.metadata:
            props[f.name] = _effect(f.name)
        elif sc._is_dc(tp):
            props[f.name] = _object(tp)
        else:
            props[f.name] = _field(tp, f)
    if const_model is not None:
        props["model"] = {**props["model"], "const": const_model}
    out = {"type": "object", "properties": props, "additionalProperties": False}
    req = (["model"] if require_model else []) + [f.name for f, _ in sc.public_fields(cls, vars(sc)) if _required(f)]
    if req:
        out["required"] = req
    return out


def _effect(key):
    from .effects import SECTIONS, section_default
    models = SECTIONS[key]
    if len(models) == 1:
        return _object(next(iter(models.values())).Params)
    default = section_default(key)
    return {"oneOf": [_object(c.Params, const_model=m, require_model=c is not default) for m, c in models.items()],
            "description": f"[effects.{key}]: model = " + " | ".join(f'"{m}"' for m in models)
                           + f' (default "{default.model}"); each model has its own keys'}


def json_schema() -> dict:
    out = _object(sc.Scene)
    out["properties"]["scale"] = {
        "type": "object", "additionalProperties": {"type": "object"},
        "description": "named override tables [scale.<name>] (dotted keys), applied with --scale NAME"}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "volcano-sph scene", **out}


def main():
    import sys
    try:
        sys.stdout.write(json.dumps(json_schema(), indent=1) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # `volcano-sph schema | head`
        sys.stderr.close()
    return 0
