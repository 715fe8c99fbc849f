"""Time per fluid particle per step (total and per stage) for the dam break vs particle count.

JIT warm-up runs outside the timer; the GPU is synchronised at each stage boundary by the solver's
timers. Writes benchmarks/results/bench_<backend>.nc (xarray) and prints a table.
Usage: python -m benchmarks.bench_step --counts 10000 30000 100000 300000 [--backend cpu|cuda]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

ROOT = Path(__file__).resolve().parents[1]


def dam_break_with(n_fluid):
    """The shipped dam break with the spacing chosen for ~n_fluid particles (column 0.5 x 0.2 x 1 m)."""
    r0 = (0.5 * 0.2 * 1.0 / n_fluid) ** (1 / 3)
    return sc.load(ROOT / "cases/dam_break.toml", {"solver.particle_spacing": float(r0),
                                                   "domain.lower": [-0.1, -0.1, -0.1]})


# hot fluid (1400 K) on 300 K walls, so heat really flows into the walls and the heat stage's active
# set (physics/conduction_cleary1999.py) holds the walls the fluid touches plus the layers it heats;
# the phase thresholds keep the fluid liquid (the state-transition stage still runs every step)
THERMAL = {"effects.conduction": {"boundary_conductivity": 2.0}, "material.conductivity": 1.5,
           "effects.phase": {"T_solidify": 250.0, "T_melt": 260.0}, "fluid[0].temperature": 1400.0}


def bench(n, backend="cpu", steps=20, warm=3, thermal=False, active_set=True, t_spread=0.0):
    scene = dam_break_with(n)
    if thermal:  # heat transfer + state transition on top (the paper's Table 2 reports their share)
        th = dict(THERMAL)
        th["effects.conduction"] = {**th["effects.conduction"], "active_set": active_set}
        scene = sc.load(ROOT / "cases/dam_break.toml", {"solver.particle_spacing": scene.solver.particle_spacing,
                                                       "domain.lower": [-0.1, -0.1, -0.1], **th})
    state = None
    if thermal and t_spread > 0:  # every fluid pair at a different temperature: no pair is skipped
        from volcano_sph.solver import initial_state
        state = initial_state(scene)
        rng = np.random.default_rng(1)
        state.fluid["T"] = state.fluid["T"] + rng.uniform(-t_spread, t_spread, len(state.fluid["T"]))
    s = Solver(scene, backend, state=state)
    for _ in range(warm):  # JIT compile and first-touch outside the timer
        s.step()
    for k in s.timers:
        s.timers[k] = 0.0
    its = []
    t0 = time.perf_counter()
    for _ in range(steps):
        its.append(s.step()["iterations"])
    wall = time.perf_counter() - t0
    per = {k: v / steps / s.n_fluid * 1e6 for k, v in s.timers.items()}
    return dict(n_fluid=s.n_fluid, n_boundary=s.n_boundary, us_per_particle_step=wall / steps / s.n_fluid * 1e6,
                iterations=float(np.mean(its)), stages_us=per, device=s.backend.device)


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000, 100_000, 300_000])
    p.add_argument("--backend", default="cpu")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--thermal", action="store_true", help="add heat transfer and state transition")
    p.add_argument("--no-active-set", action="store_true",
                   help="with --thermal: update every boundary particle's temperature every step")
    p.add_argument("--t-spread", type=float, default=0.0,
                   help="with --thermal: fluid starts at 1400 K +- this [K] (uniform random), so every pair "
                        "carries heat (the equal-temperature skip of the heat term never applies)")
    a = p.parse_args(argv)
    rows = []
    for n in a.counts:
        r = bench(n, a.backend, a.steps, thermal=a.thermal, active_set=not a.no_active_set, t_spread=a.t_spread)
        rows.append(r)
        print(f"{r['n_fluid']:>8d} fluid {r['n_boundary']:>8d} boundary  {r['us_per_particle_step']:7.3f} us/particle/step"
              f"  {r['iterations']:.1f} it/step  " + " ".join(f"{k}={v:.3f}" for k, v in r["stages_us"].items())
              + (f"  heat+state share {(r['stages_us'].get('heat', 0) + r['stages_us'].get('state_transition', 0)) / r['us_per_particle_step']:.1%}"
                 if a.thermal else ""), flush=True)
    import xarray as xr
    stages = list(rows[0]["stages_us"])
    ds = xr.Dataset(
        {"us_per_particle_step": ("n", [r["us_per_particle_step"] for r in rows], {"units": "us"}),
         "iterations": ("n", [r["iterations"] for r in rows], {"units": "1"}),
         "n_boundary": ("n", [r["n_boundary"] for r in rows], {"units": "1"}),
         "stage_us_per_particle_step": (("n", "stage"), [[r["stages_us"][k] for k in stages] for r in rows],
                                        {"units": "us"})},
        coords={"n": ("n", [r["n_fluid"] for r in rows], {"long_name": "fluid particles"}), "stage": stages},
        attrs={"device": rows[0]["device"], "backend": a.backend,
               "scene": "cases/dam_break.toml" + (" + conduction + phase" if a.thermal else ""),
               "rows": json.dumps(rows)})
    out = ROOT / "benchmarks" / "results"
    out.mkdir(exist_ok=True)
    ds.attrs["heat_active_set"] = int(not a.no_active_set)
    ds.attrs["t_spread_K"] = a.t_spread
    ds.to_netcdf(out / f"bench_{a.backend}{'_thermal' if a.thermal else ''}{'_full_heat' if a.no_active_set else ''}"
                       f"{'_tspread' if a.t_spread > 0 else ''}.nc")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
