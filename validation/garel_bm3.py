"""BM3 of the lava-flow benchmark series (Cordonnier et al. 2015; Garel, Kaminski, Tait & Limare 2012,
JGR 117): a hot axisymmetric viscous current fed at a constant flux on a horizontal plane, cooling
to the air (radiation and convection) and through a resistive substrate into the ground. Checks: the
radius against the isothermal similarity law (the viscosity does not depend on T), the surface
temperature field, the cooled and contact areas, and the global energy budget

    advected in = stored in the lava + radiated + convected + conducted into the substrate

closed to < 1 % (asked; judged at 1e-9 of the losses, below). The flow is validation/huppert_bm_a.py's (same fluid, scaled flux, vent, floor,
viscosity, time step, front); this case adds the heat.

Thermal set-up (../shared/LAVA_BENCHMARKS.md, the interThermalRadConvFoam case values): BM-A's flux and
fluid, c_p = 1500 J/(kg K), Pr = 34000 (kappa = nu / Pr = 1.047e-7 m^2/s, k = rho c_p kappa = 0.151
W/(m K)), T_vent = 315 K, T_env = 293 K, emissivity 0.96, convective coefficient 2 W/(m^2 K),
substrate k = 0.03 W/(m K) over 2 mm. Scaled with the flow (huppert_bm_a: Q is 2540x BM-A's, l =
15.7 mm instead of 2.2 mm), so that every dimensionless group of the thermal problem is the
experiment's, in the similarity variables (r / l, z / l, t / tau, theta = (T - T_env) / (T_vent -
T_env)):
- Peclet Pe = Q / (l kappa) = 95.0: kappa' = Q / (l Pe) = 3.75e-5 m^2/s, k' = rho c_p kappa' = 54.2
  W/(m K) (358x). Pr = nu / kappa' falls from 34000 to 95: Pr enters only through inertia (Pe = Re Pr),
  which is negligible while Re << 1, so the thermal problem is set by Pe alone;
- surface Biot numbers h_c l / k and 4 eps sigma T_env^3 l / k: with k' / l' = 50.4 x k / l, radiation
  keeps eps = 0.96 only if the temperatures scale by s = 50.4^(1/3) = 3.69 (the radiative flux grows as
  s^4, the contrast as s: its coefficient as s^3), so T_env' = 1083 K, T_vent' = 1164 K (the ratio
  T_vent / T_env, i.e. the nonlinearity of radiation, is the experiment's), and h_c' = 50.4 x 2 = 101
  W/(m^2 K). Emissivity cannot exceed 1, so scaling it instead is not possible;
- substrate: "k = 0.03 W/(m K) over 2 mm" is, in the interThermalRadConvFoam case, the lower wall's
  thermal resistance d / k_s to T_env (a layer without heat capacity; the experiment's plate is a
  foam, whose heat capacity per volume is ~50x below the fluid's, so its own diffusion time over 2 mm
  is a few tau: a quasi-steady resistance). Its conductance G = k_s / d = 15 W/(m^2 K) has the Biot
  number G l / k = 0.22, kept: G' = 50.4 x 15 = 756 W/(m^2 K) (effects.cooling.ground_conductance,
  volcano_sph/physics/cooling_air.py: the fluid's first layer on the floor loses A G' (T - T_env)). The
  floor's boundary particles conduct nothing (boundary_conductivity = 0): the resistance is the only
  way into the ground.
The viscosity stays one nu at every T (seeton2006 with y = 0, as BM-A: "a 22 K contrast barely changes
the viscosity of silicone oil"), so the radius is compared with the isothermal law; the thermal
groups need no Reynolds number, and Re, the aspect ratio and the duration (80 tau of the experiment's
775 tau) are huppert_bm_a's (its docstring). Cooling (volcano_sph/physics/cooling_air.py): a fluid
particle with no neighbour within 45.6 degrees of its outward normal (the cone test) is free surface
and loses A [h_c (T - T_env) + eps sigma (T^4 - T_env^4)] through A = r0^2, one within 1.5 r0 of a
boundary particle loses A G' (T - T_env) (the vent disc's first layer too, ~1 % of the footprint,
where the experiment has its inlet); the SPH heat
conduction (physics/conduction_cleary1999.py) carries heat inside the lava. The thermal boundary
layer under the surface, sqrt(kappa' tau) = 0.41 r0 at l/4 and 0.62 r0 at l/6 after one tau, is thinner
than a particle near the vent: a surface particle's mean temperature stands for the skin's there, which
overestimates the loss of the youngest surface (the resolutions show how much).

Energy budget, each term measured on its own [J], relative to T_env: advected in = the particles the
vent emitted (the solver's per-step emission count) x m c_p (T_vent - T_env) (every particle leaves the
vent at T_vent); stored = sum over the lava present of m c_p (T - T_env); conducted = the cooling
stage's per-step ground records (diagnostics heat_ground) plus the floor particles' own heat, sum
rho_b c_b r0^3 (T_b - T_env), which must stay exactly 0 (they conduct nothing: a criterion part); radiated and
convected = the sums of the cooling stage's records (heat_radiated, heat_convected). The closure
error (in - stored - radiated - convected - conducted) is reported relative to the input (the issue's
1 %) and relative to the losses alone (radiated + convected + conducted, 5-20 % of the input here).
The SPH scheme is Lagrangian (no advection error) and its pair terms are antisymmetric, so a closure at
round-off is what it must give, unlike an Eulerian code, whose advection scheme leaks: the criterion
is therefore 1e-9 of the losses (float64 sums over ~1e4 particles and ~1e4 steps stay below 1e-12), so
a lost particle, a heat term applied on one side of a pair only, a rejected pressure try that kept its
cooling or a record that is not the heat removed fails it, where 1 % of the input would let up to a
fifth of the losses go wrong unseen.
The budget checks bookkeeping, not the loss physics. Two checks of that, on the particles the cooling
stage actually took heat from (its records > 0): the cooled area, free-surface particles x r0^2, and
the ground's contact area, contact particles x r0^2, each against the footprint, the occupied r0 x r0
columns of the plan (from the positions alone). A thin current (aspect ~0.1: its top is within 1 % of
its plan area) has one top and one floor particle per column: contact 1 +- 0.1 and cooled 0.9-1.25
(the top, its rim at the nose and its roughness; binning the disordered one-particle rim leaves some
columns empty, which raises both ratios), set from that geometry with margin after a first look at
40 tau (1.11 and 1.01 at l/4) and before the full runs; judged over the window only (the
start-up is a dome with large side faces, not a thin current). This check found the density test of
the free surface (rho < 0.9 rho0) counting 15-30 % of the top, and the cooling stage now uses a cone
test (volcano_sph/physics/cooling_air.py).

Surface temperature field: per sample, the free-surface particles (the cooling stage's test) binned
in annuli of width r0, theta_s(r) = (mean T - T_env) / (T_vent - T_env), and the mean surface theta
area-weighted over r < r_N. Garel et al. 2012 measured this field (infrared surface-temperature
profiles and their scaling), but ../shared holds none of it, so here it has no independent
reference: it is reported (figure, netCDF; temperatures in the run's scaled K, divide by
temperature_scale for the experiment's) with its own checks: every surface temperature within
[T_env, T_vent] (maximum principle), theta_s decreasing outward (its log-log slope over 0.2-0.9 of
the measured front at the end < 0), and its change with resolution: the RMS difference of the end
profile between each resolution and the finest, and between the two coarser ones (a convergence
reading, not a reference). These checks hold for any cooling current fed at its centre and are
weak; a comparison with Garel's profiles is the missing piece.

Criterion (full): the energy budget closed to 1e-9 of the losses (and so < 1 % of the input) at every
sample of every run; over the window the cooled area 0.9-1.25 and the contact area 0.9-1.1 of the
footprint; the radius at the finest resolution within Dietterich's 10 % NRMSE of the law
and its exponent 0.5 +- 0.03 (the window t >= 50 tau of huppert_bm_a); surface temperatures within
[T_env, T_vent]; the surface theta falls outward; the lava does cool (losses > 1 % of the input). Quick (CI: l/4 to 20
tau, ~20 s): the heat alone, i.e. the budget closed to < 1 %, the bounds, the outward fall, losses > 1 %
of the input; the radius and the areas are reported, not judged (20 tau is inside huppert_bm_a's
start-up, and its own quick mode checks the same flow). Every run: no particle clamped to the domain.
Full mode also judges the flow regime as huppert_bm_a does (the same flow): aspect (V / (pi r_N^3)) < 0.15
and aspect x Re < 0.05 over the window in every run, >= 6 particles across the central thickness at the
finest; Re, the aspect ratio and the particles across the central and mid-radius thickness are reported
per run (issue 16 item 5).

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

import numpy as np
import xarray as xr

from validation import huppert_bm_a as bma
from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "garel_bm3"
SOURCES = ["validation/figures.py", "validation/huppert_bm_a.py"]  # besides volcano_sph/ (provenance)

C_P = 1500.0  # J/(kg K)
PR = 34000.0  # Prandtl number
KAPPA_EXP = bma.NU / PR  # m^2/s, the experiment's thermal diffusivity
ELL_EXP = (3.0 * bma.NU * bma.Q_BM_A / bma.G) ** 0.25  # m, the experiment's length scale
PECLET = bma.Q_BM_A / (ELL_EXP * KAPPA_EXP)  # Q / (l kappa), kept
KAPPA = bma.Q / (bma.ELL * PECLET)  # m^2/s, scaled
K_FLUID = bma.RHO * C_P * KAPPA  # W/(m K)
K_RATIO = KAPPA / KAPPA_EXP  # k' / k
BIOT_FACTOR = K_RATIO * ELL_EXP / bma.ELL  # (k' / l') / (k / l): every surface coefficient scales by it
T_SCALE = BIOT_FACTOR ** (1.0 / 3.0)  # radiation: eps sigma T^3 scales by T_SCALE^3
T_ENV = 293.0 * T_SCALE  # K
T_VENT = 315.0 * T_SCALE  # K
EMISSIVITY = 0.96
H_CONV = 2.0 * BIOT_FACTOR  # W/(m^2 K)
G_SUB_EXP = 0.03 / 2e-3  # W/(m^2 K): k_s / d of the experiment's substrate
G_SUB = G_SUB_EXP * BIOT_FACTOR  # W/(m^2 K), scaled (its Biot number G l / k kept)
CONTACT_AREA_TOL = 0.10  # contact area / footprint within 1 +- this (module docstring)
COOLED_AREA_RANGE = (0.9, 1.25)  # cooled area / footprint: the top, plus the rim and the top's roughness
CLOSURE_TOL = 1e-9  # budget residual / losses (module docstring; the 1 % of the input is reported)
T_END = 80.0 * bma.TAU
T_END_QUICK = 20.0 * bma.TAU
QUICK_WINDOW = 10.0 * bma.TAU  # the quick mode fits the radius over 10-20 tau (reported only)
BUDGET_TOL = 0.01  # the closure


def thermal(r0):
    """The thermal keys of huppert_bm_a.scene_text (SI): Garel's groups, scaled (module docstring)."""
    return {"conductivity": K_FLUID, "heat_capacity": C_P, "boundary_conductivity": 0.0, "T_vent": T_VENT,
            "T_floor": T_ENV, "cooling": {"T_air": T_ENV, "h_conv": H_CONV, "emissivity": EMISSIVITY,
                                          "ground_conductance": G_SUB}}


