"""CUDA backend: the same per-particle physics functions compiled as CUDA device functions, one
thread per particle. Neighbour search (cell ids, counting sort by atomics, scans, neighbour lists)
runs on the device; inside a step only the scalars of the stopping test and the time-step rule
(a few bytes) come back to the host.

Differences from the CPU backend, by design: the order of particles inside a cell after the
atomic counting sort is not fixed, so sums are reassociated and CPU/CUDA agree to round-off
(tests use allclose with stated tolerances), not bit for bit.
"""
import math

import numpy as np
from numba import cuda, int64, float64

from .. import kernels as _k
from .. import neighbors as _nb
from .. import emitter as _em
from .. import surface as _su
from ..physics import collision_ihmsen2010 as _co
from ..physics import conduction_cleary1999 as _hc
from ..physics import smoke_zhang2017 as _sm
from ..physics import cooling_air as _ca
from ..physics import density_akinci2012 as _dens
from ..physics import phase_solenthaler2007 as _ph
from ..physics import pressure_pcisph2009 as _pc
from ..physics import viscosity_morris1997 as _vm
from ..physics import xsph_monaghan1989 as _xs
from ..physics import viscosity_seeton2006 as _vs
from ..physics import viscosity_implicit as _vi

THREADS = 128
SCAN_THREADS = 256


def dev(f):
    """Compile a plain physics function as a CUDA device function."""
    return cuda.jit(device=True)(f)


DEV_KERNELS = {name: (dev(w), dev(f)) for name, (w, f) in _k.KERNELS.items()}
neighbours_of = dev(_nb.neighbours_of)
neighbours_of_periodic = dev(_nb.neighbours_of_periodic)
cell_of = dev(_nb.cell_of)
density_i = dev(_dens.density_i)
kernel_sum_i = dev(_dens.kernel_sum_i)
predict_i = dev(_pc.predict_i)
pressure_update_i = dev(_pc.pressure_update_i)
compression_i = dev(_pc.compression_i)
pressure_accel_i = dev(_pc.pressure_accel_i)
delta_i = dev(_pc.delta_i)
wall_density_i = dev(_pc.wall_density_i)
wall_delta_i = dev(_pc.wall_delta_i)
wall_pressure_update_i = dev(_pc.wall_pressure_update_i)
integrate_i = dev(_pc.integrate_i)
heat_rate_i = dev(_hc.heat_rate_i)
boundary_heat_rate_i = dev(_hc.boundary_heat_rate_i)
bb_weight_i = dev(_hc.bb_weight_i)
advance_T_i = dev(_hc.advance_T_i)
advance_Tb_i = dev(_hc.advance_Tb_i)
advance_Tb_active_i = dev(_hc.advance_Tb_active_i)
cool_i = dev(_ca.cool_i)
seeton_mu_i = dev(_vs.seeton_mu_i)
viscosity_var_i = dev(_vm.viscosity_i)
xsph_i = dev(_xs.xsph_i)
phase_update_i = dev(_ph.phase_update_i)
freeze_i = dev(_ph.freeze_i)
count_phase_i = dev(_ph.count_phase_i)
mask_solid_i = dev(_ph.mask_solid_i)
visc_lap_i = dev(_vi.visc_lap_i)
visc_apply_i = dev(_vi.visc_apply_i)
visc_diag_i = dev(_vi.visc_diag_i)
mdot_i = dev(_vi.mdot_i)
axpy_i = dev(_vi.axpy_i)
precond_i = dev(_vi.precond_i)
xpby_i = dev(_vi.xpby_i)
rhs_i = dev(_vi.rhs_i)
accel_from_i = dev(_vi.accel_from_i)
collide_i = dev(_co.collide_i)
in_slab_i = dev(_em.in_slab_i)
drive_i = dev(_em.drive_i)
shift_column_i = dev(_em.shift_column_i)
smoke_count_i = dev(_sm.smoke_count_i)
smoke_spawn_i = dev(_sm.smoke_spawn_i)
smoke_density_i = dev(_sm.smoke_density_i)
smoke_vorticity_i = dev(_sm.smoke_vorticity_i)
smoke_accel_i = dev(_sm.smoke_accel_i)
field_vertex_i = dev(_su.field_vertex_i)
smoke_commit_i = dev(_sm.smoke_commit_i)
smoke_kill_i = dev(_sm.smoke_kill_i)


# ------------------------------------------------------------------ kernel-independent kernels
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
def count_cells_k(cell, counts):
    i = cuda.grid(1)
    if i < cell.shape[0]:
        cuda.atomic.add(counts, cell[i] + 1, 1)


