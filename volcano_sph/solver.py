"""The solver: built from the scene, one ``step()`` in the order of Algorithm 2 of Zhang et al. 2017.

Stages (each under a named timer whose totals land in the diagnostics), in the order
volcano_sph/effects.py's STAGE_ORDER states once:
  [emission] -> neighbour_search -> density -> [effects: heat, cooling, state transition, viscosity,
  xsph, ...] -> pressure (physics/pressure_pcisph2009.py: PCISPH) -> [smoke] -> [collision] -> integrate.
Effects and the pressure stage receive a StepContext (volcano_sph/context.py), not the Solver.
Smoke sits before PCISPH in Algorithm 2; it reads only the lava's start-of-step state, so running it
after the solve is the same and lets a rejected step (solve above eta at max_iterations) be redone at
half the step without advancing the smoke twice. Only stages of effects the scene names are built and timed.
"""
from __future__ import annotations

import math
import time
from contextlib import contextmanager

import numpy as np

from . import kernels as _kernels
from . import sampling
from .backends import get_backend
from .effects import before_pressure, build_effects, hook_of, scene_effects
from . import neighbors as _nbmod
from .neighbors import Grid, new_table, table_fits
from .context import StepContext
from .physics.pressure_pcisph2009 import PCISPH, pcisph_delta
from .emitter import OWED_MAX, InflowPiston, Vent
from .particles import ParticleArrays
from .state import FLUID_CORE, FLUID_SCRATCH, ParticleState

#: cell keys must stay below neighbors.MAX_KEY (the hash's no-overflow bound; the smoke's dead cell is
#: key n_cells); empty cells cost no memory or time (hashed cell table)
MAX_GRID_CELLS = 2_000_000_000
assert MAX_GRID_CELLS + 1 < _nbmod.MAX_KEY


class SimulationError(RuntimeError):
    """The run cannot continue (NaN, time step collapse); the message says where and why."""


def lattice_mass(rho0, r0, h, W):
    """Particle mass [kg] that makes the full-lattice SPH density equal rho0 exactly."""
    n = int(math.ceil(h / r0)) + 1
    g = np.arange(-n, n + 1) * r0
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    r = np.sqrt(X ** 2 + Y ** 2 + Z ** 2).ravel()
    return rho0 / sum(W(rr, h) for rr in r if rr < h)


def initial_state(scene) -> ParticleState:
    """Sample fluid blocks and boundary geometry of a scene into a fresh ParticleState (after the size
    check of volcano_sph/checks.py; the sampled geometry is checked for overlaps before it is returned)."""
    from .checks import check_geometry, check_size
    check_size(scene)
    s = scene.solver
    r0, h = s.particle_spacing, scene.h
    rho0 = scene.material.rest_density
    W_py = _kernels.KERNELS[s.kernel][0]
    xs, vs = [], []
    for b in scene.fluid:
        pts = sampling.lattice_block(b.lower, b.upper, r0)
        xs.append(pts)
        vs.append(np.repeat(np.asarray(b.velocity, float)[None, :], len(pts), axis=0))
    x = np.concatenate(xs) if xs else np.zeros((0, 3))
    v = np.concatenate(vs) if vs else np.zeros((0, 3))
    block_of = np.concatenate([np.full(len(p), i, np.int64) for i, p in enumerate(xs)] + [np.zeros(0, np.int64)])
    x_sampled = x
    rng = np.random.default_rng(s.seed)
    if s.jitter > 0:
        x = x + rng.uniform(-s.jitter * r0, s.jitter * r0, size=x.shape)
    from .physics.density_akinci2012 import akinci_gamma
    xb, nb, gam, dep = [np.zeros((0, 3))], [np.zeros((0, 3))], [np.zeros(0)], [np.zeros(0)]
    bsrc = [np.zeros(0, np.int64)]
    for ib, b in enumerate(scene.boundary):
        if b.type == "box":
            p, n = sampling.box_walls(b.lower, b.upper, r0, b.layers, b.open_top)
        elif b.type == "terrain":
            from .terrain import sample_terrain, terrain_of
            H, cell, origin = terrain_of(b, scene)
            p, n, d_t = sample_terrain(H, cell, origin, r0, b.layers, scene.domain.lower[2])
        else:
            p, n = sampling.plane(b.point, b.normal, b.size, r0, b.layers)
        xb.append(p)
        nb.append(n)
        gam.append(np.full(len(p), akinci_gamma(r0, h, b.layers, W_py)))
        bsrc.append(np.full(len(p), ib, np.int64))
        if b.type == "box":  # depth behind the inner face [m] (Euclidean distance to the inner box)
            lo_, hi_ = np.asarray(b.lower, float), np.asarray(b.upper, float)
            dep.append(np.linalg.norm(np.maximum(lo_ - p, 0.0) + np.maximum(p - hi_, 0.0), axis=1))
        elif b.type == "terrain":
            dep.append(d_t)
        else:
            nn = np.asarray(b.normal, float) / np.linalg.norm(b.normal)
            dep.append((np.asarray(b.point, float) - p) @ nn)
    xb = np.concatenate(xb)
    lo, hi = np.asarray(scene.domain.lower), np.asarray(scene.domain.upper)
    # boundary particles up to r0 outside the domain are kept (a terrain's last column may reach r0/2
    # past the domain face, and fluid clamped to that face must still find ground under it); the grid
    # clamps their cells, and neighbour tests are by distance
    keep = np.all((xb >= lo - r0) & (xb <= hi + r0), axis=1)
    per = np.asarray(scene.domain.periodic, bool)
    if per.any():
        # periodic axes: fluid is wrapped into [lower, upper) (jitter may push it across a face);
        # boundary particles outside [lower, upper) are dropped, because a wall sampled over the
        # whole period already holds their images
        x[:, per] = lo[per] + np.mod(x[:, per] - lo[per], (hi - lo)[per])
        keep &= np.all((xb[:, per] >= lo[per]) & (xb[:, per] < hi[per]), axis=1)
    m = lattice_mass(rho0, r0, h, W_py)
    fluid = {
        "x": np.ascontiguousarray(x),
        "v": np.ascontiguousarray(v),
        "p": np.zeros(len(x)),
        "m": np.full(len(x), m),
        "pid": np.arange(len(x), dtype=np.int64),
    }
    check_geometry(scene, x_sampled, block_of, xb[keep])  # fluid in walls or rock, vents in the ground
    boundary = {"x": np.ascontiguousarray(xb[keep]), "n": np.ascontiguousarray(np.concatenate(nb)[keep]),
                "gamma": np.concatenate(gam)[keep], "depth": np.concatenate(dep)[keep]}
    # effect fields of the initial state (conduction: T and k), only for the effects the scene names;
    # src says where each particle came from: its fluid block, its boundary (indices into the scene's lists)
    src = {"fluid_block": block_of, "boundary": np.concatenate(bsrc)[keep]}
    for cls, params in scene_effects(scene):
        if hasattr(cls, "initial_fields"):
            cls.initial_fields(scene, params, fluid, boundary, src)
    st = ParticleState(fluid, boundary, seed=s.seed)
    st.rng = rng
    return st


