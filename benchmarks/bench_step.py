"""Time per fluid particle per step (total and per stage) of the dam break over a whole run, vs
particle count.

Each repeat is a whole run of the scene (cases/dam_break.toml: the column collapses, runs up the
far wall and splashes, to its end time 1.0 s; ``--end-time`` shortens it), so the measured cost
includes the splash, not only the quiet first steps. Only the stepping loop is timed; the setup
(scene, sampling, neighbour structures) and the JIT compile (or its cache load, one throw-away step
first) are timed apart and reported separately. Repeats: median with min and max; machines here
vary +-30 % between sittings, so compare numbers of one sitting only (for SPlisHSPlasH side by side:
benchmarks/bench_peer.py). The GPU is synchronised at each stage boundary by the solver's timers.
Writes benchmarks/results/bench_<backend>[_thermal...].nc (xarray) and prints a table; the README's
performance block is generated from it (validation/readme.py).
Usage: python -m benchmarks.bench_step --counts 10000 30000 100000 [--repeats 3] [--backend cpu|cuda]
"""
from __future__ import annotations

import argparse
import json
import sys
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


def bench(n, backend="cpu", repeats=3, end_time=None, thermal=False, active_set=True, t_spread=0.0):
    """``repeats`` whole runs of the dam break at ~n fluid particles; returns a row: the median repeat's
    per-stage cost, median / min / max of the total, setup and JIT times, every repeat."""
    import copy
    scene = dam_break_with(n)
    if thermal:  # heat transfer + state transition on top (the paper's Table 2 reports their share)
        th = dict(THERMAL)
        th["effects.conduction"] = {**th["effects.conduction"], "active_set": active_set}
        scene = sc.load(ROOT / "cases/dam_break.toml", {"solver.particle_spacing": scene.solver.particle_spacing,
                                                       "domain.lower": [-0.1, -0.1, -0.1], **th})
    end = float(end_time if end_time is not None else scene.solver.end_time)
    state = None
    if thermal and t_spread > 0:  # every fluid pair at a different temperature: no pair is skipped
        from volcano_sph.solver import initial_state
        state = initial_state(scene)
        rng = np.random.default_rng(1)
        state.fluid["T"] = state.fluid["T"] + rng.uniform(-t_spread, t_spread, len(state.fluid["T"]))
    t0 = time.perf_counter()
    w = Solver(scene, backend, state=copy.deepcopy(state))
    t1 = time.perf_counter()
    w.step()  # JIT compile (or cache load) and first touch, on a throw-away solver
    jit = time.perf_counter() - t1
    del w
    reps = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        s = Solver(scene, backend, state=copy.deepcopy(state))
        setup = time.perf_counter() - t0
        for k in s.timers:
            s.timers[k] = 0.0
        its, dts = [], []
        t0 = time.perf_counter()
        while s.t < end - 1e-12:
            r = s.step()
            its.append(r["iterations"])
            dts.append(r["dt"])
        wall = time.perf_counter() - t0
        steps = len(its)
        reps.append(dict(wall_s=wall, steps=steps, t_sim=float(s.t), setup_s=setup,
                         us_per_particle_step=wall / steps / s.n_fluid * 1e6,
                         iterations=float(np.mean(its)), iterations_max=int(np.max(its)), dt_mean=float(np.mean(dts)),
                         stages_us={k: v / steps / s.n_fluid * 1e6 for k, v in s.timers.items()}))
    us = np.array([r["us_per_particle_step"] for r in reps])
    # the median repeat (the lower one of the middle two for an even count): its total and its
    # stages are one run's, so the stages add up to the total
    med = reps[int(np.argsort(us, kind="stable")[(len(us) - 1) // 2])]
    return dict(n_fluid=s.n_fluid, n_boundary=s.n_boundary, us_per_particle_step=med["us_per_particle_step"],
                us_min=float(us.min()), us_max=float(us.max()), iterations=med["iterations"],
                iterations_max=med["iterations_max"], steps=med["steps"], t_sim=med["t_sim"], dt_mean=med["dt_mean"],
                stages_us=med["stages_us"], jit_s=jit, setup_s=float(np.median([r["setup_s"] for r in reps])),
                repeats=len(reps), runs=reps, device=s.backend.device)


def _threads():
    import numba
    return int(numba.get_num_threads())


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000, 100_000])
    p.add_argument("--backend", default="cpu")
    p.add_argument("--repeats", type=int, nargs="+", default=[3],
                   help="whole runs per count (median, min and max reported): one value, or one per count")
    p.add_argument("--end-time", type=float, default=None, help="simulated end [s] (default: the scene's, 1.0 s)")
    p.add_argument("--thermal", action="store_true", help="add heat transfer and state transition")
    p.add_argument("--no-active-set", action="store_true",
                   help="with --thermal: update every boundary particle's temperature every step")
    p.add_argument("--t-spread", type=float, default=0.0,
                   help="with --thermal: fluid starts at 1400 K +- this [K] (uniform random), so every pair "
                        "carries heat (the equal-temperature skip of the heat term never applies)")
    a = p.parse_args(argv)
    if len(a.repeats) not in (1, len(a.counts)) or min(a.repeats) < 1:
        print(f"error: --repeats: one value or one per count ({len(a.counts)}), each >= 1", file=sys.stderr)
        return 2
    reps = a.repeats * len(a.counts) if len(a.repeats) == 1 else a.repeats
    rows = []
    for n, nrep in zip(a.counts, reps):
        r = bench(n, a.backend, nrep, a.end_time, thermal=a.thermal, active_set=not a.no_active_set,
                  t_spread=a.t_spread)
        rows.append(r)
        print(f"{r['n_fluid']:>8d} fluid {r['n_boundary']:>8d} boundary  {r['us_per_particle_step']:7.3f} us/particle/step"
              f" (min {r['us_min']:.3f}, max {r['us_max']:.3f}; {r['steps']} steps to {r['t_sim']:.2f} s; setup "
              f"{r['setup_s']:.1f} s, JIT {r['jit_s']:.1f} s)  {r['iterations']:.1f} it/step  " + " ".join(f"{k}={v:.3f}" for k, v in r["stages_us"].items())
              + (f"  heat+state share {(r['stages_us'].get('heat', 0) + r['stages_us'].get('state_transition', 0)) / r['us_per_particle_step']:.1%}"
                 if a.thermal else ""), flush=True)
    import xarray as xr

    from volcano_sph import provenance as pv
    stages = list(rows[0]["stages_us"])
    ds = xr.Dataset(
        {"us_per_particle_step": ("n", [r["us_per_particle_step"] for r in rows],
                                  {"units": "us", "long_name": "wall time per fluid particle-step, the median repeat (lower middle for even counts)"}),
         "us_per_particle_step_min": ("n", [r["us_min"] for r in rows], {"units": "us"}),
         "us_per_particle_step_max": ("n", [r["us_max"] for r in rows], {"units": "us"}),
         "steps": ("n", [r["steps"] for r in rows], {"units": "1", "long_name": "steps of the whole run"}),
         "setup_s": ("n", [r["setup_s"] for r in rows], {"units": "s", "long_name": "solver setup (not timed in the step cost)"}),
         "jit_s": ("n", [r["jit_s"] for r in rows], {"units": "s", "long_name": "first step: JIT or cache load (not timed)"}),
         "iterations": ("n", [r["iterations"] for r in rows], {"units": "1"}),
         "n_boundary": ("n", [r["n_boundary"] for r in rows], {"units": "1"}),
         "stage_us_per_particle_step": (("n", "stage"), [[r["stages_us"][k] for k in stages] for r in rows],
                                        {"units": "us"})},
        coords={"n": ("n", [r["n_fluid"] for r in rows], {"long_name": "fluid particles"}), "stage": stages},
        attrs={"device": rows[0]["device"], "backend": a.backend, "repeats": " ".join(map(str, reps)),
               "timed": "whole runs to the end time, stepping loop only (setup and JIT apart)",
               "end_time_s": rows[0]["t_sim"], "git_rev": pv.git_rev(), "numba_threads": _threads(),
               "source_hash": pv.source_hash(pv.package_files() + ["benchmarks/bench_step.py"]),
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
