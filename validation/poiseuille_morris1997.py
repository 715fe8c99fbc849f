"""Transient plane Poiseuille flow against the series solution of Morris, Fox & Zhu 1997 (J. Comput.
Phys. 136, eq 21): the viscosity operator, explicit against implicit, over the time step, and the
whole solver step in a periodic channel. Runtime: ~1 min quick, ~15 min full (2 cores).

Set-up (Morris 1997): plates at z = 0 and z = L = 1 mm (no-slip boundary particles, 2 layers, wall
term with mu_b = mu), body force F = 2e-4 m/s^2 along x, nu = 1e-6 m^2/s, rho = 1000 kg/m^3, from
rest; u_max = F L^2 / (8 nu) = 2.5e-5 m/s. The channel is periodic in x and y (``[domain] periodic
= [true, true, false]``, the solver's periodic neighbour search, volcano_sph/neighbors.py) with a
period of 4h; the plates are two ``plane`` boundaries over the whole period.
Two ways of running it:
- "explicit" / "implicit": the viscosity operator alone with the particles held fixed (the flow is
  uniform in x and y, so it does not change the configuration): the case measures the viscous
  operator and its time integration, like heat_vs_fipy measures the heat term;
- "solver": ``Solver.step()`` as a run does it (neighbour search every step, PCISPH, explicit
  Morris viscosity, integration with periodic wrap), particles moving with the flow.
Compared: u_x against the series at t = 0.05 s and t = 0.5 s at each particle's current z, RMS over
u_max. Swept: spacing r0 = L/10, L/20 (, L/40 full) with the explicit form and the solver at the
explicit limit dt_e = 0.125 (h/2)^2 / nu and the implicit form (CG to 1e-8) at 4 dt_e; and at
r0 = L/20 the step dt = dt_e x {1, 4, 16, 64} (explicit beyond its limit blows up: recorded as inf),
each with its wall time.
Criterion: the errors of all three fall with r0; at the finest r0 and t = 0.5 s, RMS <= 2 % of
u_max for each; the implicit solve stays stable and within 5 % at 64 dt_e.
"""
import math
import time

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.physics.viscosity_implicit import SCRATCH, solve
from volcano_sph.solver import Solver

CASE = "poiseuille_morris1997"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)
L, NU, F, RHO = 1e-3, 1e-6, 2e-4, 1000.0
MU = NU * RHO
UMAX = F * L * L / (8 * NU)


def series(z, t, nmax=200):
    """Morris et al. 1997 eq 21: v_x(z, t) [m/s]."""
    u = F / (2 * NU) * z * (L - z)
    for n in range(nmax):
        k = 2 * n + 1
        u -= 4 * F * L * L / (NU * math.pi ** 3 * k ** 3) * np.sin(math.pi * z * k / L) * math.exp(
            -k * k * math.pi ** 2 * NU * t / (L * L))
    return u


def _scene(r0, dt, t_end):
    h = 2 * r0
    box = 4 * h  # periodic length in x and y
    text = f"""
[domain]
lower = [0.0, 0.0, {-3 * r0 - h}]
upper = [{box}, {box}, {L + 3 * r0 + h}]
periodic = [true, true, false]
gravity = [{F}, 0.0, 0.0]
[solver]
particle_spacing = {r0}
dt_fixed = {dt}
dt_max = {dt}
end_time = {t_end}
[material]
rest_density = {RHO}
viscosity = {MU}
boundary_viscosity = {MU}
[effects.viscosity]
model = "morris1997"
wall = "no_slip"
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [{box}, {box}, {L}]
[[boundary]]
type = "plane"
point = [{box / 2}, {box / 2}, 0.0]
normal = [0.0, 0.0, 1.0]
size = [{box}, {box}]
[[boundary]]
type = "plane"
point = [{box / 2}, {box / 2}, {L}]
normal = [0.0, 0.0, -1.0]
size = [{box}, {box}]
"""
    return sc.loads(text)


def _error(s, tt):
    f = s.f
    z = s.backend.to_host(f["x"])[:, 2]
    u = s.backend.to_host(f["v"])[:, 0]
    if not np.all(np.isfinite(u)) or np.abs(u).max() > 100 * UMAX:
        return np.inf, np.inf
    e = u - series(z, tt)
    return float(np.sqrt(np.mean(e ** 2)) / UMAX), float(np.abs(e).max() / UMAX)


