"""A steady film down an inclined no-slip plane against Nusselt's solution (Nusselt 1916, Z. VDI 60;
the plane-film solution of every film-flow text, e.g. Kalliadasis et al. 2012, Falling Liquid Films,
ch. 2): the whole solver step (PCISPH, implicit viscosity, no-slip wall, free surface) in the creeping
regime, over resolution, over viscosity up to 10^4 m^2/s at a step set by the pressure solve, and dt.

Reference: a film of thickness h on a plane inclined at theta, gravity g, no slip at the plane, no
stress at its free surface, flows parallel to the plane with

    u(z) = (g sin(theta) / nu) (h z - z^2 / 2),   u_s = g sin(theta) h^2 / (2 nu),
    mean speed u_bar = g sin(theta) h^2 / (3 nu)  (flux per width q = u_bar h)

(z normal to the plane). The flow is uniform along the plane, so the advective term vanishes exactly
and the solution holds at any Re below the film's long-wave instability (Re_c = 5/6 cot theta, 9.5
at 5 degrees; the runs here are at Re <= 0.04). It tests what the lubrication benchmarks
(huppert_bm1, huppert_bm_a, lister_bm_c, garel_bm3) rest on - the shear stress through a thin free
layer and the no-slip wall - with the drive a body force, not a pressure gradient.

Set-up (SI): rho = 2700 kg/m^3, g = 9.81 m/s^2, theta = 5 degrees (gravity tilted: (g sin, 0,
-g cos)), h = 0.5 m, a box periodic in x and y (12 x 6 particles, the flow uniform in both), a 2-layer
plane boundary at z = 0 with ``wall = "no_slip"`` and boundary_viscosity = mu; isoviscous through
``seeton2006`` with y = 0, ``integration = "implicit"``, ``pressure_coupling = "incremental"`` and
zero conductivity, as in huppert_bm1; dt_max = 8 ms (BM1's step). From rest to 2 s: the slowest
viscous mode of the film decays as exp(-nu (pi / 2h)^2 t), so at nu = 1 m^2/s it is e^-20 at 2 s;
the film's mean speed is averaged over the steps of the last 0.25 s.
Runs: (a) nu = 1 m^2/s at h / r0 = 4, 8, 16, 32; (b) h / r0 = 8 at nu = 10, 1e2, 1e3, 1e4 m^2/s
(issue 16 item 5: the implicit viscosity carries nu of order 1-1e4 m^2/s at the 8 ms step, where
nu dt / r0^2 reaches 2e4 and the explicit limit 0.125 r0^2 / nu is 5e-8 s); (c) dt / 2 at h / r0 = 8
for nu = 1 and 1e4 m^2/s. Quick mode (CI): (a) at 4 and 8, (b) at 1e4, (c) at nu = 1.
Measured per run: u_bar / u_bar_Nusselt - 1 (the flux error; h is the film's volume per area at rest
density, N r0^3 / (Lx Ly) = 0.5 m), the RMS over the layers of (layer-mean u - u(layer-mean z)) /
u_s, the top layer's u / u(z) - 1, the film's top (highest particle + r0 / 2) against h, Re =
u_bar h / nu, nu dt / r0^2 with the mean dt, steps, PCISPH and CG iterations and wall time.
PCISPH runs at eta = 1e-3 here (the lubrication benchmarks: 1e-2): at 1e-2 the film is compressed by
up to 1.1 % (its top measured), which lowers the flux by ~3 % (q ~ h^3) and hides the operator's own
error (measured: +0.2 % at 1e-2 where 1e-3 gives +2.6 %).
Criterion (full): the flux error at h / r0 = 32 within 0.5 % of Nusselt and at most half that at
h / r0 = 4 (it falls with r0); every viscosity of (b) within 2 % at h / r0 = 8; dt / 2 changes u_bar
by < 0.05 % at both viscosities; Re < 0.1 everywhere.
Quick mode (CI) cannot judge convergence (two coarse resolutions); it checks the state the full runs
measured: h / r0 = 8 within 3 % of Nusselt, nu = 1e4 within 2 %, dt / 2 < 0.05 %, Re < 0.1.
Result (reports/nusselt_film.nc): the flux is +3.4 / +2.6 / +2.6 / +2.7 % above Nusselt's at h / r0
= 4 / 8 / 16 / 32 - it does not converge - so the report FAILS. The error depends on the particle
configuration, not on dt (dt / 2: 0.01 %) or compression (top within 0.05 % of h): at nu >= 100 the
particles move < 0.1 r0 in 2 s and the lattice stays as sampled, and the flux is 1.2-1.5 % high; at
nu = 1 m^2/s the layers slide past each other by 2-9 r0 and it is 2.6-2.7 % high at every r0
(nu = 10 m^2/s, the layers ~0.5 r0 apart at the end, is the exception at +0.12 %: the dependence on
the arrangement is not monotone, and is not understood in detail). The size is that of the Morris
operator's lattice-sum error at the support used everywhere (h = 2 r0, with its 0.01 h^2
regulariser): for u = z^2 / 2 on a cubic lattice its Laplacian is 0.85 % low, and 1.7 / 2.3 % low
when the layers above and below are shifted by 0.25 / 0.5 r0 (evaluated with kernels.cubic_f), so
shear is under-resisted by about that much. At a fixed h / r0 that sum does not change with r0, so
the error does not converge (the SPH truncation error term set by r0 / h, not by h: Quinlan, Basa &
Lastiwka 2006, Int. J. Numer. Meth. Eng. 66). A wider support is not a cure here: support_factor = 3
gave +9.6 % at h / r0 = 4 and lost particles through the 2-layer wall at h / r0 = 8 (measured).
Per layer (h / r0 = 32) the excess is largest at z / h ~ 0.2 (+4.8 %) and +2.3 % at the top. At
h / r0 = 32 the PCISPH solve at eta = 1e-3 needs ~88 iterations and the step falls to 2.6 ms.
What it shows for BM1's lag (huppert_bm1: the front 3-4 % behind Huppert's law at every resolution,
x_N^5, i.e. the flux, ~15 % low): the same operators, wall and step give a film that flows 2-3 %
too fast, not too slow, so the viscous operator and the no-slip wall do not explain the lag. In BM1
the drive is the horizontal gradient of the hydrostatic pressure, ~h / x_N of the vertical one,
which this film does not have. Measured there (H/8, t = 20 s, 0.25 < x / x_N < 0.75, averaged over
25 steps): the horizontal pressure acceleration per particle layer, in units of g |dh/dx| of the
similarity profile, is 1.98 / 0.93 / 0.47 / 1.12 from the floor up; weighted by each layer's share
of the flux (z h - z^2 / 2) it is 0.81. The drive lands too much on the layer the wall holds, which
is where the lag is to be looked for.
"""
import math
import time

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "nusselt_film"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)

