"""SPH heat transfer (eq 4-5) against references nobody here wrote: FiPy and the heat kernel.

Three problems, each at three particle spacings (error and wall time side by side):
  slab       3D block of static particles, a hot slab across x (1400 K in 300 K), one material;
             reference: FiPy 1D finite volumes of rho c dT/dt = d/dx (k dT/dx), zero-flux ends.
  two_media  lava (fluid particles, k = 0.25 W/m/K) against rock (boundary particles carrying
             temperature, k = 2.5 W/m/K: ratio 10) with different rho c, hot lava on cold rock;
             reference: FiPy with the two materials (harmonic-mean face conductivity).
  pulse      3D Gaussian temperature pulse; reference: the exact heat-kernel solution
             T = T0 + A (s0^2 / (s0^2 + 2 a t))^(3/2) exp(-r^2 / (2 (s0^2 + 2 a t))).
The particles do not move (zero gravity, no pressure): the case measures the heat operator itself,
so the wall time is the heat stage's (explicit Euler, dt = a quarter of the solver's stable step,
about 0.04 rho c r0^2 / k, so that the O(dt) time error stays below the spatial error being measured).
slab and two_media are 1D problems: the block is periodic in y and z (period WP = 0.06 m, >= 3 h),
so there are no side faces and every particle samples the profile; compared are the particles
within r0 of the block's mid-line. pulse compares all particles within 2 sigma(t). Error: RMS and max
of T_sph - T_ref over the compared particles, divided by the initial temperature contrast [-].
Observed order: least-squares slope of log RMS against log r0.
Both SPH forms (Cleary & Monaghan 1999 and eq 5 as printed) run on two_media.
Criterion (default form, every problem): the RMS error falls with each refinement, the observed
order is >= 1, and the RMS error at r0 = 5 mm (a spacing of both modes) is within BOUND_5MM, set
about 10-30 % above what the code achieves (quick mode, 2026-12-16: slab 0.092 %, two_media 0.179 %,
pulse 0.216 %), so that a plausible bug fails it: without the lattice calibration of the Laplacian
(lap_factor = 1, a 0.84 % bias of every pair term) the same runs give 0.152 %, 0.253 % and 0.270 %.
"""
import math
import time

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver, initial_state

CASE = "heat_vs_fipy"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)
L = 0.2  # m, slab length along x
W = 0.1  # m, block width in y and z (pulse)
#: RMS error / contrast allowed at r0 = 5 mm, per problem of the default form (module docstring)
BOUND_5MM = {"slab": 0.0012, "two_media": 0.0022, "pulse": 0.0024}
WP = 0.06  # m, period in y and z of the 1D problems (slab, two_media): >= 3 h at the coarsest r0
T_HOT, T_COLD = 1400.0, 300.0  # K
LAVA = dict(rho=2600.0, c=1200.0, k=0.25)  # kg/m^3, J/kg/K, W/m/K
ROCK = dict(rho=2700.0, c=1000.0, k=2.5)


def _scene(r0, lower, upper, mat, form="cleary1999", rock=None, periodic=False):
    """periodic: y and z wrap with period WP (a 1D problem exactly: no side faces, a third of the
    particles of the W block); else an open box around the block."""
    rock = rock or ROCK
    if periodic:
        dom = f"lower = [-0.05, 0.0, 0.0]\nupper = [{L + 0.05}, {WP}, {WP}]\nperiodic = [false, true, true]"
    else:
        dom = f"lower = [-0.05, -0.05, -0.05]\nupper = [{L + 0.05}, {W + 0.05}, {W + 0.05}]"
    return sc.loads(f"""
[domain]
{dom}
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = {r0}
[material]
rest_density = {mat['rho']}
heat_capacity = {mat['c']}
conductivity = {mat['k']}
[effects.conduction]
form = "{form}"
boundary_conductivity = {rock['k']}
boundary_density = {rock['rho']}
boundary_heat_capacity = {rock['c']}
[[fluid]]
lower = {list(lower)}
upper = {list(upper)}
""")


def _lattice(lo, hi, r0):
    from volcano_sph.sampling import lattice_block
    return lattice_block(lo, hi, r0)


