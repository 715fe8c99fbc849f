"""Uniform-grid neighbour search, written once as per-particle functions for both backends.

The grid has cell size = support radius h, so all neighbours of a point lie in its 27 surrounding
cells. Particles are sorted by cell index (counting sort) and *reordered* in memory every step, so
a cell's particles are contiguous (``cell_start[c] .. cell_start[c+1]``) and neighbouring particles
are close in memory. Boundary particles get the same grid, sorted once (static grid).

Out-of-domain rule: positions are clamped into the domain box by the integrator (and counted in
the diagnostics as ``n_clamped``), so ``cell_of`` can never index outside the grid; it also clamps
defensively.

Periodic axes (``[domain] periodic``): along a periodic axis of length L = upper - lower the
integrator wraps positions into [lower, upper) instead of clamping, the cell size is stretched to
L / floor(L / h) >= h so that a whole number of cells spans the period, the cell scan wraps around
(cell -1 is cell n-1), and every pair distance uses the minimum image, d - L round(d / L)
(``min_image``; the scene requires L >= 3 h, so each neighbour has exactly one image within h and
the three scanned cells of a row are distinct). The periods travel as ``per = (L0, L1, L2)`` with
0 for an open axis; pair functions of the physics modules apply ``min_image`` to every difference
of positions, so a particle near one face sees its neighbours across the opposite face.

The per-particle functions below take every input as an argument (no globals) so that
``backends/cpu.py`` and ``backends/cuda.py`` can compile them unchanged.
"""
import math

import numba
import numpy as np


def periodic_cell_size(lower, upper, h, periodic):
    """Cubic cell size [m] >= h such that every periodic axis holds a whole number of cells.

    Raises ValueError (with the numbers) when two periodic lengths admit no common cell size within
    [h, 1.5 h]; the scene turns it into a SceneError naming domain.periodic."""
    ext = np.asarray(upper, np.float64) - np.asarray(lower, np.float64)
    axes = [a for a in range(3) if periodic[a]]
    if not axes:
        return float(h)
    L = min(ext[a] for a in axes)
    for n in range(int(math.floor(L / h + 1e-9)), 0, -1):
        cs = L / n
        if cs > 1.5 * h:
            break
        if all(abs(ext[a] / cs - round(ext[a] / cs)) < 1e-6 for a in axes):
            return float(cs)
    raise ValueError(f"periodic lengths {[float(ext[a]) for a in axes]} m have no common cell size in "
                     f"[h, 1.5 h] (h = {h} m); make them whole multiples of one length >= h")


@numba.njit(cache=True)  # called from the cell scans; numba-cuda retargets njit functions to the GPU
def wrap_cell(c, n, p):
    """Cell index c on an axis of n cells: wrapped around when the axis is periodic (period p > 0),
    -1 when it lies outside an open axis (p = 0)."""
    if p > 0.0:
        return (c + n) % n
    if c < 0 or c >= n:
        return -1
    return c


@numba.njit(cache=True)  # called from the pair functions; numba-cuda retargets njit functions to the GPU
def min_image(d, p):
    """Minimum-image difference [m] along an axis of period p [m] (p = 0: open axis, d unchanged)."""
    if p > 0.0:
        return d - p * math.floor(d / p + 0.5)
    return d


class Grid:
    """Uniform grid over the domain box: origin [m], cell size [m], cell counts."""

    def __init__(self, lower, upper, cell_size, periodic=(False, False, False)):
        self.origin = np.asarray(lower, dtype=np.float64)
        ext = np.asarray(upper, dtype=np.float64) - self.origin
        self.cell_size = periodic_cell_size(lower, upper, cell_size, periodic)
        tol = 1e-6 if any(periodic) else 1e-9  # a period is a whole number of cells up to round-off
        self.dims = np.maximum(1, np.ceil(ext / self.cell_size - tol).astype(np.int64))
        self.n_cells = int(np.prod(self.dims))
        #: periods (L0, L1, L2) [m], 0 on open axes (see the module docstring)
        self.per = tuple(float(ext[a]) if periodic[a] else 0.0 for a in range(3))

    def cells(self, x):
        """Linear cell index of each point of x [m] (numpy, host side), clamped into the grid."""
        c = np.floor((np.asarray(x) - self.origin) / self.cell_size).astype(np.int64)
        c = np.clip(c, 0, self.dims - 1)
        return (c[:, 2] * self.dims[1] + c[:, 1]) * self.dims[0] + c[:, 0]

    def cell_start(self, cells_sorted):
        """CSR offsets (n_cells + 1) of points already sorted by cell."""
        counts = np.bincount(cells_sorted, minlength=self.n_cells)
        return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def args(self):
        """(ox, oy, oz, inv_cs, nx, ny, nz) as passed to the per-particle functions."""
        o = self.origin
        return (float(o[0]), float(o[1]), float(o[2]), 1.0 / self.cell_size,
                int(self.dims[0]), int(self.dims[1]), int(self.dims[2]))

    def nargs(self):
        """``args()`` followed by the periods (p0, p1, p2) [m], as the neighbour scans take them."""
        return self.args() + self.per


