"""Cost of surface extraction (eq 12): with and without the temperature pass, and against the
simulation time of the same frame (the paper's Table 2 has extraction at 9.5-16x the simulation),
and against pysplashsurf (splashsurf's Python bindings, PyPI) on the same particles when it is
installed (`pip install pysplashsurf`; it is not a dependency of volcano-sph).

Same settings for both: kernel support h = 2 r0 (pysplashsurf's smoothing length is half the
support and, in these bindings, like the CLI, is given in multiples of the particle radius, as is
the cube size; we checked this against the docstring's "absolute units", which gives single-particle
blobs), particle radius from the lattice volume r0^3 = 4/3 pi r^3, cube size dx, iso-level 0.5.
pysplashsurf's time is its field + marching cubes (no temperature); ours is timed with and without
the eq (12) temperature pass, so "ours with T / pysplashsurf" is the conservative ratio.

The frame: the thermal dam break (dam_break.toml + heat transfer) at ~n fluid particles after a
few steps; grid spacing dx = r0 / 2. Simulation time of a frame = mean step time x steps per
output interval of the scene. JIT warm-up outside the timers. Writes benchmarks/results/bench_surface.nc.
Usage: python -m benchmarks.bench_surface --counts 10000 30000
"""
import argparse
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_step import THERMAL, dam_break_with
from volcano_sph import scene as sc
from volcano_sph import surface as su
from volcano_sph.solver import Solver

ROOT = Path(__file__).resolve().parents[1]


def bench(n, reps=7):
    base = dam_break_with(n)
    scene = sc.load(ROOT / "cases/dam_break.toml", {"solver.particle_spacing": base.solver.particle_spacing,
                                                   "domain.lower": [-0.1, -0.1, -0.1], **THERMAL})
    s = Solver(scene)
    for _ in range(3):
        s.step()
    t0 = time.perf_counter()
    steps = 5
    for _ in range(steps):
        r = s.step()
    step_time = (time.perf_counter() - t0) / steps
    frame_sim = step_time * scene.solver.output_interval / r["dt"]
    h = s.fluid_host(["x", "rho", "T"])
    vol = s.mass / h["rho"]
    dx = 0.5 * s.r0
    su.extract(h["x"][:50], vol[:50], h["T"][:50], s.h, dx)  # JIT warm-up
    with_T, no_T = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        mesh = su.extract(h["x"], vol, h["T"], s.h, dx)
        with_T.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        su.extract(h["x"], vol, None, s.h, dx, with_temperature=False)
        no_T.append(time.perf_counter() - t0)
    ss = splashsurf_time(h["x"], s.r0, s.h, dx, reps)
    return dict(n_fluid=s.n_fluid, surface_s=min(with_T), surface_no_T_s=min(no_T), frame_sim_s=frame_sim,
                step_s=step_time, triangles=len(mesh["faces"]), splashsurf_s=ss[0], splashsurf_triangles=ss[1],
                field_s=mesh["timings"]["field"], mc_s=mesh["timings"]["mc"], temperature_s=mesh["timings"]["temperature"])


def splashsurf_time(x, r0, h, dx, reps=3):
    """(best wall time [s], triangles) of pysplashsurf.reconstruct_surface on x, or (nan, 0)."""
    try:
        import pysplashsurf as ps
    except ImportError:
        return float("nan"), 0
    rad = r0 * (3.0 / (4.0 * np.pi)) ** (1.0 / 3.0)
    kw = dict(particle_radius=rad, rest_density=1000.0, smoothing_length=0.5 * h / rad, cube_size=dx / rad,
              iso_surface_threshold=0.5)
    x = np.ascontiguousarray(x, np.float64)
    ps.reconstruct_surface(x[:200], **kw)  # warm-up (thread pool)
    best, tri = float("inf"), 0
    for _ in range(reps):
        t0 = time.perf_counter()
        r = ps.reconstruct_surface(x, **kw)
        best = min(best, time.perf_counter() - t0)
        tri = len(np.asarray(r.mesh.triangles))
    return best, tri


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000])
    a = p.parse_args(argv)
    rows = [bench(n) for n in a.counts]
    for r in rows:
        print(f"{r['n_fluid']:>8d} fluid: surface {r['surface_s']:.3f} s (no T {r['surface_no_T_s']:.3f} s, "
              f"T pass +{r['surface_s'] / r['surface_no_T_s'] - 1:.0%}), {r['triangles']} triangles; "
              f"simulating the frame {r['frame_sim_s']:.2f} s -> surface/simulation {r['surface_s'] / r['frame_sim_s']:.2f}x; "
              f"pysplashsurf {r['splashsurf_s']:.3f} s ({r['splashsurf_triangles']} triangles) -> ours/pysplashsurf "
              f"{r['surface_s'] / r['splashsurf_s']:.2f}x", flush=True)
    import xarray as xr
    ds = xr.Dataset({k: ("n", [r[k] for r in rows], {"units": "s" if k.endswith("_s") else "1"})
                     for k in ("surface_s", "surface_no_T_s", "frame_sim_s", "step_s", "triangles", "splashsurf_s",
                              "splashsurf_triangles", "field_s", "mc_s", "temperature_s")},
                    coords={"n": [r["n_fluid"] for r in rows]},
                    attrs={"scene": "cases/dam_break.toml + conduction + phase", "dx": "r0/2"})
    out = ROOT / "benchmarks" / "results"
    out.mkdir(exist_ok=True)
    ds.to_netcdf(out / "bench_surface.nc")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