def _run_heat(scene, state, t_end, T0_fluid, T0_bnd=None):
    """Runs only the heat stage on static particles; returns (x, T, x_b, T_b, wall seconds)."""
    s = Solver(scene, state=state)
    b, f = s.backend, s.f
    s._neighbour_search()
    b.density(f["x"], f["m"], s.nb, s.bnd, s.h, s.s["rho"])
    f["T"][:] = b.asarray(T0_fluid(b.to_host(f["x"])))
    if T0_bnd is not None:
        s.bnd["T"][:] = b.asarray(T0_bnd(s.bnd_host["x"]))
    eff = next(e for e in s.effects if e.key == "conduction")
    lim = eff.dt_limit(s.ctx) * 0.25  # ~0.04 rho c r0^2 / k (as before the Gershgorin limit): time error well below the spatial one
    n = max(1, math.ceil(t_end / lim))
    s.dt_next = 0.0
    eff.transfer_heat(s.ctx)  # JIT warm-up outside the timer (dt = 0: no change)
    s.dt_next = t_end / n
    b.sync()
    t0 = time.perf_counter()
    for _ in range(n):
        eff.transfer_heat(s.ctx)
    b.sync()
    wall = time.perf_counter() - t0
    xb = s.bnd_host["x"] if T0_bnd is not None else np.zeros((0, 3))
    Tb = b.to_host(s.bnd["T"]) if T0_bnd is not None else np.zeros(0)
    return b.to_host(f["x"]), b.to_host(f["T"]), xb, Tb, wall, n


_FIPY = {}  # the reference does not depend on the particle spacing: one solve per problem and mode


def _fipy_1d(key, k, rhoc, T_init, t_end, nx=1000, nt=800):
    """FiPy solution on [0, L] with zero-flux ends; k, rhoc, T_init: functions of x (cell centres);
    cached under (key, t_end, nx, nt)."""
    ck = (key, t_end, nx, nt)
    if ck not in _FIPY:
        _FIPY[ck] = _fipy_solve(k, rhoc, T_init, t_end, nx, nt)
    return _FIPY[ck]


def _fipy_solve(k, rhoc, T_init, t_end, nx, nt):
    import fipy as fp
    mesh = fp.Grid1D(nx=nx, dx=L / nx)
    xc = mesh.cellCenters[0].value
    T = fp.CellVariable(mesh=mesh, value=T_init(xc))
    kc = fp.CellVariable(mesh=mesh, value=k(xc))
    rc = fp.CellVariable(mesh=mesh, value=rhoc(xc))
    eq = fp.TransientTerm(coeff=rc) == fp.DiffusionTerm(coeff=kc.harmonicFaceValue)
    for _ in range(nt):
        eq.solve(var=T, dt=t_end / nt)
    return xc, np.array(T.value)


def _hot_slab(x):
    """Initial slab profile [K]: hot between x = 0.08 and 0.12 m with tanh edges of 5 mm (smooth, so
    particle and finite-volume initial states are the same function, not two samplings of a step)."""
    d = 0.005
    return T_COLD + (T_HOT - T_COLD) * 0.5 * (np.tanh((x - 0.08) / d) - np.tanh((x - 0.12) / d))


def _column(x, r0):
    """Particles within r0 of the mid-line of the periodic block (in y and z every particle sees the
    same lattice, so this is a sample of the 1D profile at every x)."""
    return (np.abs(x[:, 1] - WP / 2) < r0) & (np.abs(x[:, 2] - WP / 2) < r0)


def _slab(r0, t_end, quick):
    mat = LAVA | {"k": 2.5}  # one material
    scene = _scene(r0, (0, 0, 0), (L, WP, WP), mat, periodic=True)
    x, T, _, _, wall, n = _run_heat(scene, None, t_end, lambda x: _hot_slab(x[:, 0]))
    xc, Tf = _fipy_1d("slab", lambda c: np.full_like(c, mat["k"]), lambda c: np.full_like(c, mat["rho"] * mat["c"]),
                      _hot_slab, t_end, nt=1000 if quick else 3000)
    sel = _column(x, r0)
    err = T[sel] - np.interp(x[sel, 0], xc, Tf)
    return err, wall, n, len(T)


