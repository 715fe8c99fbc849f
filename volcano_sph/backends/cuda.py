"""CUDA backend: the stages of the stage table (volcano_sph/stages.py) as guarded cuda.jit kernels,
one thread per index (generated: volcano_sph/generated/cuda_stages.py), plus the primitives written
for the device here: neighbour search (cell ids, the hashed cell table by compare-and-swap, scans, neighbour lists),
CSR transpose, active-set compaction and block reductions. Inside a step only the scalars of the
stopping test and the time-step rule (a few bytes) come back to the host.

Differences from the CPU backend, by design: the order of particles inside a cell after the
atomic sort into the cell table is not fixed, so sums are reassociated and CPU/CUDA agree to round-off
(tests use allclose with stated tolerances), not bit for bit.
"""
import math

import numpy as np
from numba import cuda, int64, float64

from .. import kernels as _k
from .. import neighbors as _nb
from ..generated import cuda_stages as _gen
from .base import StageBackend

THREADS = 128
SCAN_THREADS = 256
SCAN_ITEMS = 8  # elements per thread of a scan tile
SCAN_TILE = SCAN_THREADS * SCAN_ITEMS


def dev(f):
    """Compile a plain function as a CUDA device function."""
    return cuda.jit(device=True)(f)


DEV_KERNELS = {name: (dev(w), dev(f)) for name, (w, f) in _k.KERNELS.items()}
neighbours_of = dev(_nb.neighbours_of)
neighbours_of_periodic = dev(_nb.neighbours_of_periodic)
cell_of = dev(_nb.cell_of)
hash_key = dev(_nb.hash_key)


@cuda.jit
def cell_ids_k(x, ox, oy, oz, inv_cs, nx, ny, nz, cell):
    i = cuda.grid(1)
    if i < x.shape[0]:
        cell[i] = cell_of(x[i, 0], x[i, 1], x[i, 2], ox, oy, oz, inv_cs, nx, ny, nz)


@cuda.jit
def fill_int_k(a, c):
    i = cuda.grid(1)
    if i < a.shape[0]:
        a[i] = c


@cuda.jit
def reset_table_k(tab):
    """Rows 1..P+1 of a cell table emptied (key -1, begin = end = 0); the header row stays."""
    r = cuda.grid(1) + 1
    if 3 * r < tab.shape[0]:
        tab[3 * r] = -1
        tab[3 * r + 1] = 0
        tab[3 * r + 2] = 0


@cuda.jit
def insert_cells_k(cell, dead, tab, row_of, cnt):
    """Each point claims its cell's row by compare-and-swap on the key (linear probing), then
    counts itself in cnt[row]; the key ``dead`` goes to the reserved last row."""
    i = cuda.grid(1)
    if i < cell.shape[0]:
        key = cell[i]
        rd = tab.shape[0] // 3 - 1
        if key == dead:
            r = rd
            tab[3 * r] = key  # every dead point writes the same value
        elif tab[0] < 0:  # direct-mapped
            r = key + 1
            tab[3 * r] = key  # every point of the cell writes the same value
        else:
            mask = tab[0]
            s = hash_key(key) & mask
            while True:
                r = s + 1
                old = cuda.atomic.cas(tab, 3 * r, -1, key)
                if old == -1 or old == key:
                    break
                s = (s + 1) & mask
        row_of[i] = r
        cuda.atomic.add(cnt, r, 1)


@cuda.jit
def table_ranges_k(cnt, tab, fill):
    """After an inclusive scan of the row counts: row r holds points cnt[r-1] .. cnt[r]."""
    r = cuda.grid(1) + 1
    if r < cnt.shape[0]:
        b = cnt[r - 1]
        tab[3 * r + 1] = b
        tab[3 * r + 2] = cnt[r]
        fill[r] = b


