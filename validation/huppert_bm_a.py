"""BM-A of the lava-flow benchmark series (Dietterich et al. 2017): axisymmetric constant-flux spreading
of a viscous current on a horizontal plane from a vent in the plane, against Huppert's similarity
solution (Huppert 1982, JFM 121, 43-58). The whole solver: eruption vent, PCISPH pressure, implicit
viscosity, no-slip ground, at Re << 1.

Reference: a current fed at a constant volume rate Q [m^3/s] at r = 0, zero stress at its free
surface, no slip on the floor, spreads as

    r_N(t) = 0.715 (g Q^3 / (3 nu))^(1/8) t^(1/2)          (eta_N = 0.715, ../shared/LAVA_BENCHMARKS.md)

with a thickness that is steady in the similarity variable: h(r, t) = l psi(r / r_N(t)),
l = (3 nu Q / g)^(1/4). ``similarity_profile`` solves (xi psi^3 psi')' + xi^2 psi' / 2 = 0 (xi = r / sqrt
((g Q^3 / 3 nu)^(1/4) t)) by shooting from the front, psi^3 ~ (3/2) eta_N (eta_N - xi), with the
volume condition int_0^eta_N xi psi dxi = 1 / (2 pi); it returns eta_N = 0.7150 (the table's value,
re-derived here; tests/test_validation.py checks it) and psi (psi(0.5 eta_N) = 0.773).

Set-up (SI): BM-A's fluid, rho = 964 kg/m^3, nu = 3.56e-3 m^2/s (Garel et al. 2012, as in
LAVA_BENCHMARKS.md), g = 9.81 m/s^2. Scaled: BM-A's Q = 2.2e-8 m^3/s gives l = 2.2 mm and a time
scale tau = l^3 / Q = 0.49 s, so its 380 s are 775 tau and 1.7e5 particles at l / 6, with ~1e6 steps
(the step is set by the pressure solve, ~sqrt(r0 / g), while tau sqrt(g / l) = 3 / Re_g): out of
reach on 2 cores at three resolutions. What was changed, and what it costs:
- the flux: Q = g l^4 / (3 nu) with Re_Q = Q / (l nu) = 1 (BM-A: 0.003), Q = 5.6e-5 m^3/s (2540x),
  l = 15.7 mm, tau = 69 ms. In the current Re = mean radial speed x thickness / nu (at 0.4-0.6 r_N)
  stays below ~0.08 (reported per run and time); at the vent, Re = jet speed x radius / nu = 0.6:
  the source region is not creeping, the current is;
- the duration: 80 tau (quick: 60 tau) instead of 775 tau, so the current is thicker relative to
  its radius: the mean-thickness aspect ratio V / (pi r^3) is 0.14 at the window start (50 tau) and
  0.11 at the end, against ~0.03 at the end of BM-A (lubrication corrections O(aspect^2): ~2 %).
The similarity law does not depend on Q in its own variables while Re << 1 and the current is thin.
Vent: a disc of radius l / 2 in the floor (``[[emitter]]`` at z = r0 / 2, pointing up), its speed set
so that the lattice disc delivers exactly Q (volcano_sph/emitter.py: rate = disc particles x r0^2 x
speed); the current covers the vent, so the vent runs submerged (it lifts the column above it; see
emitter.py). The delivered volume (fluid particles x r0^3) is measured against Q t at every sample.
Domain: 24 l square (the floor too; 16 l before particle shifting, below: at l/6 with shifting,
three particles thrown at ~1 m/s, twenty times the flow's speed, when the start-up column collapsed
at ~14 tau flew past the floor's 8 l edge and lay clamped at the domain's corner, counted in
particles_clamped every step; the report before, without shifting, had no clamped particle, and
whether the collapse throws particles that far without shifting was not measured) and 12 l high
(the start-up column over the vent, the vent lifting the particles
above it while it is submerged, rises to 6.2 l at ~10 tau at l/4 and to 8.4 l at dt / 2: its height
depends on the time step, an artefact of the vent model that the window must have forgotten; the
report's particles_clamped, 0 asked, shows that nothing reached the domain's box: a 4 l top held the
column's tip there), a 2-layer no-slip boundary plane; viscosity as validation/huppert_bm1.py
(seeton2006 with y = 0: one nu at every T; implicit, incremental pressure coupling). Time step:
dt_max = 0.08 sqrt(r0 / g) at every resolution (the pressure solve's limit, as in BM1, where 8 ms is
0.07-0.09 sqrt(r0 / g); the force criterion 0.25 sqrt(h / g) is ~4.4x larger); heat conduction runs
with zero conductivity.

The front. The start is a dome over the vent (aspect ~1, not a thin current), and its collapse
throws single particles ahead on the no-slip floor, where a one-particle film hardly moves (the
mobility is h^3): a sparse film (annulus coverage 2-10 % of one layer) lies up to 50 % beyond the
current at 30 tau (measured at l/6) and is overtaken by ~80 tau, while the current itself, short of
the volume in the film, lags the law (0.74 r_ref at 10 tau, 0.95 at 24 tau, 0.99 at 40 tau at l/4).
The outermost particle therefore measures that film, not the current, and the window starts at
50 tau (r_N = 5.1 l), after this start-up and where the aspect ratio is below 0.15 (the bound of
BM1). The front compared is the radius r_h where the current's thickness h(r) (volume of the
particles in an annulus of width r0 / the annulus area) falls to H_STAR l = 0.3 l, interpolated
between annuli; its reference is r_h,ref = xi* r_N(t) with psi(xi*) = 0.3 (xi* = 0.965, from the
similarity profile: the same threshold on the exact solution). 0.3 l is 1.2-1.8 r0 at these
resolutions, so the threshold sits in the front's last one or two particle layers (a particle-scale
choice; tests/test_validation.py measures it on a lattice filled to the exact profile: within 1.5 %).
The outermost-particle front (mean over 24 sectors of the largest radius, + r0 / 2) against r_N and
the volume fraction beyond r_N(t) are reported beside it.

Measured per resolution r0 = l/4, l/5, l/6 (quick: l/4 to 60 tau), every 2 tau: r_h, its NRMSE over
the window t >= 50 tau (RMSE / (max - min of the reference in the window), the normalisation of
LAVA_BENCHMARKS.md), relative RMS error, exponent of a log-log fit (0.5), the thickness at r = 0.5
r_N(t) against l psi(0.5) (steadiness: its relative RMS deviation and its log-log slope, 0 expected),
the delivered volume against Q t, the flow regime (Re and aspect ratio as above), particles across
the central and the mid-radius thickness, steps, wall time. dt convergence: l/4 again at dt / 2.
On NRMSE: over the window the reference spans only 21 % of its final value (sqrt(80) - sqrt(50)), so
NRMSE is ~4.7x the relative RMS error (10 % NRMSE = ~2 % relative error); Dietterich et al. scored
over whole experiments, whose range starts near 0. ``nrmse_full_range`` (RMSE over the window / the
reference at the end) is that reading; the criterion uses the stricter window range.
Particles across: LAVA_BENCHMARKS.md asks for >= 6 across the thickness. The central thickness
(~1.5-1.8 l) has 6-11 particles, the mid-radius one (0.77 l) only 3.1 / 3.9 / 4.6 at l/4 / l/5 / l/6;
l/8 would give 6 there at ~2.4x the cost of l/6 (beyond this case's share of the 40 min budget).
The criterion asks >= 6 across the central thickness at the finest (as BM1); both numbers are in the
report and the README row.
Criterion (full): at the finest resolution NRMSE < 10 % (Dietterich's good fit), the exponent within
0.03 of 0.5 and >= 6 particles across the central thickness; the front changes by < 1 % (RMS over
the window) at dt / 2; the thickness at 0.5 r_N within 10 % of l psi(0.5) (RMS over the window) and
its log-log slope within 0.1 of 0; the delivered volume within 1 % of Q t (or 1 + OWED_MAX = 3
layers of the vent disc: the volume grows by layers and a blocked vent owes up to that many) at
every sample of the window; every run: aspect ratio < 0.15, aspect x Re < 0.05 (thin-film
inertia) and no particle clamped to the domain's box. Quick (CI: one run, l/4, 50-60 tau, no dt / 2): relative RMS error < 3 %, exponent 0.5 +- 0.1
(a short window), volume, the same regime. The README row sets NRMSE next to Dietterich's 10 %
threshold and the best code's 3.69 % (OpenFOAM, isoviscous spreading mean).

The vent's inflow zone moves at jet speed inside the pressure solve (volcano_sph/emitter.py,
InflowPiston) since the revision after 9668795; numbers quoted here from before it (they are all from
before it unless marked) came from a vent whose zone the step's viscosity and pressure slowed by an
amount set by dt; the report and its README row hold the current ones.
Particle shifting (``[effects.shifting]`` with its defaults, physics/shifting_lind2012.py) is on, with
the one setting BM1 chose (validation/huppert_bm1.py) for every lava benchmark. Numbers quoted in
this docstring were measured without it (revision 28a7768 and before) unless marked; the report and
its README row hold the current ones.
"""
import math
import time
from functools import lru_cache

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.emitter import OWED_MAX, disc_template
from volcano_sph.solver import Solver

