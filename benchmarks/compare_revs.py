"""Side-by-side timing of two revisions of the solver on the same machine, in one command.

    python -m benchmarks.compare_revs OLD_REV [NEW_REV] [--counts 10000 30000 100000] [--thermal 10000 30000]
                                      [--repeats 3] [--end-time 1.0]

Each revision is checked out into its own git worktree under /tmp; every measurement is a fresh
process that imports that tree's volcano_sph and times the dam break of that tree's
``benchmarks.bench_step.dam_break_with`` (at n fluid particles: one warm-up step on a throw-away solver, then a timed run from t = 0 to
``--end-time``, 1.0 s: the whole run). The timing loop is this file's, the same in both trees. The runs
alternate between the revisions (old, new, new, old, ...) so that a drift of the machine's speed
hits both alike. Prints the median and the spread (min-max) of the time per fluid particle-step
per revision and case, and their ratio; writes benchmarks/results/compare_<old>_<new>.nc.
NEW_REV defaults to the working tree itself.

    python -m benchmarks.compare_revs OLD_REV [NEW_REV] --results

instead runs the open scenes (dam break 0.1 s, eruption 0.3 s with smoke, slope 0.3 s, casa 0.3 s)
in both trees and compares particles.nc, diagnostics.nc (all but the wall-time variables) and
checkpoint.npz array by array: a change that claims bit-identical CPU results shows it here.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# the timing loop lives here, not in the trees' bench_step (whose signature and method changed): both
# trees run exactly this; from each tree only the scene builder is imported
SNIPPET = """
import json, sys, time
sys.path.insert(0, {tree!r})
import benchmarks.bench_step as B
from volcano_sph import scene as sc
from volcano_sph.solver import Solver
scene = B.dam_break_with({n})
if {thermal}:
    scene = sc.load(B.ROOT / "cases/dam_break.toml", {{"solver.particle_spacing": scene.solver.particle_spacing,
                                                     "domain.lower": [-0.1, -0.1, -0.1], **B.THERMAL}})
Solver(scene).step()  # JIT or cache load, outside the timer
s = Solver(scene)
its = []
t0 = time.perf_counter()
while s.t < {end_time} - 1e-12:
    its.append(s.step()["iterations"])
wall = time.perf_counter() - t0
print("RESULT " + json.dumps({{"us": wall / len(its) / s.n_fluid * 1e6, "n_fluid": s.n_fluid,
                               "it": sum(its) / len(its)}}))