@cuda.jit
def scan_tiles_k(a, sums):
    """Inclusive prefix sum of each tile of SCAN_TILE elements of an int64 array (block b scans
    a[b SCAN_TILE : (b + 1) SCAN_TILE]): each thread scans SCAN_ITEMS consecutive elements, the
    thread totals are scanned in shared memory (Hillis-Steele), and the tile's total goes to
    sums[b]. With ``add_tile_offsets_k`` (and the same done to ``sums``): a device-wide scan."""
    tid = cuda.threadIdx.x
    nt = cuda.blockDim.x
    n = a.shape[0]
    lo = cuda.blockIdx.x * SCAN_TILE + tid * SCAN_ITEMS
    hi = min(lo + SCAN_ITEMS, n)
    s = 0
    for k in range(lo, hi):
        s += a[k]
        a[k] = s
    sh = cuda.shared.array(SCAN_THREADS, int64)
    sh[tid] = s
    cuda.syncthreads()
    off = 1
    while off < nt:
        v = sh[tid - off] if tid >= off else 0
        cuda.syncthreads()
        sh[tid] += v
        cuda.syncthreads()
        off *= 2
    base = sh[tid - 1] if tid > 0 else 0
    for k in range(lo, hi):
        a[k] += base
    if tid == nt - 1:
        sums[cuda.blockIdx.x] = sh[nt - 1]


@cuda.jit
def add_tile_offsets_k(a, sums):
    """Element i of tile b > 0 gets the inclusive scan of the tiles before it, sums[b - 1]."""
    i = cuda.grid(1)
    if i < a.shape[0]:
        b = i // SCAN_TILE
        if b > 0:
            a[i] += sums[b - 1]


@cuda.jit
def copy_int_k(src, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        dst[i] = src[i]


@cuda.jit
def scatter_k(cell, fill, perm):
    i = cuda.grid(1)
    if i < cell.shape[0]:
        pos = cuda.atomic.add(fill, cell[i], 1)
        perm[pos] = i


@cuda.jit
def gather2_k(src, perm, dst):
    i = cuda.grid(1)
    if i < perm.shape[0]:
        for d in range(src.shape[1]):
            dst[i, d] = src[perm[i], d]


@cuda.jit
def gather1f_k(src, perm, dst):
    i = cuda.grid(1)
    if i < perm.shape[0]:
        dst[i] = src[perm[i]]


@cuda.jit
def gather1i_k(src, perm, dst):
    i = cuda.grid(1)
    if i < perm.shape[0]:
        dst[i] = src[perm[i]]


@cuda.jit
def count_neighbours_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, counts):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        counts[i + 1] = neighbours_of(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                      ox, oy, oz, inv_cs, nx, ny, nz, h2, counts, -1, 0)
    if i == 0:
        counts[0] = 0


@cuda.jit
def count_neighbours_periodic_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, counts):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        counts[i + 1] = neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, counts, -1, 0)
    if i == 0:
        counts[0] = 0


@cuda.jit
def fill_neighbours_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, start, idx):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        neighbours_of(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                      ox, oy, oz, inv_cs, nx, ny, nz, h2, idx, start[i], start[i + 1] - start[i])


@cuda.jit
def fill_neighbours_periodic_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, start, idx):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, idx, start[i], start[i + 1] - start[i])


@cuda.jit
def count_targets_k(start, idx, tcounts):
    """tcounts[b + 1] += number of fluid particles listing boundary particle b (CSR transpose, pass 1)."""
    i = cuda.grid(1)
    if i < start.shape[0] - 1:
        for k in range(start[i], start[i + 1]):
            cuda.atomic.add(tcounts, idx[k] + 1, 1)


@cuda.jit
def scatter_targets_k(start, idx, fill, tidx, tslot):
    """CSR transpose, pass 2: fluid i is appended to each listed boundary particle's list (atomics:
    the order inside a list is not fixed, so boundary sums are reassociated)."""
    i = cuda.grid(1)
    if i < start.shape[0] - 1:
        for k in range(start[i], start[i + 1]):
            pos = cuda.atomic.add(fill, idx[k], 1)
            tidx[pos] = i
            tslot[pos] = k


