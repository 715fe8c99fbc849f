"""Particle arrays that grow and shrink without reallocating every step.

Each field lives in a *base* array of ``capacity`` rows on the backend (host or device); the arrays
the kernels see are views of the first ``n`` rows, so every kernel's loop bound (``x.shape[0]``)
is the live count. Growing past the capacity reallocates once to 1.5x (amortised O(1) per added
particle; the live rows are copied on the device); shrinking (deletion, compaction) only moves
the views. Persistent fields have a second base (``buf``) so the per-step reordering by cell can
gather into it and swap, as before.
"""
from __future__ import annotations

import numpy as np

GROWTH = 1.5


class ParticleArrays:
    """A set of per-particle arrays with a live count and a capacity.

    ``spec``: name -> (components, dtype, unit, long name); ``extra_rows``: fields with n + k rows
    (CSR offsets: name -> k); ``buffers``: keep a second base per field for gather-and-swap."""

    def __init__(self, backend, spec, n, capacity=None, buffers=False, extra_rows=None, init=None):
        self.b = backend
        self.spec = dict(spec)
        self.extra = dict(extra_rows or {})
        self.buffers = buffers
        self.n = int(n)
        self.capacity = max(int(capacity or 0), self.n, 1)
        self.base = {}
        self.buf = {}
        for k in self.spec:
            self.base[k] = self._alloc(k, self.capacity)
            if buffers:
                self.buf[k] = self._alloc(k, self.capacity, empty=True)
        if init:
            for k, a in init.items():
                self.b.write_rows(self.base[k], 0, np.ascontiguousarray(a, dtype=self.base[k].dtype))
        self.views = {}
        self.bviews = {}
        self._refresh()

    def _shape(self, k, rows):
        c = self.spec[k][0]
        rows += self.extra.get(k, 0)
        return (rows, c) if c > 1 else (rows,)

    def _alloc(self, k, rows, empty=False):
        dt = np.dtype(self.spec[k][1])
        return (self.b.empty if empty else self.b.zeros)(self._shape(k, rows), dt)

    def _refresh(self):
        for k in self.spec:
            m = self.n + self.extra.get(k, 0)
            self.views[k] = self.base[k][:m]
            if self.buffers:
                self.bviews[k] = self.buf[k][:m]

    def __getitem__(self, k):
        return self.views[k]

    def __contains__(self, k):
        return k in self.views

    def keys(self):
        return self.views.keys()

    def items(self):
        return self.views.items()

    def swap(self, k):
        """After gathering into ``bviews[k]``: the buffer becomes the field."""
        self.base[k], self.buf[k] = self.buf[k], self.base[k]
        self.views[k], self.bviews[k] = self.bviews[k], self.views[k]

    def ensure_capacity(self, n):
        """Room for n rows; reallocates (to max(n, 1.5 capacity)) only when n exceeds the capacity.
        Returns True when it reallocated."""
        if n <= self.capacity:
            return False
        cap = max(int(n), int(self.capacity * GROWTH) + 16)
        for k in self.spec:
            new = self._alloc(k, cap)
            live = self.n + self.extra.get(k, 0)
            if live:
                self.b.copy_rows(self.base[k], new, live)
            self.base[k] = new
            if self.buffers:
                self.buf[k] = self._alloc(k, cap, empty=True)
        self.capacity = cap
        self._refresh()
        return True

    def set_n(self, n):
        """Change the live count (growing reallocates only past the capacity)."""
        self.ensure_capacity(n)
        self.n = int(n)
        self._refresh()
