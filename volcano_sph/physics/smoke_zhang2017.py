"""Smoke: generation from hot lava (eq 10-11 of Zhang et al. 2017), SPH motion with buoyancy and a
turbulence driving force, lifetime and deletion.

Generation. A fluid lava particle with T >= T_smoke at the free surface (density below
``surface_density`` rho0: smoke leaves the lava's surface, not its interior) emits a smoke particle
with probability rate * dt per step ("rate" [1/s]: expected smoke particles per surface particle
per second). Position, eq 10: x_s = x_i + r cos(theta) e1 + r sin(theta) e2 + d v_i/|v_i|, with
r = R sqrt(X_r), theta = 2 pi X_theta, d = |v_i| dt X_d, (e1, e2) an orthonormal pair normal to v_i
(normal to z when the lava rests). The sqrt makes the points uniform over the disc.
Velocity, eq 11 as printed adds a length (r cos(theta) e1 + ...) to a velocity; we read it as the
radial spread at the lava's speed, v_s = alpha (v_i + (r/R) |v_i| (cos(theta) e1 + sin(theta) e2))
+ a_buo dt, so the spread scales with the lava speed and the units agree.
The random numbers X are counter-based hashes of (seed, step, particle id, stream): a run is
reproducible, and the CPU and CUDA backends draw the same numbers without a shared RNG state.

Motion (Algorithm 2: "for smoke particle s: update position and velocity", before PCISPH).
Smoke is its own SPH fluid of rest density ``rest_density``: density by summation over smoke
neighbours, a weak-compressible repulsive pressure p = max(0, c^2 (rho - rho0)) (smoke spreads,
never pulls together; capped, see smoke_accel_i), no viscosity (as the paper), buoyancy a_buo = buoyancy * |g| upwards, a
drag towards still air -drag v [1/s], and, as the turbulence driving force, vorticity confinement
(Fedkiw et al. 2001, the force Macklin et al. 2014 use for their smoke):
omega_i = sum_j m/rho_j grad_i W_ij x (v_j - v_i) (the SPH curl of v: +2 Omega for a rigid rotation
with angular velocity Omega; the order of the cross product matters, v_ij x grad W is -curl v and
turns the confinement into a brake), N = grad|omega| / |grad|omega||,
a_vc = vorticity (N x omega_i), ``vorticity`` [m/s] (Macklin et al.'s form). A form scaled by the
particle speed, vorticity |v_i| (N x omega_i), feeds back on itself: measured on a 4 x 10^4-particle
burst, the largest acceleration grew from 10^2 to 10^4 m/s^2 in 50 steps; this one stays bounded. Smoke collides with the mountain by eq 6 (no friction). Smoke does not push the lava
(one-way lava -> smoke coupling, as in the paper).

Lifetime: each smoke particle ages by dt; past ``lifetime`` [s] (or when it leaves the domain) it
is deleted. Deletion is part of the per-step sort by cell: dead particles get a cell index past
the last cell, which the cell table keeps in its reserved last row (volcano_sph/neighbors.py), so
the sort moves them to the end and the live count is the begin of that row: the arrays stay compact (no holes), on both backends, with no extra pass.
Units: x [m], v [m/s], age [s], rho [kg/m^3], p [Pa].
"""
import math

import numba
import numpy as np
from ..neighbors import new_table, table_fits
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f

M32 = 0xFFFFFFFF


# scalar helpers: njit functions compile for the CPU and are retargeted to the GPU by numba-cuda
@numba.njit(cache=True)
def wang32(x):
    """Thomas Wang's 32-bit integer hash (int64 arithmetic, no overflow)."""
    x = x & M32
    x = ((x ^ 61) ^ (x >> 16)) & M32
    x = (x * 9) & M32
    x = x ^ (x >> 4)
    x = (x * 0x27D4EB2D) & M32
    x = x ^ (x >> 15)
    return x


