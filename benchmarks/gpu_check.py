"""CPU/CUDA parity and CUDA throughput on a real GPU, in three phases (``benchmarks/gpu_check.sh``
runs each under its own ``timeout``):

    env     versions, the device numba.cuda reports (recorded, never asserted on), one tiny kernel
    parity  every scene of PARITY_SCENES on the CPU and the CUDA backend, compared after every step
            with the per-field tolerances of RTOL (and the eq (12) surface field pass); exit 1 on any
            mismatch, error, or required scene left unrun
    bench   the dam break (benchmarks/bench_step.dam_break_with) at 100k and 1M fluid particles:
            warm-up (JIT) apart from timing, several timed repeats, median and spread

Results: OUT/gpu_check.json (one section per phase, rewritten as each phase goes) and
OUT/gpu_bench.nc (netCDF3 by xarray's scipy engine: the GPU machine has no netCDF4).

The GPU machine has Python with numba, numba-cuda, numpy, scipy, xarray, matplotlib, scikit-image and
tqdm, but no netCDF4, fipy or meshio and no network; this script blocks those three imports in every
process it runs (so a dry run here proves the GPU path never needs them) and installs nothing.

    python -m benchmarks.gpu_check [env|parity|bench|all] [--out DIR] [--budget S]   (real GPU)
    python -m benchmarks.gpu_check all --dry --out /tmp/g    (NUMBA_ENABLE_CUDASIM=1, tiny sizes)

``--dry`` runs the same code on the Numba CUDA simulator with one tiny scene, one step, and the
throughput phase on that tiny dam (96 fluid particles, 1 + 2 x 1 steps), so that CI can check that
this script does not rot (tests/test_gpu_check.py).
``--inject-density EPS`` scales the CUDA density kernel's output by (1 + EPS): an honest stand-in for a
wrong kernel, which the tolerances must catch (the test uses EPS = 1e-6 and expects exit 1).
The scene list and tolerances are importable: ``from benchmarks.gpu_check import PARITY_SCENES, RTOL``.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # tests/scenes.py and an uninstalled volcano_sph, run from anywhere
    sys.path.insert(0, str(ROOT))

# not installed on the GPU machine: imports of these fail in every process of this script
MISSING_ON_GPU = ("netCDF4", "fipy", "meshio")
PRESENT_ON_GPU = ("numba", "numba_cuda", "numpy", "scipy", "xarray", "matplotlib", "skimage", "tqdm")

# ------------------------------------------------------------------------------------- scenes
# The CUDA parity scenes (the list tests/test_cuda.py runs on the simulator) and, after them, a few
# extra configurations compiled by test_every_cuda_kernel_compiles_to_ptx_for_sm90 that the
# simulator is too slow for. Every scene is a tests/scenes.py scene (~100 fluid particles).
CONTACT = {"effects.collision": {"epsilon": 0.9}, "effects.friction": {"coefficient": 0.3}}
XSPH = {"effects.xsph": {"epsilon": 0.05}}
PHASE = {"effects.phase": {"T_solidify": 1449.99, "T_melt": 1460.0}}  # near-wall lava solidifies in step 1
SMOKE = {"effects.smoke": {"T_smoke": 1300.0, "rate": 50.0, "vorticity": 0.5}, "effects.collision": {}}
IMPLICIT = {"effects.viscosity": {"model": "seeton2006", "preset": "basalt_fuji1707", "integration": "implicit",
                                  "wall": "no_slip"}}


def _ts():
    """tests/scenes.py, loaded by path (a `tests` package in site-packages would shadow the folder)."""
    name = "_gpu_check_test_scenes"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "tests" / "scenes.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


@dataclass(frozen=True)
class ParityScene:
    name: str
    build: Callable  # () -> volcano_sph.scene.Scene
    fields: tuple  # fluid fields compared after every step
    required: bool = True  # False: run only while the parity budget lasts (a skip is not a failure)
    cost_s: float = 0.0  # extras: started only with this much budget left (JIT of what they add, guessed)


PARITY_SCENES = (
    ParityScene("periodic_contact_xsph", lambda: _ts().tiny_periodic(**CONTACT, **XSPH),
                ("x", "v", "p", "rho", "T", "contact")),
    ParityScene("dam", lambda: _ts().tiny_dam(), ("x", "v", "p", "rho")),
    ParityScene("dam_xsph", lambda: _ts().tiny_dam(**XSPH), ("x", "v", "p", "rho")),
    ParityScene("dam_contact", lambda: _ts().tiny_dam(**CONTACT), ("x", "v", "p", "rho", "contact")),
    ParityScene("vent", lambda: _ts().tiny_vent(), ("x", "v", "p", "rho", "pid")),
    ParityScene("hot_dam_smoke", lambda: _ts().tiny_hot_dam(**SMOKE), ("x", "v", "p", "rho", "T")),
    ParityScene("lava_phase_contact", lambda: _ts().tiny_lava(**PHASE, **CONTACT),
                ("x", "v", "p", "rho", "T", "phase", "contact")),
    ParityScene("hot_dam_cooling", lambda: _ts().tiny_hot_dam(**{"effects.cooling": {"h_conv": 20.0}}),
                ("x", "v", "p", "rho", "T")),
    ParityScene("lava", lambda: _ts().tiny_lava(), ("x", "v", "p", "rho", "T", "mu")),
    ParityScene("lava_phase", lambda: _ts().tiny_lava(**PHASE), ("x", "v", "p", "rho", "T", "mu", "phase")),
    ParityScene("lava_phase_implicit", lambda: _ts().tiny_lava(**PHASE, **IMPLICIT),
                ("x", "v", "p", "rho", "T", "mu", "phase")),
    # extras (not in the simulator list): warm-started PCISPH with per-particle delta, the full heat
    # update without the active set, and the Wendland C2 kernel (a second set of CPU and CUDA
    # kernels to compile, hence last)
    ParityScene("dam_warm_local_delta", lambda: _ts().tiny_dam(**{"solver.warm_start": True, "solver.local_delta": True}),
                ("x", "v", "p", "rho"), required=False, cost_s=30.0),
    ParityScene("hot_dam_full_heat", lambda: _ts().tiny_hot_dam(
        **{"effects.conduction": {"boundary_conductivity": 20.0, "active_set": False}}),
                ("x", "v", "p", "rho", "T"), required=False, cost_s=30.0),
    ParityScene("dam_wendland", lambda: _ts().tiny_dam(**{"solver.kernel": "wendland_c2"}),
                ("x", "v", "p", "rho"), required=False, cost_s=100.0),
)
SCENES = {s.name: s for s in PARITY_SCENES}
DRY_SCENES = ("dam",)  # the tiniest (96 fluid, 872 boundary): ~20 s a step on the simulator

# ----------------------------------------------------------------------------------- tolerances
# Why CPU and CUDA differ at all: the CUDA sort into the cell table places particles inside a cell in atomic
# (arbitrary) order, so every neighbour sum is reassociated (a few ulp, ~1e-16 relative); NVVM
# contracts a*b+c into FMA, and libdevice exp/pow/log differ from the CPU's libm by ~1 ulp. PCISPH
# amplifies density round-off into pressure (p ~ delta (rho - rho0), with rho - rho0 ~ 1e-2 rho0:
# ~100x), and each step feeds the last one's differences back, so after STEPS = 20 steps we expect
# relative differences of ~1e-13 to 1e-11 in v and p and less in x, rho, T. The tolerances below sit
# >= 1e3 above that, and >= 1e3 below what a wrong kernel gives: a density kernel off by one part in
# 1e6 (--inject-density 1e-6) moves, in one step of the tiny dam, rho by 1e-6, p by 1e-3, v by 2e-4
# and x by 1.2e-7 (relative, measured on the simulator: 1e3 to 1e4 x the tolerances), and real bugs
# (a missed neighbour, a wrong sign or factor, a race) give 1e-3 to 1.
#   mode "max":  max_i |cpu_i - cuda_i| <= rtol * max_i |cpu_i|  (fields with a natural scale)
#   mode "elem": max_i |cpu_i - cuda_i| / |cpu_i| <= rtol          (mu spans orders of magnitude)
#   "exact":     integer fields (contact flags, phase, particle ids) must be equal
RTOL = {
    "x": (1e-9, "max"),    # |x| ~ 0.5 m: 5e-10 m, while 20 steps move particles by ~1e-2 m
    "v": (1e-7, "max"),    # |v| ~ 0.1-1 m/s; the PCISPH-amplified field
    "p": (1e-7, "max"),    # |p| ~ rho g H ~ 3e3 Pa; amplified ~100x from rho (see above)
    "rho": (1e-9, "max"),  # ~rho0: 1e-6 kg/m^3, against density errors of ~10 kg/m^3
    "T": (1e-9, "max"),    # ~1450 K: 1.5e-6 K, against ~1-100 K of heat flow in 20 steps
    "mu": (1e-7, "elem"),  # Seeton mu(T): d ln(mu)/dT ~ 0.05 /K times dT ~ 1e-10 K, plus exp/pow ulps
}
EXACT = ("contact", "phase", "pid")
SMOKE_RTOL = {"x": (1e-9, "max"), "v": (1e-7, "max"), "age": (1e-9, "max")}
BOUNDARY_T_RTOL = (1e-9, "max")  # wall temperatures (heat scenes), as fluid T
STEP_RTOL = {"t": (1e-7, "max"), "dt": (1e-7, "max")}  # dt from the CFL on max |v| (rtol of v)
# eq (12) surface field: one pass over a fixed, host-sorted order (no sort noise, no steps): only
# FMA/ulp differences, ~1e-15
SURFACE_RTOL = {"phi": (1e-9, "max"), "T": (1e-9, "max")}
# integer step diagnostics compared exactly: PCISPH iterations, n_fluid, emitted, smoke, phase and
# contact counts, CG iterations (a differing iteration count means the solves took another path)
STEPS = 20
DRY_STEPS = 1

# -------------------------------------------------------------------------------------- helpers


def block_missing_modules():
    """Make `import netCDF4` (fipy, meshio) fail in this process, as on the GPU machine."""
    for m in MISSING_ON_GPU:
        if m not in sys.modules:
            sys.modules[m] = None


def _clean(o):
    """JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o