"""


def tree_of(rev):
    if rev in (None, "", "WORKTREE"):
        return str(ROOT), "worktree"
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()
    path = Path(f"/tmp/volcano_sph_rev_{sha}")
    if not path.exists():
        subprocess.run(["git", "worktree", "add", "-f", "--detach", str(path), sha], cwd=ROOT, check=True,
                       capture_output=True)
    return str(path), sha


def measure(tree, n, end_time, thermal):
    env = dict(os.environ, PYTHONPATH=tree)
    r = subprocess.run([sys.executable, "-c", SNIPPET.format(tree=tree, n=n, end_time=end_time, thermal=thermal)],
                       cwd=tree, env=env, capture_output=True, text=True, timeout=1800)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode != 0 or not line:
        raise RuntimeError(f"{tree}: {r.stderr[-2000:]}")
    return json.loads(line[0][7:])


SCENES = (("dam_break", 0.1), ("eruption", 0.3), ("slope", 0.3), ("casa", 0.3))


def compare_results(trees):
    import tempfile
    import xarray as xr
    outs = [Path(tempfile.mkdtemp(prefix=f"cmp_{name}_")) for _, name in trees]
    for (tree, _), out in zip(trees, outs):
        for scene, t_end in SCENES:
            subprocess.run([sys.executable, "-m", "volcano_sph.cli", "run", f"cases/{scene}.toml", "--out",
                            str(out / scene), "--end-time", str(t_end), "--no-progress"], cwd=tree,
                           env=dict(os.environ, PYTHONPATH=tree), check=True, capture_output=True, timeout=3600)
    same = True
    for scene, _ in SCENES:
        a, b = (o / scene for o in outs)
        for f in ("particles.nc", "diagnostics.nc"):
            da, db = xr.open_dataset(a / f), xr.open_dataset(b / f)
            names = [v for v in da.data_vars if not v.startswith("time_")]
            diff = [v for v in names if v not in db or not np.array_equal(da[v].values, db[v].values, equal_nan=True)]
            print(f"{scene:>10s} {f:<15s} {len(names)} variables compared, differ: {diff or 'none'}")
            same &= not diff
        za, zb = np.load(a / "checkpoint.npz"), np.load(b / "checkpoint.npz")
        def same_meta(x, y):  # solver scalars; keys one revision adds (output bookkeeping) are not compared
            mx, my = json.loads(str(x)), json.loads(str(y))
            return all(mx[k] == my[k] for k in set(mx) & set(my))
        diff = sorted(set(za.files) ^ set(zb.files)) + [k for k in za.files if k in zb.files and not (
            same_meta(za[k], zb[k]) if k == "meta" else np.array_equal(za[k], zb[k]))]
        print(f"{scene:>10s} {'checkpoint.npz':<15s} {len(za.files)} arrays compared, differ: {diff or 'none'}")
        same &= not diff
    print("BIT-IDENTICAL" if same else "DIFFERENT")
    return 0 if same else 1


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old")
    p.add_argument("new", nargs="?", default=None)
    p.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000, 100_000])
    p.add_argument("--thermal", type=int, nargs="*", default=[10_000, 30_000],
                   help="fluid counts of the thermal bench (heat transfer + state transition)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--end-time", type=float, default=1.0, help="simulated end [s] of each timed run (whole run: 1.0)")
    p.add_argument("--results", action="store_true", help="compare the results of the open scenes instead of timing")
    a = p.parse_args(argv)
    trees = [tree_of(a.old), tree_of(a.new)]
    if a.results:
        return compare_results(trees)
    cases = [(n, False) for n in a.counts] + [(n, True) for n in a.thermal]
    res = {(c, k): [] for c in cases for k in range(2)}
    nfl = {}
    for rep in range(a.repeats):
        for c in cases:
            for k in ((0, 1) if rep % 2 == 0 else (1, 0)):
                r = measure(trees[k][0], c[0], a.end_time, c[1])
                res[(c, k)].append(r["us"])
                nfl[c] = r["n_fluid"]
                print(f"  rep {rep} {'thermal ' if c[1] else ''}{c[0]:>7d} {trees[k][1]:>9s}: {r['us']:.3f} us, "
                      f"{r['it']:.1f} it/step", flush=True)
    print(f"\nus per fluid particle-step, median (min-max) of {a.repeats}, runs to t = {a.end_time} s after a "
          "warm-up step on a throw-away solver:")
    print(f"{'case':>22s} {trees[0][1]:>22s} {trees[1][1]:>22s}  new/old")
    rows = []
    for c in cases:
        o, nw = np.array(res[(c, 0)]), np.array(res[(c, 1)])
        ratio = np.median(nw) / np.median(o)
        rows.append((c, o, nw, ratio))
        name = f"{'thermal ' if c[1] else ''}{nfl[c]:,} fluid"
        print(f"{name:>22s} {np.median(o):8.3f} ({o.min():.3f}-{o.max():.3f}) {np.median(nw):8.3f} "
              f"({nw.min():.3f}-{nw.max():.3f})  {ratio:.3f}")
    import xarray as xr
    ds = xr.Dataset(
        {"us_old": (("case", "repeat"), [r[1] for r in rows], {"units": "us", "long_name": f"rev {trees[0][1]}"}),
         "us_new": (("case", "repeat"), [r[2] for r in rows], {"units": "us", "long_name": f"rev {trees[1][1]}"}),
         "ratio_of_medians": ("case", [r[3] for r in rows], {"units": "1"})},
        coords={"case": [f"{'thermal_' if c[1] else ''}{nfl[c]}" for c in cases]},
        attrs={"old": trees[0][1], "new": trees[1][1], "end_time_s": a.end_time, "repeats": a.repeats,
               "scene": "cases/dam_break.toml (thermal: + conduction + phase, benchmarks/bench_step.py)",
               "machine": f"{os.cpu_count()} cores, NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}"})
    out = ROOT / "benchmarks" / "results"
    out.mkdir(exist_ok=True)
    ds.to_netcdf(out / f"compare_{trees[0][1]}_{trees[1][1]}.nc")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
