"""Cost per step at the paper's scale against the number of lava particles (issue 15, item 1).

    python -m benchmarks.bench_scale [--counts 0 10000 30000 100000] [--steps 8] [--warmup 2]
                                     [--place pond|block] [--tree DIR] [--label NAME] [--what TEXT]

The scene is cases/eruption.toml at ``--scale paper`` (r0 = 5 mm: 3.0 M mountain particles, a
6 x 6 x 3.2 m domain, ~1.2e8 grid cells of h), every effect on, with its lava already placed, at
1450 K; the vents start after the measured window, so N stays fixed. ``--place pond`` (default):
the lava stands in the crater on its rock, as columns of 8 r0 on the lattice within RPOND = 0.3 m
of the crater centre, each from just above the rock to one level top that holds N particles, so
the wall constraint and the heat stage see wetted rock from the first step. ``--place block``: a
cube just above the crater floor (not touching it in the timed steps); above ~300k (a cube wider
than WMAX = 0.34 m would cut the crater's bowl) it keeps that footprint and grows upward. N = 0 is
the mountain alone. Each count runs in a fresh process (so its peak memory is its own): set-up
(sampling the mountain, its static cell table and volumes) and the first ``--warmup`` steps (JIT
cache load, first touch) are timed apart, then ``--steps`` steps are timed one by one; the median
step, its min and max, and the median step's stage times are reported, with the peak resident
memory of the process, the PCISPH corrections and the wall constraint's active set.

The claim to check: per-step time is a line in N through ~0 (cost follows the lava, not the grid
or the mountain): the least-squares line over the counts, its intercept against the time at the
largest N, and its slope in us per lava particle-step; memory per mountain particle (N = 0) and per
lava particle (the increase over N = 0).

``--tree DIR`` runs the children on another checkout's volcano_sph (e.g. a git worktree of an
older revision, for a before/after in one sitting); ``--label`` names the result file:
benchmarks/results/bench_scale[_LABEL].nc (xarray) and a printed table.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
R0 = 0.005  # m, the paper scale's particle spacing (cases/eruption.toml [scale.paper])
CRATER = (3.0, 3.0, 1.13)  # m: above the crater centre (floor 1.046 m; the bowl rises outward)
RPOND = 0.3  # m: the pond's radius about the crater centre (the crater's is 0.35 m)
WMAX = 0.34  # m: the widest block that clears the bowl at that height (300k as a cube); more lava is a taller column

CHILD = r"""
import json, resource, sys, time
import numpy as np
from volcano_sph import scene as sc
from volcano_sph.solver import Solver
n, steps, warmup, root, place = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
text = open(root + "/cases/eruption.toml").read()
r0, (cx, cy, z0) = %(r0)r, %(crater)r
if n > 0 and place == "pond":  # columns on the r0 lattice standing on the crater's rock, one level top
    from volcano_sph.terrain import bilinear, terrain_of
    sc0 = sc.loads(text, {"emitter.start": 1000.0}, base_dir=root + "/cases", scale="paper")
    tb = next(b for b in sc0.boundary if b.type == "terrain")
    Hf, cell, org = terrain_of(tb, sc0)
    c, R = 8 * r0, %(rpond)r
    k = int(R / c) + 1
    cols = []
    for i in range(-k, k):
        for j in range(-k, k):
            x0, y0 = cx + i * c, cy + j * c
            if (x0 + c / 2 - cx) ** 2 + (y0 + c / 2 - cy) ** 2 > R * R:
                continue
            X, Y = np.meshgrid(x0 + np.linspace(0.0, c, 9), y0 + np.linspace(0.0, c, 9))
            zs = org[2] + bilinear(Hf, cell, X.ravel() - org[0], Y.ravel() - org[1])[0]
            cols.append((x0, y0, np.ceil((zs.max() + 0.5 * r0) / r0) * r0))  # floor on the lattice, above the rock
    fl = np.array([f for _, _, f in cols])
    lo_t, hi_t = fl.min(), fl.min() + n * r0 ** 3 / c ** 2 + r0
    for _ in range(60):  # the level top that holds n r0^3 of lava
        mid = 0.5 * (lo_t + hi_t)
        lo_t, hi_t = (mid, hi_t) if np.maximum(mid - fl, 0.0).sum() * c * c < n * r0 ** 3 else (lo_t, mid)
    top = float(np.round(hi_t / r0) * r0)
    for x0, y0, f in cols:
        if top - f >= r0:
            text += ("\n[[fluid]]\nlower = [%%r, %%r, %%r]\nupper = [%%r, %%r, %%r]\ntemperature = 1450.0\n"
                     %% (float(x0), float(y0), float(f), float(x0 + c), float(y0 + c), top))
