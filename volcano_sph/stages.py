"""The stage table: one declaration per per-particle stage, from which both backends are generated.

A *stage* is a plain per-particle function ``f(i, ...)`` (written once, in the physics module that
owns it) run for every index of a loop domain. Its declaration, next to the function::

    STAGES = (Stage(xsph_i, over="x"),)

says everything the backends need:

- the function; its launcher is named after it without the ``_i`` (``name=`` overrides);
- ``over``: the argument whose first dimension is the loop domain (fluid ``x``, boundary ``xb``,
  smoke ``xs``, grid vertices ``phi`` ...);
- its arguments, by name: those of ``f`` after the index, in order. An argument named ``W`` or
  ``F`` is the smoothing kernel (value / gradient factor, volcano_sph.kernels): the CPU launcher
  takes it as a function argument, the CUDA kernels are specialised for it (closures);
- ``out``: the launcher stores f's return value, ``out[i] = f(i, ...)`` (the array is appended to
  the launcher's arguments);
- ``count``: the loop runs over the first ``count[0]`` entries only (an active set whose size
  stays on the device); ``index``: f is called with ``index[t]`` instead of ``t``, and ``out``
  is stored at ``out[index[t]]``;
- scalar arguments annotated ``float`` or ``int`` in f's signature are converted before the
  launch, so a launch never compiles a second specialisation for a Python int where a float is
  meant.

``python -m volcano_sph.codegen`` writes, from this table, ``volcano_sph/generated/cpu_stages.py``
(``numba.njit(parallel=True, cache=True)`` prange loops) and ``generated/cuda_stages.py``
(guarded ``cuda.jit`` kernels); ``tests/test_stages.py`` fails when they are out of date. A backend
runs a stage with ``backend.run(name, *args)``. Sorts, scans, reductions and atomics are not
stages: they stay hand-written per backend (backends/cpu.py, backends/cuda.py).
"""
from __future__ import annotations

import importlib
import inspect
import pkgutil
from dataclasses import dataclass

KERNEL_ARGS = ("W", "F")

#: modules outside volcano_sph.physics that declare stages (physics modules are discovered)
EXTRA_MODULES = ("volcano_sph.ops", "volcano_sph.emitter", "volcano_sph.surface", "volcano_sph.neighbors")


@dataclass(frozen=True)
class Stage:
    fn: object
    over: str
    name: str | None = None
    out: str | None = None
    count: str | None = None
    index: str | None = None

    @property
    def launcher(self) -> str:
        if self.name:
            return self.name
        n = self.fn.__name__
        return n[:-2] if n.endswith("_i") else n

    @property
    def fn_params(self) -> list[str]:
        """f's arguments after the index."""
        return list(inspect.signature(self.fn).parameters)[1:]

    @property
    def kernel(self) -> str | None:
        ks = [a for a in self.fn_params if a in KERNEL_ARGS]
        if len(ks) > 1:
            raise ValueError(f"stage {self.launcher}: takes both W and F; a stage takes one kernel function")
        return ks[0] if ks else None

    @property
    def params(self) -> list[str]:
        """The launcher's arguments as the caller passes them (no W/F): extras, f's, then out."""
        head = [a for a in (self.index, self.count) if a and a not in self.fn_params]
        tail = [self.out] if self.out else []
        return head + [a for a in self.fn_params if a not in KERNEL_ARGS] + tail

    @property
    def casts(self) -> list[tuple[int, str]]:
        """(position in params, "float" | "int") for the annotated scalar arguments."""
        sig = inspect.signature(self.fn).parameters
        out = []
        for j, a in enumerate(self.params):
            ann = sig[a].annotation if a in sig else inspect.Parameter.empty
            ann = getattr(ann, "__name__", ann)
            if ann in ("float", "int"):
                out.append((j, ann))
        return out

    def check(self):
        p = self.params
        for a in (self.over, self.count, self.index):
            if a and a not in p:
                raise ValueError(f"stage {self.launcher}: {a!r} is not an argument of {self.fn.__name__}")
        if self.out and self.out in self.fn_params:
            raise ValueError(f"stage {self.launcher}: out={self.out!r} is also an argument of {self.fn.__name__}")


def stage_modules() -> list[str]:
    """Every module that declares stages: the physics package (discovered, in name order) and
    EXTRA_MODULES."""
    from . import physics
    names = [f"volcano_sph.physics.{m.name}" for m in sorted(pkgutil.iter_modules(physics.__path__),
                                                              key=lambda m: m.name)]
    return names + list(EXTRA_MODULES)


def table() -> dict[str, tuple[str, Stage]]:
    """launcher name -> (module name, Stage), in module order."""
    out = {}
    for mod in stage_modules():
        for st in getattr(importlib.import_module(mod), "STAGES", ()):
            st.check()
            if st.launcher in out:
                raise ValueError(f"stage {st.launcher}: declared twice ({out[st.launcher][0]} and {mod})")
            out[st.launcher] = (mod, st)
    return out
