"""CPU backend: the per-particle physics functions compiled with numba.njit and looped with prange.

Every launcher here is a thin loop; the physics lives in ``volcano_sph.physics`` and
``volcano_sph.neighbors`` and is shared with the CUDA backend. Loops are gathers (each particle
writes only its own entries), so results do not depend on the number of threads: runs are
bit-reproducible on the CPU.
"""
import numba
import numpy as np
from numba import njit, prange

from .. import kernels as _k
from .. import neighbors as _nb
from .. import emitter as _em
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


def leaf(f):
    """Compile a plain physics function for the CPU."""
    return njit(cache=True)(f)


KERNELS = {name: (leaf(w), leaf(f)) for name, (w, f) in _k.KERNELS.items()}
neighbours_of = leaf(_nb.neighbours_of)
neighbours_of_periodic = leaf(_nb.neighbours_of_periodic)
cell_of = leaf(_nb.cell_of)
density_i = leaf(_dens.density_i)
kernel_sum_i = leaf(_dens.kernel_sum_i)
predict_i = leaf(_pc.predict_i)
pressure_update_i = leaf(_pc.pressure_update_i)
compression_i = leaf(_pc.compression_i)
pressure_accel_i = leaf(_pc.pressure_accel_i)
delta_i = leaf(_pc.delta_i)
wall_density_i = leaf(_pc.wall_density_i)
wall_delta_i = leaf(_pc.wall_delta_i)
wall_pressure_update_i = leaf(_pc.wall_pressure_update_i)
integrate_i = leaf(_pc.integrate_i)
heat_rate_i = leaf(_hc.heat_rate_i)
boundary_heat_rate_i = leaf(_hc.boundary_heat_rate_i)
bb_weight_i = leaf(_hc.bb_weight_i)
advance_T_i = leaf(_hc.advance_T_i)
advance_Tb_i = leaf(_hc.advance_Tb_i)
advance_Tb_active_i = leaf(_hc.advance_Tb_active_i)
cool_i = leaf(_ca.cool_i)
seeton_mu_i = leaf(_vs.seeton_mu_i)
viscosity_var_i = leaf(_vm.viscosity_i)
xsph_i = leaf(_xs.xsph_i)
phase_update_i = leaf(_ph.phase_update_i)
freeze_i = leaf(_ph.freeze_i)
count_phase_i = leaf(_ph.count_phase_i)
mask_solid_i = leaf(_ph.mask_solid_i)
visc_lap_i = leaf(_vi.visc_lap_i)
visc_apply_i = leaf(_vi.visc_apply_i)
visc_diag_i = leaf(_vi.visc_diag_i)
mdot_i = leaf(_vi.mdot_i)
axpy_i = leaf(_vi.axpy_i)
precond_i = leaf(_vi.precond_i)
xpby_i = leaf(_vi.xpby_i)
rhs_i = leaf(_vi.rhs_i)
accel_from_i = leaf(_vi.accel_from_i)
collide_i = leaf(_co.collide_i)
in_slab_i = leaf(_em.in_slab_i)
drive_i = leaf(_em.drive_i)
shift_column_i = leaf(_em.shift_column_i)
smoke_count_i = leaf(_sm.smoke_count_i)
smoke_spawn_i = leaf(_sm.smoke_spawn_i)
smoke_density_i = leaf(_sm.smoke_density_i)
smoke_vorticity_i = leaf(_sm.smoke_vorticity_i)
smoke_accel_i = leaf(_sm.smoke_accel_i)
smoke_commit_i = leaf(_sm.smoke_commit_i)
smoke_kill_i = leaf(_sm.smoke_kill_i)


# ----------------------------------------------------------------------------- neighbour search
@njit(parallel=True, cache=True)
def cell_ids(x, ox, oy, oz, inv_cs, nx, ny, nz, cell):
    for i in prange(x.shape[0]):
        cell[i] = cell_of(x[i, 0], x[i, 1], x[i, 2], ox, oy, oz, inv_cs, nx, ny, nz)