RHO = 2700.0  # kg/m^3
G = 9.81  # m/s^2
THETA = math.radians(5.0)  # rad, inclination of the plane
H = 0.5  # m, film thickness (at rest density)
DT = 0.008  # s, dt_max (huppert_bm1's step)
T_END = 2.0  # s
T_AVG = 0.25  # s, the mean speed is averaged over the steps of the last T_AVG
NX, NY = 12, 6  # particles along x and y in the periodic box
NU_RES = 1.0  # m^2/s, the resolution series
RES = (4, 8, 16, 32)  # h / r0
NU_SERIES = (10.0, 1e2, 1e3, 1e4)  # m^2/s at h / r0 = 8
TOL_FINE, TOL_NU, TOL_DT, RE_MAX = 0.005, 0.02, 0.0005, 0.1
TOL_QUICK = 0.03  # quick: the h / r0 = 8 error the full runs measured (2.6 %), not a convergence claim
ETA = 0.001  # PCISPH tolerance (mean compression): 1e-3, so that compression moves the flux by < 0.3 %


def nusselt_u(z, nu, h=H):
    """Nusselt's film velocity u(z) [m/s] at height z [m] above the plane, kinematic viscosity nu
    [m^2/s], thickness h [m]."""
    z = np.asarray(z, float)
    return G * math.sin(THETA) / nu * (h * z - 0.5 * z * z)