CASE = "huppert_bm_a"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)

RHO = 964.0  # kg/m^3 (BM-A fluid)
NU = 3.56e-3  # m^2/s (BM-A fluid)
G = 9.81  # m/s^2
RE_Q = 1.0  # Q / (l nu): sets the scaled flux
ELL = (3.0 * NU ** 2 * RE_Q / G) ** (1.0 / 3.0)  # m, l = (3 nu Q / g)^(1/4)
Q = G * ELL ** 4 / (3.0 * NU)  # m^3/s
TAU = ELL ** 3 / Q  # s
Q_BM_A = 2.2e-8  # m^3/s, the experiment's flux (for the record)
VENT_RADIUS = 0.5 * ELL  # m
T_END = 80.0 * TAU  # s (quick: 60 tau)
T_WINDOW = 50.0 * TAU  # s, start of the comparison window
EVERY = 2.0 * TAU  # s between samples
DT_FACTOR = 0.08  # dt_max = DT_FACTOR sqrt(r0 / g)
HALF = 12.0 * ELL  # m, half-width of the domain and the floor (the front stays below 6.5 l; module docstring)
TOP = 12.0 * ELL  # m, the domain's top: the start-up column over the vent rises to 6.2 l (dt) and 8.4 l (dt/2) at ~10 tau (l/4)
H_STAR = 0.3  # thickness threshold of the compared front, in units of l
SECTORS = 24
ASPECT_MAX = 0.15  # lubrication regime, the bound of validation/huppert_bm1.py (corrections O(aspect^2) < 2 %)
NRMSE_GOOD = 0.10  # Dietterich et al. 2017: "< 10 % is a good fit"
NRMSE_BEST = 0.0369  # their best code (OpenFOAM) on the isoviscous spreading benchmarks