@njit(cache=True)
def counting_sort(cell, n_cells, perm, cell_start, fill):
    """Stable counting sort by cell: perm[k] = index of the k-th particle; cell_start and the
    scratch ``fill`` have n_cells+1 entries (no allocation on the hot path)."""
    cell_start[:] = 0
    for i in range(cell.shape[0]):
        cell_start[cell[i] + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
    for c in range(n_cells):
        fill[c] = cell_start[c]
    for i in range(cell.shape[0]):
        c = cell[i]
        perm[fill[c]] = i
        fill[c] += 1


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
def count_neighbours(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, h2, counts, dummy):
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        counts[i + 1] = neighbours_of(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                      ox, oy, oz, inv_cs, nx, ny, nz, h2, dummy, -1)


@njit(parallel=True, cache=True)
def count_neighbours_periodic(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, counts,
                              dummy):
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        counts[i + 1] = neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, dummy, -1)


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
                      ox, oy, oz, inv_cs, nx, ny, nz, h2, idx, start[i])


@njit(parallel=True, cache=True)
def fill_neighbours_periodic(xq, same, xs, cell_start, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, start, idx):
    for i in prange(xq.shape[0]):
        skip = i if same else -1
        neighbours_of_periodic(xq[i, 0], xq[i, 1], xq[i, 2], skip, xs, cell_start,
                               ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, h2, idx, start[i])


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


# ----------------------------------------------------------------------------------- physics
@njit(parallel=True, cache=True)
def wall_density(xb, x, m, bf_start, bf_idx, h, per, W, rho_w):
    for b in prange(xb.shape[0]):
        rho_w[b] = wall_density_i(b, xb, x, m, bf_start, bf_idx, h, per, W)


@njit(parallel=True, cache=True)
def wall_delta(xb, x, m, psi_b, rho0, bf_start, bf_idx, h, per, F, dunit_proto, dunitb):
    for b in prange(xb.shape[0]):
        dunitb[b] = wall_delta_i(b, xb, x, m, psi_b, rho0, bf_start, bf_idx, h, per, F, dunit_proto)


@njit(parallel=True, cache=True)
def wall_pressure_update(rho_w, sigma, dunitb, inv_dt2, pb):
    for b in prange(pb.shape[0]):
        wall_pressure_update_i(b, rho_w, sigma, dunitb, inv_dt2, pb)

@njit(parallel=True, cache=True)
def density(x, m, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, W, rho):
    for i in prange(x.shape[0]):
        rho[i] = density_i(i, x, m, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, W)


@njit(parallel=True, cache=True)
def kernel_sums(xb, nb_start, nb_idx, h, per, W, out):
    for i in prange(xb.shape[0]):
        out[i] = kernel_sum_i(i, xb, nb_start, nb_idx, h, per, W)


@njit(parallel=True, cache=True)
def fill_vec(a, g0, g1, g2):
    for i in prange(a.shape[0]):
        a[i, 0] = g0
        a[i, 1] = g1
        a[i, 2] = g2


@njit(parallel=True, cache=True)
def fill_scalar(a, c):
    for i in prange(a.shape[0]):
        a[i] = c


@njit(parallel=True, cache=True)
def predict(x, v, a_np, a_p, dt, x_pred, v_pred):
    for i in prange(x.shape[0]):
        predict_i(i, x, v, a_np, a_p, dt, x_pred, v_pred)


@njit(parallel=True, cache=True)
def pressure_update(rho_pred, rho0, dunit, inv_dt2, p, err):
    for i in prange(p.shape[0]):
        pressure_update_i(i, rho_pred, rho0, dunit, inv_dt2, p, err)


@njit(parallel=True, cache=True)
def local_delta(x, m, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, F, dunit_proto, dunit):
    for i in prange(x.shape[0]):
        dunit[i] = delta_i(i, x, m, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, F,
                           dunit_proto)