def write_section(out: Path, section: str, data, fresh=False):
    """Set one section of OUT/gpu_check.json (read, update, atomic replace)."""
    path = out / "gpu_check.json"
    doc = {}
    if path.exists() and not fresh:
        try:
            doc = json.loads(path.read_text())
        except ValueError:
            doc = {}
    doc[section] = _clean(data)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, path)


def _version(dist):
    try:
        from importlib.metadata import version
        return version(dist)
    except Exception:
        return None


# ------------------------------------------------------------------------------------------ env


_cu = None  # numba.cuda, set by phase_env (a module global, so that the simulator can swap it)


def _inc_py(a):
    i = _cu.grid(1)
    if i < a.shape[0]:
        a[i] += 1.0


def _simulator_enabled(cuda):
    """Whether numba.cuda is the simulator (numba-cuda 0.30 has no cuda.simulator_enabled())."""
    f = getattr(cuda, "simulator_enabled", None)
    if callable(f):
        return bool(f())
    try:
        from numba.cuda.core import config
        return bool(config.ENABLE_CUDASIM)
    except Exception:
        return os.environ.get("NUMBA_ENABLE_CUDASIM", "0") not in ("", "0")


def phase_env(args, installed):
    info = {"status": "running", "dry": args.dry, "python": sys.version.split()[0], "platform": platform.platform(),
            "versions": {d: _version(d) for d in ("numba", "numba-cuda", "numpy", "scipy", "xarray")},
            "installed": installed, "blocked_imports": list(MISSING_ON_GPU),
            "env": {k: os.environ.get(k) for k in ("NUMBA_ENABLE_CUDASIM", "NUMBA_NUM_THREADS", "CUDA_VISIBLE_DEVICES")}}
    problems = [f"module {m} missing" for m in ("numba", "numpy", "scipy", "xarray") if not installed.get(m)]
    from numba import cuda
    info["simulator"] = _simulator_enabled(cuda)
    info["cuda_available"] = bool(cuda.is_available())
    if args.dry and not info["simulator"]:
        problems.append("--dry needs NUMBA_ENABLE_CUDASIM=1 before numba is imported")
    if not args.dry and info["simulator"]:
        problems.append("NUMBA_ENABLE_CUDASIM=1 without --dry: this check is for a real GPU")
    if not info["cuda_available"]:
        problems.append("numba.cuda sees no CUDA device")
    else:
        try:
            d = cuda.get_current_device()
            name = getattr(d, "name", None)  # the simulator's fake device has none
            name = name.decode() if isinstance(name, bytes) else (str(name) if name is not None else
                                                                   ("simulator" if info["simulator"] else None))
            info["device"] = {"name": name, "compute_capability": list(getattr(d, "compute_capability", ()) or ()),
                              "uuid": str(getattr(d, "uuid", "")) or None}
            try:
                free, total = cuda.current_context().get_memory_info()
                info["device"].update(memory_free_bytes=int(free), memory_total_bytes=int(total))
            except Exception as e:
                info["device"]["memory"] = repr(e)
            try:
                info["device"]["driver_version"] = list(cuda.cudadrv.driver.driver.get_version())
                info["device"]["runtime_version"] = list(cuda.runtime.get_version())
            except Exception as e:
                info["device"]["versions"] = repr(e)
            from volcano_sph.backends.cuda import CUDABackend
            info["backend_device"] = CUDABackend().device  # what the solver reports (recorded only)
            if ("simulator" in info["backend_device"]) != info["simulator"]:
                info["warnings"] = [f"the CUDA backend reports {info['backend_device']!r} but numba.cuda "
                                    f"simulator={info['simulator']} (volcano_sph/backends/cuda.py _device_name)"]
                print("env: WARNING", info["warnings"][0], flush=True)

            global _cu
            _cu = cuda
            _inc = cuda.jit(_inc_py)
            a = cuda.to_device(np.arange(1000, dtype=np.float64))
            t0 = time.perf_counter()
            _inc[4, 256](a)
            cuda.synchronize()
            info["tiny_kernel_s"] = time.perf_counter() - t0
            if not np.array_equal(a.copy_to_host(), np.arange(1000) + 1.0):
                problems.append("tiny kernel: wrong result")
        except Exception as e:
            problems.append(f"device: {e!r}")
            info["traceback"] = traceback.format_exc()[-3000:]
    info["problems"] = problems
    info["ok"] = not problems
    info["status"] = "done"
    print(f"env: python {info['python']}, numba {info['versions']['numba']}, numba-cuda {info['versions']['numba-cuda']},"
          f" simulator={info['simulator']}, device={info.get('device', {}).get('name')!r}"
          f" cc={info.get('device', {}).get('compute_capability')}", flush=True)
    print("env: not installed: " + ", ".join(m for m, v in installed.items() if not v), flush=True)
    for p in problems:
        print("env: PROBLEM", p, flush=True)
    write_section(args.out, "env", info, fresh=True)
    return info["ok"]