elif n > 0:
    L = (n * r0 ** 3) ** (1.0 / 3.0)
    W, H = (L, L) if L <= %(wmax)r else (%(wmax)r, n * r0 ** 3 / %(wmax)r ** 2)  # wider would cut the bowl
    text += ("\n[[fluid]]\nlower = [%%r, %%r, %%r]\nupper = [%%r, %%r, %%r]\ntemperature = 1450.0\n"
             %% (cx - W / 2, cy - W / 2, z0, cx + W / 2, cy + W / 2, z0 + H))
scene = sc.loads(text, {"emitter.start": 1000.0}, base_dir=root + "/cases", scale="paper")
t0 = time.perf_counter()
s = Solver(scene, "cpu")
setup = time.perf_counter() - t0
rss_setup = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
t0 = time.perf_counter()
for _ in range(warmup):
    s.step()
warm = time.perf_counter() - t0
walls, stages, its, wet = [], [], [], []
w = (getattr(s, "wall", None) or {}) if getattr(s, "use_wall", False) else {}
for _ in range(steps):
    for k in s.timers:
        s.timers[k] = 0.0
    t0 = time.perf_counter()
    rec = s.step()
    walls.append(time.perf_counter() - t0)
    stages.append(dict(s.timers))
    its.append(int(rec["iterations"]))
    wet.append(int(w["cnt"][0]) if "cnt" in w else -1)  # the wall constraint's active set (where it has one)