@njit(parallel=True, cache=True)
def compression(rho, rho0, err):
    for i in prange(rho.shape[0]):
        compression_i(i, rho, rho0, err)


@njit(parallel=True, cache=True)
def pressure_accel(x, m, p, rho0, nb_start, nb_idx, xb, psi_b, pb, bnb_start, bnb_idx, h, per, F, a_p):
    for i in prange(x.shape[0]):
        pressure_accel_i(i, x, m, p, rho0, nb_start, nb_idx, xb, psi_b, pb, bnb_start, bnb_idx, h, per, F, a_p)


@njit(parallel=True, cache=True)
def integrate(x, v, x_pred, v_pred, lo0, lo1, lo2, hi0, hi1, hi2, per, clamped):
    for i in prange(x.shape[0]):
        integrate_i(i, x, v, x_pred, v_pred, lo0, lo1, lo2, hi0, hi1, hi2, per, clamped)


@njit(parallel=True, cache=True)
def heat_rate(x, m, rho, T, k, nb_start, nb_idx, xb, Vb, Tb, kb, bnb_start, bnb_idx, h, per, F, form, q, pairq):
    for i in prange(x.shape[0]):
        heat_rate_i(i, x, m, rho, T, k, nb_start, nb_idx, xb, Vb, Tb, kb, bnb_start, bnb_idx, h, per, F, form, q, pairq)


@njit(parallel=True, cache=True)
def boundary_heat_rate(Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form, qb):
    for b in prange(Tb.shape[0]):
        boundary_heat_rate_i(b, Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form, qb)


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


@njit(parallel=True, cache=True)
def boundary_heat_rate_active(act, n, Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form,
                              qb):
    for t in prange(n):
        boundary_heat_rate_i(act[t], Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form,
                             qb)


@njit(parallel=True, cache=True)
def advance_Tb_active(act, n, Tb, qb, rho_b, c_b, dt, bb_start, bb_idx, flag):
    # flag writes of neighbouring threads may meet on one byte: all write 1, the result is the same
    for t in prange(n):
        advance_Tb_active_i(t, act, Tb, qb, rho_b, c_b, dt, bb_start, bb_idx, flag)


@njit(parallel=True, cache=True)
def bb_weights(xb, Vb, bb_start, bb_idx, h, per, F, w):
    for b in prange(xb.shape[0]):
        bb_weight_i(b, xb, Vb, bb_start, bb_idx, h, per, F, w)


@njit(parallel=True, cache=True)
def advance_T(T, q, rho, c, dt):
    for i in prange(T.shape[0]):
        advance_T_i(i, T, q, rho, c, dt)


@njit(parallel=True, cache=True)
def cool(T, rho, m, rho0, thr, area, h_c, eps, T_air, c, dt):
    for i in prange(T.shape[0]):
        cool_i(i, T, rho, m, rho0, thr, area, h_c, eps, T_air, c, dt)


@njit(parallel=True, cache=True)
def advance_Tb(Tb, qb, rho_b, c_b, dt):
    for b in prange(Tb.shape[0]):
        advance_Tb_i(b, Tb, qb, rho_b, c_b, dt)


@njit(parallel=True, cache=True)
def seeton_mu(T, q, y, gamma, rho0, mu_min, mu_max, mu):
    for i in prange(T.shape[0]):
        seeton_mu_i(i, T, q, y, gamma, rho0, mu_min, mu_max, mu)


@njit(parallel=True, cache=True)
def viscosity_var(x, v, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx, h, per, F, a_np):
    for i in prange(x.shape[0]):
        viscosity_var_i(i, x, v, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, xb, psi_b, bnb_start, bnb_idx,
                        h, per, F, a_np)


@njit(parallel=True, cache=True)
def xsph(x, v, m, rho, nb_start, nb_idx, h, per, W, coef, a_np):
    for i in prange(x.shape[0]):
        xsph_i(i, x, v, m, rho, nb_start, nb_idx, h, per, W, coef, a_np)


