"""Typed scene parameters: a dataclass field that carries its unit, meaning and allowed range.

Used by scene.py for the scene's own sections and by each effect module for its parameters (an
effect owns them: ``Params`` next to the effect class). The loader (scene.py) checks every value
against this metadata and names the key path in its one-line errors; ``volcano-sph schema`` turns
the same metadata into a JSON Schema.
"""
from dataclasses import field


def param(default, unit, doc, lo=None, hi=None, lo_open=False, hi_open=False, choices=None):
    """A scalar parameter: default, SI unit ("-" for none), one-line meaning, bounds or choices."""
    return field(default=default, metadata=dict(unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open,
                                                hi_open=hi_open, choices=choices))


def vec(default, unit, doc):
    """A 3-vector of floats."""
    return field(default_factory=lambda: list(default), metadata=dict(unit=unit, doc=doc, vec=3))


def bvec(default, doc):
    """A 3-vector of booleans."""
    return field(default_factory=lambda: list(default), metadata=dict(unit="-", doc=doc, bvec=3))
