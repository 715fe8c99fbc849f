"""Heat transfer, eq (4)-(5) of Zhang et al. 2017, in two SPH forms.

Physics: rho c dT/dt = div(k grad T) with k the thermal conductivity [W/m/K], c the specific heat
[J/kg/K] and rho the density [kg/m^3]. (The paper writes eq 4 as dT/dt = k lap T, i.e. k there is
a diffusivity; we keep SI conductivity and divide by rho c, which is what eq 5 needs to be
dimensionally right.)

Pair kernel (Brookshaw 1985; the 0.01 h^2 keeps it finite):  K_ij = x_ij . grad W_ij / (|x_ij|^2 + 0.01 h^2)
[1/m^5 ... times volumes gives 1/m^2]; K_ij < 0 for the kernels used here.

``form = "cleary1999"`` (default), Cleary & Monaghan 1999 (J. Comput. Phys. 148, eq 21):
    m_i c_i dT_i/dt = sum_j V_i V_j 4 k_i k_j / (k_i + k_j) (T_i - T_j) K_ij
``form = "paper"``, eq (5) as printed:
    m_i c_i dT_i/dt = -sum_j V_i V_j 2 (k_j T_j - k_i T_i) K_ij
with V = m / rho (fluid) and V_b = r0^3 (boundary: the lattice cell each boundary particle is
sampled for; the Akinci volume of eq 7 over-weights particles at the solid's faces).

Both are antisymmetric in (i, j), so sum m c T is conserved exactly in a closed system (tested).
Every pair term is scaled by one lattice calibration factor (``lattice_laplacian_factor``, +0.85 %
for the cubic spline) that makes the sum exact for quadratics on the rest lattice.
Why Cleary-Monaghan is the default: eq (5) differences k T rather than T, so with a conductivity
jump a *uniform* temperature drives a spurious flux 2 (k_j - k_i) T between the materials (lava at
1400 K on rock of 10x lower k would heat the rock at uniform temperature); the harmonic mean form
has zero flux at uniform T for any k and the right interface flux for discontinuous k (Cleary &
Monaghan 1999). Both are the same when k is uniform. The validation ``heat_vs_fipy`` compares them.

Boundary (mountain) particles carry a temperature and are updated with the opposite pair fluxes
(Algorithm 2: "for lava and mountain particles: transfer heat"), and conduct among themselves over
their static neighbour lists.
Active set (only the terrain near heat costs time): a boundary particle's heat rate is computed in
a step only if it has fluid neighbours, or if its own temperature or a boundary neighbour's
changed in the previous step (flags set by ``advance_Tb_active_i``). Every other particle has the
same neighbourhood temperatures as when its rate last left its temperature unchanged, so it is
skipped. Exactness: a skipped particle's rate is the one that last rounded to no change at that
step's dt; with a larger dt it might change T by an ulp, which the skip omits (below 1e-12 K for
T ~ 1e3 K). In rock (kappa ~ 1e-6 m^2/s) the increment falls by ~kappa dt / h^2 ~ 1e-7 per
neighbour layer, so the active set reaches only a few layers past the heated rock (binomially
growing with the step count: about 5 layers after 1e4 steps). The first step after start (or a
resume without flags) computes every particle.
Fluid-boundary pairs are evaluated once: the fluid side keeps each pair's flux * kernel term per
list slot and the boundary side reads it back through the transposed lists' slot index. In the
Cleary form a pair at equal temperatures carries exactly no heat, so its kernel is not evaluated
(the sum is bit-identical; it saves the work inside uniformly hot or cold regions, e.g. fresh vent
lava; the paper's form has a flux at equal T where k differs, so it evaluates every pair).
Explicit Euler in time. Time-step limit (``dt_limit``), from the discrete operator itself: per
particle, dT_i/dt = sum_j a_ij (T_j - T_i) with a_ij = lambda V_j 4 k_i k_j / (k_i + k_j) |K_ij| /
(rho_i c_i) >= 0, so Euler's T_i + dt sum_j a_ij (T_j - T_i) is a convex combination of the old
temperatures (no growth of any mode, and no new extremum) while dt d_i <= 1 with the Gershgorin row
sum d_i = sum_j a_ij. We bound d_i by its value on the rest lattice (``gershgorin_row_sum``) per
material i with the pair conductivity bound 4 k_i k_j / (k_i + k_j) <= min(4 k_i, 2 k_max) (k_max the
largest conductivity present: fluid, both phases, boundary), that material's rho c and the volume
max(m / rho0, r0^3), times DISORDER = 1.5 for
disordered neighbourhoods (measured on periodic lattices jittered by up to 0.3 r0: the largest row
sum is 1.29x (cubic spline) and 1.39x (Wendland C2) the lattice value; an isolated pair stays below
it, 0.84x / 0.81x; a review measured 1.48x for Wendland C2 at a wall face, so the margin is thin
there and DISORDER must not be lowered). The old rule dt <= 0.1 rho c h^2 / k = 0.4 rho c r0^2 / k exceeded even the
stability limit of the rest lattice's checkerboard mode, 0.34 rho c r0^2 / k (cubic spline, h = 2
r0): a 1 mK perturbation grew to 1e7 K in 60 steps. The new limit is 0.155 rho c r0^2 / k (cubic
spline), 0.142 (Wendland C2), at h = 2 r0; a two-material scene takes the smallest over its materials; tests/test_dt_limits.py runs perturbed one- and two-material lattices
at it. A run whose temperature leaves the range it started with by more than that range stops with
a SimulationError (``check_bounds``).
"""
import math