@lru_cache(maxsize=1)
def similarity_profile():
    """(eta_N, xi [in units of eta_N], psi) of Huppert's axisymmetric constant-flux solution (module
    docstring); psi on 400 points of xi / eta_N in (0, 1)."""
    from scipy.integrate import quad, solve_ivp
    from scipy.optimize import brentq

    def shoot(en):
        e0 = en * (1.0 - 1e-6)
        p0 = (1.5 * en * (en - e0)) ** (1.0 / 3.0)

        def f(e, y):  # y = (psi, F = xi psi^3 psi'); F' = -xi^2 psi' / 2
            d = y[1] / (e * y[0] ** 3)
            return [d, -0.5 * e * e * d]
        return solve_ivp(f, [e0, 1e-4 * en], [p0, -0.5 * e0 ** 2 * p0], rtol=1e-10, atol=1e-13, dense_output=True)

    def volume(en):
        s = shoot(en)
        return quad(lambda e: e * s.sol(e)[0], 1e-4 * en, en * (1.0 - 1e-6), limit=200)[0] - 1.0 / (2.0 * math.pi)
    en = brentq(volume, 0.3, 2.0, xtol=1e-12)
    xi = np.linspace(0.0025, 0.9975, 400)
    return en, xi, shoot(en).sol(xi * en)[0]


def psi_at(x):
    """psi at xi / eta_N = x (interpolated)."""
    _, xi, psi = similarity_profile()
    return float(np.interp(x, xi, psi))


def xi_star():
    """xi / eta_N where psi = H_STAR (the compared front's place in the similarity profile)."""
    _, xi, psi = similarity_profile()
    return float(np.interp(H_STAR, psi[::-1], xi[::-1]))


def huppert_radius(t):
    """r_N [m] at t [s] (axisymmetric constant-flux law, eta_N from ``similarity_profile``)."""
    return similarity_profile()[0] * (G * Q ** 3 / (3.0 * NU)) ** 0.125 * np.sqrt(np.asarray(t, float))


def _q_of_nu(nu):
    """q of eq 3 with y = 0 for a kinematic viscosity nu [m^2/s] (gamma = 0.7)."""
    return math.log10(math.log10(nu * 1e6 + 0.7))


def vent_speed(r0):
    """Jet speed [m/s] at which the lattice disc of radius VENT_RADIUS delivers Q."""
    return Q / (len(disc_template(VENT_RADIUS, r0, (0.0, 0.0, 1.0))) * r0 ** 2)


#: the isothermal set-up of this case: no heat anywhere (conduction runs with zero conductivity, the
#: fluid's viscosity does not depend on T); validation/garel_bm3.py passes its own
ISOTHERMAL = {"conductivity": 0.0, "heat_capacity": 1000.0, "boundary_conductivity": 0.0, "boundary_density": None,
              "boundary_heat_capacity": None, "T_vent": 300.0, "T_floor": None, "layers": 2, "cooling": None}