@cuda.jit
def heat_active_k(flag, bf_start, act, cnt):
    """Active boundary set of the heat stage (physics/conduction_cleary1999.py), appended by atomics
    (any order: each particle's rate depends on its own lists only); clears the flags."""
    b = cuda.grid(1)
    if b < flag.shape[0]:
        if flag[b] != 0 or bf_start[b + 1] > bf_start[b]:
            act[cuda.atomic.add(cnt, 0, 1)] = b
            flag[b] = 0


@cuda.jit
def wall_active_k(bf_start, pb, act, cnt):
    """Active set of the wall constraint (physics/pressure_pcisph2009.py), appended by atomics (any
    order: each particle's update reads its own entries only); every other p_b set to 0 [Pa]."""
    b = cuda.grid(1)
    if b < pb.shape[0]:
        if bf_start[b + 1] > bf_start[b]:
            act[cuda.atomic.add(cnt, 0, 1)] = b
        elif pb[b] != 0.0:
            pb[b] = 0.0


@cuda.jit
def sum_max_k(a, out):
    """out[0] += sum(a), out[1] = max(out[1], max(a)): block tree reduction, one atomic per block."""
    ssum = cuda.shared.array(THREADS, float64)
    smax = cuda.shared.array(THREADS, float64)
    tid = cuda.threadIdx.x
    i = cuda.grid(1)
    val = a[i] if i < a.shape[0] else 0.0
    ssum[tid] = val
    smax[tid] = val
    cuda.syncthreads()
    step = cuda.blockDim.x // 2
    while step > 0:
        if tid < step:
            ssum[tid] += ssum[tid + step]
            if smax[tid + step] > smax[tid]:
                smax[tid] = smax[tid + step]
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        cuda.atomic.add(out, 0, ssum[0])
        cuda.atomic.max(out, 1, smax[0])


@cuda.jit
def max_norm2_k(a, out):
    """out[0] = max |a_i|^2 (NaN counted in out[1])."""
    smax = cuda.shared.array(THREADS, float64)
    tid = cuda.threadIdx.x
    i = cuda.grid(1)
    val = 0.0
    if i < a.shape[0]:
        val = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2]
        if not (val == val) or math.isinf(val):
            cuda.atomic.add(out, 1, 1.0)
            val = 0.0
    smax[tid] = val
    cuda.syncthreads()
    step = cuda.blockDim.x // 2
    while step > 0:
        if tid < step and smax[tid + step] > smax[tid]:
            smax[tid] = smax[tid + step]
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        cuda.atomic.max(out, 0, smax[0])


@cuda.jit
def neg_min_max_k(a, out):
    """out[0] = max(-a_i) (= -min a), out[1] = max(a_i), out[2] = 1 if any a_i is NaN (out starts at -inf)."""
    slo = cuda.shared.array(THREADS, float64)
    shi = cuda.shared.array(THREADS, float64)
    tid = cuda.threadIdx.x
    i = cuda.grid(1)
    lo = -math.inf
    hi = -math.inf
    if i < a.shape[0]:
        x = a[i]
        if not (x == x):
            cuda.atomic.max(out, 2, 1.0)
        else:
            lo = -x
            hi = x
    slo[tid] = lo
    shi[tid] = hi
    cuda.syncthreads()
    step = cuda.blockDim.x // 2
    while step > 0:
        if tid < step:
            if slo[tid + step] > slo[tid]:
                slo[tid] = slo[tid + step]
            if shi[tid + step] > shi[tid]:
                shi[tid] = shi[tid + step]
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        cuda.atomic.max(out, 0, slo[0])
        cuda.atomic.max(out, 1, shi[0])