def _two_media(r0, t_end, quick, form="cleary1999"):
    scene = _scene(r0, (0, 0, 0), (L / 2, WP, WP), LAVA, form, periodic=True)
    st = initial_state(scene)
    xr_ = _lattice((L / 2, 0, 0), (L, WP, WP), r0)  # rock: a boundary block continuing the lattice
    st.boundary = {"x": xr_, "n": np.tile([-1.0, 0, 0], (len(xr_), 1)), "gamma": np.ones(len(xr_)),
                   "T": np.full(len(xr_), T_COLD), "k": np.full(len(xr_), ROCK["k"])}
    x, T, xb, Tb, wall, n = _run_heat(scene, st, t_end, lambda x: np.full(len(x), T_HOT),
                                      lambda x: np.full(len(x), T_COLD))
    lava = lambda c: c < L / 2  # noqa: E731
    xc, Tf = _fipy_1d("two_media", lambda c: np.where(lava(c), LAVA["k"], ROCK["k"]),
                      lambda c: np.where(lava(c), LAVA["rho"] * LAVA["c"], ROCK["rho"] * ROCK["c"]),
                      lambda c: np.where(lava(c), T_HOT, T_COLD), t_end, nt=1000 if quick else 3000)
    xa = np.concatenate([x, xb])
    Ta = np.concatenate([T, Tb])
    sel = _column(xa, r0)
    err = Ta[sel] - np.interp(xa[sel, 0], xc, Tf)
    return err, wall, n, len(Ta)


def _pulse(r0, t_end, quick):
    mat = LAVA | {"k": 2.5}
    a = mat["k"] / (mat["rho"] * mat["c"])  # m^2/s
    s0 = 0.01  # m
    c = np.array([W / 2] * 3)  # pulse at the block centre; faces 3.5 sigma(t_end) away
    scene = _scene(r0, (0, 0, 0), (W, W, W), mat)
    T0 = lambda x: T_COLD + (T_HOT - T_COLD) * np.exp(-np.sum((x - c) ** 2, axis=1) / (2 * s0 ** 2))  # noqa: E731
    x, T, _, _, wall, n = _run_heat(scene, None, t_end, T0)
    s2 = s0 ** 2 + 2 * a * t_end
    r2 = np.sum((x - c) ** 2, axis=1)
    ref = T_COLD + (T_HOT - T_COLD) * (s0 ** 2 / s2) ** 1.5 * np.exp(-r2 / (2 * s2))
    sel = r2 < 4 * s2  # within 2 sigma(t): the faces' influence (~1e-4) stays out
    return T[sel] - ref[sel], wall, n, len(T)


def _spacings(quick):
    # all divide L, W and WP; both modes hold 5 mm (the criterion's bound). Full stops at 0.1/30 m:
    # 0.0025 m took 16 min (46k particles x 15k steps in two_media, twice) of the 45 min budget
    return [0.01, 0.1 / 15, 0.005] if quick else [0.01, 0.005, 0.1 / 30]


PROBLEMS = ["slab", "two_media", "two_media_eq5", "pulse"]


def levels(quick=False):
    """The case's independent runs, one per (problem, spacing): the tasks of ``validate --scheduler``
    (validation/runner.py); ``run`` runs them in this order and assembles them."""
    return [{"name": f"{p} r0={r0:.4g} m", "problem": p, "r0": r0} for p in PROBLEMS for r0 in _spacings(quick)]