class Solver:
    """PCISPH solver assembled from a scene.

    Parameters: ``scene`` (volcano_sph.scene.Scene), ``backend`` ("cpu" | "cuda" | "auto" or a
    backend object; default: the scene's), ``state`` (a ParticleState to resume from).
    """

    def __init__(self, scene, backend=None, state: ParticleState | None = None):
        self.scene = scene
        s = scene.solver
        if backend is None or isinstance(backend, str):
            backend = get_backend(backend or s.backend, s.kernel)
        self.backend = b = backend
        self.r0 = s.particle_spacing
        self.h = scene.h
        self.rho0 = scene.material.rest_density
        self.g = np.asarray(scene.domain.gravity, float)
        self.lo = [float(c) for c in scene.domain.lower]
        self.hi = [float(c) for c in scene.domain.upper]
        self.grid = Grid(scene.domain.lower, scene.domain.upper, self.h, scene.domain.periodic)
        b.per = self.grid.per  # periods [m] for the pair functions' minimum image (volcano_sph/neighbors.py)
        if self.grid.n_cells > MAX_GRID_CELLS:
            from .scene import SceneError
            raise SceneError(f"domain: {self.grid.n_cells} grid cells of {self.h} m exceed {MAX_GRID_CELLS};"
                             " shrink the domain or enlarge solver.particle_spacing")
        self.effects = build_effects(scene)
        self.stage_names = (["emission"] if scene.emitter else []) + ["neighbour_search", "density"] + [e.stage for e in self.effects] + \
            ["pressure", "integrate"]
        self.timers = {k: 0.0 for k in self.stage_names}
        self.state0 = state if state is not None else initial_state(scene)
        st = self.state0
        self.t, self.step_count, self.dt = st.t, st.step, st.dt
        self.rng = st.rng
        self.cap_hit_last = bool(st.meta.get("cap_hit_last", False))
        self.mass = lattice_mass(self.rho0, self.r0, self.h, _kernels.KERNELS[s.kernel][0])  # [kg]
        self.delta_unit = pcisph_delta(self.r0, self.h, self.mass, self.rho0, 1.0,
                                       _kernels.KERNELS[s.kernel][1])  # delta * dt^2 [Pa m^3 s^2/kg]
        # -- fields: core + effect fields, persistent (reordered) and scratch
        n = st.n_fluid
        self.field_spec = dict(FLUID_CORE)
        for e in self.effects:
            self.field_spec.update(e.fields)
        for k, (c, dtp, _, _) in self.field_spec.items():  # effect fields computed each step (e.g. mu)
            if k not in st.fluid:
                st.fluid[k] = np.zeros((n, c) if c > 1 else (n,), dtype=dtp)
        # persistent fields (reordered every step) and scratch: views of growable arrays
        # (volcano_sph/particles.py), so emission never reallocates per step
        self.fa = ParticleArrays(b, self.field_spec, n, buffers=True, init={k: st.fluid[k] for k in self.field_spec})
        self.f = self.fa.views
        sspec = dict(FLUID_SCRATCH)
        for e in self.effects:  # effect scratch (e.g. heat power q [W/m^3])
            sspec.update(getattr(e, "scratch", {}))
        sspec.update(nb_start=(1, np.int64, "1", "CSR offsets"), bnb_start=(1, np.int64, "1", "CSR offsets"))
        extra = {"nb_start": 1, "bnb_start": 1}
        for e in self.effects:
            extra.update(getattr(e, "scratch_extra", {}))
        self.sa = ParticleArrays(b, sspec, n, extra_rows=extra)
        self.s = self.sa.views
        self.vents = [Vent(e, self.r0, b) for e in scene.emitter]
        self.next_pid = int(st.meta.get("next_pid", int(np.max(st.fluid["pid"])) + 1 if n else 0))
        for v, rec in zip(self.vents, st.meta.get("vents", [])):
            tr, on, ne, nbk, brun = rec[:5]
            v.travel, v.was_on, v.n_emitted, v.n_blocked, v.blocked_run = float(tr), bool(on), int(ne), int(nbk), int(brun)
            v.debt = float(rec[5]) if len(rec) > 5 else 0.0  # checkpoints written before the debt: none
        self.ctx = StepContext(self)  # what effects and stages see of the solver
        hooks = [e for e in self.effects if hasattr(e, "after_predict")]
        # the vents' inflow zones move at jet speed inside the pressure solve (emitter.py; not with phase)
        self.piston = InflowPiston(self) if self.vents and "phase" not in self.f else None
        self.pcisph = PCISPH(scene, hooks + ([self.piston] if self.piston else []))
        # effects that act on the accepted prediction (collision, friction: Algorithm 2 after PCISPH)
        # stages before the pressure solve, redone when a step is rejected; effects that only read the
        # fluid's start-of-step state and feed nothing back (smoke) run once, after the solve is accepted
        self.pre_effects = [e for e in self.effects if before_pressure(e)]
        self.post_effects = [e for e in self.effects if not before_pressure(e)]
        self.cell_start = b.asarray(new_table(n, self.grid.n_cells))  # the fluid's cell table (resized as it grows)
        self.nb_idx = b.zeros(max(1, 40 * n), np.int64)
        self.bnb_idx = b.zeros(max(1, 10 * n), np.int64)
        # each listed pair's kernel gradient factor [1/m^5], per slot (neighbors.pair_kernel_i)
        self.nb_F = b.zeros(self.nb_idx.shape[0], np.float64)
        self.bnb_F = b.zeros(self.bnb_idx.shape[0], np.float64)
        self._setup_boundary(st.boundary)
        # what the stages before the pressure solve write and later read back (each effect declares it:
        # `writes`, fluid fields; `bnd_writes`, boundary arrays), saved before a try that may be
        # rejected and put back if it is. Fluid fields go into their own reorder buffers (free between
        # neighbour searches); boundary arrays into copies made here, only for a scene whose effects
        # write them. x, v, m, pid change only at integration, p and pb are restarted by each solve,
        # and fields an effect recomputes before reading (mu, a_np, q) need nothing.
        self.undo_fields = sorted({k for e in self.pre_effects for k in getattr(e, "writes", ())})
        self.undo_bnd = {k: b.zeros(self.bnd[k].shape, self.bnd[k].dtype) for k in
                         sorted({k for e in self.pre_effects for k in getattr(e, "bnd_writes", ())})
                         if k in self.bnd and s.max_retries > 0 and s.dt_fixed == 0}
        self.diag = {k: [] for k in self.diag_names()}
        self.n_clamped_total = 0
        self._v_end = None  # max |v| [m/s] at the end of the last step (reused as the next step's v_max)
        for e in self.effects:  # set-up that needs the solver: fields derived from the initial state (mu
            if hasattr(e, "setup"):  # of T, written at t = 0), the smoke's own particle arrays
                e.setup(self.ctx)

    # ---------------------------------------------------------------------------- boundary
    def _setup_boundary(self, bnd):
        """Sort boundary particles into the static grid once and compute Akinci volumes."""
        b = self.backend
        xb = np.ascontiguousarray(bnd["x"], dtype=np.float64)
        nbd = len(xb)
        cells = self.grid.cells(xb) if nbd else np.zeros(0, np.int64)
        btab, order = self.grid.cell_table(cells)  # static: built once (volcano_sph/neighbors.py)
        xb = np.ascontiguousarray(xb[order])
        nrm = np.ascontiguousarray(np.asarray(bnd["n"], dtype=np.float64)[order])
        gamma = np.asarray(bnd.get("gamma", np.ones(nbd)), dtype=np.float64)[order]
        self.bcell_start = b.asarray(btab)
        self.n_boundary = nbd
        self.use_wall = bool(self.scene.solver.wall_pressure) and nbd > 0
        self.need_bf = False
        self.wall = None  # boundary->fluid lists and the wall constraint's arrays (below), where needed
        if nbd == 0:  # keep valid (never read) arrays so the launchers have something to bind
            self.bnd_host = {"x": xb, "n": nrm, "V": np.zeros(0), "psi": np.zeros(0), "gamma": gamma,
                             "pb": np.zeros(0)}
            self.bnd = {"x": b.zeros((1, 3), np.float64), "psi": b.zeros(1, np.float64),
                        "pb": b.zeros(1, np.float64), "xnd": b.zeros((1, 7), np.float64)}
            return
        dx = b.asarray(xb)
        start = b.zeros(nbd + 1, np.int64)
        total = b.neighbour_counts(dx, True, dx, self.bcell_start, self.grid, self.h, start, rows=False)
        idx = b.zeros(max(total, 1), np.int64)
        b.neighbour_fill(dx, True, dx, self.bcell_start, self.grid, self.h, start, idx)
        ksum = b.zeros(nbd, np.float64)
        b.kernel_sums(dx, start, idx, self.h, ksum)
        V = 1.0 / b.to_host(ksum)  # Akinci 2012 eq 4: V_b = 1 / sum_k W_bk [m^3]
        psi = gamma * self.rho0 * V  # multi-layer calibration, see physics/density_akinci2012.py
        pb = np.asarray(bnd.get("pb", np.zeros(nbd)), dtype=np.float64)[order]
        depth = np.asarray(bnd.get("depth", np.full(nbd, 0.5 * self.r0)), dtype=np.float64)[order]
        # wall constraint target: the fluid part at b when rest-spacing fluid fills the space free of
        # boundary particles, sigma_b = rho0 (1 - r0^3 / V_b) [kg/m^3] (physics/pressure_pcisph2009.py)
        sigma = self.rho0 * (1.0 - self.r0 ** 3 / V)
        self.bnd_host = {"x": xb, "n": nrm, "V": V, "psi": psi, "gamma": gamma, "pb": pb, "sigma": sigma,
                         "depth": depth}
        xnd = np.ascontiguousarray(np.concatenate([xb, nrm, depth[:, None]], axis=1))  # viscous wall terms
        self.bnd = {"x": dx, "psi": b.asarray(psi), "pb": b.asarray(pb), "xnd": b.asarray(xnd)}
        self.bb = (start, idx)  # static boundary-boundary lists
        for e in self.effects:  # effects' own boundary arrays (conduction: temperatures, heat weights)
            if hasattr(e, "setup_boundary"):
                self.bnd_host.update(e.setup_boundary(self.ctx, bnd, order, self.bb))
        # boundary-fluid lists: for the wall constraint and the effects that need them (conduction)
        self.need_bf = self.use_wall or any(getattr(e, "needs_bf", False) for e in self.effects)
        if self.need_bf:
            self.wall = {"start": b.zeros(nbd + 1, np.int64), "idx": b.zeros(max(1, 10 * self.n_fluid), np.int64),
                         "slot": b.zeros(max(1, 10 * self.n_fluid), np.int64)}
        if self.use_wall:  # the wall constraint's own arrays: multiplier data and its active set
            self.wall.update({"sigma": b.asarray(sigma), "dunit": b.zeros(nbd, np.float64),
                              "rho": b.zeros(nbd, np.float64), "act": b.zeros(nbd, np.int64),
                              "cnt": b.zeros(1, np.int64)})

    # --------------------------------------------------------------------------- bookkeeping
    def diag_names(self):
        extra = [n for e in self.effects for n in getattr(e, "diag_names", ())]
        if self.scene.emitter:
            extra = ["n_emitted"] + extra
        return (["t", "dt", "iterations", "retries", "cap_hit", "pred_err_mean", "pred_err_max", "rho_err_mean",
                 "rho_err_max", "v_max", "n_clamped", "n_fluid"] + extra + [f"time_{k}" for k in self.stage_names]
                + ["time_step"])

    @property
    def n_fluid(self):
        return self.f["x"].shape[0]

    @contextmanager
    def timer(self, name, rec):
        self.backend.sync()
        t0 = time.perf_counter()
        yield
        self.backend.sync()
        dt = time.perf_counter() - t0
        self.timers[name] += dt
        rec[f"time_{name}"] = rec.get(f"time_{name}", 0.0) + dt  # a redone step adds its second try

    def state(self) -> ParticleState:
        """A host copy of the whole state (for output and checkpoints)."""
        fl = {k: self.backend.to_host(v) for k, v in self.f.items()}
        bh = dict(self.bnd_host)
        if self.n_boundary:
            bh["pb"] = self.backend.to_host(self.bnd["pb"])
        st = ParticleState(fl, bh, self.t, self.step_count, self.dt,
                           meta={"cap_hit_last": self.cap_hit_last, "next_pid": self.next_pid,
                                 "vents": [[v.travel, v.was_on, v.n_emitted, v.n_blocked, v.blocked_run, v.debt]
                                          for v in self.vents]})
        st.rng = self.rng
        for e in self.effects:  # each effect writes its own entries (boundary temperatures, smoke particles ...)
            if hasattr(e, "checkpoint"):
                e.checkpoint(self.ctx, st)
        return st

    @property
    def smoke(self):
        """The smoke effect (its particles: ``.arr``), or None when the scene has no smoke."""
        return next((e for e in self.effects if e.key == "smoke"), None)

    def fluid_host(self, names):
        """Host copies of fluid fields (persistent or scratch), in particle-id order."""
        pid = self.backend.to_host(self.f["pid"])
        order = np.argsort(pid)
        out = {}
        for k in names:
            src = self.f[k] if k in self.f else self.s[k]
            out[k] = self.backend.to_host(src)[order]
        return out

    # --------------------------------------------------------------------------------- step
    def _neighbour_search(self):
        b, f, s = self.backend, self.f, self.s
        if not table_fits(self.cell_start.shape[0], self.fa.n, self.grid.n_cells):
            self.cell_start = b.asarray(new_table(self.fa.n + self.fa.n // 2, self.grid.n_cells))
        b.sort_by_cell(f["x"], self.grid, s["cell"], s["perm"], self.cell_start)
        for k in self.field_spec:  # reorder every persistent field for locality
            b.gather(f[k], s["perm"], self.fa.bviews[k])
            self.fa.swap(k)
        x = f["x"]
        self.nb_start, self.bnb_start = s["nb_start"], s["bnb_start"]
        total = b.neighbour_counts(x, True, x, self.cell_start, self.grid, self.h, self.nb_start)
        if total > self.nb_idx.shape[0]:
            self.nb_idx = b.zeros(int(total * 1.25) + 1, np.int64)
            self.nb_F = b.zeros(self.nb_idx.shape[0], np.float64)
        b.neighbour_fill(x, True, x, self.cell_start, self.grid, self.h, self.nb_start, self.nb_idx)
        if self.n_boundary:
            btotal = b.neighbour_counts(x, False, self.bnd["x"], self.bcell_start, self.grid, self.h,
                                        self.bnb_start)
            if btotal > self.bnb_idx.shape[0]:
                self.bnb_idx = b.zeros(int(btotal * 1.25) + 1, np.int64)
                self.bnb_F = b.zeros(self.bnb_idx.shape[0], np.float64)
            b.neighbour_fill(x, False, self.bnd["x"], self.bcell_start, self.grid, self.h, self.bnb_start,
                             self.bnb_idx)
            if self.need_bf:
                w = self.wall
                if btotal > w["idx"].shape[0]:
                    w["idx"] = b.zeros(int(btotal * 1.25) + 1, np.int64)
                    w["slot"] = b.zeros(w["idx"].shape[0], np.int64)
                b.transpose(self.bnb_start, self.bnb_idx, w["start"], w["idx"], w["slot"])
                self.bf = (w["start"], w["idx"], w["slot"])  # slot: the pair's place in the fluid's list
        self.nb = (self.nb_start, self.nb_idx, self.bnb_start, self.bnb_idx, self.nb_F, self.bnb_F)
        # every pair force of the step is evaluated at these positions: F once per pair, here
        b.pair_kernel(x, self.nb, self.bnd, self.h)

    def _emit(self):
        """Inject the layers that the vents owe for the last step (volcano_sph/emitter.py)."""
        b = self.backend
        dt = self.dt if self.dt > 0 else self.scene.solver.dt_max
        added = 0
        for v in self.vents:
            offs = v.layers_due(self.t, dt)
            if not v.on(self.t):
                continue
            e = v.e
            c = np.asarray(e.position, float)
            b.drive(self.f["x"], self.f["v"], c, v.dir, v.radius + 0.5 * self.r0, -0.5 * self.r0, self.r0,
                    e.speed * v.dir)  # the inflow zone moves at jet speed while the vent erupts
            last = None  # the plane of the last layer placed this step
            for off in offs:
                c_l = c + off * v.dir  # where this layer goes
                n_in = self._vent_blocked(v, c_l)
                if n_in > 0 and v.blocked_run >= 5:  # submerged (5 steps without room): lift the column
                    n_in = self._lift(v, c_l)
                if n_in > 0:
                    v.n_blocked += 1
                    v.blocked_run += 1
                    v.travel = self.r0  # the owed layer leaves as soon as the vent is free
                    # what that drops, the travel beyond this layer (off, which includes the later layers'),
                    # becomes debt (at most OWED_MAX layers: a vent sealed by solid lava saves up no burst)
                    v.debt = min(v.debt + off, OWED_MAX * self.r0)
                    break
                v.blocked_run = 0
                added += self._place(v, c_l)
                last = c_l
            if last is not None and v.debt >= self.r0 and self._lift(v, last) == 0:  # a layer owed: lift
                added += self._place(v, last)  # again and inject (one per step: a breaking seal gives no burst)
                v.debt -= self.r0
        return added

    def _vent_blocked(self, v, c_l):
        """Lava particles closer than 0.75 r0 to the plane of a new layer at c_l [m], inside the disc."""
        return self.backend.count_in_slab(self.f["x"], c_l, v.dir, v.radius + 0.75 * self.r0, 0.75 * self.r0,
                                          self.s["clamped"])

    def _lift(self, v, c_l):
        """Lift the lava column over a submerged vent by one layer (emitter.shift_column_i); returns what
        still blocks the layer's plane."""
        use_ph = "phase" in self.f
        self.backend.shift_column(self.f["x"], c_l, v.dir, v.radius + 0.75 * self.r0, v.radius + 1.75 * self.r0,
                                  -0.75 * self.r0, self.r0, self.f["phase"] if use_ph else self.s["clamped"], use_ph)
        return self._vent_blocked(v, c_l)

    def _place(self, v, c_l):
        """Inject one layer of vent v at c_l [m]; returns the particles added."""
        b, e = self.backend, v.e
        k = len(v.template_host)
        n0 = self.n_fluid
        self.fa.set_n(n0 + k)
        self.sa.set_n(n0 + k)
        f = self.f
        b.emit_rows(f["x"], f["v"], n0, v.template, c_l, e.speed * v.dir)
        b.iota_rows(f["pid"], n0, k, self.next_pid)
        self.next_pid += k
        for name in self.field_spec:
            if name in ("x", "v", "pid"):
                continue
            b.fill_rows(f[name], n0, k, self._start_value(name, e))
        v.n_emitted += k
        return k

    def _start_value(self, name, e):
        """Start value of a persistent field for a freshly emitted lava particle (vent ``e``): the mass,
        or what the effect that owns the field says (its ``start_value``), else 0."""
        if name == "m":
            return self.mass
        for eff in self.effects:
            if name in eff.fields and hasattr(eff, "start_value"):
                return eff.start_value(name, e)
        return 0

    def gravity_factor(self, t):
        """Gravity ramp factor in [0, 1] at time t [s]: (1 - cos(pi t / T)) / 2 for t < T."""
        T = self.scene.domain.gravity_ramp
        if T <= 0 or t >= T:
            return 1.0
        return 0.5 * (1.0 - math.cos(math.pi * t / T))

    def _choose_dt(self, v_max, cap_hit_last):
        s = self.scene.solver
        if s.dt_fixed > 0:
            if not s.dt_fixed_unchecked:
                self._check_dt_fixed(s.dt_fixed, v_max)
            return s.dt_fixed
        dt = min(s.dt_max, s.cfl * self.r0 / max(v_max, 1e-12))
        gmag = float(np.linalg.norm(self.g))
        if gmag > 0:
            dt = min(dt, 0.25 * math.sqrt(self.h / gmag))  # force criterion (Monaghan 1992)
        for e in self.effects:
            lim = e.dt_limit(self.ctx)
            if not lim > 0.0:  # NaN (a field of the effect blew up) or a non-positive limit
                raise SimulationError(f"effects.{e.key}: time-step limit {lim} s at t = {self.t:.6g} s "
                                      f"(step {self.step_count}): a field of this effect is not finite")
            dt = min(dt, lim)
        if self.dt > 0:
            dt = min(dt, 1.25 * self.dt)  # grow gently after a cut
            if cap_hit_last:
                dt = min(dt, 0.5 * self.dt)  # iteration cap hit: shrink (PCISPH diverges at large dt)
        if dt < s.dt_min:
            raise SimulationError(f"time step collapsed to {dt:.3e} s < solver.dt_min = {s.dt_min:.3e} s at "
                                  f"t = {self.t:.6g} s (step {self.step_count})")
        return dt

    def _check_dt_fixed(self, dt, v_max):
        """Refuse a forced step above a stability limit: Courant number 1 (r0 / v_max), the force
        criterion and every effect's limit. At the first step of a run it is bad input (SceneError),
        later the flow has outgrown the step (SimulationError)."""
        lims = [("Courant-number-1 limit r0 / v_max", self.r0 / max(v_max, 1e-300))]
        gmag = float(np.linalg.norm(self.g))
        if gmag > 0:
            lims.append(("force criterion 0.25 sqrt(h / |g|)", 0.25 * math.sqrt(self.h / gmag)))
        lims += [(f"effects.{e.key} limit", e.dt_limit(self.ctx)) for e in self.effects]
        name, lim = min(lims, key=lambda nl: nl[1])
        if dt > lim * (1 + 1e-12):
            from .scene import SceneError
            err = SceneError if self.step_count == self.state0.step else SimulationError
            raise err(f"solver.dt_fixed: {dt:.6g} s exceeds the {name} = {lim:.4g} s at t = {self.t:.6g} s (step "
                      f"{self.step_count}); lower it, or set solver.dt_fixed_unchecked = true to force it")

    def _save(self, save):
        """Save (True) or put back (False) what the stages before the pressure solve write."""
        b, n = self.backend, self.n_fluid
        for k in self.undo_fields:
            a, keep = self.f[k], self.fa.bviews[k]
            b.copy_rows(a, keep, n) if save else b.copy_rows(keep, a, n)
        for k, keep in self.undo_bnd.items():
            a = self.bnd[k]
            b.copy_rows(a, keep, a.shape[0]) if save else b.copy_rows(keep, a, a.shape[0])

    def _attempt(self, dt, rec, restart):
        """One try at the step dt [s] up to integration: the effects that feed the pressure solve, then
        the PCISPH loop. Returns (error tested against eta, mean, max, iterations). ``restart``: a
        redone step starts its pressure from 0, warm_start or not."""
        self.dt_next = dt  # the step the effects integrate over (heat) [s]
        self.backend.fill_vec(self.s["a_np"], self.g * self.gravity_factor(self.t))
        self._run(self.pre_effects, rec)
        with self.timer("pressure", rec):
            return self.pcisph.solve(self.ctx, dt, restart)

    def _solve(self, dt, rec):
        """Effects before the pressure solve and the solve, at dt [s]; a try whose solve does not reach
        eta within max_iterations is undone and redone at dt / 2 (at most solver.max_retries times,
        never with dt_fixed: a forced step is taken as it is). Returns (dt, e, e_mean, e_max, iterations
        of every try, retries)."""
        sv = self.scene.solver
        retries, it = 0, 0
        while True:
            keep = retries < sv.max_retries and sv.dt_fixed == 0 and 0.5 * dt >= sv.dt_min
            if keep:
                self._save(True)
            e, e_mean, e_max, it_k = self._attempt(dt, rec, retries > 0)
            it += it_k  # iterations of every try: the cost of the step
            if e <= sv.max_density_error or not keep:
                return dt, e, e_mean, e_max, it, retries
            # the pressure solve did not converge at dt (e.g. a slam, where PCISPH overshoots when one step
            # must remove a compression of order cfl * r0): undo the stages, redo the step at dt / 2
            self._save(False)
            dt *= 0.5
            retries += 1

    def _run(self, effects, rec):
        """Each effect's work in its slot (effects.SLOTS), under its stage's timer."""
        for eff in effects:
            with self.timer(eff.stage, rec):
                hook_of(eff)(self.ctx)

    def _v_max(self):
        """max |v| [m/s] at the start of the step."""
        if self._v_end is not None and not self.vents:
            return self._v_end  # the velocities have not changed since the end of the last step
            # (a vent drives its inflow zone's velocities every step, emitting or not: recomputed there)
        v_max = self.backend.max_norm(self.f["v"])
        if not math.isfinite(v_max):
            raise SimulationError(f"non-finite velocity at t = {self.t:.6g} s (step {self.step_count})")
        return v_max

    def _integrate(self):
        """Commit the accepted prediction (x, v); returns the number of particles clamped to the domain."""
        b, f, s = self.backend, self.f, self.s
        b.integrate(f["x"], f["v"], s["x_pred"], s["v_pred"], self.lo, self.hi, s["clamped"])
        return b.count_nonzero(s["clamped"])

    def _check_v_end(self, dt):
        """max |v| after the step (the next step's v_max); a non-finite one ends the run."""
        v_end = self.backend.max_norm(self.f["v"])
        if not math.isfinite(v_end):
            self._v_end = None
            raise SimulationError(f"non-finite velocity after the step at t = {self.t + dt:.6g} s "
                                  f"(step {self.step_count + 1})")
        self._v_end = v_end

    def step(self):
        """Advance one time step in the order of Algorithm 2; returns the step's diagnostics record (dict)."""
        rec, t_start = {}, time.perf_counter()
        if self.vents:
            with self.timer("emission", rec):
                rec["n_emitted"] = self._emit()
        with self.timer("neighbour_search", rec):
            self._neighbour_search()
        with self.timer("density", rec):
            self.pcisph.density(self.ctx, rec)
        v_max = self._v_max()
        # heat, cooling, state transition, non-pressure forces, then PCISPH (redone at dt/2 if it fails)
        dt, e, e_mean, e_max, it, retries = self._solve(self._choose_dt(v_max, self.cap_hit_last), rec)
        self._run(self.post_effects, rec)  # smoke, then collision and friction on the prediction
        if self.piston is not None:  # the inflow zones keep their prescribed motion
            self.piston.after_predict(self.ctx)
        with self.timer("integrate", rec):
            n_cl = self._integrate()
        self._check_v_end(dt)
        self._advance(rec, dt, e, e_mean, e_max, it, retries, v_max, n_cl, t_start)
        return rec

    def _advance(self, rec, dt, e, e_mean, e_max, it, retries, v_max, n_cl, t_start):
        """Advance time and record the step's diagnostics (the solver's and each effect's)."""
        eta = self.scene.solver.max_density_error
        self.n_clamped_total += n_cl
        self.cap_hit_last = e > eta
        self.t += dt
        self.dt = dt
        self.step_count += 1
        rec.update(t=self.t, dt=dt, iterations=it, retries=retries, cap_hit=int(e > eta),
                   pred_err_mean=e_mean, pred_err_max=e_max, v_max=v_max, n_clamped=n_cl,
                   n_fluid=self.n_fluid, time_step=time.perf_counter() - t_start)
        for eff in self.effects:
            if hasattr(eff, "diagnostics"):
                rec.update(eff.diagnostics(self.ctx))
        for k in self.diag:
            self.diag[k].append(rec.get(k, 0.0))


class Terminated(BaseException):
    """SIGTERM arrived: the run stopped between two steps after writing the state reached (``saved``)."""


@contextmanager
def _stop_requests():
    """Turn SIGINT / SIGTERM into a request checked between steps (``flag["sig"]``), so a run never
    stops inside a step; a second Ctrl-C aborts at once (KeyboardInterrupt, nothing more is written).
    Only in the main thread (elsewhere the flag stays unset)."""
    import signal
    import threading
    flag = {"sig": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag["sig"] is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        flag["sig"] = signum
    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in old:
        signal.signal(sig, handler)
    try:
        yield flag
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _stop_exception(signum, saved):
    import signal
    e = Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
    e.saved = saved
    return e


def prepare_out(out_dir, resume=None, state=None, overwrite=False):
    """Check --out before anything is computed. Returns (append, clear): ``append`` when the run
    continues the run already in the directory (a resume from that run's checkpoint), ``clear`` when
    ``overwrite`` must remove an earlier run (done by the caller once the scene has passed every
    check). Refuses (SceneError: one line, exit 2) a path that is a file or cannot be written, a
    directory whose output names are taken by directories, and a directory that holds a run unless
    the run resumes it (from its latest checkpoint) or ``overwrite``."""
    from pathlib import Path

    from .io import frame_files, run_info
    from .scene import SceneError
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out}: exists and is not a directory")
    for name in ("particles.nc", "diagnostics.nc", "checkpoint.npz"):
        if (out / name).is_dir():
            raise SceneError(f"--out {out}: {out / name} is a directory; the run needs that name for its {name}")
    if (out / "frames").exists() and not (out / "frames").is_dir():
        raise SceneError(f"--out {out}: {out / 'frames'} is not a directory")
    info = run_info(out) if out.is_dir() else None
    own = bool(resume) and out.is_dir() and Path(resume).resolve().parent == out.resolve()
    append = False
    if info is not None and own and frame_files(out):
        fr = frame_files(out)
        k = state.meta.get("frame") if state is not None else None
        if k is None or k >= len(fr):
            raise SceneError(f"--resume {resume}: not a checkpoint of the run in {out} (it names no frame of it); "
                             f"resume into another --out")
        import netCDF4
        with netCDF4.Dataset(fr[k]) as d:
            t_k = float(d.getncattr("time_s"))
        if t_k != state.t or len(fr) - 1 - k > 1:
            raise SceneError(f"--resume {resume}: the run in {out} goes on past this checkpoint (frame {k} at "
                             f"t = {state.t:.6g} s; {len(fr)} frames to t = {info[1]:.6g} s); resume from its latest "
                             f"checkpoint {out / 'checkpoint.npz'}, or into another --out")
        append = True
    clear = False
    if info is not None and not append:
        if not overwrite:
            n, t = info
            how = (f"resume it with --resume {out / 'checkpoint.npz'}, " if (out / "checkpoint.npz").is_file()
                   and frame_files(out) else "")
            raise SceneError(f"--out {out}: already holds a run ({n} frame(s), to t = {t:.6g} s); {how}"
                             f"pass --overwrite to replace it, or choose another --out")
        if own:
            raise SceneError(f"--out {out}: --overwrite would delete the checkpoint being resumed ({resume}); "
                             f"resume into another --out")
        clear = True
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".volcano_sph_write_test"
        with open(probe, "wb") as fh:
            fh.write(b"0")
        probe.unlink()
    except OSError as e:
        raise SceneError(f"--out {out}: cannot write there ({e.strerror or e})") from None
    return append, clear


@contextmanager
def _run_lock(out):
    """An exclusive lock on OUT/.lock for the run's lifetime: a second run into the same directory is
    refused instead of interleaving frames with the first."""
    import fcntl

    from .scene import SceneError
    fh = open(out / ".lock", "w")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SceneError(f"--out {out}: another run is writing there (it holds {out / '.lock'})") from None
        yield
    finally:
        fh.close()


def check_resume(scene, state):
    """Refuse a checkpoint of another scene (SceneError naming the keys that differ)."""
    import json

    from .scene import RESUME_MAY_CHANGE, SceneError, plain_diff, scene_hash, scene_plain
    h = state.meta.get("scene_hash")
    if h is None or h == scene_hash(scene):
        return
    old = state.meta.get("scene_plain", {})
    now = json.loads(json.dumps(scene_plain(scene), default=str))
    keys = plain_diff(old, now) if old else []
    shown = ", ".join(keys[:6]) + (f" and {len(keys) - 6} more" if len(keys) > 6 else "")
    raise SceneError(f"--resume: the checkpoint is of another scene (differs in {shown or 'its scene hash'}); "
                     f"only {', '.join(RESUME_MAY_CHANGE)} may change on resume")


def run(scene, out_dir, backend=None, progress=True, resume=None, checkpoint=True, max_steps=None,
        overwrite=False):
    """Run a scene to its end time (or ``max_steps`` more steps), writing a run directory (volcano_sph/io.py):
    one committed frame file per output interval, DIR/checkpoint.npz after each, and the combined
    DIR/particles.nc, diagnostics.nc at the end. The state the run ends in is always written as the last
    frame and checkpoint: at the end time, after max_steps, and on Ctrl-C or SIGTERM, which stop the
    run between two steps (KeyboardInterrupt / Terminated are then raised, with ``saved`` True; a
    second Ctrl-C aborts at once). ``resume``: a checkpoint .npz to continue from; the latest checkpoint
    of the run in ``out_dir`` resumes it by appending. A directory that holds another run is refused
    unless ``overwrite`` (cleared only after the scene has passed every check). Returns the Solver."""
    from pathlib import Path

    from .io import RunWriter, clear_run
    from .scene import SceneError
    if max_steps is not None and max_steps < 1:
        raise SceneError(f"--max-steps: must be >= 1 (got {max_steps})")
    out = Path(out_dir)
    sv = scene.solver
    with _stop_requests() as stop:
        state = ParticleState.load(resume) if resume else None
        if state is not None:
            check_resume(scene, state)
        append, clear = prepare_out(out, resume, state, overwrite)
        with _run_lock(out):
            solver = Solver(scene, backend, state)  # size, geometry and backend checks
            if sv.dt_fixed > 0 and not sv.dt_fixed_unchecked:  # a forced step above a stability limit:
                solver._check_dt_fixed(sv.dt_fixed, solver._v_max())  # refused before anything is written
            if stop["sig"] is not None:
                raise _stop_exception(stop["sig"], False)
            if clear:
                clear_run(out)
            return _run_loop(solver, RunWriter(out, solver, append=append), state, append, stop, progress,
                             checkpoint, max_steps)


def _run_loop(solver, writer, state, append, stop, progress, checkpoint, max_steps):
    sv = solver.scene.solver
    next_out = solver.t + sv.output_interval
    if state is not None:
        next_out = float(state.meta.get("next_out", next_out))

    def commit_state():
        writer.frame()
        if checkpoint:
            writer.checkpoint(next_out)

    bar = None
    saved = False
    try:
        if not append:
            writer.frame()
        else:
            writer.last_t = solver.t
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=sv.end_time, initial=solver.t, unit="sim s", dynamic_ncols=True, mininterval=1.0,
                       bar_format="{l_bar}{bar}| {n:.4f}/{total:.3f} s [{elapsed}<{remaining}{postfix}]")
        t_wall0 = time.perf_counter()
        steps0 = solver.step_count
        while solver.t < sv.end_time - 1e-12 and stop["sig"] is None:
            rec = solver.step()
            if bar is not None:
                bar.update(min(rec["dt"], max(sv.end_time - bar.n, 0.0)))
                rate = (solver.step_count - steps0) / max(time.perf_counter() - t_wall0, 1e-9)
                bar.set_postfix_str(f"{rate:.1f} steps/s, dt={rec['dt']:.2e} s, it={rec['iterations']}",
                                    refresh=False)
            if solver.t >= next_out - 1e-12:
                next_out += sv.output_interval
                commit_state()
            if max_steps is not None and solver.step_count - steps0 >= max_steps:
                break
        # the state the run ends in, always (frame and checkpoint), also when a signal stopped it
        if writer.last_step != solver.step_count:
            commit_state()
        elif checkpoint and writer.ckpt_frame != writer.n_frames - 1:
            writer.checkpoint(next_out)
        saved = True
    finally:
        if bar is not None:
            bar.close()
        try:
            writer.close()
        except Exception:
            if saved:
                raise
    if stop["sig"] is not None:
        raise _stop_exception(stop["sig"], True)
    return solver