def _run(r0, dt, t_end, form, times):
    """Errors at ``times`` and wall time [s] of one run; ``form``: explicit | implicit | solver."""
    s = Solver(_scene(r0, dt, t_end))
    b, f = s.backend, s.f
    n = max(1, int(round(t_end / dt)))
    out = {}
    if form == "solver":
        s.step()  # JIT warm-up outside the timer, then start again from rest
        s = Solver(_scene(r0, dt, t_end))
        t0 = time.perf_counter()
        for k in range(1, n + 1):
            s.step()
            for tt in times:
                if abs(s.t - tt) < 0.5 * dt and tt not in out:
                    out[tt] = _error(s, tt)
        return out, time.perf_counter() - t0, n
    s._neighbour_search()  # positions never change: one search
    b.density(f["x"], f["m"], s.nb, s.bnd, s.h, s.s["rho"])
    for k, (c, dtp, _, _) in SCRATCH.items():
        s.s[k] = np.zeros((s.n_fluid, c) if c > 1 else (s.n_fluid,), dtp)
    mu = np.full(s.n_fluid, MU)
    f["v"][:] = 0.0
    s.dt_next = dt  # the step the implicit solve integrates over
    # JIT warm-up outside the timer (both forms), then from rest again
    b.fill_vec(s.s["a_np"], (F, 0.0, 0.0))
    b.viscosity_var(f["x"], f["v"], f["m"], s.s["rho"], mu, MU, 1, RHO, s.nb, s.bnd, s.h, s.s["a_np"])
    if form == "implicit":
        solve(s.ctx, mu, MU, 1, 1e-8, 500)
    f["v"][:] = 0.0
    t0 = time.perf_counter()
    for k in range(1, n + 1):
        b.fill_vec(s.s["a_np"], (F, 0.0, 0.0))
        if form == "implicit":
            solve(s.ctx, mu, MU, 1, 1e-8, 500)
        else:
            b.viscosity_var(f["x"], f["v"], f["m"], s.s["rho"], mu, MU, 1, RHO, s.nb, s.bnd, s.h, s.s["a_np"])
        f["v"][:] += dt * s.s["a_np"]
        t = k * dt
        for tt in times:
            if abs(t - tt) < 0.5 * dt and tt not in out:
                out[tt] = _error(s, tt)
    wall = time.perf_counter() - t0
    return out, wall, n


TIMES = [0.05, 0.5]  # s: where the error is measured
T_END = 0.5  # s
# resolution sweep: explicit at its limit dt_e, implicit at 4 dt_e (it needs no small step)
FORMS = [("explicit", 1), ("implicit", 4), ("solver", 1)]
DT_FACTORS = [1, 4, 16, 64]  # time-step sweep at r0 = L/20 (explicit beyond its limit blows up: inf)


def _res(quick):
    return [L / 10, L / 20] if quick else [L / 10, L / 20, L / 40]


def _dte(r0):
    return 0.125 * r0 ** 2 / NU  # (h/2)^2 = r0^2


def levels(quick=False):
    """The case's independent runs: the resolution sweep (form x r0) and the time-step sweep (form x
    dt factor at r0 = L/20), the tasks of ``validate --scheduler`` (validation/runner.py); ``run`` runs
    them in this order and assembles them."""
    lv = [{"name": f"{fm} r0=L/{round(L / r0)}", "sweep": "r0", "form": fm, "r0": r0, "dt": fa * _dte(r0)}
          for r0 in _res(quick) for fm, fa in FORMS]
    for fa in DT_FACTORS:
        for fm in ("explicit", "implicit"):
            if fm == "implicit" and fa == 1 or (quick and fm == "implicit" and fa == 4):
                continue  # the slowest implicit runs (they match the explicit ones there)
            lv.append({"name": f"{fm} dt={fa}dt_e", "sweep": "dt", "form": fm, "factor": fa, "r0": L / 20,
                       "dt": fa * _dte(L / 20)})
    return lv


