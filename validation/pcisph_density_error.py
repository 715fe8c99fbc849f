"""PCISPH compression error vs eta on a dam break, and hydrostatic pressure vs rho g h in a tank; ~1 min quick.

Swept: eta (max_density_error). Per eta: max and mean compression error per step (accepted
prediction and realised state), PCISPH iterations per step, wall time per simulated second — what
accuracy costs in time. Reference: the stopping rule itself (error <= eta whenever the iteration cap
is not hit) and the hydrostatic law p = rho0 |g| depth (bottom layer, time-averaged over the last
third of the run). Criterion: both hold, the hydrostatic error within 2 %.
"""
import time

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "pcisph_density_error"


def _tank(r0, end_time):
    from tests.scenes import TANK
    return sc.loads(TANK, {"solver.particle_spacing": r0, "solver.end_time": end_time})


def run(quick=False, backend="cpu") -> xr.Dataset:
    from tests.scenes import tiny_dam
    etas = [0.01, 0.003] if quick else [0.03, 0.01, 0.003, 0.001]
    t_end = 0.3 if quick else 1.0
    rows = []
    for eta in etas:
        s = Solver(tiny_dam(**{"solver.max_density_error": eta, "solver.end_time": t_end}), backend)
        s.step()  # JIT warm-up outside the timer
        t0 = time.perf_counter()
        while s.t < t_end:
            s.step()
        wall = time.perf_counter() - t0
        d = {k: np.asarray(v[1:]) for k, v in s.diag.items()}
        ok = d["cap_hit"] == 0
        rows.append(dict(eta=eta, err_pred_mean=d["pred_err_mean"].max(), err_pred_max=d["pred_err_max"].max(),
                         err_real_mean=d["rho_err_mean"].max(), err_real_max=d["rho_err_max"].max(),
                         iterations=d["iterations"].mean(), cap_hits=int((~ok).sum()),
                         bound_ok=bool(np.all(d["pred_err_mean"][ok] <= eta)),
                         wall_per_sim_s=wall / (s.t - d["t"][0] + d["dt"][0])))
    # hydrostatic tank
    tank_end = 0.6 if quick else 2.0
    s = Solver(_tank(0.025, tank_end), backend)
    samples = []
    while s.t < tank_end:
        s.step()
        if s.t > 2 * tank_end / 3:
            h = s.fluid_host(["x", "p"])
            z_top = h["x"][:, 2].max() + 0.5 * s.r0
            bot = h["x"][:, 2] < 2 * s.r0
            samples.append((h["p"][bot].mean(), s.rho0 * 9.81 * (z_top - h["x"][bot, 2]).mean()))
    p_sim, p_ref = np.mean(samples, axis=0)
    hydro_err = abs(p_sim - p_ref) / p_ref
    bound_ok = all(r["bound_ok"] for r in rows)
    passed = int(bound_ok and hydro_err <= 0.02)
    ds = xr.Dataset(
        {k: ("eta", [r[k] for r in rows], {"units": u, "long_name": ln}) for k, u, ln in [
            ("err_pred_mean", "1", "largest per-step mean compression error of the accepted prediction"),
            ("err_pred_max", "1", "largest per-step max compression error of the accepted prediction"),
            ("err_real_mean", "1", "largest per-step mean compression error of the committed state"),
            ("err_real_max", "1", "largest per-step max compression error of the committed state"),
            ("iterations", "1", "mean PCISPH iterations per step"),
            ("cap_hits", "1", "steps that hit the iteration cap"),
            ("wall_per_sim_s", "s", "wall time per simulated second")]},
        coords={"eta": ("eta", etas, {"units": "1", "long_name": "max_density_error"})},
        attrs={"case": CASE, "reference": "stopping rule; hydrostatic p = rho0 g depth",
               "criterion": "mean compression error <= eta whenever the cap is not hit; |p_bottom/p_ref - 1| <= 0.02",
               "hydrostatic_p_sim_Pa": float(p_sim), "hydrostatic_p_ref_Pa": float(p_ref),
               "hydrostatic_rel_error": float(hydro_err), "error_bound_ok": int(bound_ok),
               "passed": passed, "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].loglog(ds.eta, ds.err_pred_mean, "o-", label="mean (accepted)")
    ax[0].loglog(ds.eta, ds.err_real_mean, "s--", label="mean (committed)")
    ax[0].loglog(ds.eta, ds.eta, "k:", label="eta")
    ax[0].set_xlabel("eta"); ax[0].set_ylabel("compression error"); ax[0].legend()
    ax[1].semilogx(ds.eta, ds.wall_per_sim_s, "o-")
    ax[1].set_xlabel("eta"); ax[1].set_ylabel("wall s per simulated s")
    fig.suptitle(f"{CASE}: hydrostatic error {ds.attrs['hydrostatic_rel_error']:.1%}, passed={ds.attrs['passed']}")
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)