def nusselt_mean(nu, h=H):
    """Nusselt's mean film speed u_bar = g sin(theta) h^2 / (3 nu) [m/s]."""
    return G * math.sin(THETA) * h * h / (3.0 * nu)


def _q_of_nu(nu):
    """q of eq 3 with y = 0 for a kinematic viscosity nu [m^2/s] (gamma = 0.7; huppert_bm1)."""
    return math.log10(math.log10(nu * 1e6 + 0.7))


def scene_text(r0, nu, dt):
    hs = 2.0 * r0  # support radius
    lx, ly = NX * r0, NY * r0
    mu = nu * RHO
    return f"""
name = "nusselt_film"
[domain]
lower = [0.0, 0.0, {-3 * r0 - hs}]
upper = [{lx}, {ly}, {H + 0.5}]
periodic = [true, true, false]
gravity = [{G * math.sin(THETA)!r}, 0.0, {-G * math.cos(THETA)!r}]
[solver]
particle_spacing = {r0!r}
max_density_error = {ETA}
dt_max = {dt}
end_time = {T_END}
output_interval = {T_END}
[material]
rest_density = {RHO}
viscosity = {mu!r}
boundary_viscosity = {mu!r}
conductivity = 0.0
heat_capacity = 1000.0
[effects.conduction]
boundary_conductivity = 0.0
[effects.viscosity]
model = "seeton2006"
wall = "no_slip"
q = {_q_of_nu(nu)!r}
y = 0.0
mu_min = 1e-3
mu_max = 1e9
integration = "implicit"
pressure_coupling = "incremental"
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [{lx!r}, {ly!r}, {H}]
temperature = 300.0
[[boundary]]
type = "plane"
point = [{lx / 2!r}, {ly / 2!r}, 0.0]
normal = [0.0, 0.0, 1.0]
size = [{ly!r}, {lx!r}]
"""


def levels(quick=False):
    """The independent runs (one Dask task each in ``validate --scheduler``)."""
    res = RES[:2] if quick else RES
    lv = [{"name": f"h/{n} nu={NU_RES:g}", "series": "res", "n": n, "nu": NU_RES, "dt": DT} for n in res]
    lv += [{"name": f"h/8 nu={nu:g}", "series": "nu", "n": 8, "nu": nu, "dt": DT}
           for nu in (NU_SERIES[-1:] if quick else NU_SERIES)]
    lv += [{"name": f"h/8 nu={nu:g} dt/2", "series": "dt", "n": 8, "nu": nu, "dt": DT / 2}
           for nu in ((NU_RES,) if quick else (NU_RES, NU_SERIES[-1]))]
    return lv