# --------------------------------------------------------------------------------------- parity


def _inject_density(backend, eps):
    """Scale the output of the backend's density kernel by (1 + eps) (a wrong-kernel stand-in)."""
    orig = backend.density

    def density(*a, **k):
        orig(*a, **k)
        out = a[-1]
        out.copy_to_device(out.copy_to_host() * (1.0 + eps))
    backend.density = density


def _surface_blob():
    rng = np.random.default_rng(3)
    xs = rng.random((60, 3)) * 0.06
    xs = xs[np.linalg.norm(xs - 0.03, axis=1) < 0.03]
    return xs, np.full(len(xs), 1e-6), 900.0 + 5000.0 * xs[:, 0]


SURFACE = "surface_field"  # the name of the surface field pass among the parity tasks


def _scene_traj(side, name, steps, inject):
    from volcano_sph.solver import Solver
    ps = SCENES[name]
    t0 = time.perf_counter()
    S = ps.build()
    s = Solver(S, side)
    if inject and side == "cuda":
        _inject_density(s.backend, inject)
    traj = []
    for _ in range(steps):
        rec = s.step()
        item = {"rec": {k: v for k, v in rec.items() if not k.startswith("time_")},
                "fluid": s.fluid_host(list(ps.fields))}
        if s.smoke is not None:
            item["smoke"] = s.smoke.host_arrays()
        if "T" in ps.fields:
            item["boundary_T"] = np.asarray(s.state().boundary["T"])
        traj.append(item)
    return {"traj": traj, "seconds": time.perf_counter() - t0, "device": s.backend.device,
            "n_fluid0": int(traj[0]["rec"]["n_fluid"]) if traj else 0, "n_boundary": int(s.n_boundary),
            "T0": float(S.fluid[0].temperature) if S.fluid else None}