@cuda.jit
def scan_k(a):
    """Inclusive prefix sum of an int64 array in one block: each thread scans a contiguous chunk,
    then the chunk totals are scanned in shared memory (Hillis-Steele)."""
    tid = cuda.threadIdx.x
    nt = cuda.blockDim.x
    n = a.shape[0]
    chunk = (n + nt - 1) // nt
    lo = tid * chunk
    hi = min(lo + chunk, n)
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
                                      ox, oy, oz, inv_cs, nx, ny, nz, h2, counts, -1)
    if i == 0:
        counts[0] = 0


@cuda.jit
def count_neighbours_periodic_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, counts):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        counts[i + 1] = neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, counts, -1)
    if i == 0:
        counts[0] = 0


@cuda.jit
def fill_neighbours_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, start, idx):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        neighbours_of(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                      ox, oy, oz, inv_cs, nx, ny, nz, h2, idx, start[i])


@cuda.jit
def fill_neighbours_periodic_k(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, start, idx):
    i = cuda.grid(1)
    if i < xq.shape[0]:
        skip = i if same else -1
        neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, idx, start[i])


@cuda.jit
def fill_vec_k(a, g0, g1, g2):
    i = cuda.grid(1)
    if i < a.shape[0]:
        a[i, 0] = g0
        a[i, 1] = g1
        a[i, 2] = g2


@cuda.jit
def fill_scalar_k(a, c):
    i = cuda.grid(1)
    if i < a.shape[0]:
        a[i] = c


@cuda.jit
def predict_k(x, v, a_np, a_p, dt, x_pred, v_pred):
    i = cuda.grid(1)
    if i < x.shape[0]:
        predict_i(i, x, v, a_np, a_p, dt, x_pred, v_pred)


@cuda.jit
def pressure_update_k(rho_pred, rho0, dunit, inv_dt2, p, err):
    i = cuda.grid(1)
    if i < p.shape[0]:
        pressure_update_i(i, rho_pred, rho0, dunit, inv_dt2, p, err)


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
def wall_pressure_update_k(rho_w, sigma, dunitb, inv_dt2, pb):
    b = cuda.grid(1)
    if b < pb.shape[0]:
        wall_pressure_update_i(b, rho_w, sigma, dunitb, inv_dt2, pb)


@cuda.jit
def seeton_mu_k(T, q, y, gamma, rho0, mu_min, mu_max, mu):
    i = cuda.grid(1)
    if i < T.shape[0]:
        seeton_mu_i(i, T, q, y, gamma, rho0, mu_min, mu_max, mu)


@cuda.jit
def advance_T_k(T, q, rho, c, dt):
    i = cuda.grid(1)
    if i < T.shape[0]:
        advance_T_i(i, T, q, rho, c, dt)


@cuda.jit
def cool_k(T, rho, m, rho0, thr, area, h_c, eps, T_air, c, dt):
    i = cuda.grid(1)
    if i < T.shape[0]:
        cool_i(i, T, rho, m, rho0, thr, area, h_c, eps, T_air, c, dt)


@cuda.jit
def advance_Tb_k(Tb, qb, rho_b, c_b, dt):
    b = cuda.grid(1)
    if b < Tb.shape[0]:
        advance_Tb_i(b, Tb, qb, rho_b, c_b, dt)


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
def advance_Tb_active_k(act, cnt, Tb, qb, rho_b, c_b, dt, bb_start, bb_idx, flag):
    t = cuda.grid(1)
    if t < cnt[0]:  # launched over all boundary particles: the count stays on the device
        advance_Tb_active_i(t, act, Tb, qb, rho_b, c_b, dt, bb_start, bb_idx, flag)


@cuda.jit
def compression_k(rho, rho0, err):
    i = cuda.grid(1)
    if i < rho.shape[0]:
        compression_i(i, rho, rho0, err)


@cuda.jit
def integrate_k(x, v, x_pred, v_pred, lo0, lo1, lo2, hi0, hi1, hi2, per, clamped):
    i = cuda.grid(1)
    if i < x.shape[0]:
        integrate_i(i, x, v, x_pred, v_pred, lo0, lo1, lo2, hi0, hi1, hi2, per, clamped)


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
def phase_update_k(T, phase, k, T_sol, T_melt, k_sol, k_liq, melted):
    i = cuda.grid(1)
    if i < T.shape[0]:
        phase_update_i(i, T, phase, k, T_sol, T_melt, k_sol, k_liq, melted)


@cuda.jit
def freeze_k(phase, x, x_pred, v_pred):
    i = cuda.grid(1)
    if i < phase.shape[0]:
        freeze_i(i, phase, x, x_pred, v_pred)


@cuda.jit
def count_phase_k(T, phase, T_sol, T_melt, out):
    i = cuda.grid(1)
    if i < T.shape[0]:
        count_phase_i(i, T, phase, T_sol, T_melt, out)


@cuda.jit
def mask_solid_k(phase, a):
    i = cuda.grid(1)
    if i < phase.shape[0]:
        mask_solid_i(i, phase, a)


