"""What both backends share: running a stage of the stage table, and the solver-facing calls.

``run(name, *args)`` launches the stage ``name`` of the stage table (volcano_sph/stages.py) over
its loop domain: the arguments are the launcher's, in the order the table gives (the stage
function's after the index, without W/F, then ``out``). Scalars annotated ``float``/``int`` are
converted here. A backend supplies ``_launch_stage(name, n, args, kernel)`` and the primitives that
differ per device (sorts, scans, reductions, atomics, row copies).

The named methods below are the calls the solver and the effects make today; each unpacks the
neighbour lists ``nb = (start, idx, bstart, bidx, F, bF)`` (CSR of the fluid and the boundary
neighbours of each fluid particle, then each listed pair's kernel gradient factor at the positions
the lists were built from, neighbors.pair_kernel_i) and the boundary dict ``bnd`` once for both
backends. A new stage needs no method here: call ``backend.run("name", ...)``.
"""
from __future__ import annotations

import numpy as np

_CASTS = {"float": float, "int": int}


class StageBackend:
    META: dict = {}  # launcher name -> (domain position, kernel, casts): set by each backend

    # -- int64 scratch arrays, allocated by the backend's ``empty`` (host or device) and kept
    def _scratch(self, attr, n):
        """An int64 scratch of exactly n entries."""
        a = getattr(self, attr, None)
        if a is None or a.shape[0] != n:
            a = self.empty(n, np.int64)
            setattr(self, attr, a)
        return a

    def _scratch_n(self, attr, n):
        """An int64 scratch of at least n entries (grown by 1.5x, so emission does not allocate
        every step)."""
        a = getattr(self, attr, None)
        if a is None or a.shape[0] < n:
            a = self.empty(max(n + n // 2, 16), np.int64)
            setattr(self, attr, a)
        return a

    def run(self, name, *args):
        pos, kern, casts = self.META[name]
        if casts:
            args = list(args)
            for j, t in casts:
                args[j] = _CASTS[t](args[j])
        self._launch_stage(name, args[pos].shape[0], args, kern)

    # -- density and pressure (physics/density_akinci2012.py, physics/pressure_pcisph2009.py)
    def density(self, x, m, nb, bnd, h, rho):
        self.run("density", x, m, nb[0], nb[1], bnd["x"], bnd["psi"], nb[2], nb[3], h, self.per, rho)

    def kernel_sums(self, xb, nb_start, nb_idx, h, out):
        self.run("kernel_sums", xb, nb_start, nb_idx, h, self.per, out)

    def fill_vec(self, a, g):
        self.run("fill_vec", a, float(g[0]), float(g[1]), float(g[2]))

    def fill_scalar(self, a, c):
        self.run("fill_scalar", a, float(c))

    def predict(self, x, v, a_np, a_p, dt, x_pred, v_pred):
        self.run("predict", x, v, a_np, a_p, dt, x_pred, v_pred)

    def pressure_update(self, rho_pred, rho0, dunit, inv_dt2, p, err):
        self.run("pressure_update", rho_pred, rho0, dunit, float(inv_dt2), p, err)

    def pair_kernel(self, x, nb, bnd, h):
        """nb[4], nb[5] <- F(|x_ij|) of every listed pair at positions x (right after the lists)."""
        self.run("pair_kernel", x, nb[0], nb[1], bnd["x"], nb[2], nb[3], h, self.per, nb[4], nb[5])

    def local_delta(self, x, m, rho0, nb, bnd, h, dunit_proto, dunit):
        self.run("local_delta", x, m, rho0, nb[0], nb[1], nb[4], bnd["x"], bnd["psi"], nb[2], nb[3], nb[5], self.per,
                 float(dunit_proto), dunit)

    def compression(self, rho, rho0, err):
        self.run("compression", rho, rho0, err)

    def pressure_accel(self, x, m, p, rho0, nb, bnd, h, a_p):
        self.run("pressure_accel", x, m, p, rho0, nb[0], nb[1], nb[4], bnd["x"], bnd["psi"], bnd["pb"], nb[2], nb[3],
                 nb[5], self.per, a_p)

    def integrate(self, x, v, x_pred, v_pred, lo, hi, clamped):
        self.run("integrate", x, v, x_pred, v_pred, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], self.per, clamped)

    # -- wall constraint (boundary particles carry a pressure p_b), over its active set act[:cnt[0]]
    def wall_density(self, bnd, x, m, bf, h, rho_w, act, cnt):
        self.run("wall_density", act, cnt, bnd["x"], x, m, bf[0], bf[1], h, self.per, rho_w)

    def wall_delta(self, bnd, x, m, rho0, bf, h, dunit_proto, dunitb, act, cnt):
        self.run("wall_delta", act, cnt, bnd["x"], x, m, bnd["psi"], rho0, bf[0], bf[1], h, self.per,
                 float(dunit_proto), dunitb)

    def wall_pressure_update(self, rho_w, sigma, dunitb, inv_dt2, pb, act, cnt):
        self.run("wall_pressure_update", act, cnt, rho_w, sigma, dunitb, float(inv_dt2), pb)

    # -- viscosity (physics/viscosity_seeton2006.py, viscosity_morris1997.py, viscosity_implicit.py)
    def seeton_mu(self, T, q, y, gamma, rho0, mu_min, mu_max, mu):
        self.run("seeton_mu", T, float(q), float(y), float(gamma), float(rho0), float(mu_min), float(mu_max), mu)

    def viscosity_var(self, x, v, m, rho, mu, mu_b, wall, rho0, nb, bnd, h, a_np):
        self.run("viscosity_var", x, v, m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1], nb[4],
                 bnd["xnd"], bnd["psi"], nb[2], nb[3], nb[5], h, self.per, a_np)

    def xsph(self, x, v, m, rho, nb, h, coef, a_np):
        self.run("xsph", x, v, m, rho, nb[0], nb[1], h, self.per, float(coef), a_np)

    def visc_lap(self, x, nb, bnd, h, wall, lap):
        self.run("visc_lap", x, nb[0], nb[1], bnd["xnd"], nb[2], nb[3], h, self.per, int(wall), lap[0], lap[1])

    def visc_apply(self, m, rho, mu, mu_b, wall, rho0, nb, bnd, lap, dt, u, out):
        self.run("visc_apply", m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1], bnd["psi"], nb[2],
                 nb[3], lap[0], lap[1], float(dt), u, out)

    def visc_diag(self, m, rho, mu, mu_b, wall, rho0, nb, bnd, lap, dt, out):
        self.run("visc_diag", m, rho, mu, float(mu_b), int(wall), float(rho0), nb[0], nb[1], bnd["psi"], nb[2],
                 nb[3], lap[0], lap[1], float(dt), out)

    def mdot(self, m, a, b, w):
        self.run("mdot_terms", m, a, b, w)
        return self._sum(w)

    def axpy(self, alpha, xv, y):
        self.run("axpy", float(alpha), xv, y)

    def precond(self, r, diag, z):
        self.run("precond", r, diag, z)

    def xpby(self, z, beta, p):
        self.run("xpby", z, float(beta), p)

    def cg_rhs(self, v, a_np, dt, u):
        self.run("cg_rhs", v, a_np, float(dt), u)

    def cg_accel(self, v, u, dt, a_np):
        self.run("cg_accel", v, u, float(dt), a_np)

    def cg_copy(self, src, dst):
        self.run("copy_vec", src, dst)

    def mask_solid(self, phase, a):
        self.run("mask_solid", phase, a)

    # -- emission (emitter.py)
    def drive(self, x, v, c, d, R, a_lo, a_hi, w):
        self.run("drive", x, v, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]), float(d[2]),
                 float(R * R), float(a_lo), float(a_hi), float(w[0]), float(w[1]), float(w[2]))

    def piston(self, x, x_pred, v_pred, c, d, R, a_lo, a_hi, w, dt):
        self.run("piston", x, x_pred, v_pred, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]),
                 float(d[2]), float(R * R), float(a_lo), float(a_hi), float(w[0]), float(w[1]), float(w[2]), float(dt))

    def shift_column(self, x, c, d, R_in, R_out, a_min, step, phase, use_phase):
        self.run("shift_column", x, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]), float(d[2]),
                 float(R_in), float(R_out), float(a_min), float(step), phase, int(use_phase))

    def count_in_slab(self, x, c, d, R, half, scratch):
        self.run("in_slab", x, float(c[0]), float(c[1]), float(c[2]), float(d[0]), float(d[1]), float(d[2]),
                 float(R * R), float(half), scratch)
        return self.count_nonzero(scratch)

    # -- smoke (physics/smoke_zhang2017.py)
    def smoke_count(self, T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts):
        self.run("smoke_count", T, rho, float(rho0), float(surf), phase, int(use_phase), float(T_smoke), float(prob),
                 int(seed), int(step), pid, counts)
        return self._scan_total(counts)

    def smoke_spawn(self, x, v, offs, pid, seed, step, R, alpha, ab, dt, xs, vs, age, n0):
        self.run("smoke_spawn", x, v, offs, pid, int(seed), int(step), float(R), float(alpha), float(ab[0]),
                 float(ab[1]), float(ab[2]), float(dt), xs, vs, age, int(n0))

    def smoke_density(self, xs, m, nb, h, rho):
        self.run("smoke_density", xs, float(m), nb[0], nb[1], h, rho)

    def smoke_vorticity(self, xs, vs, rho, m, nb, h, om):
        self.run("smoke_vorticity", xs, vs, rho, float(m), nb[0], nb[1], h, om)

    def smoke_accel(self, xs, vs, rho, om, m, rho0, c2, vc, drag, ab, nb, h, a):
        self.run("smoke_accel", xs, vs, rho, om, float(m), float(rho0), float(c2), float(vc), float(drag),
                 float(ab[0]), float(ab[1]), float(ab[2]), nb[0], nb[1], h, a)

    def smoke_commit(self, xs, vs, x_pred, v_pred, age, dt, lo, hi):
        self.run("smoke_commit", xs, vs, x_pred, v_pred, age, float(dt), lo[0], lo[1], lo[2], hi[0], hi[1], hi[2])

    # -- collision and friction (physics/collision_ihmsen2010.py)
    def collide(self, x, x_pred, v_pred, v, bnd, bcell_start, grid, nb, phase, use_phase, r0, eps, lam, g, dt,
                contact, h=0.0):
        """Collision and friction (physics/collision_ihmsen2010.py). ``nb``: the fluid lists (start, idx)
        and, with h [m] > r0 the support they were built with, the boundary lists' start at nb[2]
        (particles with none within h skip the boundary grid when their path is short); h = 0 (smoke,
        no boundary lists): every probe queries the grid."""
        self.run("collide", x, x_pred, v_pred, v, bnd["xnd"], bcell_start, *grid.nargs(), phase, int(use_phase),
                 nb[0], nb[1], nb[2] if h > 0.0 else nb[0], float(r0), float(h), float(eps), float(lam),
                 float(g[0]), float(g[1]), float(g[2]), float(dt), contact)

    # -- state transition (physics/phase_solenthaler2007.py)
    def phase_update(self, T, phase, k, T_sol, T_melt, k_sol, k_liq, melted):
        self.run("phase_update", T, phase, k, float(T_sol), float(T_melt), float(k_sol), float(k_liq), melted)

    def freeze(self, phase, x, x_pred, v_pred):
        self.run("freeze", phase, x, x_pred, v_pred)

    def count_phase(self, T, phase, T_sol, T_melt, out):
        self.run("count_phase", T, phase, float(T_sol), float(T_melt), out)

    # -- heat transfer (physics/conduction_cleary1999.py)
    def heat_rate(self, x, m, rho, T, k, nb, bnd, h, form, q, pairq):
        if "T" in bnd:
            Vb, Tb, kb = bnd["Vb"], bnd["T"], bnd["k"]
        else:  # no boundary temperatures: the boundary terms are off (one-element placeholders)
            if getattr(self, "_z1", None) is None:
                self._z1 = self.zeros(1, "float64")
            Vb = Tb = kb = self._z1
        self.run("heat_rate", x, m, rho, T, k, nb[0], nb[1], nb[4], bnd["x"], Vb, Tb, kb, nb[2], nb[3], nb[5], h,
                 self.per, int(form), q, pairq)

    def boundary_heat_rate(self, bnd, bb, m, rho, bf, pairq, form, qb):
        self.run("boundary_heat_rate", bnd["T"], bnd["k"], bb[0], bb[1], bb[2], m, rho, bf[0], bf[1], bf[2], pairq,
                 int(form), qb)

    def bb_weights(self, xb, Vb, bb_start, bb_idx, h, w):
        self.run("bb_weights", xb, Vb, bb_start, bb_idx, h, self.per, w)

    def boundary_heat_rate_active(self, bnd, bb, m, rho, bf, pairq, form, qb, act, cnt):
        self.run("boundary_heat_rate_active", act, cnt, bnd["T"], bnd["k"], bb[0], bb[1], bb[2], m, rho, bf[0],
                 bf[1], bf[2], pairq, int(form), qb)

    def advance_Tb_active(self, Tb, qb, rho_b, c_b, dt, act, cnt, bb, flag):
        self.run("advance_Tb_active", cnt, act, Tb, qb, float(rho_b), float(c_b), float(dt), bb[0], bb[1], flag)

    def advance_T(self, T, q, rho, c, dt):
        self.run("advance_T", T, q, rho, float(c), float(dt))

    def cool(self, T, rho, m, rho0, cone, thr, area, h_c, eps, T_air, c, dt, x, nb, bnd, Vb, G, contact, e_conv,
             e_rad, e_ground):
        self.run("cool", T, rho, m, float(rho0), int(cone), float(thr), float(area), float(h_c), float(eps),
                 float(T_air), float(c), float(dt), x, nb[0], nb[1], nb[2], nb[3], nb[4], nb[5], bnd["x"], float(Vb),
                 self.per, float(G), float(contact), e_conv, e_rad, e_ground)

    def total(self, a):
        """sum of a scalar field [its unit] (CPU: in index order, so a run is reproducible bit for bit)."""
        return self._sum(a)

    def advance_Tb(self, Tb, qb, rho_b, c_b, dt):
        self.run("advance_Tb", Tb, qb, float(rho_b), float(c_b), float(dt))

    # -- surface field, eq (12) (surface.py): host arrays in, host (phi [-], T_v [K]) out
    def surface_field(self, ox, oy, oz, dx, nx, ny, nz, x, vol, T, cell_start, order, cs, cnx, cny, cnz, h,
                      with_T, nv, kernel=None):
        """The eq (12) field pass (surface.field_vertex_i) with the named smoothing kernel (default:
        this backend's), one index per grid vertex."""
        bk = self if kernel in (None, self.kernel) else type(self)(kernel)
        phi = bk.empty(nv, "float64")
        Tv = bk.zeros(nv if with_T else 1, "float64")
        bk.run("surface_field", ox, oy, oz, dx, ny, nz, bk.asarray(x), bk.asarray(vol), bk.asarray(T),
               bk.asarray(cell_start), bk.asarray(order), cs, cnx, cny, cnz, h, with_T, phi, Tv)
        return bk.to_host(phi), bk.to_host(Tv)