def _surface_pass(side):
    from volcano_sph import surface as su
    from volcano_sph.backends import get_backend
    t0 = time.perf_counter()
    xs, vol, Ts = _surface_blob()
    be = get_backend(side)
    out = {}
    for withT in (True, False):
        _, phi, Tv = su.field(xs, vol, Ts, 0.02, 0.008, with_temperature=withT, backend=be)
        out[f"phi_T{int(withT)}"] = phi
        if withT:
            out["T"] = Tv
    return {"fields": out, "seconds": time.perf_counter() - t0, "device": getattr(be, "device", None)}


def run_task(side, name, steps, deadline, inject=0.0):
    """One parity task on one backend ("cpu" | "cuda"): a scene of SCENES (host copies of its fields
    after every step) or SURFACE. Not started past ``deadline`` (time.time(); extras need their
    cost_s left): then {"error": "not run: ..."}. Runs in a worker process (spawned) or the caller's."""
    block_missing_modules()
    ps = SCENES.get(name)
    cost = ps.cost_s if ps is not None and not ps.required else 0.0
    if time.time() + cost > deadline:
        r = {"error": "not run: parity budget spent"}
    else:
        try:
            r = _surface_pass(side) if name == SURFACE else _scene_traj(side, name, steps, inject)
        except Exception as e:
            r = {"error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()[-3000:]}
    print(f"  {side:4s} {name:24s} {r.get('seconds', float('nan')):7.1f} s  pid {os.getpid()}"
          + (f"  ERROR {r['error']}" if "error" in r else f"  {len(r['traj'])} steps" if "traj" in r else ""), flush=True)
    return r


def run_tasks(tasks, steps, deadline, inject, jobs):
    """{(side, name): result} for the (side, name) tasks, in ``jobs`` spawned worker processes (each
    JIT-compiles what its tasks need, so compile time, most of this phase, is spread over the cores),
    or in this process in turn when jobs == 1."""
    if jobs <= 1:
        return {t: run_task(*t, steps, deadline, inject) for t in tasks}
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    env_threads = os.environ.get("NUMBA_NUM_THREADS")
    if env_threads is None:  # tiny scenes: one Numba thread per worker, not cores x workers threads
        os.environ["NUMBA_NUM_THREADS"] = "1"
    out = {}
    try:
        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as ex:
            futs = {t: ex.submit(run_task, *t, steps, deadline, inject) for t in tasks}
            for t, f in futs.items():
                try:
                    out[t] = f.result()
                except Exception as e:  # the worker died (e.g. a CUDA fault that kills the process)
                    out[t] = {"error": f"worker: {type(e).__name__}: {e}", "traceback": traceback.format_exc()[-3000:]}
    finally:
        if env_threads is None:
            del os.environ["NUMBA_NUM_THREADS"]
    return out


def _err(a, b, rtol_mode):
    """(normalised error, ok) of two float arrays under (rtol, mode); NaN or shape mismatch fails."""
    rtol, mode = rtol_mode
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape:
        return math.inf, False
    if a.size == 0:
        return 0.0, True
    d = np.abs(a - b)
    if mode == "elem":
        e = float(np.max(d / np.maximum(np.abs(a), 1e-300)))
    else:
        e = float(d.max() / max(float(np.abs(a).max()), 1e-300))
    if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)):
        e = math.nan
    return e, bool(e <= rtol)


def _match_smoke(sa, sb):
    """Order of sb's smoke particles that matches sa's (nearest position, one to one), or None."""
    from scipy.spatial import cKDTree
    xa, xb = np.asarray(sa["x"]), np.asarray(sb["x"])
    if len(xa) != len(xb):
        return None
    if len(xa) == 0:
        return np.zeros(0, int)
    _, j = cKDTree(xb).query(xa)
    return j if len(np.unique(j)) == len(j) else None


class _Tally:
    """Per-quantity worst normalised error over the steps, and the failures."""

    def __init__(self):
        self.q = {}
        self.failures = []

    def add(self, key, step, e, ok, tol, kind):
        q = self.q.setdefault(key, {"kind": kind, "tol": tol, "max_err": 0.0, "worst_step": None, "per_step": []})
        q["per_step"].append(e)
        if q["worst_step"] is None or not (e <= q["max_err"]):
            q["max_err"], q["worst_step"] = e, step
        if not ok:
            self.failures.append(f"step {step + 1}: {key} {kind} error {e:.3g} > tolerance {tol}")


