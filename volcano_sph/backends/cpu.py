"""CPU backend: the stages of the stage table (volcano_sph/stages.py) as numba prange loops
(generated: volcano_sph/generated/cpu_stages.py), plus the primitives written for the host here:
neighbour search, the sort into the hashed cell table (volcano_sph/neighbors.py), CSR transpose, active-set compaction and reductions.

Loops are gathers (each particle writes only its own entries) and the reductions are serial, so
results do not depend on the number of threads: runs are bit-reproducible on the CPU.
"""
import numba
import numpy as np
from numba import njit, prange

from .. import kernels as _k
from .. import neighbors as _nb
from ..generated import cpu_stages as _gen
from .base import StageBackend


def leaf(f):
    """Compile a plain function for the CPU."""
    return njit(cache=True)(f)


KERNELS = {name: (leaf(w), leaf(f)) for name, (w, f) in _k.KERNELS.items()}
neighbours_of = leaf(_nb.neighbours_of)
neighbours_of_periodic = leaf(_nb.neighbours_of_periodic)
cell_of = leaf(_nb.cell_of)


# ----------------------------------------------------------------------------- neighbour search
@njit(parallel=True, cache=True)
def cell_ids(x, ox, oy, oz, inv_cs, nx, ny, nz, cell):
    for i in prange(x.shape[0]):
        cell[i] = cell_of(x[i, 0], x[i, 1], x[i, 2], ox, oy, oz, inv_cs, nx, ny, nz)


@njit(parallel=True, cache=True)
def gather2(src, perm, dst):
    for i in prange(perm.shape[0]):
        for d in range(src.shape[1]):
            dst[i, d] = src[perm[i], d]


@njit(parallel=True, cache=True)
def gather1(src, perm, dst):
    for i in prange(perm.shape[0]):
        dst[i] = src[perm[i]]


@njit(parallel=True, cache=True)
def count_rows(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, counts, rows, K):
    """counts[i + 1] = the neighbours of point i (neighbours_of); the first K of them are written to
    rows[i K:(i + 1) K]."""
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        counts[i + 1] = neighbours_of(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                      ox, oy, oz, inv_cs, nx, ny, nz, h2, rows, i * K, K)


@njit(parallel=True, cache=True)
def count_rows_periodic(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, counts, rows, K):
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        counts[i + 1] = neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, rows, i * K, K)


@njit(parallel=True, cache=True)
def rows_to_csr(rows, K, start, idx):
    """idx[start[i]:start[i + 1]] = rows[i K:...] (every count <= K)."""
    for i in prange(start.shape[0] - 1):
        b = start[i]
        for c in range(start[i + 1] - b):
            idx[b + c] = rows[i * K + c]


@njit(cache=True)
def scan_max(a):
    """a[0] = 0 on entry; a[1:] counts -> a becomes the CSR offsets; returns the largest count."""
    mx = 0
    for i in range(1, a.shape[0]):
        if a[i] > mx:
            mx = a[i]
        a[i] += a[i - 1]
    return mx


@njit(cache=True)
def exclusive_scan_inplace(a):
    """a[0] = 0 on entry; a[1:] counts -> a becomes the CSR offsets."""
    for i in range(1, a.shape[0]):
        a[i] += a[i - 1]


@njit(parallel=True, cache=True)
def fill_neighbours(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, start, idx):
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        neighbours_of(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                      ox, oy, oz, inv_cs, nx, ny, nz, h2, idx, start[i], start[i + 1] - start[i])


@njit(parallel=True, cache=True)
def fill_neighbours_periodic(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, start, idx):
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, idx, start[i], start[i + 1] - start[i])


@njit(cache=True)
def transpose_csr(start, idx, tstart, tidx, tslot, fill):
    """Transpose the fluid->boundary lists into boundary->fluid lists (tstart has n_boundary+1
    entries); serial, so each boundary particle lists its fluid neighbours in ascending order."""
    tstart[:] = 0
    n = start.shape[0] - 1
    for k in range(start[n]):
        tstart[idx[k] + 1] += 1
    for b in range(tstart.shape[0] - 1):
        tstart[b + 1] += tstart[b]
    for b in range(tstart.shape[0] - 1):
        fill[b] = tstart[b]
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            b = idx[k]
            tidx[fill[b]] = i
            tslot[fill[b]] = k  # where the pair sits in i's list (pair terms kept per slot)
            fill[b] += 1