def run_level(level, quick=False, backend="cpu"):
    """One run to T_END: RMS error / u_max at TIMES (inf: blew up) and the wall time [s]."""
    o, w, _ = _run(level["r0"], level["dt"], T_END, level["form"], TIMES)
    return dict(rms=[o.get(t, (np.inf, np.inf))[0] for t in TIMES], wall=w)


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    times, res, forms, facs = TIMES, _res(quick), FORMS, DT_FACTORS
    names = [fm for fm, _ in forms]
    rms_r = np.zeros((len(forms), len(res), len(times)))
    wall_r = np.zeros((len(forms), len(res)))
    rms_dt = np.full((len(forms), len(facs), len(times)), np.nan)
    wall_dt = np.full((len(forms), len(facs)), np.nan)
    for lv, r in zip(levels(quick), results):
        i = names.index(lv["form"])
        if lv["sweep"] == "r0":
            j = res.index(lv["r0"])
            rms_r[i, j], wall_r[i, j] = r["rms"], r["wall"]
        else:
            j = facs.index(lv["factor"])
            rms_dt[i, j], wall_dt[i, j] = r["rms"], r["wall"]
    fin = rms_r[:, -1, -1]
    ok = bool(np.all(np.diff(rms_r[:, :, -1], axis=1) < 0) and np.all(fin <= 0.02)
              and np.isfinite(rms_dt[1, -1, -1]) and rms_dt[1, -1, -1] <= 0.05)
    ds = xr.Dataset(
        {"rms_error_r0": (("form", "r0", "time"), rms_r,
                          {"units": "1", "long_name": "RMS(u - u_exact) / u_max (explicit and solver at dt_e, "
                                                      "implicit at 4 dt_e)"}),
         "wall_time_r0": (("form", "r0"), wall_r, {"units": "s", "long_name": "wall time to t = 0.5 s"}),
         "rms_error_dt": (("form", "dt_factor", "time"), rms_dt,
                          {"units": "1", "long_name": "RMS(u - u_exact) / u_max at r0 = L/20 (inf: blew up; nan: not run)"}),
         "wall_time_dt": (("form", "dt_factor"), wall_dt, {"units": "s", "long_name": "wall time to t = 0.5 s"})},
        coords={"form": [fm for fm, _ in forms], "r0": ("r0", res, {"units": "m"}),
                "time": ("time", times, {"units": "s"}),
                "dt_factor": ("dt_factor", facs, {"units": "1", "long_name": "dt / (0.125 (h/2)^2 / nu)"})},
        attrs={"case": CASE, "reference": "Morris, Fox & Zhu 1997 eq 21 (series, 200 terms)",
               "criterion": "errors fall with r0 for all three forms; at the finest r0, t = 0.5 s, RMS <= 2 % of "
                            "u_max for each; implicit stable and <= 5 % at 64x the explicit step",
               "periodic": "x and y, solver neighbour search (minimum image), period 4 h",
               "passed": int(ok), "backend": backend, "quick": int(quick), "u_max_m_s": UMAX})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    for i, fm in enumerate(ds.form.values):
        ax[0].loglog(ds.r0, ds.rms_error_r0.sel(form=fm, time=0.5), "o-", color=f"C{i}", label=fm)
        e = ds.rms_error_dt.sel(form=fm, time=0.5).values
        if np.isfinite(e).any():  # a form without a dt sweep stays out of those panels and their legends
            ax[1].loglog(ds.dt_factor, np.where(np.isfinite(e), e, np.nan), "o-", color=f"C{i}", label=fm)
            ax[2].loglog(ds.wall_time_dt.sel(form=fm), np.where(np.isfinite(e), e, np.nan), "o-", color=f"C{i}",
                         label=fm)
    ax[0].set_xlabel("r0 [m]"); ax[0].set_ylabel("RMS error / u_max at t = 0.5 s [-]")
    ax[1].set_xlabel("dt / explicit limit [-]"); ax[1].set_ylabel("RMS error / u_max at t = 0.5 s [-]")
    ax[2].set_xlabel("wall time to t = 0.5 s [s]"); ax[2].set_ylabel("RMS error / u_max at t = 0.5 s [-]")
    for a in ax:
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    e = ds.rms_error_r0.sel(time=0.5)
    forms = [str(f) for f in ds.form.values]
    falls = bool((e.diff("r0") < 0).all()) if "r0" in e.dims and ds.sizes["r0"] > 1 else False
    cells = "; ".join(" / ".join(f"{100 * float(e.sel(form=f, r0=r)):.2f}" for f in forms) + f" % at L/{L / r:.0f}"
                      for r in ds.r0.values[-2:])
    dt = ds.rms_error_dt.sel(time=0.5)
    imp = dt.sel(form="implicit").isel(dt_factor=-1)
    fac = int(ds.dt_factor[-1])
    ex = dt.sel(form="explicit").values
    blow = [int(f) for f, v in zip(ds.dt_factor.values, ex) if not np.isfinite(v)]
    return (f"RMS at t = 0.5 s {'falls' if falls else 'does NOT fall'} with r0 for all three forms "
            f"({' / '.join(forms)}): {cells}; implicit "
            + (f"stable at {fac}x the explicit step ({100 * float(imp):.2f} %)" if np.isfinite(imp) else
               f"unstable at {fac}x the explicit step")
            + (f", explicit blows up from {blow[0]}x" if blow else ", explicit stable at every step"))
