"""Hashed-grid neighbour search, written once as per-particle functions for both backends.

The grid has cell size = support radius h, so all neighbours of a point lie in its 27 surrounding
cells. A cell is named by its linear index ``key = (cz * ny + cy) * nx + cx``. Only occupied cells
are stored, in a hash table (Ihmsen et al. 2011, "compact hashing"; Teschner et al. 2003), so the
memory and the per-step work follow the particles, not the volume of the domain box:

- ``cell table`` (int64, flat): row 0 is the header (mask = P - 1 of the P hashed rows); rows
  1..P hold (key, begin, end) with key = -1 for an empty row; row P + 1 is reserved for one extra
  key (``dead``, the smoke's cell of the dead, sorted last). P is a power of two >= 2 x the number
  of points, so the table is at most half full and a probe ends after ~1.5 rows on average.
  A grid with at most ``DIRECT_CELLS_PER_ROW`` x P cells (a small domain, dense in particles) is
  direct-mapped instead: P = the cell count, row key + 1, header -1, no hash or probe; its empty
  rows hold the position where they would start, so the 3 cells of a grid row are one run (the lookup
  is then as cheap as a dense grid's; the hashed lookup cost ~10 % of the dam break's step).
- Points are sorted by cell (stable: a cell keeps the points in their previous memory order) and
  *reordered* in memory every step, so a cell's points are contiguous (``begin .. end``). On the
  CPU the cells follow in increasing key (z, y, x order, the memory order of the former dense
  grid); on the GPU in the order of their rows (a scan over the table), see backends/cuda.py.
- ``cell_range(key, tab)`` returns (begin, end) of a cell, an empty range when it is empty. The hash keeps
  every intermediate below 2^63 (keys < 2^31, ``MAX_KEY``), so plain Python, Numba and the CUDA
  simulator compute the same row.

Boundary particles get a table of their own, built once (static). The cost of a step is thus the
particles' count (insert, sort of the occupied keys, scatter) and never the cell count; building a
table resets its 3 (P + 2) entries, O(points).

Out-of-domain rule: positions are clamped into the domain box by the integrator (and counted in
the diagnostics as ``n_clamped``), so ``cell_of`` can never name a cell outside the grid; it also
clamps defensively.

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
from numba.extending import register_jitable

from .stages import Stage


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


#: largest cell key + 1 (the dead cell's key is n_cells): keeps key * HASH_MUL below 2^63
MAX_KEY = 2 ** 31 - 1
HASH_MUL = 2654435761  # Knuth's multiplicative constant, about 2^32 / golden ratio


@register_jitable  # plain Python where called from Python (the CUDA simulator), compiled where
def hash_key(key):  # called from jitted code of either backend
    """Row hash of a cell key in [0, MAX_KEY): the product stays below 2^63 (no wrap-around in any
    integer type), and its high bits are folded onto the low ones that the mask keeps."""
    h = key * HASH_MUL
    return h ^ (h >> 31)


@register_jitable  # as hash_key: the CUDA simulator passes arrays that an njit function cannot take
def cell_range(key, tab):
    """(begin, end) of cell ``key`` in a cell table (module docstring); begin = end when it is empty."""
    mask = tab[0]
    if mask < 0:  # direct-mapped: row key + 1 (an empty row holds an empty range)
        r = 3 * (key + 1)
        return tab[r + 1], tab[r + 2]
    s = hash_key(key) & mask
    while True:
        r = 3 * (s + 1)
        k = tab[r]
        if k == key:
            return tab[r + 1], tab[r + 2]
        if k < 0:
            return 0, 0
        s = (s + 1) & mask


@register_jitable  # as cell_range
def row_runs(tab, x_lo, x_hi):
    """How many runs of points the cells x_lo..x_hi of one grid row take: 1 in a direct-mapped
    table (its cells follow in key order and empty rows hold the position where they would
    start, so the row's points are one contiguous run), else one per cell."""
    return 1 if tab[0] < 0 else x_hi - x_lo + 1


@register_jitable  # as cell_range
def row_run(row, x_lo, x_hi, q, tab):
    """(begin, end) of the q-th run of the cells x_lo..x_hi of the grid row starting at key
    ``row`` (``row_runs``)."""
    if tab[0] < 0:
        return tab[3 * (row + x_lo + 1) + 1], tab[3 * (row + x_hi + 1) + 2]
    return cell_range(row + x_lo + q, tab)


def table_rows(n):
    """Hashed rows P of a cell table for up to n points: a power of two >= 2 n (at least 16)."""
    p = 16
    while p < 2 * n:
        p *= 2
    return p


#: a grid of at most this many cells per hashed row is direct-mapped instead (module docstring)
DIRECT_CELLS_PER_ROW = 4


def new_table(n, n_cells, direct=None):
    """An empty cell table (numpy int64) for up to n points of a grid of n_cells cells: header, P
    rows, the reserved row. Hashed (P = ``table_rows(n)``) unless the grid is small against it
    (n_cells <= DIRECT_CELLS_PER_ROW P): then direct-mapped, P = n_cells, header -1. ``direct``
    True / False forces the kind (tests)."""
    P = table_rows(n)
    if direct is None:
        direct = n_cells <= DIRECT_CELLS_PER_ROW * P
    if direct:
        P = int(n_cells)
    tab = np.zeros(3 * (P + 2), np.int64)
    tab[0] = -1 if direct else P - 1
    tab[3::3] = -1
    return tab


def table_bytes(n, n_cells, growth=1.0):
    """Bytes of the cell table for n points (x ``growth``, a table regrown 1.5x for emission) of a
    grid of n_cells cells (the kind ``new_table`` picks)."""
    m = int(math.ceil(n * growth))
    P = table_rows(m)
    if n_cells <= DIRECT_CELLS_PER_ROW * P:
        P = n_cells
    return 24 * (P + 2)


def table_fits(tab_len, n, n_cells):
    """Whether a cell table of tab_len entries holds n points: direct-mapped ones always do,
    hashed ones while at most half full."""
    P = tab_len // 3 - 2
    return P >= n_cells or P >= table_rows(n)


@numba.njit(cache=True)
def _find_or_insert(key, tab):
    mask = tab[0]
    if mask < 0:  # direct-mapped
        r = 3 * (key + 1)
        if tab[r] == key:
            return r, False
        tab[r] = key
        return r, True
    s = hash_key(key) & mask
    while True:
        r = 3 * (s + 1)
        k = tab[r]
        if k == key:
            return r, False
        if k < 0:
            tab[r] = key
            return r, True
        s = (s + 1) & mask


@numba.njit(cache=True)
def sort_into_table(cell, dead, tab, perm, row_of, keys):
    """Stable sort of points by cell into a cell table (CPU and host; serial, so deterministic).

    ``cell``: the points' keys; ``dead``: a key that goes to the reserved last row (-1: none);
    ``perm[k]``: the point that comes k-th; ``row_of``, ``keys``: scratch of len(cell). Cells come
    in increasing key, points of a cell in their order in ``cell``: the same permutation as a
    stable counting sort over a dense grid. Returns the number of points not in the dead cell.
    O(points + occupied cells x log): the table is reset (its size follows the points), never a
    grid."""
    P = tab.shape[0] // 3 - 2
    for r in range(3, tab.shape[0], 3):
        tab[r] = -1
        tab[r + 1] = 0
        tab[r + 2] = 0
    m = 0
    rd = 3 * (P + 1)
    for i in range(cell.shape[0]):
        key = cell[i]
        if key == dead:
            r = rd
            tab[r] = key
        else:
            r, new = _find_or_insert(key, tab)
            if new:
                keys[m] = key
                m += 1
        tab[r + 2] += 1
        row_of[i] = r
    ks = keys[:m]
    ks.sort()
    pos = 0
    for c in range(m):
        r, _ = _find_or_insert(ks[c], tab)
        cnt = tab[r + 2]
        tab[r + 1] = pos
        tab[r + 2] = pos
        pos += cnt
    live = pos
    cnt = tab[rd + 2]
    tab[rd + 1] = pos
    tab[rd + 2] = pos
    for i in range(cell.shape[0]):
        r = row_of[i]
        perm[tab[r + 2]] = i
        tab[r + 2] += 1
    if tab[0] < 0:  # direct-mapped: an empty row holds the position where it would start
        pos = 0
        for r in range(3, 3 * (P + 1), 3):
            if tab[r] < 0:
                tab[r + 1] = pos
                tab[r + 2] = pos
            else:
                pos = tab[r + 2]
    return live


class Grid:
    """Uniform grid over the domain box: origin [m], cell size [m], cell counts. Only a geometry:
    its cells exist as keys of the cell tables, no array is the grid's size."""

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

    def cell_table(self, cells):
        """(cell table, permutation) of points with cell keys ``cells`` (host side, numpy): the
        table of the points reordered by the permutation (module docstring)."""
        cells = np.ascontiguousarray(cells, np.int64)
        n = cells.shape[0]
        tab = new_table(n, self.n_cells)
        perm = np.empty(n, np.int64)
        sort_into_table(cells, -1, tab, perm, np.empty(n, np.int64), np.empty(n, np.int64))
        return tab, perm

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


def neighbours_of_periodic(x0, x1, x2, skip, xs, tab, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, out,
                           offset, cap):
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
            # cells x_lo..x_hi of the row in increasing x, then the wrapped cell of a periodic row
            x_lo = max(cx - 1, 0)
            x_hi = min(cx + 1, nx - 1)
            w = -1
            if p0 > 0.0:
                if cx - 1 < 0:
                    w = nx - 1
                elif cx + 1 >= nx:
                    w = 0
            nr = row_runs(tab, x_lo, x_hi)
            for q in range(nr + 1):
                if q < nr:
                    b, e = row_run(row, x_lo, x_hi, q, tab)
                elif w >= 0:
                    b, e = cell_range(row + w, tab)
                else:
                    break
                for j in range(b, e):
                    if j == skip:
                        continue
                    d0 = min_image(x0 - xs[j, 0], p0)
                    d1 = min_image(x1 - xs[j, 1], p1)
                    d2 = min_image(x2 - xs[j, 2], p2)
                    if d0 * d0 + d1 * d1 + d2 * d2 < h2:
                        if offset >= 0 and count < cap:
                            out[offset + count] = j
                        count += 1
    return count


def neighbours_of(x0, x1, x2, skip, xs, tab, ox, oy, oz, inv_cs, nx, ny, nz, h2, out, offset, cap):
    """Count the points j != skip of ``xs`` (sorted into the cell table ``tab``) with
    |x - xs_j|^2 < h2.

    If ``offset >= 0`` the indices of the first ``cap`` of them are also written to
    ``out[offset:offset + cap]`` in a fixed order (cells in z, y, x order, then memory order), which
    makes CPU runs bit-reproducible; the count is always the full one.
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
            for q in range(row_runs(tab, x_lo, x_hi)):
                b, e = row_run(row, x_lo, x_hi, q, tab)
                for j in range(b, e):
                    if j == skip:
                        continue
                    d0 = x0 - xs[j, 0]
                    d1 = x1 - xs[j, 1]
                    d2 = x2 - xs[j, 2]
                    if d0 * d0 + d1 * d1 + d2 * d2 < h2:
                        if offset >= 0 and count < cap:
                            out[offset + count] = j
                        count += 1
    return count


def pair_kernel_i(i, x, nb_start, nb_idx, xb, bnb_start, bnb_idx, h, per, F, nb_F, bnb_F):
    """The kernel's gradient factor F(|x_i - x_j|) [1/m^5] (volcano_sph.kernels) of every listed pair
    of fluid particle i, stored at the pair's slot: nb_F[k] for the fluid pair nb_idx[k], bnb_F[k]
    for the boundary pair bnb_idx[k].

    Computed once per step, right after the lists, at the positions they were built from (the
    solver's ``_neighbour_search``). Every pair force evaluated at those positions in the step
    (pressure, viscosity, heat, the local PCISPH factor) reads F from here instead of evaluating
    sqrt and the kernel again: the PCISPH loop alone evaluates its pressure force 3 or more times a
    step at the same positions. The value is the one the pair functions computed themselves (same
    minimum-image difference, same sum of squares, same kernel), so their results are unchanged to
    the bit. Memory: 8 bytes per listed pair."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        nb_F[k] = F(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
    for k in range(bnb_start[i], bnb_start[i + 1]):
        b = bnb_idx[k]
        d0 = min_image(xi0 - xb[b, 0], per[0])
        d1 = min_image(xi1 - xb[b, 1], per[1])
        d2 = min_image(xi2 - xb[b, 2], per[2])
        bnb_F[k] = F(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)


#: the per-particle stage of this module (volcano_sph/stages.py generates its launchers)
STAGES = (Stage(pair_kernel_i, over="x"),)
