"""Side by side with SPlisHSPlasH 2.19 (PCISPH): the same dam break, the same machine, one command.

The geometry of ../shared/PEER_SPLISHSPLASH.md: a water column 0.5 (x) x 0.5 (y) x 1 (z) m in the
corner of a tank 2.0 x 0.5 x 1.2 m, particle spacing r0 chosen for ~N fluid particles (the same r0
for both codes; support radius 2 r0 in both), run as a whole to END_TIME (the collapse, the run-up on
the far wall and the splash: not the quiet start). Each code runs with its own stable settings:
  ours          cases/dam_break.toml's solver (PCISPH with the wall constraint, eta = 1 % mean
                compression, min 3 iterations, CFL 0.4, dt_max 2 ms), at this geometry;
  SPlisHSPlasH  PCISPH (simulationMethod 1), Akinci 2012 boundary particles, maxError 1 %,
                minIterations 2 (its default), CFL (method 1, factor 1) with the step capped at
                0.2 (2 r)/sqrt(2 g H) (its default 5 ms cap blew up at 100k, PEER_SPLISHSPLASH.md).
For every run: wall time of the stepping loop alone (setup, JIT and boundary sampling timed apart),
per fluid particle-step and per fluid particle per simulated second, steps, mean dt, PCISPH
iterations per step, and the realised compression of both, measured the same way: the density of
the state each step starts from (the one the previous step accepted), err_i = max(0, rho_i/rho0 - 1),
its mean over the fluid and its max, each averaged over the steps (dt-weighted) and its peak.
"Iterations" are each code's own count of PCISPH iterations (predict, correct); both also evaluate
the start-of-step density, so the per-iteration work is comparable but not identical.
SPlisHSPlasH's own stop rule uses the signed mean (negative at free surfaces), so it always stops at
minIterations; compare at the realised compression, not at maxError.
SPlisHSPlasH runs in variants of minIterations (default 2 and 3: its usual setting, and ours). Ours
runs with its own step limits, like for like with SPlisHSPlasH's dt cap (the same steps, so the
compression of the two can be compared at equal dt), and at that cap with min 2 iterations
(``--our-min-iterations``, SPlisHSPlasH's default minimum). A variant of ours is compared with a
variant of SPlisHSPlasH only where it ends at equal or lower realised compression (mean and max).
The stored ``*_ratio`` is ours (own settings) / each. Repeats alternate the codes (ours, ours at
its cap, ours min 2 at its cap, it, it, ours, ...) so that machine drift hits all; median and min-max are
reported. Machines vary +-30 % between sittings: compare only within one output.

Usage (needs the ``peer`` extra: pip install 'volcano-sph[peer]'):
  python -m benchmarks.bench_peer --counts 10000 30000 100000 --repeats 3
Writes benchmarks/results/bench_peer.nc (an xarray Dataset, units in attributes) and prints a table.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

ROOT = Path(__file__).resolve().parents[1]
COLUMN = (0.5, 0.5, 1.0)  # m: x, y, z (z up)
TANK = (2.0, 0.5, 1.2)  # m
END_TIME = 0.55  # s: the column collapses, runs up the far wall (~0.4 s) and splashes back
G = 9.81  # m/s^2
RHO0 = 1000.0  # kg/m^3
ETA = 0.01  # 1 % compression, both codes


def spacing_for(n_fluid):
    """Particle spacing r0 [m] for ~n_fluid particles in the column, rounded so that every side of
    the column is a whole number of spacings (the lattice then fills it exactly, r0/2 off each face,
    in both codes)."""
    nominal = (COLUMN[0] * COLUMN[1] * COLUMN[2] / n_fluid) ** (1 / 3)
    return COLUMN[0] / round(COLUMN[0] / nominal)


def peer_dt_cap(r0):
    """SPlisHSPlasH's step cap here [s]: 0.2 (2 r)/sqrt(2 g H) (PEER_SPLISHSPLASH.md: its stable one)."""
    return 0.2 * r0 / math.sqrt(2 * G * COLUMN[2])


def our_scene(r0, dt_max=None, min_iterations=None):
    """The dam break of cases/dam_break.toml at this geometry and spacing (``dt_max`` [s]: its cap;
    ``min_iterations``: the PCISPH minimum, else the case's)."""
    extra = {"solver.dt_max": float(dt_max)} if dt_max else {}
    if min_iterations:
        extra["solver.min_iterations"] = int(min_iterations)
    return sc.load(ROOT / "cases" / "dam_break.toml", {
        **extra, "solver.particle_spacing": float(r0), "solver.end_time": END_TIME,
        "domain.lower": [-0.1, -0.1, -0.1], "domain.upper": [TANK[0] + 0.1, TANK[1] + 0.1, TANK[2] + 0.1],
        "fluid[0].upper": list(COLUMN), "boundary[0].upper": list(TANK)})


