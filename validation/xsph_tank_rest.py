"""XSPH (Monaghan 1989) in a hydrostatic tank: how much artificial viscosity brings it to rest, and
what it costs in time and in hydrostatic accuracy.

Set-up: ``cases/stress_hydrostatic_long.toml`` (0.4 m of water in a 2-layer box, jittered start,
dt = 2 ms) at r0 = 0.04 m (1000 fluid particles) for 4 s (2000 steps). Swept: the XSPH blend
eps in {0, 0.01, 0.05, 0.1} (quick: {0, 0.05}). Recorded per eps: the largest speed over the last
second (the residual motion; sqrt(g H) = 1.98 m/s is the scale), the floor pressure against
rho0 g (depth) (relative error), the largest compression, and the wall time of the run.
Criterion (fixed before the sweep was run): at eps = 0.05 the residual v_max < 0.03 m/s and below
half of the eps = 0 value; the floor pressure within 5 % for every eps (XSPH must not spoil the
hydrostatics); compression < 5 %.
"""
import time
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "xsph_tank_rest"
# files besides volcano_sph/ this report depends on (provenance)
SOURCES = ["cases/stress_hydrostatic_long.toml", "validation/figures.py"]
ROOT = Path(__file__).resolve().parents[1]
H = 0.4


def _run(eps, backend, t_end=4.0):
    ov = {"solver.particle_spacing": 0.04, "solver.end_time": t_end, "solver.backend": backend}
    if eps > 0:
        ov["effects.xsph"] = {"epsilon": eps}
    scene = sc.load(ROOT / "cases/stress_hydrostatic_long.toml", ov)
    if eps == 0:
        scene.effects.xsph = None
    s = Solver(scene)
    s.step()  # JIT outside the timer
    t0 = time.perf_counter()
    while s.t < t_end:
        s.step()
    wall = time.perf_counter() - t0
    t = np.asarray(s.diag["t"])
    v = np.asarray(s.diag["v_max"])
    h = s.fluid_host(["x", "p"])
    z = h["x"][:, 2]
    z_top = z.max() + 0.5 * s.r0
    bottom = z < 2 * s.r0
    ref = scene.material.rest_density * 9.81 * (z_top - z[bottom])
    floor = abs(h["p"][bottom].mean() - ref.mean()) / ref.mean()
    late = t >= t_end - 1.0
    return float(v[late].max()), float(floor), float(max(s.diag["rho_err_max"][len(t) // 2:])), wall, len(t)


def run(quick=False, backend="cpu") -> xr.Dataset:
    eps = [0.0, 0.05] if quick else [0.0, 0.01, 0.05, 0.1]
    rows = [_run(e, backend) for e in eps]
    v, floor, comp, wall, steps = (np.array(c) for c in zip(*rows))
    i5 = eps.index(0.05)
    passed = int(v[i5] < 0.03 and v[i5] < 0.5 * v[0] and np.all(floor < 0.05) and np.all(comp < 0.05))
    return xr.Dataset(
        {"v_max_last_second": ("eps", v, {"units": "m s-1", "long_name": "largest fluid speed over the last 1 s"}),
         "floor_pressure_error": ("eps", floor, {"units": "1", "long_name": "|p_floor - rho0 g depth| / rho0 g depth"}),
         "compression_max": ("eps", comp, {"units": "1", "long_name": "largest compression, second half"}),
         "wall_time": ("eps", wall, {"units": "s", "long_name": "wall time of the 4 s run"}),
         "steps": ("eps", steps, {"units": "1"})},
        coords={"eps": ("eps", eps, {"units": "1", "long_name": "XSPH blend per step"})},
        attrs={"case": CASE, "reference": "rest (v = 0) and hydrostatic pressure rho0 g depth",
               "criterion": "eps = 0.05: residual v_max < 0.03 m/s and < half the eps = 0 value; floor pressure "
                            "within 5 % and compression < 5 % for every eps",
               "sqrt_gH_m_s": float(np.sqrt(9.81 * H)), "passed": passed, "backend": backend, "quick": int(quick)})


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    e = ds.eps.values
    ax[0].semilogy(e, ds.v_max_last_second, "o-")
    ax[0].axhline(0.03, color="r", ls="--", lw=0.8, label="criterion at eps = 0.05: 0.03 m/s")
    ax[0].set_ylabel("v_max, last second [m/s]"); ax[0].legend(fontsize=7)
    ax[1].plot(e, 100 * ds.floor_pressure_error, "o-"); ax[1].set_ylabel("floor pressure error [%]")
    ax[2].plot(e, ds.wall_time, "o-"); ax[2].set_ylabel("wall time of the run [s]")
    for a in ax:
        a.set_xlabel("XSPH eps [-]")
    log_ticks(ax[0])
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    v = ds.v_max_last_second
    return (f"residual v_max {float(v.sel(eps=0.0)):.2f} m/s without XSPH, {float(v.sel(eps=0.05)):.3f} m/s at "
            f"eps = 0.05; floor pressure within {100 * float(ds.floor_pressure_error.max()):.1f} % and compression "
            f"<= {100 * float(ds.compression_max.max()):.1f} % for every eps")