def scene_text(r0, dt, t_end, thermal=None, tau=None):
    """The scene at spacing r0 [m], dt_max dt [s], to t_end [s]. ``thermal``: the keys of ISOTHERMAL
    (SI: W/m/K, J/kg/K, kg/m^3, K, floor layers, and the [effects.cooling] keys as a dict or None)."""
    th = dict(ISOTHERMAL, **(thermal or {}))
    h = 2.0 * r0
    mu = NU * RHO
    cond = f"boundary_conductivity = {th['boundary_conductivity']!r}\n"
    for key in ("boundary_density", "boundary_heat_capacity"):
        if th[key] is not None:
            cond += f"{key} = {th[key]!r}\n"
    cool = "" if th["cooling"] is None else "[effects.cooling]\n" + "".join(
        f"{k} = {v!r}\n" for k, v in th["cooling"].items())
    floor = "" if th["T_floor"] is None else f"temperature = {th['T_floor']!r}\n"
    if th["layers"] != 2:
        floor += f"layers = {th['layers']}\n"
    return f"""
name = "{CASE if thermal is None else 'garel_bm3'}"
[domain]
lower = [{-HALF}, {-HALF}, {-(th['layers'] + 1) * r0 - h}]
upper = [{HALF}, {HALF}, {TOP}]
gravity = [0.0, 0.0, {-G}]
[solver]
particle_spacing = {r0}
max_density_error = 0.01
dt_max = {dt}
end_time = {t_end}
output_interval = {EVERY}
[material]
rest_density = {RHO}
viscosity = {mu}
boundary_viscosity = {mu}
conductivity = {th['conductivity']!r}
heat_capacity = {th['heat_capacity']!r}
[effects.conduction]
{cond}{cool}[effects.viscosity]
model = "seeton2006"
wall = "no_slip"
q = {_q_of_nu(NU)!r}
y = 0.0
mu_min = 1e-3
mu_max = 1e9
integration = "implicit"
pressure_coupling = "incremental"
[effects.shifting]
time_scale = {tau or dt}
[[emitter]]
position = [0.0, 0.0, {0.5 * r0}]
direction = [0.0, 0.0, 1.0]
radius = {VENT_RADIUS}
speed = {vent_speed(r0)!r}
temperature = {th['T_vent']!r}
start = 0.0
duration = {1.01 * t_end}
[[boundary]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
size = [{2 * HALF}, {2 * HALF}]
{floor}"""


def _res(quick):
    return [ELL / 4] if quick else [ELL / 4, ELL / 5, ELL / 6]


def _t_end(quick):
    return 60.0 * TAU if quick else T_END


def sample_times(quick):
    return np.arange(EVERY, _t_end(quick) + 0.5 * EVERY, EVERY)


def levels(quick):
    res = _res(quick)
    lv = [{"name": f"r0=l/{ELL / r:.0f}", "r0": r, "dt": DT_FACTOR * math.sqrt(r / G)} for r in res]
    if quick:  # CI: one coarse run, no dt / 2 (the full mode checks dt)
        return lv
    c = lv[0]
    lv.append({"name": c["name"] + " dt/2", "r0": c["r0"], "dt": 0.5 * c["dt"], "tau": c["dt"]})  # the coarsest again
    return lv


def thickness_profile(x, r0):
    """(annulus centres [m], thickness [m]) of particles x: volume (r0^3 each) per annulus area, annuli of
    width r0 about the vent axis."""
    rr = np.hypot(x[:, 0], x[:, 1])
    edges = np.arange(0.0, rr.max() + 2.0 * r0, r0)
    n, _ = np.histogram(rr, edges)
    return 0.5 * (edges[1:] + edges[:-1]), n * r0 ** 3 / (np.pi * (edges[1:] ** 2 - edges[:-1] ** 2))


def threshold_front(rc, h, level):
    """Outermost radius [m] where the thickness profile h(rc) falls to ``level`` [m] (linear between
    annulus centres; nan where it never reaches it)."""
    above = np.nonzero(h >= level)[0]
    if above.size == 0:
        return float("nan")
    i = above[-1]
    if i + 1 >= h.size:
        return float(rc[i])
    return float(rc[i] + (h[i] - level) / (h[i] - h[i + 1]) * (rc[i + 1] - rc[i]))


def measure(x, v, t, r0):
    """The sample of one output time (module docstring); x, v [m, m/s] of the fluid."""
    rc, h = thickness_profile(x, r0)
    rr = np.hypot(x[:, 0], x[:, 1])
    th = np.arctan2(x[:, 1], x[:, 0])
    sec = ((th + np.pi) / (2 * np.pi) * SECTORS).astype(int) % SECTORS
    mx = np.array([rr[sec == j].max() if (sec == j).any() else 0.0 for j in range(SECTORS)])
    rn = float(huppert_radius(t))
    mid = (rr > 0.4 * rn) & (rr < 0.6 * rn)
    h_mid = mid.sum() * r0 ** 3 / (np.pi * 0.2 * rn ** 2)  # annulus area pi (0.6^2 - 0.4^2) rn^2
    vr = (x[mid, 0] * v[mid, 0] + x[mid, 1] * v[mid, 1]) / np.maximum(rr[mid], 1e-30)
    core = rr < 2.0 * r0
    near = rr < VENT_RADIUS + 2.0 * r0
    return {"front": threshold_front(rc, h, H_STAR * ELL), "outer_front": float(mx.mean() + 0.5 * r0),
            "anisotropy": float(mx.std() / mx.mean()), "h_mid": float(h_mid),
            "re_mid": float(np.mean(vr) * h_mid / NU) if mid.any() else float("nan"),
            "h_centre": float(x[core, 2].max() + 0.5 * r0) if core.any() else float("nan"),
            "vent_speed": float(np.abs(v[near, 2]).max()) if near.any() else float("nan"),
            "volume": x.shape[0] * r0 ** 3, "beyond": float(np.mean(rr > rn))}