from ..neighbors import min_image

import numpy as np
from ..stages import Stage
from dataclasses import dataclass

from ..params import param as _f


def pair_flux(form, ki, kj, Ti, Tj):
    """The conductivity-weighted temperature difference of a pair [W/m/K * K]."""
    if form == 0:
        s = ki + kj
        return 4.0 * ki * kj / s * (Ti - Tj) if s > 0.0 else 0.0
    return -2.0 * (kj * Tj - ki * Ti)


def heat_rate_i(i, x, m, rho, T, k, nb_start, nb_idx, nb_F, xb, Vb, Tb, kb, bnb_start, bnb_idx, bnb_F, h, per,
                form, out, pairq):
    """out[i] = Q_i = sum_j V_j flux_ij K_ij (fluid and boundary pairs), the heat power per volume into
    fluid particle i [W/m^3]; dT_i/dt = Q_i / (rho_i c_i). Each boundary pair's flux_ib K_ib is kept
    in pairq[slot] (slot = its place in i's boundary list) for the boundary side, which then needs
    no second kernel evaluation (``boundary_heat_rate_i``)."""
    xi0 = x[i, 0]
    xi1 = x[i, 1]
    xi2 = x[i, 2]
    h2 = 0.01 * h * h
    Ti = T[i]
    ki = k[i]
    q = 0.0
    for kk in range(nb_start[i], nb_start[i + 1]):
        j = nb_idx[kk]
        Tj = T[j]
        if form == 0 and Tj == Ti:  # the harmonic-mean flux is exactly 0: skip the kernel (same sum)
            continue
        d0 = min_image(xi0 - x[j, 0], per[0])
        d1 = min_image(xi1 - x[j, 1], per[1])
        d2 = min_image(xi2 - x[j, 2], per[2])
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        K = nb_F[kk] * r2 / (r2 + h2)  # F at the lists' positions (neighbors.pair_kernel_i)
        kj = k[j]
        fl = (4.0 * ki * kj / (ki + kj) * (Ti - Tj) if ki + kj > 0.0 else 0.0) if form == 0 else -2.0 * (kj * Tj - ki * Ti)
        q += m[j] / rho[j] * fl * K
    for kk in range(bnb_start[i], bnb_start[i + 1]):
        b = bnb_idx[kk]
        Tj = Tb[b]
        if form == 0 and Tj == Ti:
            pairq[kk] = 0.0
            continue
        d0 = min_image(xi0 - xb[b, 0], per[0])
        d1 = min_image(xi1 - xb[b, 1], per[1])
        d2 = min_image(xi2 - xb[b, 2], per[2])
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        K = bnb_F[kk] * r2 / (r2 + h2)
        kj = kb[b]
        fl = (4.0 * ki * kj / (ki + kj) * (Ti - Tj) if ki + kj > 0.0 else 0.0) if form == 0 else -2.0 * (kj * Tj - ki * Ti)
        pairq[kk] = fl * K
        q += Vb[b] * fl * K
    out[i] = q


