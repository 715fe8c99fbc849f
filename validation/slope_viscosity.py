"""Lava on a slope (Fig 6 of Zhang et al. 2017): constant against temperature-dependent viscosity.

Runs ``cases/slope.toml`` twice from the same start: (a) Seeton viscosity (eq 3, Fuji 1707 basalt
preset, clamped at the scene's mu_max) and (b) constant mu = mu(T0) = the scene's material.viscosity.
Recorded per output time: front position along the slope (98th percentile of the particles'
down-slope coordinate) [m], mean lava temperature [K], mean mu [Pa s], and the wall time of each
run. Reported: the front speed over the last third of the run for both and the slow-down
1 - v_dynamic / v_constant.
Criterion (what the paper shows qualitatively): the lava cools (mean T falls), its viscosity rises,
and the dynamic-viscosity front is slower than the constant one over the last third of the run.
Not a reference solution: no published number exists for this set-up; the claim checked is the
direction and the size is reported.
"""
import math
import time
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "slope_viscosity"
# files besides volcano_sph/ this report depends on (provenance)
SOURCES = ["cases/slope.toml", "validation/figures.py"]
ROOT = Path(__file__).resolve().parents[1]
THETA = math.radians(25.0)


def _run(overrides, t_end, every):
    s = Solver(sc.load(ROOT / "cases" / "slope.toml", overrides))
    vis = next(e for e in s.effects if e.key == "viscosity")
    tdir = np.array([math.cos(THETA), 0.0, -math.sin(THETA)])
    rows = []
    t0 = time.perf_counter()
    next_t = 0.0
    while True:
        if s.t >= next_t - 1e-12:
            h = s.fluid_host(["x", "T"])
            # mu of the temperatures now, from the effect's own eq 3 (the solver's mu field is filled
            # only inside a step, so at t = 0 it still reads 0 and "mu rises" would compare with 0)
            mu = float(np.mean(vis.mu_of(h["T"]))) if hasattr(vis, "mu_of") else s.scene.material.viscosity
            rows.append((s.t, float(np.percentile(h["x"] @ tdir, 98)), float(np.mean(h["T"])), mu))
            next_t += every
        if s.t >= t_end - 1e-12:
            break
        s.step()
    return np.array(rows), time.perf_counter() - t0, s.step_count


def run(quick=False, backend="cpu") -> xr.Dataset:
    t_end = 1.0 if quick else 2.0
    every = 0.05
    base = {"solver.end_time": t_end, "solver.backend": backend}
    if quick:  # 1.5x coarser: ~3.4x fewer particles and a 2.25x larger explicit viscous step (CI)
        base["solver.particle_spacing"] = 0.03
    dyn, w_dyn, n_dyn = _run(dict(base), t_end, every)
    const, w_const, n_const = _run({**base,
                                    "effects.viscosity": {"model": "morris1997", "wall": "no_slip"}}, t_end, every)
    n = min(len(dyn), len(const))
    dyn, const = dyn[:n], const[:n]
    t = dyn[:, 0]
    last = t >= t[-1] - t_end / 3
    v_dyn = np.polyfit(t[last], dyn[last, 1], 1)[0]
    v_const = np.polyfit(t[last], const[last, 1], 1)[0]
    slowdown = 1.0 - v_dyn / v_const if v_const > 0 else float("nan")
    cooled = dyn[-1, 2] < dyn[0, 2] - 1.0
    mu_rose = dyn[0, 3] > 0 and dyn[-1, 3] > 1.05 * dyn[0, 3]  # from the start's mu(T0), not from 0
    passed = int(cooled and mu_rose and v_dyn < v_const)
    run_dim = ["dynamic", "constant"]
    ds = xr.Dataset(
        {"front": (("run", "time"), np.stack([dyn[:, 1], const[:, 1]]),
                   {"units": "m", "long_name": "front position along the slope (98th percentile)"}),
         "T_mean": (("run", "time"), np.stack([dyn[:, 2], const[:, 2]]), {"units": "K", "long_name": "mean lava temperature"}),
         "mu_mean": (("run", "time"), np.stack([dyn[:, 3], const[:, 3]]), {"units": "Pa s", "long_name": "mean viscosity"}),
         "front_speed_last_third": ("run", [v_dyn, v_const], {"units": "m s-1"}),
         "wall_time": ("run", [w_dyn, w_const], {"units": "s", "long_name": "wall time of the run"}),
         "steps": ("run", [n_dyn, n_const], {"units": "1"}),
         "slowdown": ((), slowdown, {"units": "1", "long_name": "1 - v_dynamic / v_constant (last third)"})},
        coords={"run": run_dim, "time": ("time", t, {"units": "s"})},
        attrs={"case": CASE, "reference": "none (qualitative claim of the paper's Fig 6)",
               "criterion": "the lava cools, its mean viscosity rises and the dynamic-viscosity front is slower "
                            "than the constant-viscosity front over the last third of the run",
               "passed": passed, "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    for r in ds.run.values:
        d = ds.sel(run=r)
        ax[0].plot(ds.time, d.front, label=f"{r} ({float(d.wall_time):.0f} s wall)")
        ax[1].plot(ds.time, d.T_mean, label=r)
        ax[2].semilogy(ds.time, d.mu_mean, label=r)
    ax[0].set_ylabel("front along slope [m]"); ax[1].set_ylabel("mean T [K]"); ax[2].set_ylabel("mean mu [Pa s]")
    for a in ax:
        a.set_xlabel("t [s]"); a.legend(fontsize=7)
    ax[0].legend(fontsize=7, title=f"dynamic front {100 * float(ds.slowdown):.0f} % slower (last third)",
                 title_fontsize=7)
    log_ticks(ax[2])
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    v = ds.front_speed_last_third.sel(run=["dynamic", "constant"]).values
    fr = ds.front.sel(run=["dynamic", "constant"]).isel(time=-1).values
    mode = "quick" if int(ds.attrs.get("quick", 0)) else "full"
    return (f"dynamic front {100 * float(ds.slowdown):.0f} % slower over the last third of the {mode} "
            f"{float(ds.time[-1]):.1f} s run ({v[0]:.3f} vs {v[1]:.3f} m/s; front at {fr[0]:.3f} vs {fr[1]:.3f} m)")