@cuda.jit
def copy2_k(src, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        for d in range(dst.shape[1]):
            dst[i, d] = src[i, d]


@cuda.jit
def mdot_k(m, a, b, out):
    i = cuda.grid(1)
    if i < m.shape[0]:
        mdot_i(i, m, a, b, out)


@cuda.jit
def axpy_k(alpha, xv, y):
    i = cuda.grid(1)
    if i < y.shape[0]:
        axpy_i(i, alpha, xv, y)


@cuda.jit
def precond_k(r, diag, z):
    i = cuda.grid(1)
    if i < r.shape[0]:
        precond_i(i, r, diag, z)


@cuda.jit
def xpby_k(z, beta, p):
    i = cuda.grid(1)
    if i < z.shape[0]:
        xpby_i(i, z, beta, p)


@cuda.jit
def cg_rhs_k(v, a_np, dt, u):
    i = cuda.grid(1)
    if i < v.shape[0]:
        rhs_i(i, v, a_np, dt, u)


@cuda.jit
def cg_accel_k(v, u, dt, a_np):
    i = cuda.grid(1)
    if i < v.shape[0]:
        accel_from_i(i, v, u, dt, a_np)


# ---------------------------------------------------------------- kernels that take W or F
@cuda.jit
def collide_k(x, x_pred, v_pred, v, xnd, bcs, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, phase, use_phase,
              nb_start, nb_idx, r0, eps, lam, g0, g1, g2, dt, contact):
    i = cuda.grid(1)
    if i < x.shape[0]:
        collide_i(i, x, x_pred, v_pred, v, xnd, bcs, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, phase, use_phase,
                  nb_start, nb_idx, r0, eps, lam, g0, g1, g2, dt, contact)


@cuda.jit
def in_slab_k(x, c0, c1, c2, d0, d1, d2, R2, half, out):
    i = cuda.grid(1)
    if i < x.shape[0]:
        in_slab_i(i, x, c0, c1, c2, d0, d1, d2, R2, half, out)


@cuda.jit
def drive_k(x, v, c0, c1, c2, d0, d1, d2, R2, a_lo, a_hi, w0, w1, w2):
    i = cuda.grid(1)
    if i < x.shape[0]:
        drive_i(i, x, v, c0, c1, c2, d0, d1, d2, R2, a_lo, a_hi, w0, w1, w2)


@cuda.jit
def shift_column_k(x, c0, c1, c2, d0, d1, d2, R_in, R_out, a_min, step, phase, use_phase):
    i = cuda.grid(1)
    if i < x.shape[0]:
        shift_column_i(i, x, c0, c1, c2, d0, d1, d2, R_in, R_out, a_min, step, phase, use_phase)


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


@cuda.jit
def smoke_kill_k(age, lifetime, dead, cell):
    i = cuda.grid(1)
    if i < age.shape[0]:
        smoke_kill_i(i, age, lifetime, dead, cell)


@cuda.jit
def smoke_count_k(T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts):
    i = cuda.grid(1)
    if i == 0:
        counts[0] = 0
    if i < T.shape[0]:
        smoke_count_i(i, T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts)


@cuda.jit
def smoke_spawn_k(x, v, offs, pid, seed, step, R, alpha, ab0, ab1, ab2, dt, xs, vs, age, n0):
    i = cuda.grid(1)
    if i < x.shape[0]:
        smoke_spawn_i(i, x, v, offs, pid, seed, step, R, alpha, ab0, ab1, ab2, dt, xs, vs, age, n0)


@cuda.jit
def smoke_commit_k(xs, vs, x_pred, v_pred, age, dt, lo0, lo1, lo2, hi0, hi1, hi2):
    i = cuda.grid(1)
    if i < xs.shape[0]:
        smoke_commit_i(i, xs, vs, x_pred, v_pred, age, dt, lo0, lo1, lo2, hi0, hi1, hi2)


def make_kernel_launchers(W, F):
    """CUDA kernels specialised for one smoothing kernel (W, F device functions)."""

    @cuda.jit
    def density_k(x, m, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, rho):
        i = cuda.grid(1)
        if i < x.shape[0]:
            rho[i] = density_i(i, x, m, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, W)

    @cuda.jit
    def kernel_sums_k(xb, nb_start, nb_idx, h, per, out):
        i = cuda.grid(1)
        if i < xb.shape[0]:
            out[i] = kernel_sum_i(i, xb, nb_start, nb_idx, h, per, W)

    @cuda.jit
    def pressure_accel_k(x, m, p, rho0, nb_start, nb_idx, xb, psi_b, pb, bnb_start, bnb_idx, h, per, a_p):
        i = cuda.grid(1)
        if i < x.shape[0]:
            pressure_accel_i(i, x, m, p, rho0, nb_start, nb_idx, xb, psi_b, pb, bnb_start, bnb_idx, h, per, F, a_p)

    @cuda.jit
    def viscosity_var_k(x, v, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per,
                        a_np):
        i = cuda.grid(1)
        if i < x.shape[0]:
            viscosity_var_i(i, x, v, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx,
                            h, per, F, a_np)

    @cuda.jit
    def visc_lap_k(x, nb_start, nb_idx, xb, bnb_start, bnb_idx, h, per, wall, lapf, lapb):
        i = cuda.grid(1)
        if i < x.shape[0]:
            visc_lap_i(i, x, nb_start, nb_idx, xb, bnb_start, bnb_idx, h, per, F, wall, lapf, lapb)

    @cuda.jit
    def visc_apply_k(m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt, u, out):
        i = cuda.grid(1)
        if i < m.shape[0]:
            visc_apply_i(i, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt,
                         u, out)

    @cuda.jit
    def visc_diag_k(m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt, out):
        i = cuda.grid(1)
        if i < m.shape[0]:
            out[i] = visc_diag_i(i, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf,
                                 lapb, dt)

    @cuda.jit
    def heat_rate_k(x, m, rho, T, k, nb_start, nb_idx, xb, Vb, Tb, kb, bnb_start, bnb_idx, h, per, form, q, pairq):
        i = cuda.grid(1)
        if i < x.shape[0]:
            heat_rate_i(i, x, m, rho, T, k, nb_start, nb_idx, xb, Vb, Tb, kb, bnb_start, bnb_idx, h, per, F, form, q, pairq)

    @cuda.jit
    def boundary_heat_rate_k(Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form, qb):
        b = cuda.grid(1)
        if b < Tb.shape[0]:
            boundary_heat_rate_i(b, Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form, qb)

    @cuda.jit
    def boundary_heat_rate_active_k(act, cnt, Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq,
                                    form, qb):
        t = cuda.grid(1)
        if t < cnt[0]:
            boundary_heat_rate_i(act[t], Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form,
                                 qb)

    @cuda.jit
    def bb_weights_k(xb, Vb, bb_start, bb_idx, h, per, w):
        b = cuda.grid(1)
        if b < xb.shape[0]:
            bb_weight_i(b, xb, Vb, bb_start, bb_idx, h, per, F, w)

    @cuda.jit
    def wall_density_k(xb, x, m, bf_start, bf_idx, h, per, rho_w):
        b = cuda.grid(1)
        if b < xb.shape[0]:
            rho_w[b] = wall_density_i(b, xb, x, m, bf_start, bf_idx, h, per, W)

    @cuda.jit
    def wall_delta_k(xb, x, m, psi_b, rho0, bf_start, bf_idx, h, per, dunit_proto, dunitb):
        b = cuda.grid(1)
        if b < xb.shape[0]:
            dunitb[b] = wall_delta_i(b, xb, x, m, psi_b, rho0, bf_start, bf_idx, h, per, F, dunit_proto)

    @cuda.jit
    def local_delta_k(x, m, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, dunit_proto, dunit):
        i = cuda.grid(1)
        if i < x.shape[0]:
            dunit[i] = delta_i(i, x, m, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, F, dunit_proto)

    @cuda.jit
    def smoke_density_k(xs, m, nb_start, nb_idx, h, rho):
        i = cuda.grid(1)
        if i < xs.shape[0]:
            rho[i] = smoke_density_i(i, xs, m, nb_start, nb_idx, h, W)

    @cuda.jit
    def smoke_vorticity_k(xs, vs, rho, m, nb_start, nb_idx, h, om):
        i = cuda.grid(1)
        if i < xs.shape[0]:
            smoke_vorticity_i(i, xs, vs, rho, m, nb_start, nb_idx, h, F, om)

    @cuda.jit
    def smoke_accel_k(xs, vs, rho, om, m, rho0, c2, vc, drag, ab0, ab1, ab2, nb_start, nb_idx, h, a):
        i = cuda.grid(1)
        if i < xs.shape[0]:
            smoke_accel_i(i, xs, vs, rho, om, m, rho0, c2, vc, drag, ab0, ab1, ab2, nb_start, nb_idx, h, F, a)

    @cuda.jit
    def xsph_k(x, v, m, rho, nb_start, nb_idx, h, per, coef, a_np):
        i = cuda.grid(1)
        if i < x.shape[0]:
            xsph_i(i, x, v, m, rho, nb_start, nb_idx, h, per, W, coef, a_np)

    @cuda.jit
    def surface_field_k(ox, oy, oz, dx, nx, ny, nz, x, vol, T, cell_start, order, cs, cnx, cny, cnz, h, with_T,
                        phi, Tv):
        g = cuda.grid(1)
        if g < phi.shape[0]:
            field_vertex_i(g, ox, oy, oz, dx, ny, nz, x, vol, T, cell_start, order, cs, cnx, cny, cnz, h, W, with_T,
                           phi, Tv)

    return dict(density_k=density_k, kernel_sums_k=kernel_sums_k, surface_field_k=surface_field_k, xsph_k=xsph_k,
                boundary_heat_rate_active_k=boundary_heat_rate_active_k, pressure_accel_k=pressure_accel_k,
                local_delta_k=local_delta_k,
                wall_density_k=wall_density_k, wall_delta_k=wall_delta_k, heat_rate_k=heat_rate_k,
                boundary_heat_rate_k=boundary_heat_rate_k, viscosity_var_k=viscosity_var_k,
                visc_lap_k=visc_lap_k, visc_apply_k=visc_apply_k, visc_diag_k=visc_diag_k, bb_weights_k=bb_weights_k,
                smoke_density_k=smoke_density_k, smoke_vorticity_k=smoke_vorticity_k, smoke_accel_k=smoke_accel_k)


_LAUNCHERS = {}


def launchers(kernel):
    if kernel not in _LAUNCHERS:
        _LAUNCHERS[kernel] = make_kernel_launchers(*DEV_KERNELS[kernel])
    return _LAUNCHERS[kernel]


class CUDABackend:
    """Array management and launches on a CUDA device (or the Numba CUDA simulator)."""

    name = "cuda"

    def __init__(self, kernel="cubic_spline"):
        self.kernel = kernel
        self.per = (0.0, 0.0, 0.0)  # periods [m] of the domain, 0 = open axis (set by the solver)
        self.k = launchers(kernel)
        self.device = self._device_name()
        self._red = self.zeros(2, np.float64)
        self._red3 = self.zeros(3, np.float64)
        self._cnt = self.zeros(1, np.int64)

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

    # -- arrays
    def empty(self, shape, dtype):
        return cuda.device_array(shape, dtype)

    def zeros(self, shape, dtype):
        return cuda.to_device(np.zeros(shape, dtype))

    def asarray(self, a):
        return cuda.to_device(np.ascontiguousarray(a))

    def to_host(self, a):
        return a.copy_to_host()

    def sync(self):
        cuda.synchronize()

    def surface_field(self, ox, oy, oz, dx, nx, ny, nz, x, vol, T, cell_start, order, cs, cnx, cny, cnz, h,
                      with_T, nv, kernel=None):
        """The eq (12) field pass (surface.field_vertex_i) with the named smoothing kernel (default:
        this backend's), one thread per grid vertex; host arrays in, host (phi [-], T_v [K]) out."""
        phi = self.empty(nv, np.float64)
        Tv = self.zeros(nv if with_T else 1, np.float64)
        kern = (self.k if kernel in (None, self.kernel) else launchers(kernel))["surface_field_k"]
        self._launch(kern, nv, ox, oy, oz, dx, nx, ny, nz, self.asarray(x), self.asarray(vol),
                     self.asarray(T), self.asarray(cell_start), self.asarray(order), cs, cnx, cny, cnz, h,
                     with_T, phi, Tv)
        return self._readback(phi), self._readback(Tv)

    def _scan(self, a):
        self._launch(scan_k, SCAN_THREADS, a, threads=SCAN_THREADS)

    # -- neighbour search
    def sort_by_cell(self, x, grid, cell, perm, cell_start):
        n = x.shape[0]
        self._launch(cell_ids_k, n, x, *grid.args(), cell)
        self._launch(fill_int_k, cell_start.shape[0], cell_start, 0)
        self._launch(count_cells_k, n, cell, cell_start)
        self._scan(cell_start)
        if not hasattr(self, "_fill") or self._fill.shape[0] != cell_start.shape[0]:
            self._fill = self.empty(cell_start.shape[0], np.int64)
        self._launch(copy_int_k, cell_start.shape[0], cell_start, self._fill)
        self._launch(scatter_k, n, cell, self._fill, perm)

    def gather(self, src, perm, dst):
        if src.ndim == 2:
            k = gather2_k
        else:
            k = gather1f_k if src.dtype == np.float64 else gather1i_k
        self._launch(k, perm.shape[0], src, perm, dst)

    def neighbour_counts(self, xq, same, xs, cell_start, grid, h, counts):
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

    # -- physics
    def density(self, x, m, nb, bnd, h, rho):
        self._launch(self.k["density_k"], x.shape[0], x, m, nb[0], nb[1], bnd["x"], bnd["psi"], nb[2], nb[3],
                     h, self.per, rho)

    def kernel_sums(self, xb, nb_start, nb_idx, h, out):
        self._launch(self.k["kernel_sums_k"], xb.shape[0], xb, nb_start, nb_idx, h, self.per, out)

    def fill_vec(self, a, g):
        self._launch(fill_vec_k, a.shape[0], a, float(g[0]), float(g[1]), float(g[2]))

    def fill_scalar(self, a, c):
        self._launch(fill_scalar_k, a.shape[0], a, float(c))

    def predict(self, x, v, a_np, a_p, dt, x_pred, v_pred):
        self._launch(predict_k, x.shape[0], x, v, a_np, a_p, dt, x_pred, v_pred)

    def pressure_update(self, rho_pred, rho0, dunit, inv_dt2, p, err):
        self._launch(pressure_update_k, p.shape[0], rho_pred, rho0, dunit, float(inv_dt2), p, err)

    def local_delta(self, x, m, rho0, nb, bnd, h, dunit_proto, dunit):
        self._launch(self.k["local_delta_k"], x.shape[0], x, m, rho0, nb[0], nb[1], bnd["x"], bnd["psi"], nb[2],
                     nb[3], h, self.per, float(dunit_proto), dunit)

    def compression(self, rho, rho0, err):
        self._launch(compression_k, rho.shape[0], rho, rho0, err)

    def pressure_accel(self, x, m, p, rho0, nb, bnd, h, a_p):
        self._launch(self.k["pressure_accel_k"], x.shape[0], x, m, p, rho0, nb[0], nb[1], bnd["x"], bnd["psi"],
                     bnd["pb"], nb[2], nb[3], h, self.per, a_p)

    # -- temperature-dependent viscosity (physics/viscosity_seeton2006.py)
    def seeton_mu(self, T, q, y, gamma, rho0, mu_min, mu_max, mu):
        self._launch(seeton_mu_k, T.shape[0], T, float(q), float(y), float(gamma), float(rho0), float(mu_min),
                     float(mu_max), mu)

    def viscosity_var(self, x, v, m, rho, mu, mu_b, wall, rho0, nb, bnd, h, a_np):
        self._launch(self.k["viscosity_var_k"], x.shape[0], x, v, m, rho, mu, float(mu_b), int(wall), float(rho0),
                     nb[0], nb[1], bnd["xnd"], bnd["psi"], nb[2], nb[3], h, self.per, a_np)

    def xsph(self, x, v, m, rho, nb, h, coef, a_np):
        self._launch(self.k["xsph_k"], x.shape[0], x, v, m, rho, nb[0], nb[1], h, self.per, float(coef), a_np)

    # -- heat transfer (physics/conduction_cleary1999.py)
    def heat_rate(self, x, m, rho, T, k, nb, bnd, h, form, q, pairq):
        if "T" in bnd:
            Vb, Tb, kb = bnd["Vb"], bnd["T"], bnd["k"]
        else:
            if not hasattr(self, "_z1"):
                self._z1 = self.zeros(1, np.float64)
            Vb = Tb = kb = self._z1
        self._launch(self.k["heat_rate_k"], x.shape[0], x, m, rho, T, k, nb[0], nb[1], bnd["x"], Vb, Tb, kb, nb[2],
                     nb[3], h, self.per, int(form), q, pairq)

    def boundary_heat_rate(self, bnd, bb, m, rho, bf, pairq, form, qb):
        self._launch(self.k["boundary_heat_rate_k"], qb.shape[0], bnd["T"], bnd["k"], bb[0], bb[1], bb[2], m, rho,
                     bf[0], bf[1], bf[2], pairq, int(form), qb)

    def bb_weights(self, xb, Vb, bb_start, bb_idx, h, w):
        self._launch(self.k["bb_weights_k"], xb.shape[0], xb, Vb, bb_start, bb_idx, h, self.per, w)

    def heat_active(self, flag, bf, act, cnt):
        self._launch(fill_int_k, 1, cnt, 0)
        self._launch(heat_active_k, flag.shape[0], flag, bf[0], act, cnt)

    def boundary_heat_rate_active(self, bnd, bb, m, rho, bf, pairq, form, qb, act, cnt):
        self._launch(self.k["boundary_heat_rate_active_k"], qb.shape[0], act, cnt, bnd["T"], bnd["k"], bb[0], bb[1],
                     bb[2], m, rho, bf[0], bf[1], bf[2], pairq, int(form), qb)

    def advance_Tb_active(self, Tb, qb, rho_b, c_b, dt, act, cnt, bb, flag):
        self._launch(advance_Tb_active_k, Tb.shape[0], act, cnt, Tb, qb, float(rho_b), float(c_b), float(dt), bb[0],
                     bb[1], flag)

    def advance_T(self, T, q, rho, c, dt):
        self._launch(advance_T_k, T.shape[0], T, q, rho, float(c), float(dt))

    def cool(self, T, rho, m, rho0, thr, area, h_c, eps, T_air, c, dt):
        self._launch(cool_k, T.shape[0], T, rho, m, float(rho0), float(thr), float(area), float(h_c), float(eps),
                     float(T_air), float(c), float(dt))

    def advance_Tb(self, Tb, qb, rho_b, c_b, dt):
        self._launch(advance_Tb_k, Tb.shape[0], Tb, qb, float(rho_b), float(c_b), float(dt))

    # -- wall constraint (boundary particles carry a pressure p_b, see physics/pressure_pcisph2009.py)
    def transpose(self, start, idx, tstart, tidx, tslot):
        n = start.shape[0] - 1
        self._launch(fill_int_k, tstart.shape[0], tstart, 0)
        self._launch(count_targets_k, n, start, idx, tstart)
        self._scan(tstart)
        if not hasattr(self, "_tfill") or self._tfill.shape[0] != tstart.shape[0]:
            self._tfill = self.empty(tstart.shape[0], np.int64)
        self._launch(copy_int_k, tstart.shape[0], tstart, self._tfill)
        self._launch(scatter_targets_k, n, start, idx, self._tfill, tidx, tslot)

    def wall_density(self, bnd, x, m, bf, h, rho_w):
        self._launch(self.k["wall_density_k"], rho_w.shape[0], bnd["x"], x, m, bf[0], bf[1], h, self.per, rho_w)

    def wall_delta(self, bnd, x, m, rho0, bf, h, dunit_proto, dunitb):
        self._launch(self.k["wall_delta_k"], dunitb.shape[0], bnd["x"], x, m, bnd["psi"], rho0, bf[0], bf[1], h, self.per,
                     float(dunit_proto), dunitb)

    def wall_pressure_update(self, rho_w, sigma, dunitb, inv_dt2, pb):
        self._launch(wall_pressure_update_k, pb.shape[0], rho_w, sigma, dunitb, float(inv_dt2), pb)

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

    def drive(self, x, v, c, d, R, a_lo, a_hi, w):
        self._launch(drive_k, x.shape[0], x, v, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]),
                     float(d[2]), float(R * R), float(a_lo), float(a_hi), float(w[0]), float(w[1]), float(w[2]))

    def shift_column(self, x, c, d, R_in, R_out, a_min, step, phase, use_phase):
        self._launch(shift_column_k, x.shape[0], x, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]),
                     float(d[2]), float(R_in), float(R_out), float(a_min), float(step), phase, int(use_phase))

    def count_in_slab(self, x, c, d, R, half, scratch):
        self._launch(in_slab_k, x.shape[0], x, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]),
                     float(d[2]), float(R * R), float(half), scratch)
        return self.count_nonzero(scratch)

    # -- smoke (physics/smoke_zhang2017.py)
    def _count_sort(self, cell, n, perm, cell_start):
        self._launch(fill_int_k, cell_start.shape[0], cell_start, 0)
        self._launch(count_cells_k, n, cell, cell_start)
        self._scan(cell_start)
        if not hasattr(self, "_sfill") or self._sfill.shape[0] != cell_start.shape[0]:
            self._sfill = self.empty(cell_start.shape[0], np.int64)
        self._launch(copy_int_k, cell_start.shape[0], cell_start, self._sfill)
        self._launch(scatter_k, n, cell, self._sfill, perm)

    def smoke_sort(self, x, age, lifetime, grid, cell, perm, cell_start):
        n = x.shape[0]
        self._launch(cell_ids_k, n, x, *grid.args(), cell)
        self._launch(smoke_kill_k, n, age, float(lifetime), int(grid.n_cells), cell)
        self._count_sort(cell, n, perm, cell_start)

    def read_int(self, a, i):
        return int(self._readback(a[i:i + 1])[0])

    def smoke_count(self, T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts):
        self._launch(smoke_count_k, T.shape[0], T, rho, float(rho0), float(surf), phase, int(use_phase),
                     float(T_smoke), float(prob), int(seed), int(step), pid, counts)
        self._scan(counts)
        return self.read_int(counts, counts.shape[0] - 1)

    def smoke_spawn(self, x, v, offs, pid, seed, step, R, alpha, ab, dt, xs, vs, age, n0):
        self._launch(smoke_spawn_k, x.shape[0], x, v, offs, pid, int(seed), int(step), float(R), float(alpha),
                     float(ab[0]), float(ab[1]), float(ab[2]), float(dt), xs, vs, age, int(n0))

    def smoke_density(self, xs, m, nb, h, rho):
        self._launch(self.k["smoke_density_k"], xs.shape[0], xs, float(m), nb[0], nb[1], h, rho)

    def smoke_vorticity(self, xs, vs, rho, m, nb, h, om):
        self._launch(self.k["smoke_vorticity_k"], xs.shape[0], xs, vs, rho, float(m), nb[0], nb[1], h, om)

    def smoke_accel(self, xs, vs, rho, om, m, rho0, c2, vc, drag, ab, nb, h, a):
        self._launch(self.k["smoke_accel_k"], xs.shape[0], xs, vs, rho, om, float(m), float(rho0), float(c2),
                     float(vc), float(drag), float(ab[0]), float(ab[1]), float(ab[2]), nb[0], nb[1], h, a)

    def smoke_commit(self, xs, vs, x_pred, v_pred, age, dt, lo, hi):
        self._launch(smoke_commit_k, xs.shape[0], xs, vs, x_pred, v_pred, age, float(dt), lo[0], lo[1], lo[2],
                     hi[0], hi[1], hi[2])

    def collide(self, x, x_pred, v_pred, v, bnd, bcell_start, grid, nb, phase, use_phase, r0, eps, lam, g, dt, contact):
        self._launch(collide_k, x.shape[0], x, x_pred, v_pred, v, bnd["xnd"], bcell_start, *grid.nargs(), phase,
                     int(use_phase), nb[0], nb[1], float(r0), float(eps), float(lam), float(g[0]), float(g[1]),
                     float(g[2]), float(dt), contact)

    def integrate(self, x, v, x_pred, v_pred, lo, hi, clamped):
        self._launch(integrate_k, x.shape[0], x, v, x_pred, v_pred, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2],
                     self.per, clamped)

    def _readback(self, a):
        return a.copy_to_host()

    def mean_max(self, a):
        n = a.shape[0]
        self._launch(fill_scalar_k, 2, self._red, 0.0)
        self._launch(sum_max_k, n, a, self._red)
        s, mx = self._readback(self._red)
        return (float(s) / n if n else 0.0), float(mx)

    def min_max(self, a):
        self._launch(fill_scalar_k, 3, self._red3, -math.inf)
        self._launch(neg_min_max_k, a.shape[0], a, self._red3)
        nlo, hi, bad = self._readback(self._red3)
        return (float("nan"), float("nan")) if bad > 0 else (-float(nlo), float(hi))

    def max_norm(self, a):
        self._launch(fill_scalar_k, 2, self._red, 0.0)
        self._launch(max_norm2_k, a.shape[0], a, self._red)
        m2, bad = self._readback(self._red)
        return float("nan") if bad > 0 else math.sqrt(float(m2))

    # -- implicit viscosity (physics/viscosity_implicit.py)
    def visc_lap(self, x, nb, bnd, h, wall, lap):
        self._launch(self.k["visc_lap_k"], x.shape[0], x, nb[0], nb[1], bnd["xnd"], nb[2], nb[3], h, self.per,
                     int(wall), lap[0], lap[1])

    def visc_apply(self, m, rho, mu, mu_b, wall, rho0, nb, bnd, lap, dt, u, out):
        self._launch(self.k["visc_apply_k"], m.shape[0], m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1],
                     bnd["psi"], nb[2], nb[3], lap[0], lap[1], float(dt), u, out)

    def visc_diag(self, m, rho, mu, mu_b, wall, rho0, nb, bnd, lap, dt, out):
        self._launch(self.k["visc_diag_k"], m.shape[0], m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1],
                     bnd["psi"], nb[2], nb[3], lap[0], lap[1], float(dt), out)

    def mdot(self, m, a, b, w):
        self._launch(mdot_k, m.shape[0], m, a, b, w)
        mean, _ = self.mean_max(w)
        return mean * m.shape[0]

    def axpy(self, alpha, xv, y):
        self._launch(axpy_k, y.shape[0], float(alpha), xv, y)

    def precond(self, r, diag, z):
        self._launch(precond_k, r.shape[0], r, diag, z)

    def xpby(self, z, beta, p):
        self._launch(xpby_k, z.shape[0], z, float(beta), p)

    def cg_rhs(self, v, a_np, dt, u):
        self._launch(cg_rhs_k, v.shape[0], v, a_np, float(dt), u)

    def cg_accel(self, v, u, dt, a_np):
        self._launch(cg_accel_k, v.shape[0], v, u, float(dt), a_np)

    def cg_copy(self, src, dst):
        self._launch(copy2_k, dst.shape[0], src, dst)

    def mask_solid(self, phase, a):
        self._launch(mask_solid_k, phase.shape[0], phase, a)

    # -- state transition (physics/phase_solenthaler2007.py)
    def phase_update(self, T, phase, k, T_sol, T_melt, k_sol, k_liq, melted):
        self._launch(phase_update_k, T.shape[0], T, phase, k, float(T_sol), float(T_melt), float(k_sol),
                     float(k_liq), melted)

    def freeze(self, phase, x, x_pred, v_pred):
        self._launch(freeze_k, phase.shape[0], phase, x, x_pred, v_pred)

    def count_phase(self, T, phase, T_sol, T_melt, out):
        self._launch(count_phase_k, T.shape[0], T, phase, float(T_sol), float(T_melt), out)

    def count_values(self, a):
        if not hasattr(self, "_cnt2"):
            self._cnt2 = self.zeros(2, np.int64)
        self._launch(fill_int_k, 2, self._cnt2, 0)
        self._launch(count_values_k, a.shape[0], a, self._cnt2)
        c = self._readback(self._cnt2)
        return int(c[0]), int(c[1])

    def count_nonzero(self, a):
        self._launch(fill_int_k, 1, self._cnt, 0)
        self._launch(count_nonzero_k, a.shape[0], a, self._cnt)
        return int(self._readback(self._cnt)[0])
