"""Velocity damping ([effects.damping], physics/damping.py) against its analytic solution, over the
time step and up to a damping rate far beyond 1/dt.

A fully periodic box of fluid (no walls, no gravity, a jittered lattice moving at a uniform
velocity) has no external force but the damping: pressure and viscosity are pair forces and
conserve its momentum, so the exact total momentum is P(t) = P0 exp(-c t) while the damping acts
(t < until) and constant after. Swept: dt_max in {4, 2, 1, 0.5} ms and c in {5, 1e4} 1/s; the
second rate is the hard case (c dt = 5-40: an explicit -c v force would blow up at c dt > 2, and a
linear factor 1 - c dt would reverse the velocities). Per run: the largest |P - P_exact| / |P0| over
all steps, the largest particle speed when the damping ends (relative motion included: the pressure
of the jittered lattice keeps driving it, so it does not decay as exp(-c t)), and the wall time.
Criterion: error <= 1e-9 for every (c, dt) and every value finite (stable at c dt = 40); at every
dt the largest speed when the damping ends is, with c = 1e4, <= 0.1 of that with c = 5 (the strong
damping settles the relative motion too, down to what one step of pressure adds).
"""
import math
import time

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "damping_settle"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)

BOX = """
name = "periodic_box"
[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.3, 0.3, 0.3]
periodic = [true, true, true]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
max_density_error = 0.01
dt_max = 0.004
end_time = 0.2
jitter = 0.1
[material]
viscosity = 0.01
[effects.viscosity]
model = "morris1997"
wall = "free_slip"
[effects.damping]
rate = 5.0
until = 0.1
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.3, 0.3, 0.3]
velocity = [0.3, -0.2, 0.1]
"""
UNTIL = 0.1  # s
T_END = 0.15  # s: the last third without damping


def momentum(s):
    h = s.fluid_host(["v", "m"])
    return (h["m"][:, None] * h["v"]).sum(axis=0)


def _run(c, dt, backend):
    s = Solver(sc.loads(BOX, {"solver.dt_max": dt, "solver.backend": backend,
                              "effects.damping": {"rate": c, "until": UNTIL}}))
    P0 = momentum(s)
    v0 = float(np.abs(s.fluid_host(["v"])["v"]).max())
    err, t_off = 0.0, None
    t0 = time.perf_counter()
    while s.t < T_END - 1e-12:
        t_before = s.t
        s.step()
        if t_before < UNTIL:  # the damping acted in this step (it tests t at the start of the step)
            t_off = s.t
            v_off = float(np.abs(s.fluid_host(["v"])["v"]).max())
        ref = P0 * math.exp(-c * min(s.t, t_off))
        err = max(err, float(np.abs(momentum(s) - ref).max() / np.abs(P0).max()))
    wall = time.perf_counter() - t0
    return err, v_off / v0, wall, s.step_count


def _dts(quick):
    return [0.004, 0.001] if quick else [0.004, 0.002, 0.001, 0.0005]


RATES = [5.0, 1e4]  # 1/s


def levels(quick=False):
    """The case's independent runs, one per (rate, dt_max): the tasks of ``validate --scheduler``
    (validation/runner.py); ``run`` runs them in this order and assembles them."""
    return [{"name": f"c={c:g}/s dt={dt:g} s", "rate": c, "dt": dt} for c in RATES for dt in _dts(quick)]


_WARM = set()  # backends this process has compiled (once: serial run or Dask worker)


def run_level(level, quick=False, backend="cpu"):
    """One run: (momentum error [-], speed ratio [-], wall time [s], steps)."""
    if backend not in _WARM:  # JIT (or its cache load) outside every timer
        w = Solver(sc.loads(BOX, {"solver.backend": backend, "effects.damping": {"rate": 5.0, "until": UNTIL}}))
        for _ in range(2):
            w.step()
        _WARM.add(backend)
    return _run(level["rate"], level["dt"], backend)


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    dts, rates = _dts(quick), list(RATES)
    out = np.array(results, float).reshape(len(rates), len(dts), 4)  # (rate, dt, 4)
    err, v_rel, wall, steps = (out[..., k] for k in range(4))
    passed = int(np.all(np.isfinite(out)) and np.all(err <= 1e-9) and np.all(v_rel[1] <= 0.1 * v_rel[0]))
    dims = ("rate", "dt_max")
    return xr.Dataset(
        {"momentum_error": (dims, err, {"units": "1", "long_name": "max over steps of |P - P0 exp(-c t)| / |P0|"}),
         "v_off_relative": (dims, v_rel, {"units": "1", "long_name": "largest speed when the damping ends / at the start"}),
         "wall_time": (dims, wall, {"units": "s", "long_name": f"wall time of the {T_END} s run"}),
         "steps": (dims, steps, {"units": "1"})},
        coords={"rate": ("rate", rates, {"units": "s-1", "long_name": "damping rate c"}),
                "dt_max": ("dt_max", dts, {"units": "s", "long_name": "solver.dt_max (the step taken)"})},
        attrs={"case": CASE, "reference": "P(t) = P0 exp(-c min(t, t_off)) (pair forces conserve momentum)",
               "criterion": "momentum error <= 1e-9 at every (c, dt), all finite; largest speed when the "
                            "damping ends with c = 1e4 <= 0.1 of that with c = 5 at every dt",
               "passed": passed, "backend": backend, "quick": int(quick)})


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    dt = 1e3 * ds.dt_max.values
    for c in ds.rate.values:
        ax[0].loglog(dt, np.maximum(ds.momentum_error.sel(rate=c), 1e-17), "o-", label=f"c = {c:g} 1/s")
        ax[1].semilogx(dt, ds.wall_time.sel(rate=c), "o-", label=f"c = {c:g} 1/s")
    ax[0].axhline(1e-9, color="r", ls="--", lw=0.8, label="criterion 1e-9")
    ax[0].set_ylabel("max |P - P0 exp(-ct)| / |P0| [-]")
    ax[1].set_ylabel("wall time [s]")
    for a in ax:
        a.set_xlabel("dt [ms]")
        a.legend(fontsize=8)
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    e = ds.momentum_error
    return (f"momentum error <= {float(e.max()):.1e} of P0 at dt {1e3 * float(ds.dt_max.min()):g}-"
            f"{1e3 * float(ds.dt_max.max()):g} ms for c = 5 and 1e4 1/s (c dt up to "
            f"{1e4 * float(ds.dt_max.max()):.0f}); largest speed when the damping ends "
            f"{float(ds.v_off_relative.sel(rate=1e4).max()):.3f} (c = 1e4) vs "
            f"{float(ds.v_off_relative.sel(rate=5.0).min()):.2f}-{float(ds.v_off_relative.sel(rate=5.0).max()):.2f} "
            f"(c = 5) of the start's")