def run_level(level, quick=False, backend="cpu"):
    n, nu, dt = level["n"], level["nu"], level["dt"]
    r0 = H / n
    s = Solver(sc.loads(scene_text(r0, nu, dt), {"solver.backend": backend}))
    t0 = time.perf_counter()
    means = []
    while s.t < T_END - 1e-9:
        s.step()
        if s.t >= T_END - T_AVG - 1e-9:
            means.append(float(np.mean(s.fluid_host(["v"])["v"][:, 0])))
    wall = time.perf_counter() - t0
    f = s.fluid_host(["x", "v"])
    x, v = f["x"], f["v"]
    h_vol = x.shape[0] * r0 ** 3 / (NX * r0 * NY * r0)  # m: the film's volume per area at rest density
    layer = np.clip(np.round(x[:, 2] / r0 - 0.5).astype(int), 0, None)
    zl = np.array([x[layer == k, 2].mean() for k in range(layer.max() + 1) if (layer == k).any()])
    ul = np.array([v[layer == k, 0].mean() for k in range(layer.max() + 1) if (layer == k).any()])
    d = s.diag
    return {"u_bar": float(np.mean(means)), "h_vol": float(h_vol), "z_layer": zl.tolist(), "u_layer": ul.tolist(),
            "top": float(x[:, 2].max() + 0.5 * r0), "wall": wall, "steps": s.step_count,
            "dt_mean": float(np.mean(d["dt"])), "iterations": float(np.mean(d["iterations"])),
            "cg_iterations": float(np.mean(d["cg_iterations"])), "n_fluid": s.n_fluid}


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def _metrics(lv, r):
    nu, r0 = lv["nu"], H / lv["n"]
    hv = r["h_vol"]
    ub = nusselt_mean(nu, hv)
    us = 1.5 * ub  # surface speed
    zl, ul = np.asarray(r["z_layer"]), np.asarray(r["u_layer"])
    ref = nusselt_u(zl, nu, hv)
    return {"flux_error": r["u_bar"] / ub - 1.0,
            "profile_rms": float(np.sqrt(np.mean((ul - ref) ** 2)) / us),
            "top_layer_error": float(ul[-1] / ref[-1] - 1.0),
            "top_error": r["top"] / hv - 1.0,
            "reynolds": abs(r["u_bar"]) * hv / nu,
            "nu_dt_r02": nu * r["dt_mean"] / r0 ** 2}


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    lvs = levels(quick)
    m = [_metrics(lv, r) for lv, r in zip(lvs, results)]
    names = [lv["name"] for lv in lvs]
    res = [(lv, mm) for lv, mm in zip(lvs, m) if lv["series"] == "res"]
    nus = [(lv, mm) for lv, mm in zip(lvs, m) if lv["series"] == "nu"]  # (b): nu = 1e1-1e4 at h / r0 = 8
    pairs = []  # (nu, |u_bar(dt/2) / u_bar(dt) - 1|)
    for lv, r in zip(lvs, results):
        if lv["series"] == "dt":
            base = next(rr for l2, rr in zip(lvs, results) if l2["n"] == 8 and l2["nu"] == lv["nu"] and l2["dt"] == DT)
            pairs.append((lv["nu"], abs(r["u_bar"] / base["u_bar"] - 1.0)))
    err_res = [abs(mm["flux_error"]) for _, mm in res]
    fine = res[-1][1]
    re_max = max(mm["reynolds"] for mm in m)
    nu_worst = max(abs(mm["flux_error"]) for _, mm in nus)
    dt_worst = max(p for _, p in pairs)
    if quick:
        parts = {"h/8 within 3 %": abs(fine["flux_error"]) < TOL_QUICK,
                 "nu = 1e4 within 2 %": nu_worst < TOL_NU, "dt/2 < 0.05 %": dt_worst < TOL_DT,
                 "Re < 0.1": re_max < RE_MAX}
    else:
        parts = {"h/32 within 0.5 %": abs(fine["flux_error"]) < TOL_FINE,
                 "error at h/32 <= 1/2 of h/4": err_res[-1] <= 0.5 * err_res[0],
                 "nu = 1e1-1e4 within 2 % at h/8": nu_worst < TOL_NU, "dt/2 < 0.05 %": dt_worst < TOL_DT,
                 "Re < 0.1": re_max < RE_MAX}
    ok = all(parts.values())
    run_ = ("run",)

    def col(k):
        return np.array([mm[k] for mm in m])

    def rcol(k):
        return np.array([float(r[k]) for r in results])
    nmax = max(len(r["z_layer"]) for r in results)
    zl = np.full((len(results), nmax), np.nan)
    ul = np.full((len(results), nmax), np.nan)
    for i, r in enumerate(results):
        zl[i, :len(r["z_layer"])] = r["z_layer"]
        ul[i, :len(r["u_layer"])] = r["u_layer"]
    order = None
    if len(res) > 2 and all(e > 0 for e in err_res):
        order = float(-np.polyfit(np.log([lv["n"] for lv, _ in res]), np.log(err_res), 1)[0])
    ds = xr.Dataset(
        {"flux_error": (run_, col("flux_error"), {"units": "1", "long_name": "u_bar / u_bar_Nusselt - 1 (flux error)"}),
         "profile_rms": (run_, col("profile_rms"), {"units": "1", "long_name": "RMS over layers of (u - u_Nusselt) / u_s"}),
         "top_layer_error": (run_, col("top_layer_error"), {"units": "1", "long_name": "top layer u / u_Nusselt(z) - 1"}),
         "top_error": (run_, col("top_error"), {"units": "1", "long_name": "(highest particle + r0/2) / h - 1"}),
         "reynolds": (run_, col("reynolds"), {"units": "1", "long_name": "Re = u_bar h / nu"}),
         "nu_dt_r02": (run_, col("nu_dt_r02"), {"units": "1", "long_name": "nu dt / r0^2 at the mean dt"}),
         "h_over_r0": (run_, np.array([lv["n"] for lv in lvs]), {"units": "1", "long_name": "h / r0"}),
         "nu": (run_, np.array([lv["nu"] for lv in lvs]), {"units": "m^2/s", "long_name": "kinematic viscosity"}),
         "dt_max": (run_, np.array([lv["dt"] for lv in lvs]), {"units": "s", "long_name": "dt_max of the run"}),
         "dt_mean": (run_, rcol("dt_mean"), {"units": "s", "long_name": "mean time step"}),
         "u_bar": (run_, rcol("u_bar"), {"units": "m/s", "long_name": "mean film speed over the last 0.25 s"}),
         "wall_time": (run_, rcol("wall"), {"units": "s", "long_name": "wall time of the run (stepping)"}),
         "steps": (run_, rcol("steps"), {"units": "1", "long_name": "steps"}),
         "iterations": (run_, rcol("iterations"), {"units": "1", "long_name": "mean PCISPH iterations per step"}),
         "cg_iterations": (run_, rcol("cg_iterations"), {"units": "1", "long_name": "mean CG iterations per step"}),
         "z_layer": (("run", "layer"), zl, {"units": "m", "long_name": "layer-mean height at t_end"}),
         "u_layer": (("run", "layer"), ul, {"units": "m/s", "long_name": "layer-mean u_x at t_end"}),
         "dt_half_change": (("dt_pair",), np.array([p for _, p in pairs]),
                            {"units": "1", "long_name": "|u_bar(dt/2) / u_bar(dt) - 1| at h / r0 = 8"})},
        coords={"run": names, "layer": np.arange(nmax), "dt_pair": ("dt_pair", [nu for nu, _ in pairs], {"units": "m^2/s"})},
        attrs={"case": CASE, "reference": "Nusselt 1916: u = g sin(theta) (h z - z^2/2) / nu, u_bar = g sin(theta) h^2 / (3 nu)",
               "criterion": "; ".join(parts), "criterion_parts_passed": "; ".join(f"{k}: {int(v)}" for k, v in parts.items()),
               "setup": f"rho {RHO} kg/m^3, theta 5 degrees, h {H} m, periodic {NX} x {NY} particles, no-slip plane, "
                        f"implicit viscosity (incremental coupling), dt_max {DT} s, {T_END} s from rest",
               "order_flux_error": order if order is not None else float("nan"),
               "passed": int(ok), "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    zz = np.linspace(0, 1, 50)
    ax[0].plot(2 * zz - zz * zz, zz, "k-", lw=1, label="Nusselt")  # u / u_s = 2 z/h - (z/h)^2
    for i, r in enumerate(ds.run.values):
        if ds.dt_max.sel(run=r) != DT or ds.nu.sel(run=r) != NU_RES:
            continue
        z = ds.z_layer.sel(run=r).values / H
        nu = float(ds.nu.sel(run=r))
        u = ds.u_layer.sel(run=r).values / (1.5 * nusselt_mean(nu))
        ax[0].plot(u, z, "o", ms=3, color=f"C{i}", label=str(r))
    ax[0].set_xlabel("u / u_s [-]"); ax[0].set_ylabel("z / h [-]"); ax[0].legend(fontsize=7)
    res = [r for r in ds.run.values if ds.nu.sel(run=r) == NU_RES and ds.dt_max.sel(run=r) == DT]
    n = ds.h_over_r0.sel(run=res).values
    e = np.abs(ds.flux_error.sel(run=res).values)
    ax[1].loglog(n, e, "o-", label="|flux error|, nu = 1 m^2/s")
    ax[1].loglog(n, ds.profile_rms.sel(run=res).values, "s--", label="profile RMS / u_s")
    for nn, ee, w in zip(n, e, ds.wall_time.sel(run=res).values):
        ax[1].annotate(f"{w:.0f} s", (nn, ee), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax[1].axhline(TOL_FINE, color="k", ls=":", lw=0.8)
    ax[1].set_xlabel("h / r0 [-]"); ax[1].set_ylabel("error [-]"); ax[1].legend(fontsize=7)
    nus = [r for r in ds.run.values if ds.h_over_r0.sel(run=r) == 8 and ds.dt_max.sel(run=r) == DT]
    ax[2].loglog(ds.nu_dt_r02.sel(run=nus).values, np.abs(ds.flux_error.sel(run=nus).values), "o-",
                 label="|flux error| at h / r0 = 8")
    for r in nus:
        ax[2].annotate(f"nu={float(ds.nu.sel(run=r)):g}", (float(ds.nu_dt_r02.sel(run=r)),
                       abs(float(ds.flux_error.sel(run=r)))), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax[2].axhline(TOL_NU, color="k", ls=":", lw=0.8)
    ax[2].set_xlabel("nu dt / r0^2 [-] (dt = 8 ms)"); ax[2].set_ylabel("|flux error| [-]"); ax[2].legend(fontsize=7)
    for a in ax[1:]:
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    res = [r for r in ds.run.values if float(ds.nu.sel(run=r)) == NU_RES and float(ds.dt_max.sel(run=r)) == DT]
    cells = ", ".join(f"{100 * float(ds.flux_error.sel(run=r)):+.2f} % (h/{int(ds.h_over_r0.sel(run=r))}, "
                      f"{float(ds.wall_time.sel(run=r)):.0f} s)" for r in res)
    fine = res[-1]
    nus = [r for r in ds.run.values if int(ds.h_over_r0.sel(run=r)) == 8 and float(ds.dt_max.sel(run=r)) == DT
           and float(ds.nu.sel(run=r)) != NU_RES]
    small = min(nus, key=lambda r: float(ds.nu.sel(run=r)))
    worst = max(nus, key=lambda r: abs(float(ds.flux_error.sel(run=r))))
    big = max(nus, key=lambda r: float(ds.nu.sel(run=r)))
    dtc = ", ".join(f"{100 * float(v):.2f} % (nu {float(k):g})" for k, v in zip(ds.dt_pair.values, ds.dt_half_change.values))
    s = (f"flux vs Nusselt at nu = 1 m^2/s: {cells}; profile RMS at h/{int(ds.h_over_r0.sel(run=fine))} "
         f"{100 * float(ds.profile_rms.sel(run=fine)):.2f} % of u_s; nu = {float(ds.nu.sel(run=small)):g}-"
         f"{float(ds.nu.sel(run=big)):g} m^2/s at the "
         f"8 ms step (nu dt / r0^2 up to {float(ds.nu_dt_r02.sel(run=big)):.2g}): within "
         f"{100 * abs(float(ds.flux_error.sel(run=worst))):.2f} % at h/8; dt/2 changes the flux by {dtc}; "
         f"Re <= {float(ds.reynolds.max()):.2g}"
         + ("" if int(ds.attrs["quick"]) else f"; fitted order of the flux error {float(ds.attrs['order_flux_error']):.2f}"))
    return s  # validation/readme.py prefixes a failed report's row with **FAIL**