@njit(parallel=True, cache=True)
def phase_update(T, phase, k, T_sol, T_melt, k_sol, k_liq, melted):
    for i in prange(T.shape[0]):
        phase_update_i(i, T, phase, k, T_sol, T_melt, k_sol, k_liq, melted)


@njit(parallel=True, cache=True)
def freeze(phase, x, x_pred, v_pred):
    for i in prange(phase.shape[0]):
        freeze_i(i, phase, x, x_pred, v_pred)


@njit(parallel=True, cache=True)
def count_phase(T, phase, T_sol, T_melt, out):
    for i in prange(T.shape[0]):
        count_phase_i(i, T, phase, T_sol, T_melt, out)


@njit(parallel=True, cache=True)
def mask_solid(phase, a):
    for i in prange(phase.shape[0]):
        mask_solid_i(i, phase, a)


@njit(parallel=True, cache=True)
def visc_lap(x, nb_start, nb_idx, xb, bnb_start, bnb_idx, h, per, F, wall, lapf, lapb):
    for i in prange(x.shape[0]):
        visc_lap_i(i, x, nb_start, nb_idx, xb, bnb_start, bnb_idx, h, per, F, wall, lapf, lapb)


@njit(parallel=True, cache=True)
def visc_apply(m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt, u, out):
    for i in prange(m.shape[0]):
        visc_apply_i(i, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt, u,
                     out)


@njit(parallel=True, cache=True)
def visc_diag(m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb, dt, out):
    for i in prange(m.shape[0]):
        out[i] = visc_diag_i(i, m, rho, mu, mu_b, wall, rho0, nb_start, nb_idx, psi_b, bnb_start, bnb_idx, lapf, lapb,
                             dt)


@njit(parallel=True, cache=True)
def mdot_terms(m, a, b, out):
    for i in prange(m.shape[0]):
        mdot_i(i, m, a, b, out)