def compare_scene(name, a, b):
    """Compare one scene's CPU (a) and CUDA (b) trajectories; returns the JSON record."""
    ps = SCENES[name]
    rec = {"required": ps.required, "fields": list(ps.fields), "cpu_s": a.get("seconds"), "cuda_s": b.get("seconds")}
    errs = [f"{side}: {r['error']}" for side, r in (("cpu", a), ("cuda", b)) if "error" in r]
    if errs:
        skipped = all(e.endswith("not run: parity budget spent") for e in errs)
        rec.update(ok=False, skipped=skipped, failures=errs,
                   tracebacks=[r.get("traceback") for r in (a, b) if r.get("traceback")])
        return rec
    ta, tb = a["traj"], b["traj"]
    t = _Tally()
    if len(ta) != len(tb):
        t.failures.append(f"steps: cpu {len(ta)}, cuda {len(tb)}")
    sanity = {"contact": False, "heat": False, "smoke": False}
    for k, (ia, ib) in enumerate(zip(ta, tb)):
        ra, rb = ia["rec"], ib["rec"]
        for key, va in ra.items():
            vb = rb.get(key)
            if isinstance(va, (bool, np.bool_, int, np.integer)):
                t.add(f"diag.{key}", k, float(abs(int(va) - int(vb))) if vb is not None else math.inf,
                      vb is not None and int(va) == int(vb), 0, "exact")
            elif key in STEP_RTOL:
                e, ok = _err([va], [vb], STEP_RTOL[key])
                t.add(f"diag.{key}", k, e, ok, STEP_RTOL[key][0], STEP_RTOL[key][1])
        for f in ps.fields:
            fa, fb = ia["fluid"][f], ib["fluid"][f]
            if f in EXACT:
                n_bad = int(np.sum(np.asarray(fa) != np.asarray(fb))) if np.shape(fa) == np.shape(fb) else -1
                t.add(f, k, float(n_bad) if n_bad >= 0 else math.inf, n_bad == 0, 0, "exact")
            else:
                e, ok = _err(fa, fb, RTOL[f])
                t.add(f, k, e, ok, RTOL[f][0], RTOL[f][1])
        if "contact" in ps.fields and np.asarray(ia["fluid"]["contact"]).sum() > 0:
            sanity["contact"] = True
        if "T" in ps.fields:
            e, ok = _err(ia["boundary_T"], ib["boundary_T"], BOUNDARY_T_RTOL)
            t.add("boundary_T", k, e, ok, *BOUNDARY_T_RTOL)
            if a["T0"] is not None and np.asarray(ia["fluid"]["T"]).min() < a["T0"] - 1e-6:
                sanity["heat"] = True
        if "smoke" in ia:
            sa, sb = ia["smoke"], ib.get("smoke", {})
            if len(sa.get("x", ())) > 0:
                sanity["smoke"] = True
            j = _match_smoke(sa, sb) if sb else None
            if j is None:
                t.failures.append(f"step {k + 1}: smoke particles differ (cpu {len(sa.get('x', ()))}, "
                                  f"cuda {len(sb.get('x', ()))}, or no one-to-one match by position)")
            else:
                for f, tol in SMOKE_RTOL.items():
                    e, ok = _err(sa[f], np.asarray(sb[f])[j], tol)
                    t.add(f"smoke.{f}", k, e, ok, *tol)
    # the scene must exercise what it is there for, or its parity says nothing
    if "contact" in ps.fields and not sanity["contact"]:
        t.failures.append("sanity: no particle ever in contact (the collision stage never acted)")
    if "T" in ps.fields and not sanity["heat"]:
        t.failures.append("sanity: fluid temperature never dropped (heat did not flow)")
    if ta and "smoke" in ta[0] and not sanity["smoke"]:
        t.failures.append("sanity: no smoke particle was generated")
    rec.update(ok=not t.failures, skipped=False, steps=len(ta), n_fluid0=a["n_fluid0"], n_boundary=a["n_boundary"],
               failures=t.failures[:50], n_failures=len(t.failures), quantities=t.q,
               worst_err_over_tol=max((_ratio(q) for q in t.q.values() if q["tol"]), default=0.0))
    return rec


def _ratio(q):
    """Worst error over tolerance of one quantity (exact ones: 0 or inf)."""
    e = q["max_err"]
    if e is None or e != e:
        return math.inf
    if q["tol"] == 0:
        return 0.0 if e == 0 else math.inf
    return e / q["tol"]


def compare_surface(a, b):
    if a is None or b is None:
        return {"ok": False, "failures": ["surface field pass not run"]}
    errs = [f"{side}: {r['error']}" for side, r in (("cpu", a), ("cuda", b)) if "error" in r]
    if errs:
        return {"ok": False, "failures": errs}
    t = _Tally()
    for key in a["fields"]:
        tol = SURFACE_RTOL["T" if key == "T" else "phi"]
        e, ok = _err(a["fields"][key], b["fields"][key], tol)
        t.add(key, 0, e, ok, *tol)
    if not np.asarray(a["fields"]["phi_T1"]).max() > 0.05:
        t.failures.append("sanity: phi never exceeds 0.05")
    return {"ok": not t.failures, "failures": t.failures, "quantities": t.q,
            "cpu_s": a.get("seconds"), "cuda_s": b.get("seconds")}