def run_level(level, quick=False, backend="cpu"):
    """One problem at one spacing: normalised RMS and max error [-], heat-stage wall time [s], steps, particles."""
    a_slab = 2.5 / (LAVA["rho"] * LAVA["c"])
    t_slab = (0.01 ** 2) / a_slab  # diffusion length 1 cm: smooth, far from the free faces
    problems = {
        "slab": lambda r0: _slab(r0, t_slab, quick),
        "two_media": lambda r0: _two_media(r0, 4000.0, quick),
        "two_media_eq5": lambda r0: _two_media(r0, 4000.0, quick, form="paper"),
        "pulse": lambda r0: _pulse(r0, 0.5 * t_slab, quick),
    }
    err, w, n, N = problems[level["problem"]](level["r0"])
    return dict(rms=float(np.sqrt(np.mean(err ** 2)) / (T_HOT - T_COLD)),
                max=float(np.max(np.abs(err)) / (T_HOT - T_COLD)), wall=float(w), steps=int(n), particles=int(N))


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    spacings = _spacings(quick)
    names = list(PROBLEMS)
    shape = (len(names), len(spacings))
    rms, mx, wall, steps, npart = (np.array([r[k] for r in results], float).reshape(shape)
                                   for k in ("rms", "max", "wall", "steps", "particles"))
    order = np.array([np.polyfit(np.log(spacings), np.log(rms[i]), 1)[0] for i in range(len(names))])
    default = [i for i, nm in enumerate(names) if not nm.endswith("_eq5")]
    j5 = int(np.argmin(np.abs(np.asarray(spacings) - 0.005)))
    ok = {nm: bool(np.all(np.diff(rms[i]) < 0) and order[i] >= 1.0 and rms[i, j5] <= BOUND_5MM.get(nm, np.inf))
          for i, nm in enumerate(names)}
    passed = int(all(ok[names[i]] for i in default))
    dims = ("problem", "r0")
    ds = xr.Dataset(
        {"rms_error": (dims, rms, {"units": "1", "long_name": "RMS(T_sph - T_ref) / (T_hot - T_cold)"}),
         "max_error": (dims, mx, {"units": "1", "long_name": "max|T_sph - T_ref| / (T_hot - T_cold)"}),
         "wall_time": (dims, wall, {"units": "s", "long_name": "wall time of the heat stage (all steps)"}),
         "steps": (dims, steps, {"units": "1", "long_name": "explicit heat steps"}),
         "particles": (dims, npart, {"units": "1", "long_name": "particles (fluid + boundary)"}),
         "observed_order": ("problem", order, {"units": "1", "long_name": "slope of log RMS vs log r0"}),
         "problem_passed": ("problem", [int(ok[n]) for n in names], {"units": "1"})},
        coords={"problem": names, "r0": ("r0", spacings, {"units": "m", "long_name": "particle spacing"})},
        attrs={"case": CASE, "reference": "FiPy 4 finite volumes (1D, 1000 cells, implicit Euler, 1000 (quick) or "
                                          "3000 steps) for slab and "
                                          "two_media; exact heat kernel for pulse",
               "criterion": "default form, every problem: RMS error falls with each refinement, observed order "
                            ">= 1, RMS error at r0 = 5 mm <= " + ", ".join(f"{100 * v:.2f} % ({k})"
                                                                         for k, v in BOUND_5MM.items())
                            + " of the temperature contrast",
               "passed": passed, "backend": backend, "quick": int(quick),
               "T_hot_K": T_HOT, "T_cold_K": T_COLD})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for p in ds.problem.values:
        d = ds.sel(problem=p)
        ax[0].loglog(ds.r0, d.rms_error, "o-", label=f"{p} (order {float(d.observed_order):.2f})")
        ax[1].loglog(d.wall_time, d.rms_error, "o-", label=p)
    ax[0].plot([0.005] * len(BOUND_5MM), list(BOUND_5MM.values()), "k_", ms=14, label="criterion at 5 mm")
    ax[0].set_xlabel("particle spacing r0 [m]"); ax[0].legend(fontsize=7)
    ax[1].set_xlabel("wall time of the heat stage [s]"); ax[1].legend(fontsize=7, loc="lower left")
    for a in ax:
        a.set_ylabel("RMS error / contrast [-]")
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    names = [str(p) for p in ds.problem.values]
    d = ds.sel(problem=[p for p in names if not p.endswith("_eq5")])
    o, f = d.observed_order.values, d.rms_error.isel(r0=-1).values
    s = (f"observed order {o.min():.2f}-{o.max():.2f}, finest RMS error {100 * f.min():.2f}-{100 * f.max():.2f} % "
         f"of the contrast")
    if "two_media_eq5" in names:
        s += (f"; eq 5 as printed is {100 * float(ds.rms_error.sel(problem='two_media_eq5').min()):.0f} % off "
              f"across the k jump")
    return s
