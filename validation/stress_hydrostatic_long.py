"""The long hydrostatic hard case: ``cases/stress_hydrostatic_long.toml`` held at rest for 6,000 steps.

Set-up: the scene as shipped (0.4 m of water in a 2-layer box, r0 = 0.02 m: 8000 fluid particles,
dt = 2 ms, XSPH eps = 0.05, start jittered by 0.1 r0), 6,000 steps (12 s), loading = the first 2000
steps. Quick: r0 = 0.04 m (1000 fluid particles), 1500 steps (3 s), loading = the first 750 (at this
spacing v_max is below 0.025 m/s from step 750 on). Recorded per step: t, v_max, the largest and mean
compression and the PCISPH iterations; at the end: clamped particles over the run and the smallest
distance of a fluid particle to the inner wall faces.
The full run was 20,000 steps (40 s) until 2026-12-16. In that run (revision 2986965) the largest
speed after loading came at step 3102 (0.0697 m/s) and the largest compression at step 5750 (1.44 %);
steps 6,000-20,000 stayed below both, but only just: a burst of 0.0685 m/s (98 % of the maximum) at
step 17827, compression 1.43 %. The typical residual speed decays: the mean of v_max per 2,000 steps
falls 0.031, 0.025, 0.012 m/s, then stays at 0.007-0.011 m/s, so the mean after loading over 6,000
steps (0.028 m/s) is twice that over 20,000 (0.014 m/s). 6,000 steps keep the worst seen at 30 % of
the cost, which brings the whole full-mode validation under its 45 min budget (with 8,000 steps it
took 46 min on a loaded machine); what they give up is a leak or burst that only starts after 12 s.
Criterion: after loading v_max < 0.05 sqrt(g H) and the largest compression < 5 %,
no particle clamped over the run, every particle inside the inner wall faces at the end.
"""
import time
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

SOURCES = ["cases/stress_hydrostatic_long.toml", "validation/figures.py"]
CASE = "stress_hydrostatic_long"
ROOT = Path(__file__).resolve().parents[1]
G = 9.81


def run(quick=False, backend="cpu") -> xr.Dataset:
    steps, loading = (1500, 750) if quick else (6000, 2000)
    ov = {"solver.backend": backend}
    if quick:
        ov["solver.particle_spacing"] = 0.04
    scene = sc.load(ROOT / "cases" / f"{CASE}.toml", ov)
    dt = scene.solver.dt_max
    scene.solver.end_time = steps * dt
    s = Solver(scene)
    t0 = time.perf_counter()
    for _ in range(steps):
        s.step()
    wall = time.perf_counter() - t0
    d = {k: np.asarray(s.diag[k], float) for k in ("t", "v_max", "rho_err_max", "rho_err_mean", "iterations")}
    b = scene.boundary[0]
    lo, hi = np.asarray(b.lower, float), np.asarray(b.upper, float)
    x = s.fluid_host(["x"])["x"]
    dmin = float(np.min(np.minimum(x - lo, hi - x)))
    fl = scene.fluid[0]
    H = float(fl.upper[2] - fl.lower[2])
    sqrt_gh = float(np.sqrt(G * H))
    late = slice(loading, None)
    v_late, v_mean = float(d["v_max"][late].max()), float(d["v_max"][late].mean())
    comp = float(d["rho_err_max"][late].max())
    passed = int(v_late < 0.05 * sqrt_gh and comp < 0.05 and s.n_clamped_total == 0 and dmin > 0.0)
    return xr.Dataset(
        {"t": ("step", d["t"], {"units": "s"}),
         "v_max": ("step", d["v_max"], {"units": "m s-1", "long_name": "largest fluid speed"}),
         "rho_err_max": ("step", d["rho_err_max"], {"units": "1", "long_name": "largest compression"}),
         "rho_err_mean": ("step", d["rho_err_mean"], {"units": "1", "long_name": "mean compression"}),
         "iterations": ("step", d["iterations"], {"units": "1", "long_name": "PCISPH iterations"})},
        attrs={"case": CASE, "reference": "rest (v = 0), no leak through the walls",
               "scene": f"cases/{CASE}.toml ({s.n_fluid} fluid + {s.n_boundary} boundary, r0 = {s.r0:g} m, "
                        f"dt = {dt * 1e3:g} ms, XSPH eps {scene.effects.xsph.epsilon:g}, "
                        f"jitter {scene.solver.jitter:g} r0)",
               "criterion": f"after loading (step {loading} on) v_max < 0.05 sqrt(g H) and compression < 5 %, "
                            "no clamping, every particle inside the inner wall faces",
               "steps": int(steps), "n_fluid": int(s.n_fluid), "particle_spacing_m": float(s.r0),
               "n_clamped_total": int(s.n_clamped_total), "loading_steps": loading,
               "v_max_after_loading_m_s": v_late, "v_max_mean_after_loading_m_s": v_mean,
               "compression_max_after_loading": comp, "sqrt_gH_m_s": sqrt_gh,
               "final_min_distance_to_inner_wall_faces_m": dmin, "steps_wall_time_s": float(wall),
               "passed": passed, "backend": backend, "quick": int(quick)})


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    ax[0].semilogy(ds.t, ds.v_max, lw=0.5,
                   label=f"v_max (after loading <= {ds.attrs['v_max_after_loading_m_s']:.3f} m/s)")
    ax[0].axhline(0.05 * ds.attrs["sqrt_gH_m_s"], color="r", ls="--", lw=0.8, label="0.05 sqrt(g H)")
    ax[0].axvline(float(ds.t[ds.attrs["loading_steps"]]), color="k", ls=":", lw=0.8,
                  label=f"end of loading (step {ds.attrs['loading_steps']} of {ds.attrs['steps']})")
    ax[0].set_xlabel("t [s]"); ax[0].set_ylabel("v_max [m/s]"); ax[0].legend(fontsize=7)
    ax[1].plot(ds.t, 100 * ds.rho_err_max, lw=0.5, label="max")
    ax[1].plot(ds.t, 100 * ds.rho_err_mean, lw=0.5, label="mean")
    ax[1].set_xlabel("t [s]"); ax[1].set_ylabel("compression [%]"); ax[1].legend(fontsize=7)
    log_ticks(ax[0])
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    a = ds.attrs
    return (f"{a['steps']:,} steps at r0 = {a['particle_spacing_m'] * 1e3:g} mm: v_max <= "
            f"{a['v_max_after_loading_m_s']:.3f} m/s after loading (step {a['loading_steps']:,} on), mean "
            f"{a['v_max_mean_after_loading_m_s']:.3f} m/s; compression <= {100 * a['compression_max_after_loading']:.2f} %; "
            f"{a['n_clamped_total']} clamped; "
            + ("no leaks" if a["final_min_distance_to_inner_wall_faces_m"] > 0 else "particles outside the walls"))
