"""Whole-run cost per particle-step from 10k to 1M fluid particles at a fixed resolution (issue 15, item 4).

    python -m benchmarks.bench_weak [--counts 10000 100000 300000 1000000] [--repeats 3 3 1 1]
                                    [--end-time 0.55] [--base 10000]

What is scaled, and why. The dam break of cases/dam_break.toml (a column 0.5 m long in x and 1 m
high, in a 1.6 m tank) keeps the spacing r0 of the ``--base`` count (10k: r0 = 21.5 mm) and is
widened in y: column and tank are 0.2 k m wide for k = N / base. Every y-slice then runs the same
flow (the side walls are the only part that does not scale), so the time step and the PCISPH
iterations stay close to those of the base run (the CFL step follows the fastest particle of all,
and a wider slab has more chances of a fast splash: 370 steps at 10k and 395 at 100k to 0.55 s were
measured), and the work per step grows as N. A cost per particle-step that rises with N is then the
code's, not the flow's: neighbour search and sort, cache and memory traffic, serial passes. Refining r0 instead (strong scaling:
benchmarks/bench_step.py) also changes the flow and the step: at 1M the whole run to 1 s would be
~3,200 steps, about 2.7 h on 2 cores here, and it measures the same thing less cleanly.

Each count runs in a fresh process, so the peak resident memory it reports is its own: the child
first steps a small base-size solver once (JIT compile or cache load, first touch), then builds the
N-particle solver (set-up timed apart) and times its whole run from rest to ``--end-time`` (default
0.55 s: the collapse, the front hitting the far wall at ~0.35 s, and the run-up), stepping loop
only; the stage timers of the solver are kept. Repeats: median with min and max.

Reported: per count, us per fluid particle-step (median, min, max), steps, PCISPH iterations per
step, mean dt, neighbour-list entries per step (fluid-fluid, fluid-boundary), stage costs, set-up,
peak memory and bytes per particle (the first run's high-water mark minus the process's resident
memory just before the N solver was built, per fluid and per fluid + boundary particle; at small N
the warm-up solver's own peak can exceed the run's); over the counts, the least-squares exponent alpha of the time per step (whole-run
stepping time / steps) against N: alpha = 1 is a whole-run cost per particle-step independent of N,
and issue 15 asks alpha <= 1.05 from 10k to 1M; with its standard error, the same fit on the
fastest run of each count, the exponent against the neighbour-list entries per step instead of N
(the narrow base slab has a larger share of fluid near its side walls, so less pair work per fluid
particle is not ruled out by N alone), and the exponent of the whole-run time itself (which also
counts the extra steps of the wider runs).
Writes benchmarks/results/bench_weak.nc (xarray) and prints a table; the README's paragraph is
generated from it (validation/readme.py).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COLUMN = (0.5, 0.2, 1.0)  # m: the base column (x, y, z) of cases/dam_break.toml
TANK = (1.6, 0.2, 1.2)  # m: the base tank

CHILD = r"""
import json, os, resource, sys, time
import numpy as np
sys.path.insert(0, %(root)r)
from benchmarks.bench_weak import widened
from volcano_sph.solver import Solver
n, base, end, repeats = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
def rss_now():  # resident memory now [bytes] (not the high-water mark)
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
w = Solver(widened(base, base))
t0 = time.perf_counter()
w.step()  # JIT compile or cache load, first touch
jit = time.perf_counter() - t0
# w stays alive (and nothing is collected by hand): freeing the warm-up's compiled dispatchers and then
# compiling a new specialisation makes numba's cache writer fail ("underlying object has vanished")
rss0 = rss_now()
runs, peak = [], None
for _ in range(repeats):
    t0 = time.perf_counter()
    s = Solver(widened(n, base))
    setup = time.perf_counter() - t0
    for k in s.timers:
        s.timers[k] = 0.0
    its, dts, pf, pb = [], [], 0, 0
    t0 = time.perf_counter()
    while s.t < end - 1e-12:
        r = s.step()
        its.append(int(r["iterations"]))
        dts.append(float(r["dt"]))
        pf += int(s.nb_start[s.n_fluid])  # this step's neighbour pairs (CSR totals; read, not timed apart)
        pb += int(s.bnb_start[s.n_fluid]) if s.n_boundary else 0
    wall = time.perf_counter() - t0
    runs.append(dict(wall_s=wall, setup_s=setup, steps=len(its), t_sim=float(s.t), iterations=float(np.mean(its)),
                     dt_mean=float(np.mean(dts)), stages_s=dict(s.timers), n_fluid=int(s.n_fluid),
                     n_boundary=int(s.n_boundary), pairs_fluid=pf / len(its), pairs_boundary=pb / len(its)))
    if peak is None:  # the first run's high-water mark: a later repeat's solver is built while the last may linger
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    del s
print("RESULT " + json.dumps(dict(runs=runs, jit_s=jit, rss_before_bytes=rss0, rss_peak_bytes=peak)))
"""


def widened(n, base=10_000):
    """The dam break at the spacing of ``base`` fluid particles, widened in y to hold ~n of them."""
    from volcano_sph import scene as sc
    r0 = (COLUMN[0] * COLUMN[1] * COLUMN[2] / base) ** (1 / 3)
    k = n / base
    wy = COLUMN[1] * k
    wy = max(round(wy / r0), 1) * r0  # a whole number of lattice rows
    e = max(0.1, 3.0 * r0)  # m: the domain around the tank holds its 2 wall layers (0.1 m: the shipped scene's)
    return sc.load(ROOT / "cases/dam_break.toml", {
        "solver.particle_spacing": float(r0), "domain.lower": [-e, -e, -e],
        "domain.upper": [TANK[0] + e, wy + e, TANK[2] + e],
        "fluid[0].upper": [COLUMN[0], wy, COLUMN[2]], "boundary[0].upper": [TANK[0], wy, TANK[2]]})


def run_count(n, base, end, repeats):
    p = subprocess.run([sys.executable, "-c", CHILD % {"root": str(ROOT)}, str(n), str(base), str(end), str(repeats)],
                       capture_output=True, text=True, cwd=str(ROOT))
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode != 0 or not line:
        raise SystemExit(f"count {n}: the run failed (exit {p.returncode}):\n{p.stderr[-3000:]}")
    return json.loads(line[-1][7:])


def exponent(n, t):
    """Least-squares (alpha, c, standard error of alpha) of log t = log c + alpha log n (the error nan
    for two points)."""
    x, y = np.log(np.asarray(n, float)), np.log(np.asarray(t, float))
    A = np.vstack([np.ones(len(x)), x]).T
    (lc, al), *_ = np.linalg.lstsq(A, y, rcond=None)
    dof = len(x) - 2
    se = float(np.sqrt(np.sum((y - lc - al * x) ** 2) / dof / np.sum((x - x.mean()) ** 2))) if dof > 0 else float("nan")
    return float(al), float(np.exp(lc)), se


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--counts", type=int, nargs="+", default=[10_000, 100_000, 300_000, 1_000_000])
    p.add_argument("--repeats", type=int, nargs="+", default=None,
                   help="whole runs per count: one value, or one per count (default: 3 up to 100k, 1 above)")
    p.add_argument("--end-time", type=float, default=0.55, help="simulated end of each run [s], in (0, 1]")
    p.add_argument("--base", type=int, default=10_000, help="fluid count whose spacing every run keeps")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_weak.nc"))
    a = p.parse_args(argv)
    if a.repeats is None:
        a.repeats = [3 if n <= 100_000 else 1 for n in a.counts]
    if len(a.repeats) not in (1, len(a.counts)) or min(a.repeats) < 1:
        print(f"error: --repeats: one value or one per count ({len(a.counts)}), each >= 1", file=sys.stderr)
        return 2
    if min(a.counts) < a.base or a.base < 100:
        print(f"error: --counts: each >= --base ({a.base}); --base >= 100", file=sys.stderr)
        return 2
    if not 0.0 < a.end_time <= 1.0:
        print(f"error: --end-time: in (0, 1] s, got {a.end_time}", file=sys.stderr)
        return 2
    reps = a.repeats * len(a.counts) if len(a.repeats) == 1 else a.repeats
    t_all = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    rows = []
    for n, nr in zip(a.counts, reps):
        r = run_count(n, a.base, a.end_time, nr)
        us = np.array([q["wall_s"] / q["steps"] / q["n_fluid"] * 1e6 for q in r["runs"]])
        med = r["runs"][int(np.argsort(us, kind="stable")[(len(us) - 1) // 2])]
        nf, nb = med["n_fluid"], med["n_boundary"]
        grown = max(r["rss_peak_bytes"] - r["rss_before_bytes"], 0)
        row = dict(n_fluid=nf, n_boundary=nb, us=float(med["wall_s"] / med["steps"] / nf * 1e6), us_min=float(us.min()),
                   us_max=float(us.max()), wall_s=med["wall_s"], steps=med["steps"], t_sim=med["t_sim"],
                   iterations=med["iterations"], dt_mean=med["dt_mean"], setup_s=med["setup_s"], jit_s=r["jit_s"],
                   stages_us={k: v / med["steps"] / nf * 1e6 for k, v in med["stages_s"].items()},
                   rss_peak_bytes=r["rss_peak_bytes"], bytes_per_fluid=grown / nf, bytes_per_particle=grown / (nf + nb),
                   pairs_fluid=med["pairs_fluid"], pairs_boundary=med["pairs_boundary"],
                   repeats=nr, runs=r["runs"])
        rows.append(row)
        st = " ".join(f"{k}={v:.2f}" for k, v in row["stages_us"].items() if v > 0.005)
        print(f"{nf:>9d} fluid {nb:>9d} boundary  {row['us']:6.3f} us/particle-step (min {row['us_min']:.3f}, max "
              f"{row['us_max']:.3f}; {nr} run(s)); {row['steps']} steps to {row['t_sim']:.3f} s, {row['iterations']:.2f} "
              f"it/step, dt {row['dt_mean'] * 1e3:.3f} ms; set-up {row['setup_s']:.1f} s; peak {row['rss_peak_bytes'] / 1e9:.2f} GB, "
              f"{row['bytes_per_particle']:.0f} B per particle  [us] {st}", flush=True)
    n = np.array([r["n_fluid"] for r in rows], float)
    wall = np.array([r["wall_s"] for r in rows])
    steps = np.array([r["steps"] for r in rows], float)
    pairs = np.array([r["pairs_fluid"] + r["pairs_boundary"] for r in rows])
    tmin = np.array([r["us_min"] for r in rows]) * n * steps * 1e-6  # the fastest run's stepping time
    alpha, _, _ = exponent(n, wall) if len(rows) > 1 else (float("nan"), 0.0, float("nan"))
    alpha_step, _, se_step = exponent(n, wall / steps) if len(rows) > 1 else (float("nan"), 0.0, float("nan"))
    alpha_min, _, _ = exponent(n, tmin / steps) if len(rows) > 1 else (float("nan"), 0.0, float("nan"))
    alpha_pairs, _, _ = exponent(pairs, wall / steps) if len(rows) > 1 else (float("nan"), 0.0, float("nan"))
    print(f"time per step ~ N^{alpha_step:.3f} (standard error {se_step:.3f}; fastest runs N^{alpha_min:.3f}; against "
          f"neighbour pairs per step ^{alpha_pairs:.3f}); issue 15 asks <= 1.05 over 10k-1M; whole-run time ~ N^{alpha:.3f}")

    import numba
    import xarray as xr

    from volcano_sph import provenance as pv
    stages = sorted({k for r in rows for k in r["stages_us"]})
    ds = xr.Dataset(
        {"us_per_particle_step": ("n", [r["us"] for r in rows],
                                  {"units": "us", "long_name": "wall time per fluid particle-step, the median run"}),
         "us_per_particle_step_min": ("n", [r["us_min"] for r in rows], {"units": "us"}),
         "us_per_particle_step_max": ("n", [r["us_max"] for r in rows], {"units": "us"}),
         "wall_s": ("n", wall, {"units": "s", "long_name": "stepping time of the median whole run"}),
         "steps": ("n", steps, {"units": "1"}),
         "iterations": ("n", [r["iterations"] for r in rows], {"units": "1", "long_name": "PCISPH corrections per step, mean"}),
         "dt_mean": ("n", [r["dt_mean"] for r in rows], {"units": "s"}),
         "setup_s": ("n", [r["setup_s"] for r in rows], {"units": "s"}),
         "jit_s": ("n", [r["jit_s"] for r in rows], {"units": "s", "long_name": "first step of a base-size solver"}),
         "n_boundary": ("n", [r["n_boundary"] for r in rows], {"units": "1"}),
         "repeats": ("n", [r["repeats"] for r in rows], {"units": "1"}),
         "rss_peak_bytes": ("n", [r["rss_peak_bytes"] for r in rows], {"units": "bytes", "long_name": "peak resident memory of the count's process"}),
         "bytes_per_particle": ("n", [r["bytes_per_particle"] for r in rows],
                                {"units": "bytes", "long_name": "peak memory growth from building and running the N solver, per fluid + boundary particle"}),
         "bytes_per_fluid_particle": ("n", [r["bytes_per_fluid"] for r in rows], {"units": "bytes"}),
         "pairs_fluid": ("n", [r["pairs_fluid"] for r in rows], {"units": "1", "long_name": "fluid-fluid neighbour list entries per step, mean"}),
         "pairs_boundary": ("n", [r["pairs_boundary"] for r in rows], {"units": "1", "long_name": "fluid-boundary neighbour list entries per step, mean"}),
         "stage_us_per_particle_step": (("n", "stage"), [[r["stages_us"].get(k, 0.0) for k in stages] for r in rows],
                                        {"units": "us"})},
        coords={"n": ("n", n.astype(np.int64), {"units": "1", "long_name": "fluid particles"}), "stage": stages},
        attrs={"scene": "cases/dam_break.toml at the spacing of --base fluid particles, column and tank widened in y",
               "base": a.base, "end_time_s": a.end_time, "alpha_wall": alpha, "alpha_step": alpha_step,
               "alpha_step_se": se_step, "alpha_step_fastest": alpha_min, "alpha_pairs": alpha_pairs,
               "timed": "whole runs from rest to the end time, stepping loop only (set-up and JIT apart)",
               "started_utc": started, "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "wall_time_s": time.perf_counter() - t_all, "threads": os.environ.get("NUMBA_NUM_THREADS", "default"),
               "numba_threads": int(numba.get_num_threads()), "git_rev": pv.git_rev(),
               "machine": platform.processor() or platform.machine(), "numba": numba.__version__,
               "numpy": np.__version__, "rows": json.dumps(rows),
               "source_hash": pv.source_hash(pv.package_files() + ["benchmarks/bench_weak.py"])})
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(out)
    print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
