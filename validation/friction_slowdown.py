"""Friction slowdown: ground friction (eq 8-9 of Zhang et al. 2017) against Coulomb's law, and its
effect on a lava tongue.

(a) Incline. Five non-interacting particles (3 h apart across the slope, at different offsets to
the boundary lattice) start at rest at their rest height r0 above the first boundary layer of an
incline of angle theta, for theta in {10, 20, 30} deg and lambda in {0, 0.1, 0.3, 0.6}. Reference
(shared/REFERENCES.md): a = g (sin theta - lambda cos theta) while lambda < tan theta, rest
otherwise. Two surfaces: "plane" (boundary particles on the incline's own lattice: a flat wall) and
"terrain" (the incline as a heightfield sampled on the axis-aligned lattice, a staircase of
particles with gradient normals, as a real mountain is). The acceleration is the least-squares fit
of s(t) = s0 + v0 t + a t^2/2 to the down-slope displacement over 0.5 s. Error per (theta, lambda):
|a - a_ref| / g, mean over the five particles; for the resting cases the largest displacement.
Criterion: plane error <= 1 % of g, terrain error <= 5 % of g (the staircase is rough on the
particle scale), resting cases move less than r0/2.

(b) Lava tongue. ``cases/friction_tongue.toml`` (PCISPH lava, constant viscosity, collision and
friction) for lambda in {0, 0.1, 0.3, 0.6}: front position (98th percentile of the down-slope
coordinate) and front speed vs time, wall time per run. Criterion: the final front position and
the front speed over the last third of the run decrease strictly with lambda.
"""
import math
import time
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.physics.collision_ihmsen2010 import coulomb_incline_acceleration
from volcano_sph.solver import Solver, initial_state

CASE = "friction_slowdown"
# files besides volcano_sph/ this report depends on (provenance)
SOURCES = ["cases/friction_tongue.toml", "validation/figures.py"]
ROOT = Path(__file__).resolve().parents[1]
THETAS = (10.0, 20.0, 30.0)
LAMBDAS = (0.0, 0.1, 0.3, 0.6)
G = 9.81
R0 = 0.02
N_P = 5

INCLINE = """
name = "incline"
[domain]
lower = [-1.0, -0.4, -0.8]
upper = [1.0, 0.4, 0.8]
[solver]
particle_spacing = {r0}
dt_max = 0.002
end_time = 0.5
backend = "{backend}"
[effects.collision]
[effects.friction]
coefficient = {lam}
[[fluid]]
lower = [0.0, 0.0, 0.3]
upper = [{r0}, {wy}, 0.32]
"""
PLANE = """
[[boundary]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [{nx}, 0.0, {nz}]
size = [0.7, 1.9]
layers = 2
"""
TERRAIN = """
[[boundary]]
type = "terrain"
file = "{file}"
origin = [-0.95, -0.35, 0.0]
cell_size = 0.01
layers = 2
"""