@cuda.jit
def count_nonzero_k(a, out):
    i = cuda.grid(1)
    if i < a.shape[0] and a[i] != 0:
        cuda.atomic.add(out, 0, 1)


@cuda.jit
def count_values_k(a, out):
    """out[0] += #(a == 1), out[1] += #(a == 2)."""
    i = cuda.grid(1)
    if i < a.shape[0]:
        if a[i] == 1:
            cuda.atomic.add(out, 0, 1)
        elif a[i] == 2:
            cuda.atomic.add(out, 1, 1)


@cuda.jit
def emit_rows_k(x, v, start, template, o0, o1, o2, v0, v1, v2):
    k = cuda.grid(1)
    if k < template.shape[0]:
        i = start + k
        x[i, 0] = o0 + template[k, 0]
        x[i, 1] = o1 + template[k, 1]
        x[i, 2] = o2 + template[k, 2]
        v[i, 0] = v0
        v[i, 1] = v1
        v[i, 2] = v2


@cuda.jit
def iota_rows_k(a, start, count, first):
    k = cuda.grid(1)
    if k < count:
        a[start + k] = first + k


@cuda.jit
def fill_rows_k(a, start, count, value):
    k = cuda.grid(1)
    if k < count:
        a[start + k] = value


@cuda.jit
def copy_rows2_k(src, dst, n):
    i = cuda.grid(1)
    if i < n:
        for d in range(src.shape[1]):
            dst[i, d] = src[i, d]


@cuda.jit
def copy_rows1_k(src, dst, n):
    i = cuda.grid(1)
    if i < n:
        dst[i] = src[i]


_LAUNCHERS = {}


def launchers(kernel):
    """Every stage kernel for one smoothing kernel: the plain ones and those make(W, F) builds."""
    if kernel not in _LAUNCHERS:
        _LAUNCHERS[kernel] = {**_gen.PLAIN, **_gen.make(*DEV_KERNELS[kernel])}
    return _LAUNCHERS[kernel]