def phase_parity(args, t_start):
    names = args.scenes or (list(DRY_SCENES) if args.dry else [s.name for s in PARITY_SCENES])
    unknown = [n for n in names if n not in SCENES]
    if unknown:
        raise SystemExit(f"unknown scene(s) {unknown}; known: {list(SCENES)}")
    steps = args.steps or (DRY_STEPS if args.dry else STEPS)
    jobs = args.jobs or (1 if args.dry else max(2, (os.cpu_count() or 2) - 2))
    deadline = t_start + args.budget
    head = {"status": "running", "dry": args.dry, "steps": steps, "scenes_requested": names, "jobs": jobs,
            "inject_density": args.inject_density, "budget_s": args.budget,
            "tolerances": {"fluid": RTOL, "exact": EXACT, "smoke": SMOKE_RTOL, "boundary_T": BOUNDARY_T_RTOL,
                           "step": STEP_RTOL, "surface": SURFACE_RTOL}}
    write_section(args.out, "parity", head)
    print(f"parity: {len(names)} scenes x {steps} steps, CPU and CUDA"
          f" {f'in up to {jobs} worker processes' if jobs > 1 else 'in turn, in this process'}"
          + (f", CUDA density scaled by 1 + {args.inject_density:g}" if args.inject_density else ""), flush=True)
    req = [n for n in names if SCENES[n].required]
    extra = [n for n in names if not SCENES[n].required]
    order = req + ([] if args.no_surface else [SURFACE]) + extra  # extras last: they give way to the budget
    tasks = [(side, n) for n in order for side in ("cpu", "cuda")]
    jobs = head["jobs"] = min(jobs, len(tasks))
    res = run_tasks(tasks, steps, deadline, args.inject_density, jobs)
    a = {"scenes": {n: res[("cpu", n)] for n in names}, "surface": res.get(("cpu", SURFACE))}
    b = {"scenes": {n: res[("cuda", n)] for n in names}, "surface": res.get(("cuda", SURFACE))}
    for side, d in (("cpu", a), ("cuda", b)):
        d["device"] = next((r["device"] for (sd, _), r in res.items() if sd == side and r.get("device")), None)
        d["seconds"] = sum(r.get("seconds", 0.0) for (sd, _), r in res.items() if sd == side)
    scenes = {n: compare_scene(n, a["scenes"][n], b["scenes"][n]) for n in names}
    surface = (compare_surface(a["surface"], b["surface"]) if not args.no_surface
               else {"ok": True, "skipped": True, "failures": []})
    failed = [n for n, r in scenes.items() if not r["ok"] and not (r.get("skipped") and not r["required"])]
    skipped = [n for n, r in scenes.items() if r.get("skipped")]
    ok = not failed and surface["ok"]
    for n, r in list(scenes.items()) + [("surface_field", surface)]:
        tag = "SKIP" if r.get("skipped") else ("PASS" if r["ok"] else "FAIL")
        line = f"  {tag} {n:24s}"
        q = r.get("quantities", {})
        if q:
            line += "  " + "  ".join(f"{k} {v['max_err']:.1e}" for k, v in q.items()
                                     if k in RTOL or k.startswith("phi") or k == "boundary_T")
            line += f"  (worst err/tol {max(_ratio(v) for v in q.values()):.1e})"
        print(line, flush=True)
        for fmsg in r.get("failures", [])[:5]:
            print(f"       {fmsg}", flush=True)
    head.update(status="done", ok=ok, failed=failed, skipped=skipped, device=b.get("device"), cpu_device=a.get("device"),
                cpu_task_s=a.get("seconds"), cuda_task_s=b.get("seconds"), seconds=time.time() - t_start,
                scenes=scenes, surface_field=surface)
    write_section(args.out, "parity", head)
    print(("PARITY OK" if ok else f"PARITY FAILED: {failed + ([] if surface['ok'] else ['surface_field'])}")
          + f" ({time.time() - t_start:.0f} s; device {b.get('device')!r}"
          + (f"; skipped extras {skipped}" if skipped else "") + ")", flush=True)
    return ok


# ---------------------------------------------------------------------------------------- bench


def bench_scene(name, n):
    """The benchmark scene: the shipped dam break at ~n fluid particles (bench_step.dam_break_with), or
    (dry runs) the tests' tiny dam, whatever n: dam_break_with needs a spacing <= 0.05 m for its two
    wall layers to fit the domain (>= 800 fluid and ~3.7k wall particles, ~100 s a step on the simulator)."""
    if name == "dam_break":
        from benchmarks.bench_step import dam_break_with
        return dam_break_with(n)
    if name == "tiny_dam":
        return _ts().tiny_dam()
    raise SystemExit(f"unknown bench scene {name!r} (dam_break, tiny_dam)")