def run_level(level, quick=False, backend="cpu"):
    r0, dt = level["r0"], level["dt"]
    t_end = _t_end(quick)
    s = Solver(sc.loads(scene_text(r0, dt, t_end, tau=level.get("tau")), {"solver.backend": backend}))
    times = sample_times(quick)
    out = {k: np.full(times.size, np.nan) for k in ("front", "outer_front", "anisotropy", "h_mid", "re_mid",
                                                      "h_centre", "vent_speed", "volume", "beyond")}
    t0 = time.perf_counter()
    k = 0
    while k < times.size:
        if s.t >= times[k] - 1e-9:
            f = s.fluid_host(["x", "v"])
            for key, val in measure(f["x"], f["v"], s.t, r0).items():
                out[key][k] = val
            k += 1
            continue
        s.step()
    rc, h = thickness_profile(s.fluid_host(["x"])["x"], r0)
    wall = time.perf_counter() - t0
    d = s.diag
    out.update({"wall": wall, "steps": s.step_count, "n_fluid": s.n_fluid, "n_boundary": s.n_boundary,
                "clamped": s.n_clamped_total, "iterations": float(np.mean(d["iterations"])), "cg_iterations": float(np.mean(d["cg_iterations"])),
                "dt_mean": float(np.mean(d["dt"])), "profile_r": rc, "profile_h": h})
    return out