@njit(cache=True)
def ordered_sum(a):
    """Serial sum: the same result for any thread count (reproducible CG)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i]
    return s


@njit(parallel=True, cache=True)
def axpy(alpha, xv, y):
    for i in prange(y.shape[0]):
        axpy_i(i, alpha, xv, y)


@njit(parallel=True, cache=True)
def precond(r, diag, z):
    for i in prange(r.shape[0]):
        precond_i(i, r, diag, z)


@njit(parallel=True, cache=True)
def xpby(z, beta, p):
    for i in prange(z.shape[0]):
        xpby_i(i, z, beta, p)


@njit(parallel=True, cache=True)
def cg_rhs(v, a_np, dt, u):
    for i in prange(v.shape[0]):
        rhs_i(i, v, a_np, dt, u)


@njit(parallel=True, cache=True)
def cg_accel(v, u, dt, a_np):
    for i in prange(v.shape[0]):
        accel_from_i(i, v, u, dt, a_np)


@njit(parallel=True, cache=True)
def collide(x, x_pred, v_pred, v, xnd, bcs, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, phase, use_phase, nb_start,
            nb_idx, r0, eps, lam, g0, g1, g2, dt, contact):
    for i in prange(x.shape[0]):
        collide_i(i, x, x_pred, v_pred, v, xnd, bcs, ox, oy, oz, inv_cs, nx, ny, nz, p0, p1, p2, phase, use_phase,
                  nb_start, nb_idx, r0, eps, lam, g0, g1, g2, dt, contact)


@njit(parallel=True, cache=True)
def in_slab(x, c0, c1, c2, d0, d1, d2, R2, half, out):
    for i in prange(x.shape[0]):
        in_slab_i(i, x, c0, c1, c2, d0, d1, d2, R2, half, out)


@njit(parallel=True, cache=True)
def drive(x, v, c0, c1, c2, d0, d1, d2, R2, a_lo, a_hi, w0, w1, w2):
    for i in prange(x.shape[0]):
        drive_i(i, x, v, c0, c1, c2, d0, d1, d2, R2, a_lo, a_hi, w0, w1, w2)


@njit(parallel=True, cache=True)
def smoke_kill(age, lifetime, dead, cell):
    for i in prange(age.shape[0]):
        smoke_kill_i(i, age, lifetime, dead, cell)


@njit(parallel=True, cache=True)
def smoke_count(T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts):
    for i in prange(T.shape[0]):
        smoke_count_i(i, T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts)


@njit(parallel=True, cache=True)
def smoke_spawn(x, v, offs, pid, seed, step, R, alpha, ab0, ab1, ab2, dt, xs, vs, age, n0):
    for i in prange(x.shape[0]):
        smoke_spawn_i(i, x, v, offs, pid, seed, step, R, alpha, ab0, ab1, ab2, dt, xs, vs, age, n0)


@njit(parallel=True, cache=True)
def smoke_density(xs, m, nb_start, nb_idx, h, W, rho):
    for i in prange(xs.shape[0]):
        rho[i] = smoke_density_i(i, xs, m, nb_start, nb_idx, h, W)


@njit(parallel=True, cache=True)
def smoke_vorticity(xs, vs, rho, m, nb_start, nb_idx, h, F, om):
    for i in prange(xs.shape[0]):
        smoke_vorticity_i(i, xs, vs, rho, m, nb_start, nb_idx, h, F, om)


@njit(parallel=True, cache=True)
def smoke_accel(xs, vs, rho, om, m, rho0, c2, vc, drag, ab0, ab1, ab2, nb_start, nb_idx, h, F, a):
    for i in prange(xs.shape[0]):
        smoke_accel_i(i, xs, vs, rho, om, m, rho0, c2, vc, drag, ab0, ab1, ab2, nb_start, nb_idx, h, F, a)


@njit(parallel=True, cache=True)
def smoke_commit(xs, vs, x_pred, v_pred, age, dt, lo0, lo1, lo2, hi0, hi1, hi2):
    for i in prange(xs.shape[0]):
        smoke_commit_i(i, xs, vs, x_pred, v_pred, age, dt, lo0, lo1, lo2, hi0, hi1, hi2)


@njit(parallel=True, cache=True)
def shift_column(x, c0, c1, c2, d0, d1, d2, R_in, R_out, a_min, step, phase, use_phase):
    for i in prange(x.shape[0]):
        shift_column_i(i, x, c0, c1, c2, d0, d1, d2, R_in, R_out, a_min, step, phase, use_phase)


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


class CPUBackend:
    """Array management and launches on the host. Arrays are numpy arrays."""

    name = "cpu"

    def __init__(self, kernel="cubic_spline"):
        self.W, self.F = KERNELS[kernel]
        self.per = (0.0, 0.0, 0.0)  # periods [m] of the domain, 0 = open axis (set by the solver)
        self.device = f"CPU ({numba.get_num_threads()} numba threads)"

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
    def sort_by_cell(self, x, grid, cell, perm, cell_start):
        cell_ids(x, *grid.args(), cell)
        if getattr(self, "_fill", None) is None or self._fill.shape[0] != cell_start.shape[0]:
            self._fill = np.empty(cell_start.shape[0], np.int64)
        counting_sort(cell, grid.n_cells, perm, cell_start, self._fill)

    def gather(self, src, perm, dst):
        (gather2 if src.ndim == 2 else gather1)(src, perm, dst)

    def neighbour_counts(self, xq, same, xs, cell_start, grid, h, counts):
        if any(grid.per):
            count_neighbours_periodic(xq, same, xs, cell_start, *grid.nargs(), h * h, counts, counts)
        else:
            count_neighbours(xq, same, xs, cell_start, *grid.args(), h * h, counts, counts)
        counts[0] = 0
        exclusive_scan_inplace(counts)
        return int(counts[-1])

    def neighbour_fill(self, xq, same, xs, cell_start, grid, h, start, idx):
        if any(grid.per):
            fill_neighbours_periodic(xq, same, xs, cell_start, *grid.nargs(), h * h, start, idx)
        else:
            fill_neighbours(xq, same, xs, cell_start, *grid.args(), h * h, start, idx)

    # -- physics
    def density(self, x, m, nb, bnd, h, rho):
        density(x, m, nb[0], nb[1], bnd["x"], bnd["psi"], nb[2], nb[3], h, self.per, self.W, rho)

    def kernel_sums(self, xb, nb_start, nb_idx, h, out):
        kernel_sums(xb, nb_start, nb_idx, h, self.per, self.W, out)

    def fill_vec(self, a, g):
        fill_vec(a, float(g[0]), float(g[1]), float(g[2]))

    def fill_scalar(self, a, c):
        fill_scalar(a, float(c))

    def predict(self, x, v, a_np, a_p, dt, x_pred, v_pred):
        predict(x, v, a_np, a_p, dt, x_pred, v_pred)

    def pressure_update(self, rho_pred, rho0, dunit, inv_dt2, p, err):
        pressure_update(rho_pred, rho0, dunit, float(inv_dt2), p, err)

    def local_delta(self, x, m, rho0, nb, bnd, h, dunit_proto, dunit):
        local_delta(x, m, rho0, nb[0], nb[1], bnd["x"], bnd["psi"], nb[2], nb[3], h, self.per, self.F,
                    float(dunit_proto), dunit)

    def compression(self, rho, rho0, err):
        compression(rho, rho0, err)

    def pressure_accel(self, x, m, p, rho0, nb, bnd, h, a_p):
        pressure_accel(x, m, p, rho0, nb[0], nb[1], bnd["x"], bnd["psi"], bnd["pb"], nb[2], nb[3], h, self.per, self.F, a_p)

    # -- temperature-dependent viscosity (physics/viscosity_seeton2006.py)
    def seeton_mu(self, T, q, y, gamma, rho0, mu_min, mu_max, mu):
        seeton_mu(T, float(q), float(y), float(gamma), float(rho0), float(mu_min), float(mu_max), mu)

    def viscosity_var(self, x, v, m, rho, mu, mu_b, wall, rho0, nb, bnd, h, a_np):
        viscosity_var(x, v, m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1], bnd["xnd"], bnd["psi"],
                      nb[2], nb[3], h, self.per, self.F, a_np)

    def xsph(self, x, v, m, rho, nb, h, coef, a_np):
        xsph(x, v, m, rho, nb[0], nb[1], h, self.per, self.W, float(coef), a_np)

    # -- implicit viscosity (physics/viscosity_implicit.py)
    def visc_lap(self, x, nb, bnd, h, wall, lap):
        visc_lap(x, nb[0], nb[1], bnd["xnd"], nb[2], nb[3], h, self.per, self.F, int(wall), lap[0], lap[1])

    def visc_apply(self, m, rho, mu, mu_b, wall, rho0, nb, bnd, lap, dt, u, out):
        visc_apply(m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1], bnd["psi"], nb[2], nb[3], lap[0],
                   lap[1], float(dt), u, out)

    def visc_diag(self, m, rho, mu, mu_b, wall, rho0, nb, bnd, lap, dt, out):
        visc_diag(m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1], bnd["psi"], nb[2], nb[3], lap[0],
                  lap[1], float(dt), out)

    def mdot(self, m, a, b, w):
        mdot_terms(m, a, b, w)
        return float(ordered_sum(w))

    def axpy(self, alpha, xv, y):
        axpy(float(alpha), xv, y)

    def precond(self, r, diag, z):
        precond(r, diag, z)

    def xpby(self, z, beta, p):
        xpby(z, float(beta), p)

    def cg_rhs(self, v, a_np, dt, u):
        cg_rhs(v, a_np, float(dt), u)

    def cg_accel(self, v, u, dt, a_np):
        cg_accel(v, u, float(dt), a_np)

    def cg_copy(self, src, dst):
        dst[...] = src

    def mask_solid(self, phase, a):
        mask_solid(phase, a)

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

    def drive(self, x, v, c, d, R, a_lo, a_hi, w):
        drive(x, v, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]), float(d[2]), float(R * R),
              float(a_lo), float(a_hi), float(w[0]), float(w[1]), float(w[2]))

    def shift_column(self, x, c, d, R_in, R_out, a_min, step, phase, use_phase):
        shift_column(x, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]), float(d[2]), float(R_in),
                     float(R_out), float(a_min), float(step), phase, int(use_phase))

    def count_in_slab(self, x, c, d, R, half, scratch):
        in_slab(x, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]), float(d[2]), float(R * R),
                float(half), scratch)
        return int(count_nonzero(scratch))

    # -- smoke (physics/smoke_zhang2017.py)
    def smoke_sort(self, x, age, lifetime, grid, cell, perm, cell_start):
        cell_ids(x, *grid.args(), cell)
        smoke_kill(age, float(lifetime), grid.n_cells, cell)
        if getattr(self, "_sfill", None) is None or self._sfill.shape[0] != cell_start.shape[0]:
            self._sfill = np.empty(cell_start.shape[0], np.int64)
        counting_sort(cell, grid.n_cells + 1, perm, cell_start, self._sfill)

    def read_int(self, a, i):
        return int(a[i])

    def smoke_count(self, T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts):
        smoke_count(T, rho, float(rho0), float(surf), phase, int(use_phase), float(T_smoke), float(prob), int(seed),
                    int(step), pid, counts)
        counts[0] = 0
        exclusive_scan_inplace(counts)
        return int(counts[-1])

    def smoke_spawn(self, x, v, offs, pid, seed, step, R, alpha, ab, dt, xs, vs, age, n0):
        smoke_spawn(x, v, offs, pid, int(seed), int(step), float(R), float(alpha), float(ab[0]), float(ab[1]),
                    float(ab[2]), float(dt), xs, vs, age, int(n0))

    def smoke_density(self, xs, m, nb, h, rho):
        smoke_density(xs, float(m), nb[0], nb[1], h, self.W, rho)

    def smoke_vorticity(self, xs, vs, rho, m, nb, h, om):
        smoke_vorticity(xs, vs, rho, float(m), nb[0], nb[1], h, self.F, om)

    def smoke_accel(self, xs, vs, rho, om, m, rho0, c2, vc, drag, ab, nb, h, a):
        smoke_accel(xs, vs, rho, om, float(m), float(rho0), float(c2), float(vc), float(drag), float(ab[0]),
                    float(ab[1]), float(ab[2]), nb[0], nb[1], h, self.F, a)

    def smoke_commit(self, xs, vs, x_pred, v_pred, age, dt, lo, hi):
        smoke_commit(xs, vs, x_pred, v_pred, age, float(dt), lo[0], lo[1], lo[2], hi[0], hi[1], hi[2])

    # -- collision and friction (physics/collision_ihmsen2010.py)
    def collide(self, x, x_pred, v_pred, v, bnd, bcell_start, grid, nb, phase, use_phase, r0, eps, lam, g, dt, contact):
        collide(x, x_pred, v_pred, v, bnd["xnd"], bcell_start, *grid.nargs(), phase, int(use_phase), nb[0], nb[1],
                float(r0), float(eps), float(lam), float(g[0]), float(g[1]), float(g[2]), float(dt), contact)

    # -- state transition (physics/phase_solenthaler2007.py)
    def phase_update(self, T, phase, k, T_sol, T_melt, k_sol, k_liq, melted):
        phase_update(T, phase, k, float(T_sol), float(T_melt), float(k_sol), float(k_liq), melted)

    def freeze(self, phase, x, x_pred, v_pred):
        freeze(phase, x, x_pred, v_pred)

    def count_phase(self, T, phase, T_sol, T_melt, out):
        count_phase(T, phase, float(T_sol), float(T_melt), out)

    def count_values(self, a):
        n1, n2 = count_values(a)
        return int(n1), int(n2)

    # -- heat transfer (physics/conduction_cleary1999.py)
    def _tb(self, bnd):
        if "T" in bnd:
            return bnd["Vb"], bnd["T"], bnd["k"]
        z = np.zeros(1)
        return z, z, z

    def heat_rate(self, x, m, rho, T, k, nb, bnd, h, form, q, pairq):
        Vb, Tb, kb = self._tb(bnd)
        heat_rate(x, m, rho, T, k, nb[0], nb[1], bnd["x"], Vb, Tb, kb, nb[2], nb[3], h, self.per, self.F, int(form), q, pairq)

    def boundary_heat_rate(self, bnd, bb, m, rho, bf, pairq, form, qb):
        boundary_heat_rate(bnd["T"], bnd["k"], bb[0], bb[1], bb[2], m, rho, bf[0], bf[1], bf[2], pairq, int(form), qb)

    def bb_weights(self, xb, Vb, bb_start, bb_idx, h, w):
        bb_weights(xb, Vb, bb_start, bb_idx, h, self.per, self.F, w)

    def heat_active(self, flag, bf, act, cnt):
        heat_active(flag, bf[0], act, cnt)

    def boundary_heat_rate_active(self, bnd, bb, m, rho, bf, pairq, form, qb, act, cnt):
        boundary_heat_rate_active(act, int(cnt[0]), bnd["T"], bnd["k"], bb[0], bb[1], bb[2], m, rho, bf[0], bf[1],
                                  bf[2], pairq, int(form), qb)

    def advance_Tb_active(self, Tb, qb, rho_b, c_b, dt, act, cnt, bb, flag):
        advance_Tb_active(act, int(cnt[0]), Tb, qb, float(rho_b), float(c_b), float(dt), bb[0], bb[1], flag)

    def advance_T(self, T, q, rho, c, dt):
        advance_T(T, q, rho, float(c), float(dt))

    def cool(self, T, rho, m, rho0, thr, area, h_c, eps, T_air, c, dt):
        cool(T, rho, m, float(rho0), float(thr), float(area), float(h_c), float(eps), float(T_air), float(c), float(dt))

    def advance_Tb(self, Tb, qb, rho_b, c_b, dt):
        advance_Tb(Tb, qb, float(rho_b), float(c_b), float(dt))

    def sum_product(self, a, w):
        return float(np.dot(np.asarray(a, np.float64), np.asarray(w, np.float64)))

    # -- wall constraint (boundary particles carry a pressure p_b, see physics/pressure_pcisph2009.py)
    def transpose(self, start, idx, tstart, tidx, tslot):
        if getattr(self, "_tfill", None) is None or self._tfill.shape[0] != tstart.shape[0]:
            self._tfill = np.empty(tstart.shape[0], np.int64)
        transpose_csr(start, idx, tstart, tidx, tslot, self._tfill)

    def wall_density(self, bnd, x, m, bf, h, rho_w):
        wall_density(bnd["x"], x, m, bf[0], bf[1], h, self.per, self.W, rho_w)

    def wall_delta(self, bnd, x, m, rho0, bf, h, dunit_proto, dunitb):
        wall_delta(bnd["x"], x, m, bnd["psi"], rho0, bf[0], bf[1], h, self.per, self.F, float(dunit_proto), dunitb)

    def wall_pressure_update(self, rho_w, sigma, dunitb, inv_dt2, pb):
        wall_pressure_update(rho_w, sigma, dunitb, float(inv_dt2), pb)

    def integrate(self, x, v, x_pred, v_pred, lo, hi, clamped):
        integrate(x, v, x_pred, v_pred, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], self.per, clamped)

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