def cell_of(x0, x1, x2, ox, oy, oz, inv_cs, nx, ny, nz):
    """Linear cell index of a point, clamped into the grid."""
    cx = min(max(int(math.floor((x0 - ox) * inv_cs)), 0), nx - 1)
    cy = min(max(int(math.floor((x1 - oy) * inv_cs)), 0), ny - 1)
    cz = min(max(int(math.floor((x2 - oz) * inv_cs)), 0), nz - 1)
    return (cz * ny + cy) * nx + cx


def neighbours_of_periodic(x0, x1, x2, skip, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, out,
                           offset):
    """``neighbours_of`` with periods p0, p1, p2 [m] (0: open axis): the cell scan wraps around on
    periodic axes and distances take the minimum image (module docstring). Same fixed order."""
    cx = min(max(int(math.floor((x0 - ox) * inv_cs)), 0), nx - 1)
    cy = min(max(int(math.floor((x1 - oy) * inv_cs)), 0), ny - 1)
    cz = min(max(int(math.floor((x2 - oz) * inv_cs)), 0), nz - 1)
    count = 0
    for dz in range(-1, 2):
        z = wrap_cell(cz + dz, nz, p2)
        if z < 0:
            continue
        for dy in range(-1, 2):
            y = wrap_cell(cy + dy, ny, p1)
            if y < 0:
                continue
            row = (z * ny + y) * nx
            # cells x_lo..x_hi of one row are contiguous in the sorted arrays; a periodic row that
            # wraps is scanned as two runs (the wrapped cell, then the rest)
            x_lo = max(cx - 1, 0)
            x_hi = min(cx + 1, nx - 1)
            w_lo = 0
            w_hi = -1
            if p0 > 0.0:
                if cx - 1 < 0:
                    w_lo = nx - 1
                    w_hi = nx - 1
                elif cx + 1 >= nx:
                    w_lo = 0
                    w_hi = 0
            for run in range(2):
                a = x_lo
                e = x_hi
                if run == 1:
                    if w_hi < w_lo:
                        break
                    a = w_lo
                    e = w_hi
                for j in range(cell_start[row + a], cell_start[row + e + 1]):
                    if j == skip:
                        continue
                    d0 = min_image(x0 - xs[j, 0], p0)
                    d1 = min_image(x1 - xs[j, 1], p1)
                    d2 = min_image(x2 - xs[j, 2], p2)
                    if d0 * d0 + d1 * d1 + d2 * d2 < h2:
                        if offset >= 0:
                            out[offset + count] = j
                        count += 1
    return count


def neighbours_of(x0, x1, x2, skip, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, out, offset):
    """Count the points j != skip of ``xs`` (sorted by cell) with |x - xs_j|^2 < h2.

    If ``offset >= 0`` their indices are also written to ``out[offset:]`` in a fixed order
    (cells in z, y, x order, then memory order), which makes CPU runs bit-reproducible.
    Open domain; a periodic one uses ``neighbours_of_periodic`` (the launchers choose, so the open
    scan stays this plain loop: one function holding both scans cost ~25 % more search time on the
    dam break, measured).
    """
    cx = min(max(int(math.floor((x0 - ox) * inv_cs)), 0), nx - 1)
    cy = min(max(int(math.floor((x1 - oy) * inv_cs)), 0), ny - 1)
    cz = min(max(int(math.floor((x2 - oz) * inv_cs)), 0), nz - 1)
    count = 0
    for dz in range(-1, 2):
        z = cz + dz
        if z < 0 or z >= nz:
            continue
        for dy in range(-1, 2):
            y = cy + dy
            if y < 0 or y >= ny:
                continue
            row = (z * ny + y) * nx
            x_lo = max(cx - 1, 0)
            x_hi = min(cx + 1, nx - 1)
            # cells x_lo..x_hi of one row are contiguous in the sorted arrays
            for j in range(cell_start[row + x_lo], cell_start[row + x_hi + 1]):
                if j == skip:
                    continue
                d0 = x0 - xs[j, 0]
                d1 = x1 - xs[j, 1]
                d2 = x2 - xs[j, 2]
                if d0 * d0 + d1 * d1 + d2 * d2 < h2:
                    if offset >= 0:
                        out[offset + count] = j
                    count += 1
    return count