def _fit(t, front, win):
    ref = xi_star() * huppert_radius(t)
    e = front[win] - ref[win]
    nrmse = float(np.sqrt(np.mean(e ** 2)) / (ref[win].max() - ref[win].min()))
    rel = float(np.sqrt(np.mean((e / ref[win]) ** 2)))
    expo = float(np.polyfit(np.log(t[win]), np.log(front[win]), 1)[0])
    return nrmse, rel, expo


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    lvs = levels(quick)
    res = _res(quick)
    t = sample_times(quick)
    win = t >= T_WINDOW - 1e-12
    ref_rn = huppert_radius(t)
    ref = xi_star() * ref_rn
    runs = [lv["name"] for lv in lvs]
    st = {k: np.stack([r[k] for r in results]) for k in ("front", "outer_front", "anisotropy", "h_mid", "re_mid",
                                                          "h_centre", "vent_speed", "volume", "beyond")}
    fits = [_fit(t, f, win) for f in st["front"]]
    fits_outer = [_fit(t, f * xi_star(), win) for f in st["outer_front"]]  # the outermost particle against r_N
    nrmse, rel, expo = (np.array([f[i] for f in fits]) for i in range(3))
    nrmse_full = np.array([np.sqrt(np.mean((f[win] - ref[win]) ** 2)) / ref[-1] for f in st["front"]])
    h_ref = psi_at(0.5) * ELL
    h_dev = np.sqrt(np.nanmean(((st["h_mid"][:, win] - h_ref) / h_ref) ** 2, axis=1))
    h_slope = np.array([np.polyfit(np.log(t[win]), np.log(hm[win]), 1)[0] for hm in st["h_mid"]])
    vol_err = st["volume"] / (Q * t) - 1.0
    # the volume grows by whole layers (disc particles x r0^3) and a blocked vent owes up to 1 + OWED_MAX
    # of them (volcano_sph/emitter.py): the tolerance is 1 % or that many layers
    layer = np.array([len(disc_template(VENT_RADIUS, lv["r0"], (0.0, 0.0, 1.0))) * lv["r0"] ** 3 for lv in lvs])
    vol_err_max = np.max(np.abs(vol_err[:, win]), axis=1)
    vol_tol = np.maximum(0.01, (1 + OWED_MAX) * layer / (Q * t[win][0]))
    aspect_t = st["volume"] / (np.pi * st["front"] ** 3)  # mean thickness / radius
    aspect = np.nanmax(aspect_t[:, win], axis=1)
    re = np.nanmax(st["re_mid"][:, win], axis=1)
    reduced_re = np.nanmax((aspect_t * st["re_mid"])[:, win], axis=1)
    re_vent = np.array([vent_speed(lv["r0"]) * VENT_RADIUS / NU for lv in lvs])
    across_c = np.array([np.nanmin(hc[win]) / lv["r0"] for hc, lv in zip(st["h_centre"], lvs)])
    across_m = np.array([np.nanmin(hm[win]) / lv["r0"] for hm, lv in zip(st["h_mid"], lvs)])
    if quick:
        dt_change = dt_change_fit = float("nan")
    else:
        rel_dt = (st["front"][-1, win] - st["front"][0, win]) / st["front"][0, win]
        dt_change = float(np.sqrt(np.mean(rel_dt ** 2)))
        # the same for the power laws fitted over the window (the sample-to-sample noise of the front,
        # +-1.5 % at l/4 from the particle layers at the nose, filtered out): the systematic change
        fit = [np.exp(np.polyval(np.polyfit(np.log(t[win]), np.log(f[win]), 1), np.log(t[win])))
               for f in (st["front"][0], st["front"][-1])]
        dt_change_fit = float(np.sqrt(np.mean(((fit[1] - fit[0]) / fit[0]) ** 2)))
    finest = len(res) - 1
    regime = bool(np.all(aspect < ASPECT_MAX) and np.all(reduced_re < 0.05))
    clamped = np.array([r["clamped"] for r in results])
    regime = regime and bool(np.all(clamped == 0))  # no particle held at the domain's box
    vol_ok = bool(np.all(vol_err_max <= vol_tol))
    if quick:
        ok = bool(rel[finest] < 0.03 and abs(expo[finest] - 0.5) <= 0.1 and vol_ok and regime)
    else:
        ok = bool(nrmse[finest] < NRMSE_GOOD and abs(expo[finest] - 0.5) <= 0.03 and dt_change < 0.01 and vol_ok
                  and regime and h_dev[finest] < 0.1 and abs(h_slope[finest]) < 0.1 and across_c[finest] >= 6)
    nprof = max(len(r["profile_r"]) for r in results)
    prof_r = np.full((len(results), nprof), np.nan)
    prof_h = np.full((len(results), nprof), np.nan)
    for i, r in enumerate(results):
        prof_r[i, :len(r["profile_r"])] = r["profile_r"]
        prof_h[i, :len(r["profile_h"])] = r["profile_h"]
    en, xi, psi = similarity_profile()
    ds = xr.Dataset(
        {"front": (("run", "time"), st["front"], {"units": "m", "long_name": f"radius where the thickness falls to {H_STAR} l"}),
         "front_reference": ("time", ref, {"units": "m", "long_name": f"xi* r_N(t): where Huppert's profile is {H_STAR} l"}),
         "rn_reference": ("time", ref_rn, {"units": "m", "long_name": "Huppert 1982 r_N = 0.715 (g Q^3 / 3 nu)^(1/8) t^(1/2)"}),
         "vent_speed": (("run", "time"), st["vent_speed"], {"units": "m s-1", "long_name": "largest vertical speed within the vent radius + 2 r0"}),
         "nrmse_full_range": ("run", nrmse_full, {"units": "1", "long_name": "RMSE over the window / reference radius at the end (the range from t = 0)"}),
         "outer_front": (("run", "time"), st["outer_front"], {"units": "m", "long_name": "outermost particle + r0/2 (mean of 24 sectors)"}),
         "anisotropy": (("run", "time"), st["anisotropy"], {"units": "1", "long_name": "std / mean of the sectors' outermost radius"}),
         "volume_beyond_rn": (("run", "time"), st["beyond"], {"units": "1", "long_name": "fraction of the particles beyond r_N(t)"}),
         "thickness_mid": (("run", "time"), st["h_mid"], {"units": "m", "long_name": "thickness over 0.4-0.6 r_N(t) (volume / area)"}),
         "thickness_mid_reference": ((), h_ref, {"units": "m", "long_name": "l psi(0.5)"}),
         "thickness_mid_deviation": ("run", h_dev, {"units": "1", "long_name": "RMS of (h_mid - l psi(0.5)) / (l psi(0.5)) over the window"}),
         "thickness_mid_slope": ("run", h_slope, {"units": "1", "long_name": "log-log slope of h_mid(t) over the window (0: steady)"}),
         "central_height": (("run", "time"), st["h_centre"], {"units": "m", "long_name": "top particle + r0/2 within 2 r0 of the axis"}),
         "volume": (("run", "time"), st["volume"], {"units": "m3", "long_name": "fluid particles x r0^3"}),
         "volume_error": (("run", "time"), vol_err, {"units": "1", "long_name": "volume / (Q t) - 1"}),
         "volume_error_max": ("run", vol_err_max, {"units": "1", "long_name": "largest |volume / (Q t) - 1| over the window"}),
         "volume_tolerance": ("run", vol_tol, {"units": "1", "long_name": "1 % or 1 + OWED_MAX layers of the vent disc, whichever is larger"}),
         "in_window": ("time", win.astype(np.int8), {"units": "1", "long_name": "1: compared (t >= 50 tau)"}),
         "nrmse": ("run", nrmse, {"units": "1", "long_name": "RMSE / (max - min of the reference) over the window"}),
         "relative_rms_error": ("run", rel, {"units": "1", "long_name": "RMS of (r - r_ref) / r_ref over the window"}),
         "exponent": ("run", expo, {"units": "1", "long_name": "log-log slope of the front over the window (0.5 expected)"}),
         "outer_front_nrmse": ("run", np.array([f[0] for f in fits_outer]), {"units": "1", "long_name": "NRMSE of the outermost particle against r_N"}),
         "outer_front_exponent": ("run", np.array([f[2] for f in fits_outer]), {"units": "1", "long_name": "log-log slope of the outermost particle"}),
         "particles_across_centre": ("run", across_c, {"units": "1", "long_name": "fewest particles across the central thickness in the window"}),
         "particles_across_mid": ("run", across_m, {"units": "1", "long_name": "fewest particles across the thickness at 0.5 r_N in the window"}),
         "reynolds_t": (("run", "time"), st["re_mid"], {"units": "1", "long_name": "Re = mean radial speed x thickness / nu over 0.4-0.6 r_N"}),
         "aspect_ratio_t": (("run", "time"), aspect_t, {"units": "1", "long_name": "mean thickness V / (pi r^2) / r"}),
         "reynolds": ("run", re, {"units": "1", "long_name": "largest Re over the window"}),
         "reynolds_vent": ("run", re_vent, {"units": "1", "long_name": "jet speed x vent radius / nu"}),
         "aspect_ratio": ("run", aspect, {"units": "1", "long_name": "largest aspect ratio over the window"}),
         "reduced_reynolds": ("run", reduced_re, {"units": "1", "long_name": "largest aspect x Re over the window (thin-film inertia)"}),
         "r0": ("run", [lv["r0"] for lv in lvs], {"units": "m"}),
         "dt_max": ("run", [lv["dt"] for lv in lvs], {"units": "s"}),
         "dt_mean": ("run", [r["dt_mean"] for r in results], {"units": "s"}),
         "steps": ("run", [r["steps"] for r in results], {"units": "1"}),
         "particles_clamped": ("run", clamped, {"units": "1", "long_name": "particle-steps held at the domain's box (0 asked)"}),
         "n_fluid": ("run", [r["n_fluid"] for r in results], {"units": "1"}),
         "n_boundary": ("run", [r["n_boundary"] for r in results], {"units": "1"}),
         "pressure_iterations": ("run", [r["iterations"] for r in results], {"units": "1", "long_name": "mean PCISPH iterations per step"}),
         "cg_iterations": ("run", [r["cg_iterations"] for r in results], {"units": "1", "long_name": "mean implicit-viscosity CG iterations per step"}),
         "wall_time": ("run", [r["wall"] for r in results], {"units": "s", "long_name": "wall time of the run (stepping and sampling)"}),
         "dt_halving_change": ((), dt_change, {"units": "1", "long_name": "RMS of (r(dt/2) - r(dt)) / r(dt) over the window (coarsest r0)"}),
         "dt_halving_change_fit": ((), dt_change_fit, {"units": "1", "long_name": "RMS change of the window's fitted power law at dt / 2"}),
         "profile_r": (("run", "bin"), prof_r, {"units": "m", "long_name": "annulus centre at the end"}),
         "profile_h": (("run", "bin"), prof_h, {"units": "m", "long_name": "thickness at the end (volume / annulus area)"}),
         "similarity_xi": ("xi", xi, {"units": "1", "long_name": "r / r_N"}),
         "similarity_psi": ("xi", psi, {"units": "1", "long_name": "h / l of Huppert's profile"}),
         "eta_n": ((), en, {"units": "1", "long_name": "eta_N from the shooting solution"}),
         "xi_star": ((), xi_star(), {"units": "1", "long_name": f"r / r_N where psi = {H_STAR}"}),
         "flux": ((), Q, {"units": "m3 s-1", "long_name": "vent volume rate (scaled; BM-A: 2.2e-8)"}),
         "length_scale": ((), ELL, {"units": "m", "long_name": "l = (3 nu Q / g)^(1/4)"}),
         "time_scale": ((), TAU, {"units": "s", "long_name": "tau = l^3 / Q"}),
         "nu": ((), NU, {"units": "m2 s-1", "long_name": "kinematic viscosity"}),
         "gravity": ((), G, {"units": "m s-2"}),
         "vent_radius": ((), VENT_RADIUS, {"units": "m"})},
        coords={"run": runs, "time": ("time", t, {"units": "s"})},
        attrs={"case": CASE, "reference": "Huppert 1982 (JFM 121) axisymmetric constant-flux similarity solution, eta_N = 0.715",
               "criterion": ("quick: relative RMS error < 3 %, exponent 0.5 +- 0.1 (a 10 tau window)" if quick else
                             "finest resolution: NRMSE < 10 % (Dietterich et al. 2017 good fit), exponent 0.5 +- 0.03, "
                             "thickness at 0.5 r_N within 10 % of l psi(0.5) and log-log slope within 0.1 of 0, "
                             ">= 6 particles across the central thickness")
                            + ("" if quick else "; front changes < 1 % (RMS over the window) at dt / 2")
                            + "; volume within 1 % (or 3 layers) of Q t over the window; "
                            "every run: aspect ratio < 0.15, aspect x Re < 0.05 and no particle clamped to the domain",
               "setup": f"scaled BM-A: rho {RHO} kg/m^3, nu {NU} m^2/s, Q {Q:.4g} m^3/s (BM-A {Q_BM_A}), l {ELL:.4g} m, "
                        f"tau {TAU:.4g} s, to {_t_end(quick) / TAU:.0f} tau; vent radius l/2 in a no-slip plane, implicit "
                        "viscosity with incremental pressure coupling",
               "nrmse_good": NRMSE_GOOD, "nrmse_best_dietterich": NRMSE_BEST,
               "passed": int(ok), "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 4, figsize=(16, 3.8))
    t = ds.time.values / float(ds.time_scale)
    ax[0].loglog(t, ds.front_reference.values, "k-", lw=2, label="Huppert 1982 (h = 0.3 l)")
    ax[0].loglog(t, ds.rn_reference.values, "k:", lw=1, label="r_N")
    for i, r in enumerate(ds.run.values):
        ax[0].loglog(t, ds.front.sel(run=r).values, "o", ms=3, color=f"C{i}", label=str(r))
        ax[0].loglog(t, ds.outer_front.sel(run=r).values, "-", lw=0.7, color=f"C{i}")
    w = ds.in_window.values.astype(bool)
    ax[0].axvspan(t[w].min(), t[w].max(), color="0.9", zorder=0, label="compared")
    ax[0].set_xlabel("t / tau"); ax[0].set_ylabel("front [m] (lines: outermost particle)"); ax[0].legend(fontsize=6)
    res = [r for r in ds.run.values if "dt/2" not in str(r)]
    r0 = ds.r0.sel(run=res).values
    ax[1].loglog(r0, ds.nrmse.sel(run=res).values * 100, "o-", label="NRMSE")
    ax[1].loglog(r0, ds.relative_rms_error.sel(run=res).values * 100, "s--", label="relative RMS")
    ax[1].axhline(100 * ds.attrs["nrmse_good"], color="C3", ls=":", label="10 % (good fit)")
    ax[1].axhline(100 * ds.attrs["nrmse_best_dietterich"], color="C2", ls=":", label="3.69 % (best code)")
    ax[1].set_xlabel("r0 [m]"); ax[1].set_ylabel("front error [%]"); ax[1].legend(fontsize=7)
    ax[2].loglog(r0, ds.wall_time.sel(run=res).values, "o-")
    ax[2].set_xlabel("r0 [m]"); ax[2].set_ylabel(f"wall time to {float(t[-1]):g} tau [s]")
    ell = float(ds.length_scale)
    ax[3].plot(ds.similarity_xi.values, ds.similarity_psi.values, "k-", lw=2, label="l psi (Huppert)")
    rn_end = float(ds.rn_reference.values[-1])
    for i, r in enumerate(res):
        ax[3].plot(ds.profile_r.sel(run=r).values / rn_end, ds.profile_h.sel(run=r).values / ell, ".", ms=3,
                   color=f"C{i}", label=str(r))
    ax[3].set_xlim(0, 1.3); ax[3].set_xlabel("r / r_N at the end"); ax[3].set_ylabel("thickness / l"); ax[3].legend(fontsize=7)
    for a in ax[:3]:
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    res = [r for r in ds.run.values if "dt/2" not in str(r)]
    cells = ", ".join(f"{100 * float(ds.nrmse.sel(run=r)):.1f} % ({str(r)[3:]}, {float(ds.wall_time.sel(run=r)):.0f} s)"
                      for r in res)
    f = res[-1]
    return (f"front NRMSE {cells} vs Dietterich's 10 % good fit / 3.69 % best; exponent "
            f"{float(ds.exponent.sel(run=f)):.3f} (0.5); thickness at r_N/2 within "
            f"{100 * float(ds.thickness_mid_deviation.sel(run=f)):.1f} % of Huppert's (slope "
            f"{float(ds.thickness_mid_slope.sel(run=f)):+.3f}); "
            + ("" if np.isnan(float(ds.dt_halving_change)) else
               f"dt/2 changes the front by {100 * float(ds.dt_halving_change):.2f} % (its fitted power law by "
               f"{100 * float(ds.dt_halving_change_fit):.2f} %); ")
            + f"delivered volume within "
            f"{100 * float(ds.volume_error_max.max()):.2f} % of Q t; outermost particle NRMSE "
            f"{100 * float(ds.outer_front_nrmse.sel(run=f)):.0f} % (a stranded film); Re <= {float(ds.reynolds.max()):.3f}, "
            f"aspect <= {float(ds.aspect_ratio.max()):.2f}, particles across the central / mid-radius thickness >= "
            f"{float(ds.particles_across_centre.sel(run=f)):.1f} / {float(ds.particles_across_mid.sel(run=f)):.1f} "
            f"(6 asked); NRMSE over the range from t = 0: {100 * float(ds.nrmse_full_range.sel(run=f)):.1f} %")