@numba.njit(cache=True)
def hash01(a, b, c, d):
    """Uniform number in [0, 1) from four integers (counter-based, reproducible everywhere)."""
    h = wang32(a)
    h = wang32(h ^ (b & M32))
    h = wang32(h ^ (c & M32))
    h = wang32(h ^ (d & M32))
    return h / 4294967296.0


def smoke_count_i(i, T, rho, rho0, surf, phase, use_phase, T_smoke, prob, seed, step, pid, counts):
    """counts[i + 1] = 1 when lava particle i emits a smoke particle this step (module docstring);
    index 0 clears counts[0], so the scan that follows gives offsets."""
    if i == 0:
        counts[0] = 0
    e = 0
    if T[i] >= T_smoke and rho[i] < surf * rho0:
        ok = True
        if use_phase != 0:
            if phase[i] != 0:
                ok = False
        if ok and hash01(seed, step, pid[i], 0) < prob:
            e = 1
    counts[i + 1] = e


def smoke_spawn_i(i, x, v, offs, pid, seed, step, R, alpha, ab0, ab1, ab2, dt, xs, vs, age, n0):
    """Writes the smoke particle of lava particle i (eq 10-11) at row n0 + offs[i]."""
    if offs[i + 1] == offs[i]:
        return
    s = n0 + offs[i]
    xr = hash01(seed, step, pid[i], 1)
    xt = hash01(seed, step, pid[i], 2)
    xd = hash01(seed, step, pid[i], 3)
    v0 = v[i, 0]
    v1 = v[i, 1]
    v2 = v[i, 2]
    sp = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if sp > 1e-9:
        u0 = v0 / sp
        u1 = v1 / sp
        u2 = v2 / sp
    else:
        u0 = 0.0
        u1 = 0.0
        u2 = 1.0
    # e1 = normalize(u x a) with a the axis least aligned with u, e2 = u x e1
    if abs(u0) < 0.9:
        a0, a1, a2 = 1.0, 0.0, 0.0
    else:
        a0, a1, a2 = 0.0, 1.0, 0.0
    e10 = u1 * a2 - u2 * a1
    e11 = u2 * a0 - u0 * a2
    e12 = u0 * a1 - u1 * a0
    ne = math.sqrt(e10 * e10 + e11 * e11 + e12 * e12)
    e10 /= ne
    e11 /= ne
    e12 /= ne
    e20 = u1 * e12 - u2 * e11
    e21 = u2 * e10 - u0 * e12
    e22 = u0 * e11 - u1 * e10
    r = R * math.sqrt(xr)
    th = 2.0 * math.pi * xt
    c = math.cos(th)
    sn = math.sin(th)
    d = sp * dt * xd
    xs[s, 0] = x[i, 0] + r * c * e10 + r * sn * e20 + d * u0
    xs[s, 1] = x[i, 1] + r * c * e11 + r * sn * e21 + d * u1
    xs[s, 2] = x[i, 2] + r * c * e12 + r * sn * e22 + d * u2
    q = sp * r / R if R > 0.0 else 0.0
    vs[s, 0] = alpha * (v0 + q * (c * e10 + sn * e20)) + ab0 * dt
    vs[s, 1] = alpha * (v1 + q * (c * e11 + sn * e21)) + ab1 * dt
    vs[s, 2] = alpha * (v2 + q * (c * e12 + sn * e22)) + ab2 * dt
    age[s] = 0.0