def _incline(theta_deg, lam, surface, backend, tmp):
    th = math.radians(theta_deg)
    txt = INCLINE.format(r0=R0, lam=lam, backend=backend, wy=N_P * R0)
    n = np.array([math.sin(th), 0.0, math.cos(th)])
    sdir = np.array([math.cos(th), 0.0, -math.sin(th)])
    if surface == "plane":
        txt += PLANE.format(nx=n[0], nz=n[2])
        base = np.zeros(3)
        lift = 0.5 * R0  # the plane's first layer lies r0/2 below its surface
    else:
        xs = -0.95 + np.arange(191) * 0.01
        H = np.tile(-math.tan(th) * xs, (71, 1))
        f = Path(tmp) / f"incline_{theta_deg:g}.npy"
        np.save(f, H)
        txt += TERRAIN.format(file=f.as_posix())
        base = np.zeros(3)
        lift = None
    scene = sc.loads(txt)
    st = initial_state(scene)
    start = []
    for k in range(N_P):
        y = (k - (N_P - 1) / 2) * 3 * scene.h
        p = base - 0.6 * sdir + np.array([0.0, y, 0.0]) + sdir * (k * R0 / N_P)  # lattice offsets vary
        if lift is None:  # terrain: rest height r0 above the boundary particle below, found by search
            xb = st.boundary["x"]
            near = np.linalg.norm(xb[:, :2] - p[:2], axis=1) < 0.75 * R0
            top = xb[near][np.argmax(xb[near] @ n)]
            p = p + n * ((top - p) @ n + R0)
        else:
            p = p + lift * n
        start.append(p)
    st.fluid["x"][:] = np.array(start)
    s = Solver(scene, backend, st)
    x0 = np.array(start)
    ts, disp = [], []
    t0 = time.perf_counter()
    while s.t < 0.5 - 1e-12:
        s.step()
        h = s.fluid_host(["x"])["x"]
        ts.append(s.t)
        disp.append((h - x0) @ sdir)
    wall = time.perf_counter() - t0
    ts, disp = np.array(ts), np.array(disp)  # (steps, particles)
    A = np.stack([np.ones_like(ts), ts, 0.5 * ts ** 2], 1)
    a_fit = np.linalg.lstsq(A, disp, rcond=None)[0][2]
    return a_fit, float(np.abs(disp).max()), wall


def _tongue(lam, quick, backend):
    ov = {"effects.friction.coefficient": lam, "solver.backend": backend}
    t_end = 0.8 if quick else 1.0
    if quick:
        ov.update({"solver.particle_spacing": 0.04, "solver.dt_max": 0.004})
    ov["solver.end_time"] = t_end
    s = Solver(sc.load(ROOT / "cases" / "friction_tongue.toml", ov))
    th = math.radians(25.0)
    sdir = np.array([math.cos(th), 0.0, -math.sin(th)])
    rows = []
    every = 0.05
    next_t = 0.0
    t0 = time.perf_counter()
    while True:
        if s.t >= next_t - 1e-12:
            x = s.fluid_host(["x"])["x"]
            rows.append((s.t, float(np.percentile(x @ sdir, 98))))
            next_t += every
        if s.t >= t_end - 1e-12:
            break
        s.step()
    return np.array(rows), time.perf_counter() - t0