class CUDABackend(StageBackend):
    """Array management and launches on a CUDA device (or the Numba CUDA simulator)."""

    name = "cuda"
    META = _gen.META

    def __init__(self, kernel="cubic_spline"):
        self.kernel = kernel
        self.per = (0.0, 0.0, 0.0)  # periods [m] of the domain, 0 = open axis (set by the solver)
        self.k = launchers(kernel)
        self.device = self._device_name()
        self._red = self.zeros(2, np.float64)
        self._red3 = self.zeros(3, np.float64)
        self._cnt = self.zeros(1, np.int64)
        self.readbacks = 0  # device-to-host copies so far (to_host and the scalar readbacks): issue 15 item 5

    def _device_name(self):
        try:  # (numba-cuda has no cuda.simulator_enabled(); its config moved between versions)
            from numba.cuda.core import config as cuda_config
        except ImportError:  # pragma: no cover - older numba-cuda
            from numba.core import config as cuda_config
        sim = bool(getattr(cuda_config, "ENABLE_CUDASIM", False))
        try:
            d = cuda.get_current_device()
            name = d.name.decode() if isinstance(d.name, bytes) else str(d.name)
            return f"CUDA {name}" + (" (simulator)" if sim else "")
        except Exception:  # a dry (PTX-only) backend without a device
            return "CUDA (simulator)" if sim else "CUDA (no device)"

    # -- launches: one place, so that a dry backend can record every kernel and its argument types
    def _launch(self, kern, n, *args, threads=THREADS):
        if n <= 0:
            return
        kern[(n + threads - 1) // threads, threads](*args)

    def _launch_stage(self, name, n, args, kern):
        self._launch(self.k[name], n, *args)

    # -- arrays
    def empty(self, shape, dtype):
        return cuda.device_array(shape, dtype)

    def zeros(self, shape, dtype):
        return cuda.to_device(np.zeros(shape, dtype))

    def asarray(self, a):
        return cuda.to_device(np.ascontiguousarray(a))

    def to_host(self, a):
        self.readbacks += 1
        return a.copy_to_host()

    def sync(self):
        cuda.synchronize()

    def _readback(self, a):
        self.readbacks += 1
        return a.copy_to_host()

    def _scan(self, a, level=0):
        """Inclusive prefix sum of the int64 array a in place, device-wide: one block per tile of
        SCAN_TILE elements, then the tile totals scanned the same way (recursively: 2048^2 = 4 M
        elements take two levels), then added to the later tiles. O(n) work, no serial chunk."""
        n = a.shape[0]
        if n == 0:
            return
        nb = (n + SCAN_TILE - 1) // SCAN_TILE
        sums = self._scratch_n(f"_scan_sums{level}", nb)
        self._launch(scan_tiles_k, nb * SCAN_THREADS, a, sums, threads=SCAN_THREADS)  # nb blocks
        if nb > 1:
            sums = sums[:nb]
            self._scan(sums, level + 1)
            self._launch(add_tile_offsets_k, n, a, sums)

    # -- neighbour search
    def _table_sort(self, cell, n, dead, perm, tab):
        """Sort n points by cell into the cell table ``tab`` (volcano_sph/neighbors.py): rows
        claimed by compare-and-swap, counted by atomics, scanned in row order (so cells follow in
        the order of their rows, not of their keys; the dead cell's reserved row comes last), then
        scattered by atomics (the order inside a cell is not fixed on the GPU). Work: O(table
        rows + points), the table sized by the points."""
        rows = tab.shape[0] // 3  # header + P + reserved
        self._launch(reset_table_k, rows - 1, tab)
        cnt = self._scratch_n("_tab_cnt", rows)  # (not _cnt: the 1-entry counter of count_nonzero)
        cnt = cnt[:rows] if cnt.shape[0] > rows else cnt
        self._launch(fill_int_k, rows, cnt, 0)
        row_of = self._scratch_n("_row", n)[:n]  # the kernels bound themselves by its length
        self._launch(insert_cells_k, n, cell, dead, tab, row_of, cnt)
        self._scan(cnt)
        fill = self._scratch_n("_tfill_rows", rows)
        self._launch(table_ranges_k, rows - 1, cnt, tab, fill)
        self._launch(scatter_k, n, row_of, fill, perm)

    def sort_by_cell(self, x, grid, cell, perm, tab):
        self._launch(cell_ids_k, x.shape[0], x, *grid.args(), cell)
        self._table_sort(cell, x.shape[0], -1, perm, tab)

    def gather(self, src, perm, dst):
        if src.ndim == 2:
            k = gather2_k
        else:
            k = gather1f_k if src.dtype == np.float64 else gather1i_k
        self._launch(k, perm.shape[0], src, perm, dst)

    def neighbour_counts(self, xq, same, xs, cell_start, grid, h, counts, rows=True):  # rows: a CPU hint
        if any(grid.per):
            self._launch(count_neighbours_periodic_k, xq.shape[0], xq, same, xs, cell_start, *grid.nargs(), h * h,
                         counts)
        else:
            self._launch(count_neighbours_k, xq.shape[0], xq, same, xs, cell_start, *grid.args(), h * h, counts)
        self._scan(counts)
        return int(counts[counts.shape[0] - 1])

    def neighbour_fill(self, xq, same, xs, cell_start, grid, h, start, idx):
        if any(grid.per):
            self._launch(fill_neighbours_periodic_k, xq.shape[0], xq, same, xs, cell_start, *grid.nargs(), h * h,
                         start, idx)
        else:
            self._launch(fill_neighbours_k, xq.shape[0], xq, same, xs, cell_start, *grid.args(), h * h, start, idx)

    def transpose(self, start, idx, tstart, tidx, tslot):
        n = start.shape[0] - 1
        self._launch(fill_int_k, tstart.shape[0], tstart, 0)
        self._launch(count_targets_k, n, start, idx, tstart)
        self._scan(tstart)
        fill = self._scratch("_tfill", tstart.shape[0])
        self._launch(copy_int_k, tstart.shape[0], tstart, fill)
        self._launch(scatter_targets_k, n, start, idx, fill, tidx, tslot)

    def smoke_sort(self, x, age, lifetime, grid, cell, perm, tab):
        n = x.shape[0]
        self._launch(cell_ids_k, n, x, *grid.args(), cell)
        self.run("smoke_kill", age, float(lifetime), int(grid.n_cells), cell)
        self._table_sort(cell, n, int(grid.n_cells), perm, tab)
        return self.read_int(tab, tab.shape[0] - 2)  # the begin of the dead's row: the live count

    def heat_active(self, flag, bf, act, cnt):
        self._launch(fill_int_k, 1, cnt, 0)
        self._launch(heat_active_k, flag.shape[0], flag, bf[0], act, cnt)

    def wall_active(self, bf, pb, act, cnt):
        self._launch(fill_int_k, 1, cnt, 0)
        self._launch(wall_active_k, pb.shape[0], bf[0], pb, act, cnt)

    # -- scans and reductions
    def _scan_total(self, counts):
        self._scan(counts)
        return self.read_int(counts, counts.shape[0] - 1)

    def _sum(self, w):
        mean, _ = self.mean_max(w)
        return mean * w.shape[0]

    def read_int(self, a, i):
        return int(self._readback(a[i:i + 1])[0])

    def mean_max(self, a):
        n = a.shape[0]
        self.run("fill_scalar", self._red, 0.0)
        self._launch(sum_max_k, n, a, self._red)
        s, mx = self._readback(self._red)
        return (float(s) / n if n else 0.0), float(mx)

    def min_max(self, a):
        self.run("fill_scalar", self._red3, -math.inf)
        self._launch(neg_min_max_k, a.shape[0], a, self._red3)
        nlo, hi, bad = self._readback(self._red3)
        return (float("nan"), float("nan")) if bad > 0 else (-float(nlo), float(hi))

    def max_norm(self, a):
        self.run("fill_scalar", self._red, 0.0)
        self._launch(max_norm2_k, a.shape[0], a, self._red)
        m2, bad = self._readback(self._red)
        return float("nan") if bad > 0 else math.sqrt(float(m2))

    def count_values(self, a):
        cnt2 = self._scratch("_cnt2", 2)
        self._launch(fill_int_k, 2, cnt2, 0)
        self._launch(count_values_k, a.shape[0], a, cnt2)
        c = self._readback(cnt2)
        return int(c[0]), int(c[1])

    def count_nonzero(self, a):
        self._launch(fill_int_k, 1, self._cnt, 0)
        self._launch(count_nonzero_k, a.shape[0], a, self._cnt)
        return int(self._readback(self._cnt)[0])

    # -- growable arrays and emission (particles.py, emitter.py): all on the device
    def write_rows(self, dst, start, host):
        dst[start:start + len(host)].copy_to_device(np.ascontiguousarray(host))

    def copy_rows(self, src, dst, n):
        self._launch(copy_rows2_k if src.ndim == 2 else copy_rows1_k, n, src, dst, n)

    def emit_rows(self, x, v, start, template, origin, vel):
        self._launch(emit_rows_k, template.shape[0], x, v, int(start), template, float(origin[0]), float(origin[1]),
                     float(origin[2]), float(vel[0]), float(vel[1]), float(vel[2]))

    def iota_rows(self, a, start, count, first):
        self._launch(iota_rows_k, count, a, int(start), int(count), int(first))

    def fill_rows(self, a, start, count, value):
        value = float(value) if a.dtype == np.float64 else int(value)
        self._launch(fill_rows_k, count, a, int(start), int(count), value)