def bb_weight_i(b, xb, Vb, bb_start, bb_idx, h, per, F, w):
    """Static pair weights w_k = V_c K_bc [1/m^2] of boundary particle b's boundary neighbours
    (positions never change: computed once, so the per-step sum needs no kernel evaluations)."""
    h2 = 0.01 * h * h
    for kk in range(bb_start[b], bb_start[b + 1]):
        c = bb_idx[kk]
        d0 = min_image(xb[b, 0] - xb[c, 0], per[0])
        d1 = min_image(xb[b, 1] - xb[c, 1], per[1])
        d2 = min_image(xb[b, 2] - xb[c, 2], per[2])
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        w[kk] = Vb[c] * F(math.sqrt(r2), h) * r2 / (r2 + h2)


def boundary_heat_rate_i(b, Tb, kb, bb_start, bb_idx, bb_w, m, rho, bf_start, bf_idx, bf_slot, pairq, form, out):
    """Heat power per unit volume into boundary particle b [W/m^3]: the opposite of the fluid pair
    terms that list it (their flux_fb K_fb, kept by ``heat_rate_i`` in pairq at the fluid's list
    slot bf_slot, times the fluid volume m_f/rho_f), plus its boundary neighbours (static weights
    bb_w of ``bb_weight_i``). Must run after ``heat_rate_i`` in the same step."""
    Ti = Tb[b]
    ki = kb[b]
    q = 0.0
    for kk in range(bf_start[b], bf_start[b + 1]):
        f = bf_idx[kk]
        q -= m[f] / rho[f] * pairq[bf_slot[kk]]
    for kk in range(bb_start[b], bb_start[b + 1]):
        c = bb_idx[kk]
        kj = kb[c]
        Tj = Tb[c]
        fl = (4.0 * ki * kj / (ki + kj) * (Ti - Tj) if ki + kj > 0.0 else 0.0) if form == 0 else -2.0 * (kj * Tj - ki * Ti)
        q += bb_w[kk] * fl
    out[b] = q


def advance_Tb_active_i(t, act, Tb, qb, rho_b, c_b, dt, bb_start, bb_idx, flag):
    """Boundary temperature update [K] of the t-th active boundary particle b = act[t]; when T_b
    changed (bitwise), b and its boundary neighbours are flagged for the next step's active set."""
    b = act[t]
    old = Tb[b]
    new = old + dt * qb[b] / (rho_b * c_b)
    Tb[b] = new
    if new != old:
        flag[b] = 1
        for kk in range(bb_start[b], bb_start[b + 1]):
            flag[bb_idx[kk]] = 1


def advance_T_i(i, T, q, rho, c, dt):
    """T_i += dt Q_i / (rho_i c) [K] (explicit Euler); Q in W/m^3, rho in kg/m^3, c in J/kg/K."""
    T[i] += dt * q[i] / (rho[i] * c)


def advance_Tb_i(b, Tb, qb, rho_b, c_b, dt):
    """Boundary temperature update [K]; rho_b [kg/m^3] and c_b [J/kg/K] of the mountain material.
    Energy bookkeeping: a boundary particle holds rho_b c_b V_b T_b with the same V_b its pair terms
    use, so the total sum m c T + sum rho_b c_b V_b T_b is conserved exactly."""
    Tb[b] += dt * qb[b] / (rho_b * c_b)


FORMS = {"cleary1999": 0, "paper": 1}


