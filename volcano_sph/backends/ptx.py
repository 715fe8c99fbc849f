"""Compile every CUDA kernel of the solver to PTX without a GPU (``numba.cuda.compile_ptx``).

A *dry* CUDA backend runs the solver's steps with host arrays and records each kernel launch with
its argument types instead of launching; each recorded (kernel, signature) is then compiled to PTX
for the requested compute capability (sm_90 = H100 by default). Kernels that no launch reached are
reported, so a kernel the solver never uses on this scene cannot silently escape the check.
"""
from __future__ import annotations

import numba
import numpy as np
from numba import cuda


class _FakeDevice:
    def __init__(self, cc):
        self.compute_capability = cc


def _all_kernels(mod):
    out = {}
    for name, obj in vars(mod).items():
        if hasattr(obj, "py_func") and hasattr(obj, "configure") and name.endswith("_k"):
            out[name] = obj
    return out


def dry_backend(kernel="cubic_spline"):
    from . import cuda as cb

    class DryCUDABackend(cb.CUDABackend):
        def __init__(self, kernel):
            self.kernel = kernel
            self.k = cb.launchers(kernel)
            self.device = "dry CUDA (PTX only)"
            self.records = {}
            self._red = np.zeros(2)
            self._red3 = np.zeros(3)
            self._cnt = np.zeros(1, np.int64)

        def _launch(self, kern, n, *args, threads=cb.THREADS):
            sig = tuple(numba.typeof(a) for a in args)
            name = next((k for k, v in {**_all_kernels(cb), **self.k}.items() if v is kern), repr(kern))
            self.records.setdefault(name, (kern, set()))[1].add(sig)

        def empty(self, shape, dtype):
            return np.zeros(shape, dtype)

        def zeros(self, shape, dtype):
            return np.zeros(shape, dtype)

        def asarray(self, a):
            return np.ascontiguousarray(a)

        def to_host(self, a):
            return np.array(a)

        def sync(self):
            pass

        def _readback(self, a):
            return np.array(a)

        def write_rows(self, dst, start, host):
            dst[start:start + len(host)] = host

        def smoke_count(self, *args):  # some smoke, so every smoke kernel launches
            super().smoke_count(*args)
            return min(4, args[0].shape[0])

        def smoke_sort(self, x, age, lifetime, grid, cell, perm, tab):  # nobody dies in a dry run
            super().smoke_sort(x, age, lifetime, grid, cell, perm, tab)
            return x.shape[0]

        def count_in_slab(self, *args):  # "occupied" every other call: the submerged-vent path launches too
            super().count_in_slab(*args)
            self._slab = not getattr(self, "_slab", False)
            return 1 if self._slab else 0

        def mdot(self, m, a, b, w):  # a non-zero inner product, so the CG loop launches all its kernels
            super().mdot(m, a, b, w)
            return 1.0

    return DryCUDABackend(kernel)


def exercise(backend, scene_variants, steps=2):
    """Run ``steps`` steps of each scene on ``backend``, then the launches a short run skips (the
    submerged-vent lift, after 5 blocked steps, and a blocked-vent test) and the eq (12) surface
    field pass on a small blob,
    so that every stage of the stage table is launched at least once."""
    from ..solver import Solver
    from .. import surface as su
    for scene in scene_variants:
        s = Solver(scene, backend=backend)
        for _ in range(steps):
            s.step()
        for v in s.vents:
            backend.shift_column(s.f["x"], v.e.position, v.dir, v.radius, v.radius + s.r0, -s.r0, s.r0,
                                 s.s["clamped"], 0)
            # and the occupancy test on a slab that holds the layers just emitted
            backend.count_in_slab(s.f["x"], v.e.position, v.dir, v.radius + s.r0, 2.0 * s.r0, s.s["clamped"])
    xs = np.random.default_rng(0).random((16, 3)) * 0.05
    su.field(xs, np.full(16, 1e-6), np.full(16, 1000.0), 0.02, 0.01, backend.kernel, True, backend=backend)
    # a scan longer than one tile (the tiny scenes' arrays fit in one): the device-wide scan's pass
    # that adds the tile totals launches too
    if hasattr(backend, "_scan"):  # a CUDA backend (exercise also drives recording CPU ones)
        from . import cuda as _cb
        backend._scan(np.zeros(2 * _cb.SCAN_TILE + 1, np.int64))


def compile_all(scene_variants, cc=(9, 0), kernel="cubic_spline", steps=2):
    """Run ``steps`` dry steps of each scene, compile every recorded kernel to PTX.

    Returns (ptx_sizes: {kernel name: bytes}, missing: kernels never launched). The kernels that
    must be reached are the hand-written ones of backends/cuda.py and every stage of the stage
    table (volcano_sph/stages.py)."""
    from . import cuda as cb
    import numba.cuda.dispatcher as disp

    b = dry_backend(kernel)
    with np.errstate(all="ignore"):  # dry arrays are zeros: 1/0 volumes are expected, never used
        exercise(b, scene_variants, steps)
    # device functions called from a kernel ask the current device for its compute capability;
    # without a GPU we answer with the target's (only for this PTX compilation)
    saved = disp.get_current_device
    disp.get_current_device = lambda: _FakeDevice(cc)
    sizes = {}
    try:
        for name, (kern, sigs) in b.records.items():
            for sig in sigs:
                ptx, _ = cuda.compile_ptx(kern.py_func, sig, cc=cc)
                assert f".target sm_{cc[0]}{cc[1]}" in ptx
                sizes[name] = sizes.get(name, 0) + len(ptx)
    finally:
        disp.get_current_device = saved
    from ..stages import table
    defined = set(_all_kernels(cb)) | set(table())
    return sizes, sorted(defined - set(sizes))