@njit(cache=True)
def heat_active(flag, bf_start, act, cnt):
    """Active boundary set of the heat stage (physics/conduction_cleary1999.py): flagged particles
    and those with fluid neighbours, in index order; clears the flags. cnt[0] = their number."""
    n = 0
    for b in range(flag.shape[0]):
        if flag[b] != 0 or bf_start[b + 1] > bf_start[b]:
            act[n] = b
            n += 1
            flag[b] = 0
    cnt[0] = n


@njit(cache=True)
def wall_active(bf_start, pb, act, cnt):
    """Active set of the wall constraint (physics/pressure_pcisph2009.py): the boundary particles
    with fluid neighbours this step, in index order; every other one gets p_b = 0 [Pa] (written only
    where it is not 0 already). cnt[0] = their number."""
    n = 0
    for b in range(pb.shape[0]):
        if bf_start[b + 1] > bf_start[b]:
            act[n] = b
            n += 1
        elif pb[b] != 0.0:
            pb[b] = 0.0
    cnt[0] = n


@njit(cache=True)
def ordered_sum(a):
    """Serial sum: the same result for any thread count (reproducible CG)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i]
    return s


@njit(cache=True)
def count_values(a):
    n1 = 0
    n2 = 0
    for i in range(a.shape[0]):
        if a[i] == 1:
            n1 += 1
        elif a[i] == 2:
            n2 += 1
    return n1, n2


@njit(cache=True)
def mean_max(a):
    s = 0.0
    mx = 0.0
    for i in range(a.shape[0]):
        s += a[i]
        if a[i] > mx:
            mx = a[i]
    return (s / a.shape[0] if a.shape[0] > 0 else 0.0), mx


@njit(cache=True)
def max_norm(a):
    """max_i |a_i|; NaN if any component is NaN or the square overflows (a later finite row cannot hide it)."""
    mx = 0.0
    bad = False
    for i in range(a.shape[0]):
        s = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2]
        if s > mx:
            mx = s
        elif not s <= mx:  # NaN
            bad = True
    if bad or mx == np.inf:
        return np.nan
    return np.sqrt(mx)


@njit(cache=True)
def min_max(a):
    """(min a, max a) of a scalar field; (NaN, NaN) if any entry is NaN."""
    lo = np.inf
    hi = -np.inf
    for i in range(a.shape[0]):
        x = a[i]
        if x < lo:
            lo = x
        if x > hi:
            hi = x
        if not x == x:
            return np.nan, np.nan
    return lo, hi


@njit(cache=True)
def count_nonzero(a):
    c = 0
    for i in range(a.shape[0]):
        if a[i] != 0:
            c += 1
    return c


def _grow(a, n):
    """An int32 scratch of at least n entries (grown 1.5x)."""
    if a is None or a.shape[0] < n:
        a = np.empty(max(n + n // 2, 16), np.int32)
    return a


class CPUBackend(StageBackend):
    """Array management and launches on the host. Arrays are numpy arrays."""

    name = "cpu"
    META = _gen.META

    def __init__(self, kernel="cubic_spline"):
        self.kernel = kernel
        self.W, self.F = KERNELS[kernel]
        self.per = (0.0, 0.0, 0.0)  # periods [m] of the domain, 0 = open axis (set by the solver)
        self.device = f"CPU ({numba.get_num_threads()} numba threads)"

    def _launch_stage(self, name, n, args, kern):
        if kern is None:
            _gen.LAUNCHERS[name](*args)
        else:
            _gen.LAUNCHERS[name](*args, self.W if kern == "W" else self.F)

    # -- arrays
    def empty(self, shape, dtype):
        return np.empty(shape, dtype)

    def zeros(self, shape, dtype):
        return np.zeros(shape, dtype)

    def asarray(self, a):
        return np.ascontiguousarray(a)

    def to_host(self, a):
        return np.array(a)

    def sync(self):
        pass

    # -- neighbour search
    def sort_by_cell(self, x, grid, cell, perm, tab):
        cell_ids(x, *grid.args(), cell)
        n = cell.shape[0]
        _nb.sort_into_table(cell, -1, tab, perm, self._scratch_n("_row", n), self._scratch_n("_keys", n))

    def gather(self, src, perm, dst):
        (gather2 if src.ndim == 2 else gather1)(src, perm, dst)

    #: neighbours kept per point by the counting pass (grown to the largest count seen, + 25 %, up to
    #: ROW_CAP_MAX, which holds a support of 4 r0, ~270 neighbours; int32, 4 bytes per point and slot)
    ROW_CAP0, ROW_CAP_MAX = 48, 320

    def neighbour_counts(self, xq, same, xs, cell_start, grid, h, counts, rows=True):
        """The counts, and, while every count fits the row capacity K, the lists themselves: the
        counting pass keeps each point's first K neighbours in a row of a scratch, so that
        ``neighbour_fill`` only copies the rows into the CSR instead of searching a second time
        (the same indices in the same order). A point with more than K makes the fill search
        again, and K grows for the next search. ``rows=False``: count only (a one-off search, such
        as the static boundary's at set-up, whose rows would only inflate the scratch)."""
        K = getattr(self, "_row_cap", self.ROW_CAP0) if rows else 0
        buf = self._rows = _grow(getattr(self, "_rows", None), xq.shape[0] * K)
        if any(grid.per):
            count_rows_periodic(xq, same, xs, cell_start, *grid.nargs(), h * h, counts, buf, K)
        else:
            count_rows(xq, same, xs, cell_start, *grid.args(), h * h, counts, buf, K)
        counts[0] = 0
        mx = int(scan_max(counts))
        self._pending = (counts, xq, xs, same, K, mx) if rows else None
        if rows and mx > K:
            self._row_cap = min(max(K, mx + mx // 4), self.ROW_CAP_MAX)
        return int(counts[-1])

    def neighbour_fill(self, xq, same, xs, cell_start, grid, h, start, idx):
        p, self._pending = getattr(self, "_pending", None), None
        if (p is not None and p[0] is start and p[1] is xq and p[2] is xs and p[3] == same
                and p[5] <= p[4]):  # the search just counted, and every list is in its row: copy
            rows_to_csr(self._rows, p[4], start, idx)
            return
        if any(grid.per):
            fill_neighbours_periodic(xq, same, xs, cell_start, *grid.nargs(), h * h, start, idx)
        else:
            fill_neighbours(xq, same, xs, cell_start, *grid.args(), h * h, start, idx)

    def transpose(self, start, idx, tstart, tidx, tslot):
        transpose_csr(start, idx, tstart, tidx, tslot, self._scratch("_tfill", tstart.shape[0]))

    def smoke_sort(self, x, age, lifetime, grid, cell, perm, tab):
        cell_ids(x, *grid.args(), cell)
        self.run("smoke_kill", age, float(lifetime), grid.n_cells, cell)
        n = cell.shape[0]
        return int(_nb.sort_into_table(cell, grid.n_cells, tab, perm, self._scratch_n("_row", n),
                                       self._scratch_n("_keys", n)))

    def heat_active(self, flag, bf, act, cnt):
        heat_active(flag, bf[0], act, cnt)

    def wall_active(self, bf, pb, act, cnt):
        wall_active(bf[0], pb, act, cnt)

    # -- scans and reductions
    def _scan_total(self, counts):
        """counts[1:] -> CSR offsets in place (counts[0] = 0); returns the total."""
        counts[0] = 0
        exclusive_scan_inplace(counts)
        return int(counts[-1])

    def _sum(self, w):
        return float(ordered_sum(w))

    def read_int(self, a, i):
        return int(a[i])

    def mean_max(self, a):
        m, x = mean_max(a)
        return float(m), float(x)

    def max_norm(self, a):
        return float(max_norm(a))

    def min_max(self, a):
        lo, hi = min_max(a)
        return float(lo), float(hi)

    def count_nonzero(self, a):
        return int(count_nonzero(a))

    def count_values(self, a):
        n1, n2 = count_values(a)
        return int(n1), int(n2)

    # -- growable arrays and emission (particles.py, emitter.py)
    def write_rows(self, dst, start, host):
        dst[start:start + len(host)] = host

    def copy_rows(self, src, dst, n):
        dst[:n] = src[:n]

    def emit_rows(self, x, v, start, template, origin, vel):
        k = template.shape[0]
        x[start:start + k] = template + np.asarray(origin)[None, :]
        v[start:start + k] = np.asarray(vel)[None, :]

    def iota_rows(self, a, start, count, first):
        a[start:start + count] = np.arange(first, first + count)

    def fill_rows(self, a, start, count, value):
        a[start:start + count] = value