def lattice_laplacian_factor(r0, h, F_py, W_py):
    """lambda [-] that makes the pair sum exact for quadratics on the cubic lattice of spacing r0 [m].

    With the 0.01 h^2 regulariser the Brookshaw/Morris sum underestimates the Laplacian by a fixed
    fraction (0.84 % for the cubic spline at h = 2 r0), independent of r0: the heat rate would carry
    a constant relative bias and the method would stop converging once the discretisation error
    falls below it (measured in validation/heat_vs_fipy.py). Scaling every pair term by the same
    lambda keeps the sum antisymmetric (exact energy conservation) and removes the bias:
    lambda = -1 / (sum_j V x_j^2 K_0j) on the prototype lattice, since lap(x^2) = 2, with the
    lattice particle volume V = m / rho0 = 1 / sum_j W_0j (the mass is set so the lattice has rho0).
    """
    import numpy as np
    n = int(np.ceil(h / r0)) + 1
    g = np.arange(-n, n + 1) * r0
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    X, Y, Z = X.ravel(), Y.ravel(), Z.ravel()
    r2 = X ** 2 + Y ** 2 + Z ** 2
    keep = (r2 > 0) & (r2 < h * h)
    K = np.array([F_py(math.sqrt(q), h) * q / (q + 0.01 * h * h) for q in r2[keep]])
    V = 1.0 / sum(W_py(math.sqrt(q), h) for q in r2 if q < h * h)
    return -1.0 / float(np.sum(V * X[keep] ** 2 * K))


#: measured bound on (largest row sum in a disordered neighbourhood) / (rest-lattice row sum), see above
DISORDER = 1.5


def gershgorin_row_sum(r0, h, F_py, W_py, lap_factor):
    """S [1/m^2] with d_i <= min(4 k_i, 2 k_max) S / (rho c)_i on the rest lattice of spacing r0 [m] (see
    the module docstring): S = lambda V sum_j |K_0j|, V = max(1 / sum_j W_0j, r0^3) (fluid and boundary volumes)."""
    n = int(np.ceil(h / r0)) + 1
    g = np.arange(-n, n + 1) * r0
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    r2 = (X ** 2 + Y ** 2 + Z ** 2).ravel()
    V = max(1.0 / sum(W_py(math.sqrt(q), h) for q in r2 if q < h * h), r0 ** 3)
    K = sum(abs(F_py(math.sqrt(q), h)) * q / (q + 0.01 * h * h) for q in r2 if 0 < q < h * h)
    return lap_factor * V * K


def heat_dt_limit(scene, n_boundary=1):
    """Largest stable explicit heat step [s] of a scene: 1 / max_i d_i over the materials i present.

    Per material i (fluid with each conductivity it can take: material, k_solid, k_liquid; boundary),
    the row sum is d_i <= DISORDER * S * min(4 k_i, 2 k_max) / (rho c)_i: the pair conductivity
    4 k_i k_j / (k_i + k_j) is at most 4 k_i (its own side) and at most 2 max(k_i, k_j) (an upper bound:
    the exact maximum over j, 4 k_i k_max / (k_i + k_max), is up to 1.5x smaller). So a poorly
    conducting material next to a good conductor is not given the good conductor's k over its own
    rho c (the old global pairing k_max / (rho c)_min). A bound for the Cleary-Monaghan form; the paper's
    form (eq 5 as printed) is not of the a_ij (T_j - T_i) form and has no such bound; it gets the same
    limit, which holds for it when k is uniform (both forms are then the same). The conductivities are
    the scene's: a state built by hand with other per-particle k is not covered.
    """
    from ..kernels import KERNELS
    W_py, F_py = KERNELS[scene.solver.kernel]
    r0, h = scene.solver.particle_spacing, scene.h
    cond = scene.effects.conduction
    rc_f = scene.material.rest_density * scene.material.heat_capacity
    mats = [(scene.material.conductivity, rc_f)]
    ph = scene.effects.phase
    if ph is not None:
        mats += [(ph.k_solid, rc_f), (ph.k_liquid, rc_f)]
    if n_boundary:
        mats.append((cond.boundary_conductivity, cond.boundary_density * cond.boundary_heat_capacity))
    k_max = max(k for k, _ in mats)
    if k_max <= 0:
        return float("inf")
    S = gershgorin_row_sum(r0, h, F_py, W_py, lattice_laplacian_factor(r0, h, F_py, W_py))
    d = max(DISORDER * S * min(4.0 * k, 2.0 * k_max) / rc for k, rc in mats)
    return 1.0 / d