i = int(np.argsort(walls, kind="stable")[(len(walls) - 1) // 2])
sm = [e for e in s.effects if hasattr(e, "arr") and getattr(e, "arr", None) is not None]
print("RESULT " + json.dumps(dict(n_lava=int(s.n_fluid), n_boundary=int(s.n_boundary),
      n_smoke=int(sm[0].arr.n) if sm else 0, setup_s=setup, warmup_s=warm, step_s=walls[i],
      step_min_s=min(walls), step_max_s=max(walls), steps=steps, stages_s=stages[i], iterations=its[i],
      iterations_mean=float(np.mean(its)), n_wall_active=wet[i],
      rss_setup_bytes=rss_setup, rss_peak_bytes=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
      grid_cells=int(s.grid.n_cells))))
""" % {"r0": R0, "crater": CRATER, "wmax": WMAX, "rpond": RPOND}


def run_count(n, steps, warmup, tree, place="pond"):
    env = dict(os.environ)
    if tree:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    root = str(tree or ROOT)
    p = subprocess.run([sys.executable, "-c", CHILD, str(n), str(steps), str(warmup), root, place], env=env,
                       capture_output=True, text=True, cwd=root)
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode != 0 or not line:
        raise SystemExit(f"count {n}: the run failed (exit {p.returncode}):\n{p.stderr[-3000:]}")
    return json.loads(line[-1][7:])


def fit_line(n, t):
    """Least-squares t = a + b n: (a [s], b [s per lava particle])."""
    A = np.vstack([np.ones_like(n), n]).T
    (a, b), *_ = np.linalg.lstsq(A, t, rcond=None)
    return float(a), float(b)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--counts", type=int, nargs="+", default=[0, 10_000, 30_000, 100_000])
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--tree", type=Path, default=None, help="another checkout's root (its volcano_sph runs)")
    p.add_argument("--label", default="")
    p.add_argument("--place", choices=("pond", "block"), default="pond",
                   help="pond: the lava stands in the crater on the rock (wets it); block: above the floor")
    p.add_argument("--what", default="", help="what the measured revision is (recorded, shown in the README)")
    a = p.parse_args(argv)
    if min(a.counts) < 0 or a.steps < 1 or a.warmup < 1:
        print("error: --counts >= 0, --steps >= 1, --warmup >= 1", file=sys.stderr)
        return 2
    t_all = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    rows = []
    for n in a.counts:
        r = run_count(n, a.steps, a.warmup, a.tree, a.place)
        rows.append(r)
        st = " ".join(f"{k}={v * 1e3:.1f}" for k, v in r["stages_s"].items() if v > 5e-4)
        print(f"{r['n_lava']:>8d} lava {r['n_boundary']:>8d} mountain {r['n_smoke']:>6d} smoke: step "
              f"{r['step_s'] * 1e3:8.1f} ms (min {r['step_min_s'] * 1e3:.1f}, max {r['step_max_s'] * 1e3:.1f}), "
              f"{r['iterations']} corrections, {r['n_wall_active']} wall-active; "
              f"set-up {r['setup_s']:.1f} s, warm-up {r['warmup_s']:.1f} s; peak {r['rss_peak_bytes'] / 1e9:.2f} GB"
              f"  [ms] {st}", flush=True)
    n = np.array([r["n_lava"] for r in rows], float)
    t = np.array([r["step_s"] for r in rows])
    a0, b0 = fit_line(n, t) if len(rows) > 1 else (float(t[0]), float("nan"))
    rss = np.array([r["rss_peak_bytes"] for r in rows], float)
    base = rows[int(np.argmin(n))]
    per_mountain = base["rss_peak_bytes"] / max(base["n_boundary"], 1)
    per_lava = float(np.polyfit(n, rss, 1)[0]) if len(rows) > 1 and n.max() > 0 else float("nan")
    print(f"line t = a + b N: a = {a0 * 1e3:.1f} ms ({a0 / t.max():.1%} of the step at N = {int(n.max())}), "
          f"b = {b0 * 1e6:.2f} us per lava particle-step; memory {per_mountain:.0f} B per mountain particle "
          f"(N = {int(base['n_lava'])}), {per_lava:.0f} B per lava particle (slope); grid {base['grid_cells']:.3g} cells")

    import xarray as xr

    from volcano_sph import provenance as pv
    stages = sorted({k for r in rows for k in r["stages_s"]})
    ds = xr.Dataset(
        {"step_s": ("n", t, {"units": "s", "long_name": "wall time per step, median of the timed steps"}),
         "step_min_s": ("n", [r["step_min_s"] for r in rows], {"units": "s"}),
         "step_max_s": ("n", [r["step_max_s"] for r in rows], {"units": "s"}),
         "stage_s": (("n", "stage"), [[r["stages_s"].get(k, 0.0) for k in stages] for r in rows],
                     {"units": "s", "long_name": "the median step's stage times"}),
         "setup_s": ("n", [r["setup_s"] for r in rows], {"units": "s"}),
         "warmup_s": ("n", [r["warmup_s"] for r in rows], {"units": "s", "long_name": "first steps (JIT, first touch)"}),
         "rss_peak_bytes": ("n", rss, {"units": "bytes", "long_name": "peak resident memory of the run's process"}),
         "n_boundary": ("n", [r["n_boundary"] for r in rows], {"units": "1"}),
         "n_smoke": ("n", [r["n_smoke"] for r in rows], {"units": "1"}),
         "iterations": ("n", [r.get("iterations", -1) for r in rows],
                        {"units": "1", "long_name": "PCISPH corrections of the median step"}),
         "iterations_mean": ("n", [r.get("iterations_mean", np.nan) for r in rows],
                             {"units": "1", "long_name": "PCISPH corrections, mean over the timed steps"}),
         "n_wall_active": ("n", [r.get("n_wall_active", -1) for r in rows],
                           {"units": "1", "long_name": "boundary particles in the wall constraint's active set "
                                                       "(-1: the revision iterates every boundary particle)"})},
        coords={"n": ("n", n.astype(np.int64), {"units": "1", "long_name": "lava particles"}),
                "stage": stages},
        attrs={"scene": "cases/eruption.toml --scale paper, " + (
                   "lava standing in the crater on the rock (a pond of columns, level top)" if a.place == "pond"
                   else "lava placed as a block above the crater floor"), "placement": a.place,
               "intercept_s": a0, "slope_s_per_particle": b0, "intercept_fraction": a0 / float(t.max()),
               "bytes_per_mountain_particle": per_mountain, "bytes_per_lava_particle": per_lava,
               "grid_cells": int(base["grid_cells"]), "steps": a.steps, "warmup": a.warmup,
               "tree": str(a.tree or ROOT), "wall_time_s": time.perf_counter() - t_all, "what": a.what,
               "started_utc": started, "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "threads": os.environ.get("NUMBA_NUM_THREADS", "default")})
    import numba
    import platform
    ds.attrs.update({"git_rev": pv.git_rev(a.tree or ROOT), "machine": platform.processor() or platform.machine(),
                     "numba": numba.__version__, "numpy": np.__version__,
                     "source_hash": pv.source_hash(pv.package_files(a.tree or ROOT) + ["benchmarks/bench_scale.py"]
                                                   if not a.tree else pv.package_files(a.tree), a.tree or ROOT)})
    out = ROOT / "benchmarks" / "results" / f"bench_scale{'_' + a.label if a.label else ''}.nc"
    ds.to_netcdf(out)
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