def _t_end(quick):
    return T_END_QUICK if quick else T_END


def sample_times(quick):
    return np.arange(bma.EVERY, _t_end(quick) + 0.5 * bma.EVERY, bma.EVERY)


def levels(quick):
    return [lv for lv in bma.levels(quick) if "dt/2" not in lv["name"]]


def surface_profile(x, T, surf, edges):
    """theta_s per annulus (edges [m]) of the free-surface particles (mask ``surf``): mean
    (T - T_env) / (T_vent - T_env); nan in an annulus without surface particles."""
    rr = np.hypot(x[surf, 0], x[surf, 1])
    th = (T[surf] - T_ENV) / (T_VENT - T_ENV)
    n, _ = np.histogram(rr, edges)
    s, _ = np.histogram(rr, edges, weights=th)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan), float(T[surf].min()), float(T[surf].max())


def run_level(level, quick=False, backend="cpu"):
    r0, dt = level["r0"], level["dt"]
    t_end = _t_end(quick)
    s = Solver(sc.loads(bma.scene_text(r0, dt, t_end, thermal(r0), level.get("tau")), {"solver.backend": backend}))
    b = s.backend
    times = sample_times(quick)
    edges = np.arange(0.0, bma.HALF + r0, r0)
    keys = ("front", "outer_front", "volume", "re_mid", "h_mid", "h_centre", "e_in", "e_stored", "e_sub", "e_rad", "e_conv",
            "e_ground", "theta_mean", "T_surf_min", "T_surf_max", "n_emitted", "n_clamped", "n_surface",
            "n_ground", "n_columns")
    out = {k: np.full(times.size, np.nan) for k in keys}
    theta = np.full((times.size, edges.size - 1), np.nan)
    cond = next(e for e in s.effects if e.key == "conduction")
    t0 = time.perf_counter()
    k = 0
    while k < times.size:
        if s.t >= times[k] - 1e-9:
            f = s.fluid_host(["x", "v", "T", "m", "rho"])
            for key, val in bma.measure(f["x"], f["v"], s.t, r0).items():
                if key in out:
                    out[key][k] = val
            d = s.diag
            m = f["m"]
            out["n_emitted"][k] = float(np.sum(d["n_emitted"]))
            out["n_clamped"][k] = float(s.n_clamped_total)
            out["e_in"][k] = out["n_emitted"][k] * s.mass * C_P * (T_VENT - T_ENV)  # what the vent emitted
            out["e_stored"][k] = float(np.sum(m * C_P * (f["T"] - T_ENV)))  # the lava present
            Tb = b.to_host(s.bnd["T"])
            out["e_sub"][k] = float(np.sum(cond.rho_b * cond.c_b * b.to_host(s.bnd["Vb"]) * (Tb - T_ENV)))
            out["e_rad"][k] = float(np.sum(d["heat_radiated"]))
            out["e_conv"][k] = float(np.sum(d["heat_convected"]))
            out["e_ground"][k] = float(np.sum(d["heat_ground"]))
            # the particles the cooling stage took heat from in the last step: to the air, to the ground
            # (every one is hotter than T_env, so a zero record means the stage's test left it out)
            rec = s.fluid_host(["e_rad", "e_ground"])
            out["n_surface"][k] = float(np.sum(rec["e_rad"] > 0.0))
            out["n_ground"][k] = float(np.sum(rec["e_ground"] > 0.0))
            # the footprint, independent of both tests: occupied r0 x r0 columns of the plan
            out["n_columns"][k] = float(len(np.unique(np.floor(f["x"][:, :2] / r0).astype(np.int64), axis=0)))
            prof, lo, hi = surface_profile(f["x"], f["T"], rec["e_rad"] > 0.0, edges)
            theta[k] = prof
            rn = float(bma.huppert_radius(s.t))
            rc = 0.5 * (edges[1:] + edges[:-1])
            inside = (rc < rn) & np.isfinite(prof)
            area = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
            out["theta_mean"][k] = float(np.sum((prof * area)[inside]) / np.sum(area[inside]))
            out["T_surf_min"][k], out["T_surf_max"][k] = lo, hi
            k += 1
            continue
        s.step()
    wall = time.perf_counter() - t0
    out.update({"wall": wall, "steps": s.step_count, "n_fluid": s.n_fluid, "n_boundary": s.n_boundary,
                "theta": theta, "edges": edges,
                "dt_mean": float(np.mean(s.diag["dt"])), "retries": int(np.sum(s.diag["retries"]))})
    return out


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def _profile_on(xi, r, theta_row, rn):
    """theta_s interpolated at r / r_N = xi (nan outside the sampled annuli)."""
    ok = np.isfinite(theta_row)
    if ok.sum() < 2:
        return np.full(xi.size, np.nan)
    return np.interp(xi, r[ok] / rn, theta_row[ok], left=np.nan, right=np.nan)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    lvs = levels(quick)
    t = sample_times(quick)
    win = t >= (QUICK_WINDOW if quick else bma.T_WINDOW) - 1e-12
    ref = bma.xi_star() * bma.huppert_radius(t)
    runs = [lv["name"] for lv in lvs]
    st = {k: np.stack([r[k] for r in results]) for k in ("front", "outer_front", "volume", "re_mid", "h_mid",
                                                          "h_centre", "e_in",
                                                          "e_stored", "e_sub", "e_rad", "e_conv", "e_ground",
                                                          "theta_mean", "T_surf_min", "T_surf_max", "n_emitted",
                                                          "n_clamped", "n_surface", "n_ground", "n_columns")}
    fits = [bma._fit(t, f, win) for f in st["front"]]
    nrmse, rel, expo = (np.array([f[i] for f in fits]) for i in range(3))
    conducted = st["e_ground"] + st["e_sub"]
    losses = st["e_rad"] + st["e_conv"] + conducted
    residual = st["e_in"] - st["e_stored"] - losses
    closure = residual / st["e_in"]
    closure_losses = residual / losses
    closure_max = np.max(np.abs(closure), axis=1)  # a nan sample makes it nan, which fails
    closure_losses_max = np.max(np.abs(closure_losses), axis=1)
    loss_fraction = losses[:, -1] / st["e_in"][:, -1]
    lost = st["n_emitted"][:, -1] - np.array([r["n_fluid"] for r in results])
    no_clamp = bool(np.all(st["n_clamped"][:, -1] == 0))
    # cooled and contact areas (particles x r0^2) against the footprint (occupied r0 x r0 columns)
    area_surface = st["n_surface"] / st["n_columns"]
    area_ground = st["n_ground"] / st["n_columns"]
    dev_s = np.max(np.abs(area_surface[:, win] - 1.0), axis=1)
    dev_g = np.max(np.abs(area_ground[:, win] - 1.0), axis=1)
    lo_s, hi_s = COOLED_AREA_RANGE
    areas_ok = quick or bool(np.all((area_surface[:, win] >= lo_s) & (area_surface[:, win] <= hi_s))
                             and np.all(dev_g <= CONTACT_AREA_TOL))  # quick: inside the start-up, reported only
    bounds = bool(np.all(st["T_surf_min"] >= T_ENV - 1e-9) and np.all(st["T_surf_max"] <= T_VENT + 1e-9))
    # surface theta against r / r_N at the end: its outward fall and its change with resolution
    xi = np.linspace(0.2, 0.9, 15)
    prof_end = []
    for r in results:  # against the measured front at the end (its r_N: front / xi*)
        rc = 0.5 * (r["edges"][1:] + r["edges"][:-1])
        prof_end.append(_profile_on(xi, rc, r["theta"][-1], r["front"][-1] / bma.xi_star()))
    prof_end = np.array(prof_end)
    slope = np.array([np.polyfit(np.log(xi[np.isfinite(p) & (p > 0)]), np.log(p[np.isfinite(p) & (p > 0)]), 1)[0]
                      if np.sum(np.isfinite(p) & (p > 0)) >= 3 else np.nan for p in prof_end])
    diff_to_finest = np.sqrt(np.nanmean((prof_end - prof_end[-1]) ** 2, axis=1))
    diff_coarse = (float(np.sqrt(np.nanmean((prof_end[0] - prof_end[1]) ** 2))) if len(results) >= 3
                   else float("nan"))
    finest = len(results) - 1
    falls = bool(np.all(slope < 0))
    cools = bool(np.all(loss_fraction > 0.01))
    floor_cold = bool(np.all(st["e_sub"] == 0.0))  # the floor's particles conduct nothing (boundary k = 0)
    budget_ok = (bool(np.all(closure_losses_max < CLOSURE_TOL) and np.all(closure_max < BUDGET_TOL)) and no_clamp
                 and floor_cold)
    # the flow regime, as huppert_bm_a judges it (the same flow): thin (aspect), creeping (aspect x Re) and
    # resolved (particles across the central thickness at the finest)
    aspect_t = st["volume"] / (np.pi * st["front"] ** 3)
    aspect = np.nanmax(aspect_t[:, win], axis=1)
    reduced_re = np.nanmax((aspect_t * st["re_mid"])[:, win], axis=1)
    across_c = np.array([np.nanmin(hc[win]) / lv["r0"] for hc, lv in zip(st["h_centre"], lvs)])
    across_m = np.array([np.nanmin(hm[win]) / lv["r0"] for hm, lv in zip(st["h_mid"], lvs)])
    if quick:
        radius_ok = regime = True  # reported, not judged (module docstring)
    else:
        radius_ok = bool(nrmse[finest] < bma.NRMSE_GOOD and abs(expo[finest] - 0.5) <= 0.03)
        regime = bool(np.all(aspect < bma.ASPECT_MAX) and np.all(reduced_re < 0.05) and across_c[finest] >= 6)
    ok = budget_ok and areas_ok and radius_ok and bounds and falls and cools and regime
    nb = max(r["theta"].shape[1] for r in results)
    theta = np.full((len(results), t.size, nb), np.nan)
    redges = np.full((len(results), nb + 1), np.nan)
    for i, r in enumerate(results):
        theta[i, :, :r["theta"].shape[1]] = r["theta"]
        redges[i, :r["edges"].size] = r["edges"]
    E = {"units": "J"}
    ds = xr.Dataset(
        {"front": (("run", "time"), st["front"], {"units": "m", "long_name": f"radius where the thickness falls to {bma.H_STAR} l"}),
         "front_reference": ("time", ref, {"units": "m", "long_name": "xi* r_N(t), the isothermal law (Huppert 1982)"}),
         "nrmse": ("run", nrmse, {"units": "1", "long_name": "front RMSE / (max - min of the reference) over the window"}),
         "relative_rms_error": ("run", rel, {"units": "1", "long_name": "RMS of (r - r_ref) / r_ref over the window"}),
         "exponent": ("run", expo, {"units": "1", "long_name": "log-log slope of the front over the window (0.5)"}),
         "in_window": ("time", win.astype(np.int8), {"units": "1", "long_name": "1: compared"}),
         "energy_in": (("run", "time"), st["e_in"], dict(E, long_name="advected in: emitted m c_p (T_vent - T_env)")),
         "energy_stored": (("run", "time"), st["e_stored"], dict(E, long_name="stored in the lava: sum m c_p (T - T_env)")),
         "energy_ground": (("run", "time"), st["e_ground"], dict(E, long_name="conducted into the ground through its resistance (cooling stage records)")),
         "energy_substrate": (("run", "time"), st["e_sub"], dict(E, long_name="heat in the floor's boundary particles: sum rho_b c_b V_b (T_b - T_env) (0: they conduct nothing)")),
         "energy_radiated": (("run", "time"), st["e_rad"], dict(E, long_name="radiated to the air (cooling stage records)")),
         "energy_convected": (("run", "time"), st["e_conv"], dict(E, long_name="convected to the air (cooling stage records)")),
         "budget_closure": (("run", "time"), closure, {"units": "1", "long_name": "(in - stored - radiated - convected - conducted) / in"}),
         "budget_closure_of_losses": (("run", "time"), closure_losses, {"units": "1", "long_name": "the same residual / (radiated + convected + conducted)"}),
         "budget_closure_max": ("run", closure_max, {"units": "1", "long_name": "largest |closure| over the samples (of the input; 1 % asked)"}),
         "budget_closure_of_losses_max": ("run", closure_losses_max, {"units": "1", "long_name": "largest |residual| / losses over the samples (criterion 1e-9)"}),
         "cooled_area_ratio": (("run", "time"), area_surface, {"units": "1", "long_name": "free-surface particles cooled / occupied r0 x r0 plan columns"}),
         "contact_area_ratio": (("run", "time"), area_ground, {"units": "1", "long_name": "particles cooled by the ground / occupied r0 x r0 plan columns"}),
         "cooled_area_deviation": ("run", dev_s, {"units": "1", "long_name": "largest |cooled area ratio - 1| over the window"}),
         "contact_area_deviation": ("run", dev_g, {"units": "1", "long_name": "largest |contact area ratio - 1| over the window"}),
         "particles_lost": ("run", lost, {"units": "1", "long_name": "emitted - present at the end"}),
         "loss_fraction": ("run", loss_fraction, {"units": "1", "long_name": "(radiated + convected + conducted) / in at the end"}),
         "surface_theta_mean": (("run", "time"), st["theta_mean"], {"units": "1", "long_name": "area-weighted mean surface (T - T_env) / (T_vent - T_env) over r < r_N"}),
         "surface_T_min": (("run", "time"), st["T_surf_min"], {"units": "K", "long_name": "coldest free-surface particle"}),
         "surface_T_max": (("run", "time"), st["T_surf_max"], {"units": "K", "long_name": "hottest free-surface particle"}),
         "surface_theta": (("run", "time", "annulus"), theta, {"units": "1", "long_name": "mean (T - T_env) / (T_vent - T_env) of the free-surface particles per annulus"}),
         "annulus_edges": (("run", "edge"), redges, {"units": "m", "long_name": "annulus edges (width r0)"}),
         "xi_profile": ("xi", xi, {"units": "1", "long_name": "r / r_N"}),
         "surface_theta_end": (("run", "xi"), prof_end, {"units": "1", "long_name": "surface theta at the end against r / r_N"}),
         "surface_theta_slope": ("run", slope, {"units": "1", "long_name": "log-log slope of the end surface theta over 0.2-0.9 r_N (< 0: falls outward)"}),
         "surface_theta_change_to_finest": ("run", diff_to_finest, {"units": "1", "long_name": "RMS difference of the end surface theta from the finest run's"}),
         "surface_theta_change_coarse": ((), diff_coarse, {"units": "1", "long_name": "RMS difference of the end surface theta between the two coarsest runs"}),
         "reynolds": ("run", np.nanmax(st["re_mid"][:, win], axis=1), {"units": "1", "long_name": "largest Re over the window (huppert_bm_a's)"}),
         "aspect_ratio": ("run", aspect, {"units": "1", "long_name": "largest V / (pi r^3) over the window"}),
         "reduced_reynolds": ("run", reduced_re, {"units": "1", "long_name": "largest aspect x Re over the window (thin-film inertia)"}),
         "particles_across_centre": ("run", across_c, {"units": "1", "long_name": "fewest particles across the central thickness in the window"}),
         "particles_across_mid": ("run", across_m, {"units": "1", "long_name": "fewest particles across the thickness at 0.5 r_N in the window"}),
         "particles_emitted": ("run", st["n_emitted"][:, -1], {"units": "1", "long_name": "particles the vent emitted"}),
         "particles_clamped": ("run", st["n_clamped"][:, -1], {"units": "1", "long_name": "particle-steps clamped to the domain"}),
         "r0": ("run", [lv["r0"] for lv in lvs], {"units": "m"}),
         "dt_max": ("run", [lv["dt"] for lv in lvs], {"units": "s"}),
         "dt_mean": ("run", [r["dt_mean"] for r in results], {"units": "s"}),
         "steps": ("run", [r["steps"] for r in results], {"units": "1"}),
         "retries": ("run", [r["retries"] for r in results], {"units": "1", "long_name": "pressure tries redone at dt/2"}),
         "n_fluid": ("run", [r["n_fluid"] for r in results], {"units": "1"}),
         "n_boundary": ("run", [r["n_boundary"] for r in results], {"units": "1"}),
         "wall_time": ("run", [r["wall"] for r in results], {"units": "s", "long_name": "wall time of the run"}),
         "peclet": ((), PECLET, {"units": "1", "long_name": "Q / (l kappa), the experiment's and the run's"}),
         "temperature_scale": ((), T_SCALE, {"units": "1", "long_name": "T' / T of the experiment (radiation's Biot number kept)"}),
         "T_env": ((), T_ENV, {"units": "K"}), "T_vent": ((), T_VENT, {"units": "K"}),
         "conductivity": ((), K_FLUID, {"units": "W m-1 K-1", "long_name": "fluid (scaled)"}),
         "h_conv": ((), H_CONV, {"units": "W m-2 K-1", "long_name": "convective coefficient (scaled)"}),
         "ground_conductance": ((), G_SUB, {"units": "W m-2 K-1", "long_name": "k_s / d of the substrate (scaled; experiment 15)"}),
         "time_scale": ((), bma.TAU, {"units": "s"}), "length_scale": ((), bma.ELL, {"units": "m"})},
        coords={"run": runs, "time": ("time", t, {"units": "s"})},
        attrs={"case": CASE,
               "reference": "energy conservation (advected in = stored + radiated + convected + conducted); the isothermal "
                            "axisymmetric law of Huppert 1982 for the radius; Garel et al. 2012 thermal values, scaled",
               "criterion": ("every run: energy budget residual < 1e-9 of the losses (and < 1 % of the input) at every "
                             "sample, the floor particles' heat exactly 0, no particle clamped; " + ("" if quick else "over the window cooled area 0.9-1.25 and "
                             "contact area 0.9-1.1 of the footprint; ") + "surface T within [T_env, T_vent]; surface theta falls outward; losses > 1 % of "
                             "the input; " + ("quick: the radius is reported only" if quick else
                                              "finest: front NRMSE < 10 %, exponent 0.5 +- 0.03 (t >= 50 tau); every run over the "
                                              "window: aspect < 0.15, aspect x Re < 0.05; finest: >= 6 particles across "
                                              "the central thickness")),
               "setup": f"huppert_bm_a's scaled flow to {_t_end(quick) / bma.TAU:.0f} tau with Garel's thermal groups: Pe "
                        f"{PECLET:.1f}, T x {T_SCALE:.3f} ({T_ENV:.1f} / {T_VENT:.1f} K), k {K_FLUID:.3g} W/m/K, h_c "
                        f"{H_CONV:.3g} W/m^2/K, eps {EMISSIVITY}, ground conductance k_s / d {G_SUB:.4g} W/m^2/K",
               "passed": int(ok), "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, axs = plt.subplots(2, 3, figsize=(14, 7.6))
    ax = axs.ravel()
    t = ds.time.values / float(ds.time_scale)
    ax[0].loglog(t, ds.front_reference.values, "k-", lw=2, label="isothermal law (h = 0.3 l)")
    for i, r in enumerate(ds.run.values):
        ax[0].loglog(t, ds.front.sel(run=r).values, "o", ms=3, color=f"C{i}", label=str(r))
    ax[0].set_xlabel("t / tau"); ax[0].set_ylabel("front [m]"); ax[0].legend(fontsize=7)
    log_ticks(ax[0])
    r = ds.run.values[-1]
    e_in = ds.energy_in.sel(run=r).values
    for name, lab in (("energy_stored", "stored"), ("energy_ground", "conducted (ground)"),
                      ("energy_radiated", "radiated"), ("energy_convected", "convected")):
        ax[1].plot(t, ds[name].sel(run=r).values / e_in, label=lab)
    ax[1].set_yscale("log"); ax[1].set_xlabel("t / tau"); ax[1].set_ylabel(f"fraction of advected in ({r})")
    ax[1].legend(fontsize=7)
    for i, rr in enumerate(ds.run.values):
        ax[2].semilogy(t, np.abs(ds.budget_closure.sel(run=rr).values) + 1e-17, "o-", ms=3, color=f"C{i}", label=str(rr))
        ax[2].semilogy(t, np.abs(ds.budget_closure_of_losses.sel(run=rr).values) + 1e-17, "x:", ms=3, color=f"C{i}")
    ax[2].axhline(0.01, color="C3", ls=":", label="1 % of the input (asked)")
    ax[2].axhline(CLOSURE_TOL, color="k", ls="--", lw=0.8, label="1e-9 of the losses (criterion)")
    ax[2].set_xlabel("t / tau"); ax[2].set_ylabel("|residual| / input (o), / losses (x)"); ax[2].legend(fontsize=6)
    for i, rr in enumerate(ds.run.values):
        ax[3].plot(ds.xi_profile.values, ds.surface_theta_end.sel(run=rr).values, "o-", ms=3, color=f"C{i}", label=str(rr))
    ax[3].set_xlabel("r / r_N at the end"); ax[3].set_ylabel("surface (T - T_env) / (T_vent - T_env)")
    ax[3].legend(fontsize=7)
    r0 = ds.r0.values
    ax[4].loglog(r0, ds.nrmse.values * 100, "o-", label="radius NRMSE (isothermal law)")
    ax[4].axhline(10.0, color="C3", ls=":", label="10 % (good fit, Dietterich)")
    ax[4].axhline(3.69, color="C2", ls=":", label="3.69 % (best code)")
    ax[4].set_xlabel("r0 [m]"); ax[4].set_ylabel("front error [%]"); ax[4].legend(fontsize=7)
    ax[5].loglog(r0, ds.wall_time.values, "o-")
    ax[5].set_xlabel("r0 [m]"); ax[5].set_ylabel(f"wall time to {float(t[-1]):g} tau [s]")
    for a in (ax[4], ax[5]):
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    f = ds.run.values[-1]
    cells = ", ".join(f"{100 * float(ds.nrmse.sel(run=r)):.1f} % ({str(r)[3:]}, {float(ds.wall_time.sel(run=r)):.0f} s)"
                      for r in ds.run.values)
    return (f"energy budget residual <= {float(ds.budget_closure_of_losses_max.max()):.1e} of the losses, "
            f"{float(ds.budget_closure_max.max()):.1e} of the input (1 % asked; losses "
            f"{100 * float(ds.loss_fraction.min()):.1f}-{100 * float(ds.loss_fraction.max()):.1f} % of it); cooled / contact "
            f"area within {100 * float(ds.cooled_area_deviation.max()):.1f} / "
            f"{100 * float(ds.contact_area_deviation.max()):.1f} % of the footprint (over the window); radius vs the isothermal law: NRMSE "
            f"{cells} vs Dietterich's 10 % good fit / 3.69 % best, exponent {float(ds.exponent.sel(run=f)):.3f}; "
            f"surface theta falls outward (slope {float(ds.surface_theta_slope.sel(run=f)):+.2f})"
            + ("" if ds.run.size < 2 else
               f", its end profile at the coarsest resolution differs by "
               f"{100 * float(ds.surface_theta_change_to_finest.values[0]):.1f} % of the contrast from the finest")
            + " (no measured field to compare)"
            + ("" if "particles_across_centre" not in ds else
               f"; Re <= {float(ds.reynolds.max()):.3f}, aspect <= {float(ds.aspect_ratio.max()):.2f}, aspect x Re <= "
               f"{float(ds.reduced_reynolds.max()):.3f}, particles across the central / mid-radius thickness >= "
               f"{float(ds.particles_across_centre.sel(run=f)):.1f} / {float(ds.particles_across_mid.sel(run=f)):.1f} (6 asked)"))