def smoke_density_i(i, xs, m, nb_start, nb_idx, h, W):
    """Smoke density [kg/m^3] from smoke neighbours."""
    rho = m * W(0.0, h)
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = xs[i, 0] - xs[j, 0]
        d1 = xs[i, 1] - xs[j, 1]
        d2 = xs[i, 2] - xs[j, 2]
        rho += m * W(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
    return rho


def smoke_vorticity_i(i, xs, vs, rho, m, nb_start, nb_idx, h, F, om):
    """omega_i = sum_j m/rho_j grad_i W_ij x (v_j - v_i) = (curl v)_i [1/s].

    From the difference form of the SPH gradient, d v_c / d x_b ~ sum_j V_j (v_j - v_i)_c d_b W_ij, so
    (curl v)_a = eps_abc d_b v_c ~ sum_j V_j (grad_i W_ij x (v_j - v_i))_a. A rigid rotation
    v = Omega x x gives omega = 2 Omega (tests/test_smoke_vorticity.py)."""
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = xs[i, 0] - xs[j, 0]
        d1 = xs[i, 1] - xs[j, 1]
        d2 = xs[i, 2] - xs[j, 2]
        f = m / rho[j] * F(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
        g0 = f * d0
        g1 = f * d1
        g2 = f * d2
        u0 = vs[j, 0] - vs[i, 0]
        u1 = vs[j, 1] - vs[i, 1]
        u2 = vs[j, 2] - vs[i, 2]
        w0 += g1 * u2 - g2 * u1
        w1 += g2 * u0 - g0 * u2
        w2 += g0 * u1 - g1 * u0
    om[i, 0] = w0
    om[i, 1] = w1
    om[i, 2] = w2


def smoke_accel_i(i, xs, vs, rho, om, m, rho0, c2, vc, drag, ab0, ab1, ab2, nb_start, nb_idx, h, F, a):
    """Smoke acceleration [m/s^2]: repulsive pressure, vorticity confinement, drag, buoyancy.

    Pressure force in the volume-weighted form a = -1/rho_i sum_j m/rho_j (p_i + p_j)/2 grad W_ij with
    the pressure p = c^2 rho0 min(max(rho/rho0 - 1, 0), 1): smoke marks a dilute gas, and a burst
    born far above the rest density then spreads at about the sound speed (|a| <~ c^2 / h)
    instead of exploding (measured: uncapped, a 10^5-particle burst drove dt to ~1e-6 s)."""
    e = rho[i] / rho0 - 1.0
    e = 0.0 if e < 0.0 else (1.0 if e > 1.0 else e)
    pi = c2 * rho0 * e
    wi = math.sqrt(om[i, 0] * om[i, 0] + om[i, 1] * om[i, 1] + om[i, 2] * om[i, 2])
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    e0 = 0.0
    e1 = 0.0
    e2 = 0.0
    for k in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[k]
        d0 = xs[i, 0] - xs[j, 0]
        d1 = xs[i, 1] - xs[j, 1]
        d2 = xs[i, 2] - xs[j, 2]
        fr = F(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
        ej = rho[j] / rho0 - 1.0
        ej = 0.0 if ej < 0.0 else (1.0 if ej > 1.0 else ej)
        f = -m / rho[j] * 0.5 * (pi + c2 * rho0 * ej) / rho[i] * fr
        a0 += f * d0
        a1 += f * d1
        a2 += f * d2
        wj = math.sqrt(om[j, 0] * om[j, 0] + om[j, 1] * om[j, 1] + om[j, 2] * om[j, 2])
        g = m / rho[j] * (wj - wi) * fr
        e0 += g * d0
        e1 += g * d1
        e2 += g * d2
    ne = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if ne > 1e-12 and vc > 0.0:
        s = vc / ne
        a0 += s * (e1 * om[i, 2] - e2 * om[i, 1])
        a1 += s * (e2 * om[i, 0] - e0 * om[i, 2])
        a2 += s * (e0 * om[i, 1] - e1 * om[i, 0])
    a[i, 0] = a0 - drag * vs[i, 0] + ab0
    a[i, 1] = a1 - drag * vs[i, 1] + ab1
    a[i, 2] = a2 - drag * vs[i, 2] + ab2


def smoke_commit_i(i, xs, vs, x_pred, v_pred, age, dt, lo0, lo1, lo2, hi0, hi1, hi2):
    """Accept the (collided) prediction, age by dt [s]; a particle outside the domain dies."""
    out = False
    for d in range(3):
        xd = x_pred[i, d]
        lo = lo0 if d == 0 else (lo1 if d == 1 else lo2)
        hi = hi0 if d == 0 else (hi1 if d == 1 else hi2)
        if xd < lo or xd > hi:
            out = True
        xs[i, d] = min(max(xd, lo), hi)
        vs[i, d] = v_pred[i, d]
    age[i] = 1e30 if out else age[i] + dt


def smoke_kill_i(i, age, lifetime, dead_cell, cell):
    """Dead smoke (age > lifetime) gets the key past the grid, which the cell table keeps in its
    reserved last row: the dead sort to the end and are cut off (compaction)."""
    if age[i] > lifetime:
        cell[i] = dead_cell


SMOKE_FIELDS = {"x": (3, np.float64, "m", "smoke position"), "v": (3, np.float64, "m s-1", "smoke velocity"),
                "age": (1, np.float64, "s", "time since the smoke particle was generated")}
SMOKE_SCRATCH = {"rho": (1, np.float64, "kg m-3", "smoke density"), "om": (3, np.float64, "s-1", "vorticity"),
                 "a": (3, np.float64, "m s-2", "acceleration"), "zero": (3, np.float64, "m s-2", "zeros"),
                 "x_pred": (3, np.float64, "m", "predicted position"),
                 "v_pred": (3, np.float64, "m s-1", "predicted velocity"),
                 "cell": (1, np.int64, "1", "grid cell"), "perm": (1, np.int64, "1", "sort permutation"),
                 "contact": (1, np.int32, "1", "touched the mountain"),
                 "nb_start": (1, np.int64, "1", "CSR offsets")}



@dataclass
class SmokeParams:
    T_smoke: float = _f(1400.0, "K", "fluid lava at or above this temperature emits smoke (Algorithm 1)", lo=1.0, hi=1e4)
    rate: float = _f(5.0, "1/s", "expected smoke particles per hot surface lava particle per second", lo=0.0, hi=1e6)
    radius: float = _f(0.02, "m", "R of eq 10: radius of the emission cylinder", lo=0.0, hi=1e3)
    alpha: float = _f(0.5, "-", "alpha of eq 11: share of the lava velocity the smoke takes", lo=0.0, hi=10.0)
    lifetime: float = _f(2.0, "s", "smoke particles older than this are deleted", lo=0.0, lo_open=True, hi=1e6)
    buoyancy: float = _f(0.5, "-", "buoyant acceleration of smoke in units of |g|, against gravity", lo=0.0, hi=100.0)
    drag: float = _f(1.0, "1/s", "drag towards still air: a = -drag v", lo=0.0, hi=1e4)
    vorticity: float = _f(0.02, "m/s", "vorticity confinement strength epsilon, a = epsilon (N x omega) (turbulence "
                          "driving force, Macklin et al. 2014)", lo=0.0, hi=10.0)
    rest_density: float = _f(1.0, "kg/m^3", "rest density of smoke (particle mass = rest_density r0^3)", lo=0.0,
                             lo_open=True, hi=1e4)
    sound_speed: float = _f(2.0, "m/s", "speed of sound of the smoke's repulsive pressure (limits dt to 0.4 h / c)",
                            lo=0.0, lo_open=True, hi=1e4)
    surface_density: float = _f(0.9, "-", "lava counts as free surface below this fraction of rho0", lo=0.1, hi=1.0)
    max_particles: int = _f(5_000_000, "-", "no new smoke past this many smoke particles", lo=1, hi=10**9)


class Smoke:
    """Effect ``[effects.smoke]`` (module docstring). Needs ``[effects.conduction]`` (temperature).

    Stage "smoke" (Algorithm 2: after the lava's viscosity, before PCISPH). The smoke reads the lava's
    start-of-step state (x, v, rho, and T after this step's heat transfer) and feeds nothing back,
    so it sits after "pressure" in STAGE_ORDER (volcano_sph/effects.py): it runs once per step right
    after the pressure solve is accepted,
    before anything moves the lava: the same result as before PCISPH, and a step the solver rejects
    and redoes at half the step (``solver.max_retries``) never advances the smoke twice.
    Smoke particles live in their own arrays (``.arr``), allocated only when the scene has this effect.
    Diagnostics per step: n_smoke, n_smoke_emitted, n_smoke_deleted.
    """
    Params = SmokeParams

    key = "smoke"
    stage = "smoke"
    fields = {}
    scratch = {"smoke_offs": (1, np.int64, "1", "smoke emission offsets")}
    scratch_extra = {"smoke_offs": 1}
    diag_units = {"n_smoke": ("1", "smoke particles"), "n_smoke_emitted": ("1", "smoke particles generated this step (eq 10-11)"), "n_smoke_deleted": ("1", "smoke particles deleted past their lifetime this step")}
    diag_names = tuple(diag_units)

    def __init__(self, scene, params):
        self.p = params
        self.scene = scene
        self.r0 = scene.solver.particle_spacing
        self.mass = params.rest_density * self.r0 ** 3
        self.use_phase = scene.effects.phase is not None
        self.arr = None
        self.last = (0, 0)

    def setup(self, ctx):
        from ..particles import ParticleArrays
        b = ctx.backend
        st = ctx.state0
        init = getattr(st, "smoke", None) or {}
        n = len(init["x"]) if init else 0
        self.arr = ParticleArrays(b, SMOKE_FIELDS, n, capacity=max(n, 1024), buffers=True, init=init or None)
        self.sc = ParticleArrays(b, SMOKE_SCRATCH, n, capacity=max(n, 1024), extra_rows={"nb_start": 1})
        self.cell_start = b.asarray(new_table(max(n, 1024), ctx.grid.n_cells))  # the dead: its reserved row
        self.nb_idx = b.zeros(max(1, 40 * n), np.int64)
        gm = float(np.linalg.norm(ctx.g))
        gh = -ctx.g / gm if gm > 0 else np.array([0.0, 0.0, 1.0])
        self.a_buo = self.p.buoyancy * gm * gh
        self.seed = int(self.scene.solver.seed)

    @property
    def n(self):
        return self.arr.n if self.arr is not None else 0

    def dt_limit(self, ctx):
        """Sound speed, CFL on the smoke speed, and the force criterion on the last smoke accelerations."""
        lim = 0.4 * ctx.h / self.p.sound_speed
        if self.arr is None or self.arr.n == 0:
            return lim
        b = ctx.backend
        vmax = b.max_norm(self.arr["v"])
        amax = b.max_norm(self.sc["a"])
        if not (math.isfinite(vmax) and math.isfinite(amax)):
            return float("nan")  # the solver stops with a SimulationError naming effects.smoke
        lim = min(lim, ctx.scene.solver.cfl * self.r0 / max(vmax, 1e-12))
        return min(lim, 0.25 * math.sqrt(ctx.h / max(amax, 1e-12)))

    def frame_output(self, ctx):
        """The smoke particles of a frame (volcano_sph/io.py): positions [m], velocities [m/s], ages [s]."""
        h = self.host_arrays()
        n = len(h.get("x", ()))
        x, v, age = (h["x"], h["v"], h["age"]) if n else (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
        return {"n_smoke": ((), np.int64(n), "1", "number of smoke particles in the frame"),
                "smoke_x": (("smoke_particle", "vec"), x, "m", "smoke particle position"),
                "smoke_v": (("smoke_particle", "vec"), v, "m s-1", "smoke particle velocity"),
                "smoke_age": (("smoke_particle",), age, "s", "time since the smoke particle was generated")}

    def host_arrays(self):
        if self.arr is None:
            return {}
        return {k: self.arr.b.to_host(v) for k, v in self.arr.items()}

    def update_smoke(self, ctx):
        b, f, s = ctx.backend, ctx.f, ctx.s
        p = self.p
        dt = ctx.dt_next
        A, S = self.arr, self.sc
        # -- generation from hot surface lava (eq 10-11), appended at the end
        n_new = 0
        if ctx.n_fluid:
            prob = min(1.0, p.rate * dt)
            phase = f["phase"] if self.use_phase else s["smoke_offs"]
            n_new = b.smoke_count(f["T"], s["rho"], ctx.rho0, p.surface_density, phase, self.use_phase,
                                  p.T_smoke, prob, self.seed, ctx.step_count, f["pid"], s["smoke_offs"])
            if n_new and A.n + n_new > p.max_particles:  # cap reached: no new smoke this step
                n_new = 0
            if n_new:
                n0 = A.n
                A.set_n(n0 + n_new)
                S.set_n(n0 + n_new)
                b.smoke_spawn(f["x"], f["v"], s["smoke_offs"], f["pid"], self.seed, ctx.step_count, p.radius,
                              p.alpha, self.a_buo, dt, A["x"], A["v"], A["age"], n0)
        n_del = 0
        if A.n:
            # -- sort by cell; the dead go to the extra cell at the end and are cut off (compaction)
            if not table_fits(self.cell_start.shape[0], A.n, ctx.grid.n_cells):
                self.cell_start = b.asarray(new_table(A.n + A.n // 2, ctx.grid.n_cells))
            live = b.smoke_sort(A["x"], A["age"], p.lifetime, ctx.grid, S["cell"], S["perm"], self.cell_start)
            for k in SMOKE_FIELDS:
                b.gather(A[k], S["perm"], A.bviews[k])
                A.swap(k)
            n_del = A.n - live
            A.set_n(live)
            S.set_n(live)
        if A.n:
            x = A["x"]
            total = b.neighbour_counts(x, True, x, self.cell_start, ctx.grid, ctx.h, S["nb_start"])
            if total > self.nb_idx.shape[0]:
                self.nb_idx = b.zeros(int(total * 1.25) + 1, np.int64)
            b.neighbour_fill(x, True, x, self.cell_start, ctx.grid, ctx.h, S["nb_start"], self.nb_idx)
            nb = (S["nb_start"], self.nb_idx)
            b.smoke_density(x, self.mass, nb, ctx.h, S["rho"])
            b.smoke_vorticity(x, A["v"], S["rho"], self.mass, nb, ctx.h, S["om"])
            b.smoke_accel(x, A["v"], S["rho"], S["om"], self.mass, p.rest_density, p.sound_speed ** 2, p.vorticity,
                          p.drag, self.a_buo, nb, ctx.h, S["a"])
            b.fill_vec(S["zero"], (0.0, 0.0, 0.0))
            b.predict(x, A["v"], S["a"], S["zero"], dt, S["x_pred"], S["v_pred"])
            if ctx.n_boundary:
                b.collide(x, S["x_pred"], S["v_pred"], A["v"], ctx.bnd, ctx.bcell_start, ctx.grid,
                          (S["nb_start"], self.nb_idx), S["contact"], 0, self.r0, 1.0, 0.0,
                          np.zeros(3), dt, S["contact"])
            b.smoke_commit(x, A["v"], S["x_pred"], S["v_pred"], A["age"], dt, ctx.lo, ctx.hi)
        self.last = (n_new, n_del)

    def checkpoint(self, ctx, st):
        """The smoke particles (x, v, age) go into checkpoints (st: ParticleState)."""
        st.smoke = self.host_arrays()

    def diagnostics(self, ctx):
        return {"n_smoke": self.n, "n_smoke_emitted": self.last[0], "n_smoke_deleted": self.last[1]}


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(smoke_kill_i, over="age"), Stage(smoke_count_i, over="T"), Stage(smoke_spawn_i, over="x"),
          Stage(smoke_density_i, over="xs", out="rho"), Stage(smoke_vorticity_i, over="xs"),
          Stage(smoke_accel_i, over="xs"), Stage(smoke_commit_i, over="xs"))

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (Smoke,)