def bench_count(n, steps, repeats, warm, deadline, scene="dam_break"):
    """Time the scene with ~n fluid particles on CUDA: build, warm-up (JIT, first touch), then up to
    ``repeats`` timed blocks of ``steps`` steps (fewer when the budget runs out)."""
    from volcano_sph.solver import Solver
    t0 = time.perf_counter()
    s = Solver(bench_scene(scene, n), "cuda")
    b = s.backend
    b.sync()
    row = {"requested": n, "n_fluid": s.n_fluid, "n_boundary": s.n_boundary, "device": b.device,
           "build_s": time.perf_counter() - t0}
    t1 = time.perf_counter()
    t_last = 0.0
    for _ in range(warm):
        tw = time.perf_counter()
        s.step()
        b.sync()
        t_last = time.perf_counter() - tw
    row["warmup_s"] = time.perf_counter() - t1
    row["warmup_steps"] = warm
    reps = []
    for r in range(repeats):
        left = deadline - time.time()
        if r > 0 and left < 1.5 * steps * t_last + 2.0:
            break
        for k in s.timers:
            s.timers[k] = 0.0
        its = []
        b.sync()
        rb0 = getattr(b, "readbacks", 0)
        tr = time.perf_counter()
        for _ in range(steps):
            its.append(s.step()["iterations"])
        b.sync()
        wall = time.perf_counter() - tr
        t_last = wall / steps
        nf = s.n_fluid
        reps.append({"wall_s": wall, "us_per_particle_step": wall / steps / nf * 1e6, "iterations": float(np.mean(its)),
                     "readbacks_per_step": (getattr(b, "readbacks", 0) - rb0) / steps,
                     "stages_us": {k: v / steps / nf * 1e6 for k, v in s.timers.items()}})
    us = np.array([r["us_per_particle_step"] for r in reps])
    row.update(steps=steps, repeats=reps, n_repeats=len(reps), us_median=float(np.median(us)), us_min=float(us.min()),
               us_max=float(us.max()), spread=float((us.max() - us.min()) / np.median(us)),
               steps_per_s_median=float(1e6 / (np.median(us) * s.n_fluid)),
               iterations_mean=float(np.mean([r["iterations"] for r in reps])),
               readbacks_per_step=float(np.median([r["readbacks_per_step"] for r in reps])),
               stages_us_median={k: float(np.median([r["stages_us"][k] for r in reps])) for k in reps[0]["stages_us"]},
               t_sim_s=s.t)
    try:
        from numba import cuda
        free, total = cuda.current_context().get_memory_info()
        row["memory_used_bytes"] = int(total - free)
    except Exception:
        pass
    return row


def write_bench_nc(rows, path, attrs):
    import xarray as xr
    R = max(r["n_repeats"] for r in rows)
    stages = list(rows[0]["stages_us_median"])
    per = np.full((len(rows), R), np.nan)
    for i, r in enumerate(rows):
        per[i, :r["n_repeats"]] = [x["us_per_particle_step"] for x in r["repeats"]]
    f = lambda k: np.array([r[k] for r in rows], np.float64)  # noqa: E731
    i32 = lambda k: np.array([r[k] for r in rows], np.int32)  # noqa: E731 (netCDF3 has no int64)
    ds = xr.Dataset(
        {"us_per_particle_step": (("n", "repeat"), per, {"units": "us", "long_name": "wall time per fluid particle per step"}),
         "us_median": ("n", f("us_median"), {"units": "us"}), "us_min": ("n", f("us_min"), {"units": "us"}),
         "us_max": ("n", f("us_max"), {"units": "us"}),
         "spread": ("n", f("spread"), {"units": "1", "long_name": "(max - min) / median over repeats"}),
         "steps_per_s": ("n", f("steps_per_s_median"), {"units": "s-1"}),
         "iterations": ("n", f("iterations_mean"), {"units": "1", "long_name": "PCISPH iterations per step"}),
         "readbacks_per_step": ("n", f("readbacks_per_step"), {"units": "1", "long_name": "device-to-host copies per "
                                                                                     "step (the backend's count)"}),
         "n_boundary": ("n", i32("n_boundary"), {"units": "1"}),
         "n_requested": ("n", i32("requested"), {"units": "1"}),
         "steps_per_repeat": ("n", i32("steps"), {"units": "1"}),
         "build_s": ("n", f("build_s"), {"units": "s"}),
         "warmup_s": ("n", f("warmup_s"), {"units": "s", "long_name": "warm-up steps incl. JIT compile"}),
         "stage_us_per_particle_step": (("n", "stage"), np.array([[r["stages_us_median"].get(k, np.nan) for k in stages]
                                                                  for r in rows]), {"units": "us"})},
        coords={"n": ("n", i32("n_fluid"), {"long_name": "fluid particles"}),
                "repeat": ("repeat", np.arange(R, dtype=np.int32)), "stage": ("stage", np.array(stages, dtype=str))},
        attrs=attrs)
    tmp = path.with_suffix(".nc.tmp")
    ds.to_netcdf(tmp, engine="scipy")
    os.replace(tmp, path)