def _stats(dt, mean, mx):
    dt, mean, mx = (np.asarray(a, float) for a in (dt, mean, mx))
    w = dt / dt.sum()
    return dict(compression_mean_avg=float(np.sum(w * mean)), compression_mean_peak=float(mean.max()),
                compression_max_avg=float(np.sum(w * mx)), compression_max_peak=float(mx.max()))


def our_code(same_dt=False, min_iterations=None):
    """The name of one of our variants in the output."""
    return "volcano-sph" + (f" min_it {min_iterations}" if min_iterations else "") + (", its dt cap" if same_dt else "")


def run_ours(r0, backend="cpu", same_dt=False, min_iterations=None):
    """One whole run of ours; the stepping loop is timed alone (setup and JIT apart). ``same_dt``:
    with SPlisHSPlasH's step cap (peer_dt_cap) instead of our own dt_max, like for like;
    ``min_iterations``: PCISPH's minimum (SPlisHSPlasH's default is 2, ours 3)."""
    dt_max = peer_dt_cap(r0) if same_dt else None
    t0 = time.perf_counter()
    s = Solver(our_scene(r0, dt_max, min_iterations), backend)
    w = Solver(our_scene(r0, dt_max, min_iterations), backend)  # JIT (or its cache load), outside the timer
    w.step()
    del w
    setup = time.perf_counter() - t0
    c0, t0 = time.process_time(), time.perf_counter()
    while s.t < END_TIME - 1e-12:
        s.step()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    d = {k: np.asarray(v, float) for k, v in s.diag.items()}
    n = len(d["dt"])
    s.step()  # outside the timer: its density stage measures the state the last timed step accepted
    d2 = {k: np.asarray(v, float) for k, v in s.diag.items()}
    # step k's record holds the compression of the state it started from; shifted by one: the states
    # the timed steps accepted (as in validation/pcisph_density_error.py)
    st = _stats(d["dt"], d2["rho_err_mean"][1:n + 1], d2["rho_err_max"][1:n + 1])
    st["compression_mean_start"] = float(d["rho_err_mean"][0])  # the initial column (rest: ~0)
    return dict(code=our_code(same_dt, min_iterations), n_fluid=s.n_fluid,
                n_boundary=s.n_boundary, steps=n, t_sim=float(np.sum(d["dt"])),  # the timed steps only
                wall=wall, cpu=cpu, setup=setup, dt_mean=float(d["dt"].mean()), dt_max=float(d["dt"].max()),
                iterations=float(d["iterations"][:n].mean()), **st)


def _load_splish():
    # its OpenMP threads = our numba threads (set before the library loads)
    import numba
    os.environ.setdefault("OMP_NUM_THREADS", str(numba.get_num_threads()))
    # PEER_SPLISHSPLASH.md: the wheel's bundled libGLU pulls in the system libGL while the wheel ships
    # its own libGLdispatch; loading the system one first avoids a segfault at import
    try:
        ctypes.CDLL("libGLdispatch.so.0", mode=ctypes.RTLD_GLOBAL)
    except OSError:
        pass
    import pysplishsplash
    return pysplishsplash


_BOX_OBJ = """# unit cube, centred at the origin
v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 8 7
f 4 7 3
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
"""


def splish_scene(r0, min_iterations=2):
    """The SPlisHSPlasH scene (its y is our z: y up). Particle radius r0/2, so the same spacing."""
    r = r0 / 2
    dt_cap = peer_dt_cap(r0)
    return {
        "Configuration": {
            "particleRadius": r, "simulationMethod": 1, "boundaryHandlingMethod": 0, "gravitation": [0, -G, 0],
            "timeStepSize": dt_cap, "cflMethod": 1, "cflFactor": 1.0, "cflMaxTimeStepSize": dt_cap,
            "enableVTKExport": False, "enablePartioExport": False, "numberOfStepsPerRenderUpdate": 1},
        "Materials": [{"id": "Fluid", "density0": RHO0, "viscosityMethod": 1}],  # Standard: set in run_splish
        # the same fluid particles as ours (a lattice from r0/2 off the column's faces, 0.5 + r0/2
        # overall): its block [-r0/2, column + r0/2] puts them there. Its Akinci boundary particles sit
        # on the mesh surface, so the tank walls go 0.75 r0 out (the fluid then starts at rest density;
        # walls at 0.5 r0 out start it 12 % over-dense there): its tank is 1.5 r0 wider and longer
        "RigidBodies": [{"geometryFile": "box.obj",
                         "translation": [TANK[0] / 2, (TANK[2] - 0.75 * r0) / 2, TANK[1] / 2],
                         "scale": [TANK[0] + 1.5 * r0, TANK[2] + 0.75 * r0, TANK[1] + 1.5 * r0], "isDynamic": False,
                         "isWall": True, "mapInvert": True, "mapThickness": 0.0, "mapResolution": [40, 30, 15]}],
        "FluidBlocks": [{"denseMode": 0, "start": [-r0 / 2] * 3,
                         "end": [COLUMN[0] + r0 / 2, COLUMN[2] + r0 / 2, COLUMN[1] + r0 / 2],
                         "translation": [0, 0, 0], "scale": [1, 1, 1]}]}