def run(quick=False, backend="cpu") -> xr.Dataset:
    import tempfile
    surfaces = ("plane", "terrain")
    a = np.zeros((2, len(THETAS), len(LAMBDAS), N_P))
    moved = np.zeros((2, len(THETAS), len(LAMBDAS)))
    wall = np.zeros((2, len(THETAS), len(LAMBDAS)))
    ref = np.array([[coulomb_incline_acceleration(math.radians(t), lam, G) for lam in LAMBDAS] for t in THETAS])
    with tempfile.TemporaryDirectory() as tmp:
        for si, surf in enumerate(surfaces):
            for ti, th in enumerate(THETAS):
                for li, lam in enumerate(LAMBDAS):
                    a[si, ti, li], moved[si, ti, li], wall[si, ti, li] = _incline(th, lam, surf, backend, tmp)
    err = np.abs(a - ref[None, :, :, None]).mean(axis=-1) / G
    rest = ref == 0.0
    tol = np.array([0.01, 0.05])
    ok_a = bool(np.all(err[:, ~rest] <= tol[:, None]))
    ok_rest = bool(np.all(moved[:, rest] < 0.5 * R0))
    tongue, tw = [], []
    for lam in LAMBDAS:
        rows, w = _tongue(lam, quick, backend)
        tongue.append(rows)
        tw.append(w)
    n = min(len(r) for r in tongue)
    t = tongue[0][:n, 0]
    front = np.stack([r[:n, 1] for r in tongue])
    last = t >= t[-1] - t[-1] / 3
    speed_last = np.array([np.polyfit(t[last], f[last], 1)[0] for f in front])
    speed = np.gradient(front, t, axis=1)
    ok_tongue = bool(np.all(np.diff(front[:, -1]) < 0) and np.all(np.diff(speed_last) < 0))
    passed = int(ok_a and ok_rest and ok_tongue)
    ds = xr.Dataset(
        {"a_sim": (("surface", "theta", "lam", "particle"), a, {"units": "m s-2", "long_name": "fitted acceleration"}),
         "a_ref": (("theta", "lam"), ref, {"units": "m s-2", "long_name": "Coulomb a = g (sin - lambda cos), 0 at rest"}),
         "error": (("surface", "theta", "lam"), err, {"units": "1", "long_name": "|a_sim - a_ref| / g, mean over particles"}),
         "max_displacement": (("surface", "theta", "lam"), moved, {"units": "m"}),
         "wall_time_incline": (("surface", "theta", "lam"), wall, {"units": "s"}),
         "tongue_front": (("lam", "time"), front, {"units": "m", "long_name": "front along the slope (98th pct)"}),
         "tongue_speed": (("lam", "time"), speed, {"units": "m s-1", "long_name": "front speed"}),
         "tongue_speed_last_third": ("lam", speed_last, {"units": "m s-1"}),
         "wall_time_tongue": ("lam", tw, {"units": "s"})},
        coords={"surface": list(surfaces), "theta": ("theta", list(THETAS), {"units": "degree"}),
                "lam": ("lam", list(LAMBDAS), {"units": "1", "long_name": "friction factor lambda of eq 9"}),
                "particle": np.arange(N_P), "time": ("time", t, {"units": "s"})},
        attrs={"case": CASE, "reference": "Coulomb friction on an incline (shared/REFERENCES.md)",
               "criterion": "incline |a - a_ref|/g <= 1% (plane), <= 5% (terrain); resting cases move < r0/2; "
                            "tongue front position and late front speed fall strictly with lambda",
               "passed": passed, "backend": backend, "quick": int(quick),
               "particle_spacing_m": R0})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import title
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for ti, th in enumerate(ds.theta.values):
        ax[0].plot(ds.lam, ds.a_ref[ti], "k-", lw=0.8, label="Coulomb" if ti == 0 else None)
        ax[0].plot(ds.lam, ds.a_sim.sel(surface="plane")[ti].mean("particle"), "o", label=f"plane {th:g} deg")
        ax[0].plot(ds.lam, ds.a_sim.sel(surface="terrain")[ti].mean("particle"), "x", label=f"terrain {th:g} deg")
    ax[0].set_xlabel("lambda [-]"); ax[0].set_ylabel("a [m/s^2]")
    ax[0].legend(fontsize=6, title_fontsize=6,
                 title=f"max error: plane {100 * float(ds.error.sel(surface='plane').max()):.2f} %,\n"
                       f"terrain {100 * float(ds.error.sel(surface='terrain').max()):.2f} % of g")
    for li, lam in enumerate(ds.lam.values):
        ax[1].plot(ds.time, ds.tongue_front[li], label=f"lambda={lam:g} ({float(ds.wall_time_tongue[li]):.0f} s wall)")
        ax[2].plot(ds.time, ds.tongue_speed[li], label=f"lambda={lam:g}")
    ax[1].set_xlabel("t [s]"); ax[1].set_ylabel("tongue front [m]"); ax[1].legend(fontsize=7)
    ax[2].set_xlabel("t [s]"); ax[2].set_ylabel("front speed [m/s]"); ax[2].legend(fontsize=7)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    err = ds.error.max(["theta", "lam"])
    rest = (ds.a_ref == 0.0)
    moved = float(ds.max_displacement.where(rest).max()) / float(ds.attrs["particle_spacing_m"])
    fr = ds.tongue_front.isel(time=-1).values
    sp = ds.tongue_speed_last_third.values
    falls = bool(np.all(np.diff(fr) < 0) and np.all(np.diff(sp) < 0))
    return (f"incline error <= {100 * float(err.sel(surface='plane')):.2f} % of g (plane), <= "
            f"{100 * float(err.sel(surface='terrain')):.2f} % (terrain); resting cases move <= {moved:.2f} r0; "
            f"tongue front ({fr[0]:.3f} to {fr[-1]:.3f} m) and late speed "
            + ("fall strictly with lambda" if falls else "do NOT fall strictly with lambda"))