def phase_bench(args, t_start):
    scene = args.bench_scene or ("tiny_dam" if args.dry else "dam_break")
    counts = args.counts or ([96] if scene == "tiny_dam" else [100_000, 1_000_000])
    steps = args.bench_steps or (1 if args.dry else 10)
    repeats = args.repeats or (2 if args.dry else 5)
    warm = args.warm or (1 if args.dry else 3)
    deadline = t_start + args.budget
    head = {"status": "running", "dry": args.dry,
            "scene": ("cases/dam_break.toml (benchmarks/bench_step.dam_break_with)" if scene == "dam_break"
                      else "tests/scenes.py tiny_dam"),
            "counts": counts, "steps": steps, "repeats": repeats, "warmup_steps": warm, "budget_s": args.budget,
            "rows": [], "failures": []}
    write_section(args.out, "bench", head)
    block_missing_modules()
    attrs = {"backend": "cuda", "scene": head["scene"], "dry": int(args.dry), "numba": _version("numba") or "",
             "numba_cuda": _version("numba-cuda") or "", "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    for n in counts:
        est = 0.0
        if head["rows"]:  # the next count, scaled from the last one (no JIT left: same kernels, same types)
            pr = head["rows"][-1]
            ratio = n / max(pr["requested"], 1)
            est = ratio * (pr["build_s"] + (warm + steps) * pr["us_median"] * 1e-6 * pr["n_fluid"])
        if time.time() + est > deadline:
            head["failures"].append(f"{n}: not run (bench budget: ~{est:.0f} s needed, "
                                    f"{max(0.0, deadline - time.time()):.0f} s left)")
            print("bench:", head["failures"][-1], flush=True)
            continue
        try:
            r = bench_count(n, steps, repeats, warm, deadline, scene)
            head["rows"].append(r)
            print(f"bench: {r['n_fluid']:>8d} fluid {r['n_boundary']:>8d} boundary  median {r['us_median']:.4f} us/particle/step"
                  f"  [{r['us_min']:.4f}, {r['us_max']:.4f}] over {r['n_repeats']} x {steps} steps"
                  f"  ({r['steps_per_s_median']:.1f} steps/s, {r['iterations_mean']:.1f} it/step;"
                  f" build {r['build_s']:.1f} s, warm-up {r['warmup_s']:.1f} s)", flush=True)
        except Exception as e:
            head["failures"].append(f"{n}: {type(e).__name__}: {e}")
            head.setdefault("tracebacks", []).append(traceback.format_exc()[-3000:])
            print(f"bench: {n}: ERROR {type(e).__name__}: {e}", flush=True)
        if head["rows"]:  # after every count, so a timeout keeps what was measured
            try:
                write_bench_nc(head["rows"], args.out / "gpu_bench.nc",
                               dict(attrs, device=head["rows"][0]["device"], rows=json.dumps(_clean(head["rows"]))))
                head["netcdf"] = str(args.out / "gpu_bench.nc")
            except Exception as e:
                head["failures"].append(f"gpu_bench.nc: {type(e).__name__}: {e}")
        write_section(args.out, "bench", head)
    head.update(status="done", ok=not head["failures"] and len(head["rows"]) == len(counts), seconds=time.time() - t_start)
    write_section(args.out, "bench", head)
    print(("BENCH OK" if head["ok"] else f"BENCH FAILED: {head['failures']}") + f" ({head['seconds']:.0f} s)", flush=True)
    return head["ok"]


# ----------------------------------------------------------------------------------------- main


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("phase", nargs="?", default="all", choices=["env", "parity", "bench", "all"])
    p.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", "reports/gpu")))
    p.add_argument("--dry", action="store_true", help="NUMBA_ENABLE_CUDASIM=1, one tiny scene, 1 step, bench on the tiny dam")
    p.add_argument("--budget", type=float, default=None,
                   help="seconds for this phase (all: for each phase); defaults: parity 220, bench 165 (dry: 1e4)")
    p.add_argument("--scenes", nargs="+", default=None, help=f"parity scenes (default all; dry: {' '.join(DRY_SCENES)})")
    p.add_argument("--steps", type=int, default=None, help=f"parity steps per scene (default {STEPS}; dry {DRY_STEPS})")
    p.add_argument("--jobs", type=int, default=None,
                   help="parity worker processes (default: cores - 2, at least 2; dry: 1 = in this process)")
    p.add_argument("--inject-density", type=float, default=0.0, metavar="EPS",
                   help="scale the CUDA density kernel's output by 1 + EPS (a wrong kernel: parity must fail)")
    p.add_argument("--no-surface", action="store_true", help="parity: leave out the surface field pass")
    p.add_argument("--counts", type=int, nargs="+", default=None, help="bench fluid counts (default 100000 1000000)")
    p.add_argument("--bench-scene", choices=["dam_break", "tiny_dam"], default=None,
                   help="dam_break (default: bench_step.dam_break_with at each count) or tiny_dam (dry default)")
    p.add_argument("--bench-steps", type=int, default=None, help="timed steps per repeat (default 10; dry 1)")
    p.add_argument("--repeats", type=int, default=None, help="timed repeats (default 5; dry 2)")
    p.add_argument("--warm", type=int, default=None, help="untimed warm-up steps incl. JIT (default 3; dry 1)")
    a = p.parse_args(argv)
    if a.dry:
        if "numba" in sys.modules and os.environ.get("NUMBA_ENABLE_CUDASIM") != "1":
            raise SystemExit("--dry: numba already imported without NUMBA_ENABLE_CUDASIM=1")
        os.environ["NUMBA_ENABLE_CUDASIM"] = "1"  # before numba is imported here and in spawned workers
    a.out.mkdir(parents=True, exist_ok=True)
    installed = {m: importlib.util.find_spec(m) is not None for m in PRESENT_ON_GPU + MISSING_ON_GPU}
    block_missing_modules()
    budgets = {"env": 1e4, "parity": 220.0, "bench": 165.0} if not a.dry else {k: 1e4 for k in ("env", "parity", "bench")}
    ok = True
    for ph in (["env", "parity", "bench"] if a.phase == "all" else [a.phase]):
        t0 = time.time()
        args = argparse.Namespace(**vars(a))
        args.budget = a.budget if a.budget is not None else budgets[ph]
        if ph == "env":
            good = phase_env(args, installed)
            if not good and a.phase == "all":
                return 2
        elif ph == "parity":
            good = phase_parity(args, t0)
        else:
            good = phase_bench(args, t0)
        ok = ok and good
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