def run_splish(r0, min_iterations=2):
    """One whole run of SPlisHSPlasH: only the loop of its time steps is timed; the realised
    compression is read from its density field between steps (outside the timer)."""
    pss = _load_splish()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        (d / "box.obj").write_text(_BOX_OBJ)
        (d / "scene.json").write_text(json.dumps(splish_scene(r0, min_iterations)))
        t0 = time.perf_counter()
        base = pss.Exec.SimulatorBase()
        # PEER_SPLISHSPLASH.md: headless, runSimulation() does the deferred init (boundary sampling) and
        # runs to stopAt; so stop at once there, then raise STOP_AT and loop over timeStepNoGUI()
        base.init(sceneFile=str(d / "scene.json"), useCache=False, outputDir=str(d / "out"), initialPause=False,
                  useGui=False, stopAt=1e-4)
        base.initSimulation()
        base.runSimulation()
        base.setValueFloat(base.STOP_AT, END_TIME)
        sim = pss.Simulation.getCurrent()
        # its pressure solver's parameters, set on the solver object (neither the scene's
        # "Configuration" nor a "PCISPH" block reached it: it kept minIterations 3, maxError 0.01 %);
        # read back and recorded. maxError is in percent
        ts = sim.getTimeStep()
        ts.setValueUInt(ts.MIN_ITERATIONS, int(min_iterations))
        ts.setValueUInt(ts.MAX_ITERATIONS, 100)
        ts.setValueFloat(ts.MAX_ERROR, 100.0 * ETA)
        fluid = sim.getFluidModel(0)
        visc = fluid.getViscosityBase()  # water, kinematic 1e-6 m^2/s; no wall term (ours: free slip)
        visc.setValueFloat(visc.VISCOSITY_COEFFICIENT, 1e-6)
        visc.setValueFloat(visc.VISCOSITY_COEFFICIENT_BOUNDARY, 0.0)
        used = dict(min_iterations=int(ts.getValueUInt(ts.MIN_ITERATIONS)),
                    max_iterations=int(ts.getValueUInt(ts.MAX_ITERATIONS)),
                    max_error_percent=float(ts.getValueFloat(ts.MAX_ERROR)),
                    cfl_max_time_step=float(sim.getValueFloat(sim.CFL_MAX_TIMESTEPSIZE)),
                    viscosity=type(visc).__name__, viscosity_coefficient=float(visc.getValueFloat(
                        visc.VISCOSITY_COEFFICIENT)), fluid_volume=float(fluid.getVolume(0)),
                    omp_num_threads=os.environ.get("OMP_NUM_THREADS", ""))
        tm = pss.TimeManager.getCurrent()
        n_fluid = fluid.numActiveParticles()
        n_bnd = sum(sim.getBoundaryModel(i).numberOfParticles() for i in range(sim.numberOfBoundaryModels()))
        setup = time.perf_counter() - t0
        t_start = tm.getTime()
        wall = cpu = 0.0
        dts, its, cm, cx = [], [], [], []
        while True:
            c0, t0 = time.process_time(), time.perf_counter()
            more = base.timeStepNoGUI()
            wall += time.perf_counter() - t0
            cpu += time.process_time() - c0
            if not more:
                break
            dts.append(tm.getTimeStepSize())
            its.append(sim.getTimeStep().getNumIterations())
            rho = np.array(fluid.getFieldBuffer("density"), copy=False)[:n_fluid]  # re-read: z-sort reorders
            e = np.maximum(rho / RHO0 - 1.0, 0.0)  # the density this step started from
            cm.append(float(e.mean()))
            cx.append(float(e.max()))
        t_sim = tm.getTime() - t_start
        base.cleanup()
    # the density read after step k is the one step k started from (the state step k-1 accepted):
    # pair it with step k-1's dt
    st = _stats(dts[:-1], cm[1:], cx[1:])
    st["compression_mean_start"] = float(cm[0])  # the density the first timed step started from
    return dict(code=f"SPlisHSPlasH min_it {min_iterations}", n_fluid=int(n_fluid), n_boundary=int(n_bnd), steps=len(dts),
                t_sim=float(t_sim), wall=wall, cpu=cpu, setup=setup, dt_mean=float(np.mean(dts)),
                dt_max=float(np.max(dts)),
                iterations=float(np.mean(its)), solver_parameters=used, **st)