@dataclass
class ConductionParams:
    form: str = _f("cleary1999", "-", "SPH heat term: Cleary & Monaghan 1999 harmonic mean, or eq 5 as printed",
                   choices=("cleary1999", "paper"))
    boundary_conductivity: float = _f(2.0, "W/m/K", "thermal conductivity of boundary (mountain) particles",
                                      lo=0.0, hi=1e4)
    boundary_density: float = _f(2700.0, "kg/m^3", "density of the boundary material (its heat capacity per "
                                 "volume is boundary_density * boundary_heat_capacity)", lo=0.0, lo_open=True, hi=1e5)
    boundary_heat_capacity: float = _f(1000.0, "J/kg/K", "specific heat capacity of the boundary material",
                                       lo=0.0, lo_open=True, hi=1e6)
    active_set: bool = _f(True, "-", "update only boundary particles near fluid or near a temperature change "
                          "(false: all of them every step; see physics/conduction_cleary1999.py)")


class Conduction:
    """Effect ``[effects.conduction]``: heat transfer between fluid and boundary particles.

    Parameters (scene): ``form`` ("cleary1999" | "paper"), the fluid's ``material.conductivity``
    [W/m/K] and ``material.heat_capacity`` [J/kg/K], and for boundary particles
    ``effects.conduction.boundary_conductivity`` [W/m/K], ``boundary_density`` [kg/m^3],
    ``boundary_heat_capacity`` [J/kg/K]; initial temperatures from each fluid block's and boundary's
    ``temperature`` [K]. Stage "heat" (Algorithm 2). Fields: T [K], k [W/m/K].
    """
    Params = ConductionParams

    key = "conduction"
    stage = "heat"
    fields = {"T": (1, "float64", "K", "temperature"), "k": (1, "float64", "W m-1 K-1", "thermal conductivity")}
    writes = ("T",)  # what transfer_heat changes and a later step reads (undone when the solver redoes a step)
    bnd_writes = ("T", "heat_flag")
    scratch = {"q": (1, "float64", "W m-3", "heat power per volume")}
    diag_units = {"n_heat_boundary": ("1", "boundary particles in the heat stage's active set this step")}

    def __init__(self, scene, params):
        self.model = params.form
        self.form = FORMS[params.form]
        self.c = scene.material.heat_capacity
        self.k_fluid = scene.material.conductivity
        self.kb = params.boundary_conductivity
        self.rho_b = params.boundary_density
        self.c_b = params.boundary_heat_capacity
        self.rho0 = scene.material.rest_density
        self.active_set = params.active_set
        self._pairq = None  # per fluid-boundary pair flux * kernel term, shared by both sides
        self._dt_lim = None
        self._T_range = None  # (lowest, highest) temperature of the scene's sources [K], set at the first step
        self.diag_names = ("n_heat_boundary",) if self.active_set else ()
        from ..kernels import KERNELS
        W_py, F_py = KERNELS[scene.solver.kernel]
        self.lap_factor = lattice_laplacian_factor(scene.solver.particle_spacing, scene.h, F_py, W_py)

    needs_bf = True  # the boundary side of the heat term walks the boundary-fluid lists

    @staticmethod
    def initial_fields(scene, params, fluid, boundary, src):
        """T [K] and k [W/m/K] of the initial state, in place in the ``fluid`` and ``boundary`` dicts:
        each fluid block's and boundary's ``temperature``, the ``crater_temperature`` inside
        ``crater_radius`` of a generated volcano (its hot conduit); k from ``material.conductivity``
        and ``boundary_conductivity``. ``src``: each particle's fluid block / boundary (indices)."""
        T_block = np.array([float(b.temperature) for b in scene.fluid] + [0.0])
        fluid["T"] = T_block[src["fluid_block"]]
        fluid["k"] = np.full(len(fluid["x"]), scene.material.conductivity)
        xb, ib = boundary["x"], src["boundary"]
        Tb = np.array([float(b.temperature) for b in scene.boundary] + [0.0])[ib]
        for j, b in enumerate(scene.boundary):
            if b.type == "terrain" and not b.file and b.crater_temperature > 0:  # the hot conduit
                from ..terrain import volcano_centre
                cx, cy = volcano_centre(b.size, b.cell_size)
                Tb[(ib == j) & (np.hypot(xb[:, 0] - b.origin[0] - cx, xb[:, 1] - b.origin[1] - cy)
                                < b.crater_radius)] = b.crater_temperature
        boundary["T"] = Tb
        boundary["k"] = np.full(len(xb), params.boundary_conductivity)

    def setup_boundary(self, ctx, src, order, bb):
        """Conduction's boundary arrays, built once into ``ctx.bnd``: T [K], k [W/m/K], the heat volume
        Vb [m^3], the heat power q [W/m^3], the active set's flags (from a checkpoint, else all set) and
        the static boundary-boundary heat weights (``self.bb_heat``). ``src``: the boundary of the
        initial state or checkpoint, ``order``: the solver's static boundary order, ``bb``: the
        boundary-boundary lists (start, idx). Returns the host copies of T and k (output, checkpoints).

        Heat volume of a boundary particle: its sampling cell r0^3, not the Akinci volume. V_b =
        1/sum W_bk is right for the density sum but too large (x1.2-1.6) wherever the boundary has a
        face (solid-fluid interface), which biased the interface flux and the wall's heat capacity
        (measured in validation/heat_vs_fipy.py, two_media)."""
        from ..scene import SceneError
        b, nbd = ctx.backend, ctx.n_boundary
        missing = [k for k in ("T", "k") if k not in src]
        if missing:
            raise SceneError(f"effects.conduction: the start state has no boundary {' or '.join(missing)} "
                             f"(a checkpoint of a scene without [effects.conduction]?)")
        T = np.asarray(src["T"], np.float64)[order]
        k = np.asarray(src["k"], np.float64)[order]
        bnd = ctx.bnd
        bnd.update(T=b.asarray(T), k=b.asarray(k), Vb=b.asarray(np.full(nbd, ctx.r0 ** 3)), q=b.zeros(nbd, np.float64))
        flag = np.asarray(src["heat_flag"], np.uint8)[order] if "heat_flag" in src else np.ones(nbd, np.uint8)
        bnd.update(heat_flag=b.asarray(flag), heat_act=b.zeros(nbd, np.int64), heat_cnt=b.zeros(1, np.int64))
        start, idx = bb
        w = b.zeros(max(int(b.to_host(start)[-1]), 1), np.float64)
        b.bb_weights(bnd["x"], bnd["Vb"], start, idx, ctx.h, w)
        self.bb_heat = (start, idx, w)
        return {"T": T, "k": k}

    def start_value(self, name, vent):
        """T [K] and k [W/m/K] of lava a vent emits: the vent's temperature, the material's conductivity."""
        return vent.temperature if name == "T" else self.k_fluid

    def checkpoint(self, ctx, st):
        """The boundary temperatures and the active set's flags go into checkpoints (st: ParticleState)."""
        if ctx.n_boundary and "T" in ctx.bnd:
            st.boundary["T"] = ctx.backend.to_host(ctx.bnd["T"])
            st.boundary["heat_flag"] = ctx.backend.to_host(ctx.bnd["heat_flag"])

    def diagnostics(self, ctx):
        if not (self.active_set and ctx.n_boundary):
            return {"n_heat_boundary": 0} if self.active_set else {}
        return {"n_heat_boundary": int(ctx.backend.to_host(ctx.bnd["heat_cnt"])[0])}

    def dt_limit(self, ctx):
        """The Gershgorin bound of the explicit heat operator [s] (module docstring, ``heat_dt_limit``)."""
        if self._dt_lim is None or self._dt_lim[0] != bool(ctx.n_boundary):
            self._dt_lim = (bool(ctx.n_boundary), heat_dt_limit(ctx.scene, ctx.n_boundary))
        return self._dt_lim[1]

    def _bounds(self, ctx):
        """(lowest, highest) temperature [K] any source of the scene holds: the initial fluid and
        boundary temperatures, the vents' and the air's."""
        b = ctx.backend
        vals = [float(e.temperature) for e in ctx.scene.emitter]
        if ctx.scene.effects.cooling is not None:
            vals.append(float(ctx.scene.effects.cooling.T_air))
        for a in ([ctx.f["T"]] if ctx.n_fluid else []) + ([ctx.bnd["T"]] if "T" in ctx.bnd else []):
            h = b.to_host(a)
            vals += [float(h.min()), float(h.max())]
        return (min(vals), max(vals)) if vals else (0.0, 0.0)

    def check_bounds(self, ctx):
        """SimulationError when a temperature is non-finite or outside the scene's range widened by that
        range (+ 1 K) on each side, or below 0 K: an explicit-update blow-up, since the maximum principle keeps a stable
        Cleary-Monaghan step inside the range. Eq 5 as printed has no maximum principle (its spurious
        flux at uniform T moves temperatures out of the range without any instability), so for it the
        margin is at least half the largest |T| of the range: only a blow-up is caught."""
        if self._T_range is None:
            return
        lo, hi = self._T_range
        margin = hi - lo + 1.0
        if self.model == "paper":
            margin = max(margin, 0.5 * max(abs(lo), abs(hi)))
        lim_lo, lim_hi = max(lo - margin, 0.0), hi + margin  # and never below 0 K
        b = ctx.backend
        for name, a in (("fluid", ctx.f["T"] if ctx.n_fluid else None),
                        ("boundary", ctx.bnd.get("T") if ctx.n_boundary else None)):
            if a is None:
                continue
            mn, mx = b.min_max(a)
            if not (lim_lo <= mn and mx <= lim_hi):  # also catches NaN
                from ..solver import SimulationError
                raise SimulationError(f"{name} temperature left its range [{lo:.6g}, {hi:.6g}] K (min {mn:.6g} K, "
                                      f"max {mx:.6g} K) at t = {ctx.t:.6g} s (step {ctx.step_count}): "
                                      "the explicit heat update is unstable")

    def transfer_heat(self, ctx):
        b, f, s = ctx.backend, ctx.f, ctx.s
        if self._T_range is None:
            self._T_range = self._bounds(ctx)
        dt = ctx.dt_next * self.lap_factor  # the calibration scales every pair term alike
        nslots = ctx.nb[3].shape[0]
        if self._pairq is None or self._pairq.shape[0] < nslots:  # grows with the boundary lists
            self._pairq = b.zeros(max(nslots, 1), np.float64)
        b.heat_rate(f["x"], f["m"], s["rho"], f["T"], f["k"], ctx.nb, ctx.bnd, ctx.h, self.form, s["q"],
                    self._pairq)
        if ctx.n_boundary:
            bnd = ctx.bnd
            if self.active_set:
                b.heat_active(bnd["heat_flag"], ctx.bf, bnd["heat_act"], bnd["heat_cnt"])
                b.boundary_heat_rate_active(bnd, self.bb_heat, f["m"], s["rho"], ctx.bf, self._pairq, self.form,
                                            bnd["q"], bnd["heat_act"], bnd["heat_cnt"])
                b.advance_Tb_active(bnd["T"], bnd["q"], self.rho_b, self.c_b, dt, bnd["heat_act"], bnd["heat_cnt"],
                                    self.bb_heat, bnd["heat_flag"])
            else:
                b.boundary_heat_rate(bnd, self.bb_heat, f["m"], s["rho"], ctx.bf, self._pairq, self.form, bnd["q"])
                b.advance_Tb(bnd["T"], bnd["q"], self.rho_b, self.c_b, dt)
        b.advance_T(f["T"], s["q"], s["rho"], self.c, dt)
        self.check_bounds(ctx)


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(heat_rate_i, over="x"), Stage(boundary_heat_rate_i, over="Tb"),
          Stage(boundary_heat_rate_i, name="boundary_heat_rate_active", over="act", count="cnt", index="act"),
          Stage(advance_Tb_active_i, over="act", count="cnt"), Stage(bb_weight_i, name="bb_weights", over="xb"),
          Stage(advance_T_i, over="T"), Stage(advance_Tb_i, over="Tb"))

#: the effects of this module (volcano_sph/effects.py discovers them)
EFFECTS = (Conduction,)
