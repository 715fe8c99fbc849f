"""Uniform-grid neighbour search, written once as per-particle functions for both backends.

The grid has cell size = support radius h, so all neighbours of a point lie in its 27 surrounding
cells. Particles are sorted by cell index (counting sort) and *reordered* in memory every step, so
a cell's particles are contiguous (``cell_start[c] .. cell_start[c+1]``) and neighbouring particles
are close in memory. Boundary particles get the same grid, sorted once (static grid).

Out-of-domain rule: positions are clamped into the domain box by the integrator (and counted in
the diagnostics as ``n_clamped``), so ``cell_of`` can never index outside the grid; it also clamps
defensively.

The per-particle functions below take every input as an argument (no globals) so that
``backends/cpu.py`` and ``backends/cuda.py`` can compile them unchanged.
"""
import math

import numpy as np


class Grid:
    """Uniform grid over the domain box: origin [m], cell size [m], cell counts."""

    def __init__(self, lower, upper, cell_size):
        self.origin = np.asarray(lower, dtype=np.float64)
        self.cell_size = float(cell_size)
        ext = np.asarray(upper, dtype=np.float64) - self.origin
        self.dims = np.maximum(1, np.ceil(ext / self.cell_size - 1e-9).astype(np.int64))
        self.n_cells = int(np.prod(self.dims))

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


def cell_of(x0, x1, x2, ox, oy, oz, inv_cs, nx, ny, nz):
    """Linear cell index of a point, clamped into the grid."""
    cx = min(max(int(math.floor((x0 - ox) * inv_cs)), 0), nx - 1)
    cy = min(max(int(math.floor((x1 - oy) * inv_cs)), 0), ny - 1)
    cz = min(max(int(math.floor((x2 - oz) * inv_cs)), 0), nz - 1)
    return (cz * ny + cy) * nx + cx


def neighbours_of(x0, x1, x2, skip, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, out, offset):
    """Count the points j != skip of ``xs`` (sorted by cell) with |x - xs_j|^2 < h2.

    If ``offset >= 0`` their indices are also written to ``out[offset:]`` in a fixed order
    (cells in z, y, x order, then memory order), which makes CPU runs bit-reproducible.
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