def _versions():
    v = {"python": platform.python_version()}
    for m in ("numba", "numpy"):
        v[m] = __import__(m).__version__
    try:
        from importlib.metadata import version
        v["pysplishsplash"] = version("pysplishsplash")
        v["volcano_sph"] = version("volcano-sph")
    except Exception:
        pass
    return v


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000, 100_000])
    p.add_argument("--repeats", type=int, nargs="+", default=[3],
                   help="whole runs per code and count: one value, or one per count (e.g. 3 3 1)")
    p.add_argument("--peer-min-iterations", type=int, nargs="+", default=[2, 3],
                   help="SPlisHSPlasH variants: its PCISPH minIterations (2: its usual setting; its signed-mean "
                        "stop rule always stops there; 3: ours, for equal compression)")
    p.add_argument("--our-min-iterations", type=int, nargs="*", default=[2],
                   help="extra variants of ours at SPlisHSPlasH's dt cap with this PCISPH minimum (ours is 3; 2 is "
                        "SPlisHSPlasH's default): a variant counts only where its realised compression is equal or lower")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_peer.nc"))
    a = p.parse_args(argv)
    if len(a.repeats) not in (1, len(a.counts)) or min(a.repeats) < 1:
        print(f"error: --repeats: one value or one per count ({len(a.counts)}), each >= 1", file=sys.stderr)
        return 2
    if any(m < 1 for m in a.our_min_iterations + a.peer_min_iterations):
        print("error: --our-min-iterations / --peer-min-iterations: each >= 1", file=sys.stderr)
        return 2
    reps = a.repeats * len(a.counts) if len(a.repeats) == 1 else a.repeats
    try:
        _load_splish()
    except ImportError:
        print("error: bench_peer needs SPlisHSPlasH: pip install 'volcano-sph[peer]' (pysplishsplash 2.19.0)",
              file=sys.stderr)
        return 2
    import numba
    import xarray as xr

    from volcano_sph import provenance as pv
    runs = []
    t_all = time.perf_counter()
    for n, nrep in zip(a.counts, reps):
        r0 = spacing_for(n)
        for k in range(nrep):  # alternate the codes: drift of the machine hits both
            for code in ["ours", "ours_same_dt"] + [("ours_min", m) for m in a.our_min_iterations] + \
                    a.peer_min_iterations:
                r = (run_ours(r0) if code == "ours" else run_ours(r0, same_dt=True) if code == "ours_same_dt"
                     else run_ours(r0, same_dt=True, min_iterations=code[1]) if isinstance(code, tuple)
                     else run_splish(r0, code))
                r.update(target=n, r0=r0, repeat=k,
                         us_per_particle_step=1e6 * r["wall"] / (r["steps"] * r["n_fluid"]),
                         us_per_particle_sim_s=1e6 * r["wall"] / (r["t_sim"] * r["n_fluid"]))
                runs.append(r)
                print(f"{r['code']:>26s} {r['n_fluid']:>7d} + {r['n_boundary']:>7d}  repeat {k}: "
                      f"{r['wall']:7.1f} s, {r['steps']} steps, {r['us_per_particle_step']:.2f} us/particle-step, "
                      f"{r['us_per_particle_sim_s']:.0f} us per particle per simulated s, {r['iterations']:.2f} it, "
                      f"compression mean {100 * r['compression_mean_avg']:.3f} % (peak "
                      f"{100 * r['compression_mean_peak']:.3f} %), max {100 * r['compression_max_avg']:.2f} %",
                      flush=True)
    codes = ["volcano-sph", "volcano-sph, its dt cap"] + [our_code(True, m) for m in a.our_min_iterations] + \
        [f"SPlisHSPlasH min_it {m}" for m in a.peer_min_iterations]
    keys = [("wall", "s", "wall time of the stepping loop"), ("cpu", "s", "process CPU time of the stepping loop"),
            ("setup", "s", "setup, boundary sampling and JIT (not in wall)"),
            ("us_per_particle_step", "us", "wall time per fluid particle-step"),
            ("us_per_particle_sim_s", "us", "wall time per fluid particle per simulated second"),
            ("steps", "1", "time steps"), ("dt_mean", "s", "mean time step"),
            ("dt_max", "s", "largest time step taken"),
            ("compression_mean_start", "1", "mean realised compression of the initial column"),
            ("iterations", "1", "mean PCISPH iterations per step"),
            ("compression_mean_avg", "1", "dt-weighted run average of the mean realised compression"),
            ("compression_mean_peak", "1", "peak over steps of the mean realised compression"),
            ("compression_max_avg", "1", "dt-weighted run average of the max realised compression"),
            ("compression_max_peak", "1", "peak over steps of the max realised compression"),
            ("n_fluid", "1", "fluid particles"), ("n_boundary", "1", "boundary particles")]
    shape = (len(a.counts), len(codes), max(reps))  # NaN where a count has fewer repeats
    data = {}
    for key, unit, ln in keys:
        arr = np.full(shape, np.nan)
        for r in runs:
            arr[a.counts.index(r["target"]), codes.index(r["code"]), r["repeat"]] = r[key]
        data[key] = (("target", "code", "repeat"), arr, {"units": unit, "long_name": ln})
    ds = xr.Dataset(data, coords={
        "target": ("target", a.counts, {"units": "1", "long_name": "requested fluid particles"}),
        "code": ("code", codes), "repeat": ("repeat", np.arange(max(reps)), {"units": "1"}),
        "repeats": ("target", reps, {"units": "1", "long_name": "whole runs per code at this count"}),
        "r0": ("target", [spacing_for(n) for n in a.counts], {"units": "m", "long_name": "particle spacing"})})
    for key in ("us_per_particle_step", "us_per_particle_sim_s"):
        med = ds[key].median("repeat")
        ds[f"{key}_median"] = med.assign_attrs(units="us", long_name=ds[key].attrs["long_name"] + ", median")
        ds[f"{key}_min"] = ds[key].min("repeat").assign_attrs(units="us")
        ds[f"{key}_max"] = ds[key].max("repeat").assign_attrs(units="us")
        ratio = med.sel(code=codes[0]) / med  # per code: ours (own settings) / that code (1 for ours)
        ds[f"{key}_ratio"] = ratio.assign_attrs(units="1", long_name="ours / this code, medians")
    ds.attrs.update({
        "geometry": f"column {COLUMN} m in a tank {TANK} m (x, y, z; z up), whole run to {END_TIME} s",
        "ours": "cases/dam_break.toml solver at this geometry (PCISPH + wall constraint, eta 1 % mean, min 3 it)"
                + "".join(f"; also min {m} it at SPlisHSPlasH's dt cap" for m in a.our_min_iterations),
        "peer": "SPlisHSPlasH 2.19 PCISPH, Akinci boundary, maxError 1 %, minIterations "
                f"{' and '.join(map(str, a.peer_min_iterations))} (one variant each), CFL factor 1, dt cap "
                "0.2 (2r)/sqrt(2 g H)",
        "peer_parameters": json.dumps({r["code"]: r["solver_parameters"] for r in runs if "solver_parameters" in r}),
        "compression": "err_i = max(0, rho_i/rho0 - 1) of the state each step starts from, mean over the fluid / max",
        "goal": "ratio <= 0.67 per particle-step and per simulated second at equal or lower realised compression "
                "(issue 15)",
        "numba_threads": int(numba.get_num_threads()), "machine": platform.processor() or platform.machine(),
        "versions": json.dumps(_versions()), "git_rev": pv.git_rev(),
        "source_hash": pv.source_hash(pv.package_files() + ["benchmarks/bench_peer.py"]),
        "wall_time_s": time.perf_counter() - t_all, "runs": json.dumps(runs)})
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(out)
    print("\n| fluid | code | µs per particle-step (ours / it) | µs per particle per sim. s (ours / it) | it/step | "
          "mean compression % |")
    for n in a.counts:
        x = ds.sel(target=n)
        for c in codes:
            y = x.sel(code=c)
            print(f"| {int(y.n_fluid[0])} | {c} | {float(y.us_per_particle_step_median):.2f} "
                  f"({float(y.us_per_particle_step_ratio):.2f}x) | {float(y.us_per_particle_sim_s_median):.0f} "
                  f"({float(y.us_per_particle_sim_s_ratio):.2f}x) | {float(y.iterations.median()):.1f} | "
                  f"{100 * float(y.compression_mean_avg.median()):.3f} |")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
