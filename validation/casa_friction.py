"""CASA (Fig 7 of Zhang et al. 2017): lava rushing down a mountain with and without ground friction.

Runs ``cases/casa.toml`` twice from the same start: with its friction factor lambda (eq 8-9) and with
lambda = 0 (collision only, eq 6). Recorded per 0.1 s: the front extent (98th percentile of the lava's
horizontal distance from the volcano axis) [m], the front speed [m/s], the largest lava speed [m/s],
leaks (lava particles more than r0 below the terrain surface), and each run's wall time.
Criterion (the paper's claim, Fig 7): ground friction slows the lava down: the friction run's
extent is smaller at the end, its lava comes to rest (v_max < 0.5 m/s at the end), neither run
leaks through the mountain, and neither reaches the domain's side faces (the domain is 24 m wide so
the frictionless front, ~9 m from the axis at 2 s, is measured free and not against a clamp). No reference solution exists for this scene: the direction is checked
and the size reported.
"""
import math
import time
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver
from volcano_sph.terrain import bilinear, terrain_of

CASE = "casa_friction"
SOURCES = ["cases/casa.toml", "validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)
ROOT = Path(__file__).resolve().parents[1]


def _run(lam, quick, backend):
    ov = {"effects.friction.coefficient": lam, "solver.backend": backend}
    t_end = 2.0  # the friction run is at rest by ~1.5 s; the frictionless one is ~9 m out at 2 s
    ov["solver.end_time"] = t_end
    if quick:
        ov["solver.particle_spacing"] = 0.06
    scene = sc.load(ROOT / "cases" / "casa.toml", ov)
    b = scene.boundary[0]
    H, cell, origin = terrain_of(b, scene)
    axis = np.array([origin[0] + 0.5 * (H.shape[1] - 1) * cell, origin[1] + 0.5 * (H.shape[0] - 1) * cell])
    s = Solver(scene)
    r0 = scene.solver.particle_spacing
    rows = []
    next_t = 0.0
    t0 = time.perf_counter()
    while True:
        if s.t >= next_t - 1e-12:
            x = s.fluid_host(["x"])["x"]
            rad = np.hypot(x[:, 0] - axis[0], x[:, 1] - axis[1])
            hz, _, _ = bilinear(H, cell, x[:, 0] - origin[0], x[:, 1] - origin[1])
            leaks = int(np.sum(x[:, 2] < origin[2] + hz - r0))
            v = s.fluid_host(["v"])["v"]
            lo, hi = np.asarray(scene.domain.lower), np.asarray(scene.domain.upper)
            face = float(min((x[:, :2] - lo[:2]).min(), (hi[:2] - x[:, :2]).min()))  # nearest side face [m]
            rows.append((s.t, float(np.percentile(rad, 98)), float(np.linalg.norm(v, axis=1).max()), leaks, face,
                         s.n_clamped_total))
            next_t += 0.1
        if s.t >= t_end - 1e-12:
            break
        s.step()
    return np.array(rows), time.perf_counter() - t0, s


def run(quick=False, backend="cpu") -> xr.Dataset:
    lam = sc.load(ROOT / "cases" / "casa.toml").effects.friction.coefficient
    fr, w_fr, s_fr = _run(lam, quick, backend)
    nf, w_nf, s_nf = _run(0.0, quick, backend)
    n = min(len(fr), len(nf))
    fr, nf = fr[:n], nf[:n]
    t = fr[:, 0]
    ext = np.stack([fr[:, 1], nf[:, 1]])
    speed = np.gradient(ext, t, axis=1)
    vmax = np.stack([fr[:, 2], nf[:, 2]])
    leaks = np.stack([fr[:, 3], nf[:, 3]]).astype(int)
    face = np.stack([fr[:, 4], nf[:, 4]])
    clamped = np.stack([fr[:, 5], nf[:, 5]]).astype(int)
    h = s_fr.h
    # neither run may touch the domain: otherwise "friction shortens the flow" compares with a clamp
    free = bool(face.min() > h and clamped.max() == 0)
    passed = int(ext[0, -1] < ext[1, -1] and vmax[0, -1] < 0.5 and leaks.max() == 0 and free)
    ds = xr.Dataset(
        {"extent": (("run", "time"), ext, {"units": "m", "long_name": "front extent from the volcano axis (98th pct)"}),
         "front_speed": (("run", "time"), speed, {"units": "m s-1", "long_name": "d extent / dt"}),
         "v_max": (("run", "time"), vmax, {"units": "m s-1", "long_name": "largest lava speed"}),
         "leaks": (("run", "time"), leaks, {"units": "1", "long_name": "lava particles > r0 below the terrain"}),
         "face_distance": (("run", "time"), face, {"units": "m", "long_name": "nearest lava particle's distance "
                                                   "to a side face of the domain"}),
         "n_clamped": (("run", "time"), clamped, {"units": "1", "long_name": "clamps at the domain faces so far"}),
         "wall_time": ("run", [w_fr, w_nf], {"units": "s"}),
         "steps": ("run", [s_fr.step_count, s_nf.step_count], {"units": "1"}),
         "lambda": ("run", [lam, 0.0], {"units": "1", "long_name": "friction factor of eq 9"})},
        coords={"run": ["friction", "no_friction"], "time": ("time", t, {"units": "s"})},
        attrs={"case": CASE, "reference": "none (qualitative claim of the paper's Fig 7)",
               "criterion": "with friction the final extent is smaller, the lava comes to rest (v_max < 0.5 m/s), "
                            "no leaks through the mountain in either run, and neither run comes within h of a "
                            "side face of the domain or is clamped there",
               "domain_free": int(free),
               "passed": passed, "backend": backend, "quick": int(quick),
               "n_fluid": s_fr.n_fluid, "n_mountain": s_fr.n_boundary,
               "particle_spacing_m": s_fr.r0})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import title
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    for r in ds.run.values:
        d = ds.sel(run=r)
        lab = f"{r} (lambda={float(d['lambda']):g}): final {float(d.extent[-1]):.2f} m, {float(d.wall_time):.0f} s wall"
        ax[0].plot(ds.time, d.extent, label=lab)
        ax[1].plot(ds.time, d.front_speed, label=r)
        ax[2].plot(ds.time, d.v_max, label=r)
    ax[0].set_ylabel("front extent [m]"); ax[1].set_ylabel("front speed [m/s]"); ax[2].set_ylabel("max speed [m/s]")
    for a in ax:
        a.set_xlabel("t [s]"); a.legend(fontsize=7)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    ext = ds.extent.isel(time=-1)
    lam = float(ds["lambda"].sel(run="friction"))
    return (f"final extent {float(ext.sel(run='friction')):.2f} m with lambda = {lam:g} vs "
            f"{float(ext.sel(run='no_friction')):.2f} m without at t = {float(ds.time[-1]):.1f} s; v_max at the end "
            f"{float(ds.v_max.sel(run='friction').isel(time=-1)):.2f} m/s with friction; {int(ds.leaks.max())} leaks")
