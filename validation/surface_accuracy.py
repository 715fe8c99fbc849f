"""Surface extraction (eq 12) against exact geometry and an exact temperature field.

Particles on the rest lattice (spacing r0 = 10 mm, h = 2 r0) filling (a) a sphere of radius 0.1 m
and (b) a box 0.2 x 0.2 x 0.1 m, each with the linear temperature T = 1000 K + 1000 K/m * x.
Swept: grid spacing dx in {r0, r0/2, r0/4} (quick: {r0, r0/2}). Per case and dx: enclosed volume
and area of the extracted mesh against the exact solid (relative errors), watertightness, the
largest vertex-temperature error against the linear field, and the wall time (field + temperature
pass + marching cubes): what accuracy costs.
Criterion: every mesh watertight; sphere volume error falls with dx and is <= 1 % at the finest dx;
sphere area within 5 % (the lattice leaves a ripple of scale r0 on the iso-surface, measured ~2.5 %
at r0/R = 0.1, that does not vanish with dx); vertex temperature error <= |grad T| h / 2 (eq 12 is
a Shepard average, exact for constants; at the surface its neighbourhood is one-sided, which
biases it inwards by at most about h/2). The box's volume and area are reported, not judged: the
kernel rounds its edges and corners over ~h, which no grid refinement removes (~6 % area, ~1.3 %
volume at this size, 5 h thick).
"""
import time

import numpy as np
import xarray as xr

from volcano_sph import surface as su
from volcano_sph.kernels import KERNELS
from volcano_sph.sampling import lattice_block
from volcano_sph.solver import lattice_mass

CASE = "surface_accuracy"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)
R0, H = 0.01, 0.02
R = 0.1
BOX = (0.2, 0.2, 0.1)
GRAD = 1000.0  # K/m


def _particles(shape):
    if shape == "sphere":
        pts = lattice_block([-R] * 3, [R] * 3, R0)
        x = pts[np.linalg.norm(pts, axis=1) < R]
        return x, 4.0 / 3.0 * np.pi * R ** 3, 4.0 * np.pi * R ** 2
    a, b, c = BOX
    x = lattice_block([0, 0, 0], list(BOX), R0)
    return x, a * b * c, 2 * (a * b + b * c + a * c)


def _dxs(quick):
    return [R0, R0 / 2] if quick else [R0, R0 / 2, R0 / 4]


SHAPES = ["sphere", "box"]
_WARM = []  # this process compiled the extraction (once: serial run or Dask worker)


def levels(quick=False):
    """The case's independent runs, one per (shape, grid spacing): the tasks of ``validate --scheduler``
    (validation/runner.py); ``run`` runs them in this order and assembles them."""
    return [{"name": f"{shp} dx={dx:.4g} m", "shape": shp, "dx": dx} for shp in SHAPES for dx in _dxs(quick)]


def run_level(level, quick=False, backend="cpu"):
    """One shape at one grid spacing: volume/area errors [-], vertex T error [K], watertight, wall times [s]."""
    if not _WARM:  # JIT outside every timer
        su.extract(*[np.zeros((8, 3)) + np.arange(8)[:, None] * R0, np.full(8, R0 ** 3), np.full(8, 1.0)], H, R0)
        _WARM.append(1)
    m = lattice_mass(1000.0, R0, H, KERNELS["cubic_spline"][0])
    x, V_ex, A_ex = _particles(level["shape"])
    vol = np.full(len(x), m / 1000.0)
    T = 1000.0 + GRAD * x[:, 0]
    dx = level["dx"]
    t0 = time.perf_counter()
    mesh = su.extract(x, vol, T, H, dx)
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    su.extract(x, vol, None, H, dx, with_temperature=False)
    wall_noT = time.perf_counter() - t0
    A, V = su.area_volume(mesh["verts"], mesh["faces"])
    return dict(vol=abs(V / V_ex - 1), area=abs(A / A_ex - 1),
                T=float(np.max(np.abs(mesh["T_vert"] - (1000.0 + GRAD * mesh["verts"][:, 0])))),
                tight=int(su.is_watertight(mesh["faces"])), wall=wall, wall_noT=wall_noT)


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    dxs, shapes = _dxs(quick), list(SHAPES)
    shape = (len(shapes), len(dxs))
    vol_err, area_err, T_err, wall, wall_noT = (np.array([r[k] for r in results], float).reshape(shape)
                                                for k in ("vol", "area", "T", "wall", "wall_noT"))
    tight = np.array([r["tight"] for r in results], np.int8).reshape(shape)
    T_bound = GRAD * H / 2
    ok = bool(np.all(tight == 1) and np.all(np.diff(vol_err[0]) < 0) and vol_err[0, -1] <= 0.01
              and np.all(area_err[0] <= 0.05) and np.all(T_err <= T_bound))
    dims = ("shape", "dx")
    ds = xr.Dataset(
        {"volume_error": (dims, vol_err, {"units": "1", "long_name": "|V_mesh / V_exact - 1|"}),
         "area_error": (dims, area_err, {"units": "1", "long_name": "|A_mesh / A_exact - 1|"}),
         "T_vertex_error": (dims, T_err, {"units": "K", "long_name": "max |T_vertex - T_exact(vertex)|"}),
         "watertight": (dims, tight, {"units": "1"}),
         "wall_time": (dims, wall, {"units": "s", "long_name": "extraction with the temperature pass"}),
         "wall_time_no_T": (dims, wall_noT, {"units": "s", "long_name": "extraction without the temperature pass"})},
        coords={"shape": shapes, "dx": ("dx", dxs, {"units": "m", "long_name": "grid spacing"})},
        attrs={"case": CASE, "reference": "exact sphere / box volume and area; exact linear temperature field",
               "criterion": "watertight; sphere volume error falls with dx, <= 1 % at finest; sphere area within 5 %; "
                            f"vertex T error <= |grad T| h / 2 = {T_bound:g} K",
               "passed": int(ok), "backend": backend, "quick": int(quick), "r0_m": R0, "h_m": H})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    for i, s in enumerate(ds.shape.values):
        d = ds.sel(shape=s)
        ax[0].loglog(ds.dx, d.volume_error, "o-", label=f"{s} volume")
        ax[0].loglog(ds.dx, d.area_error, "s--", label=f"{s} area")
        # the two shapes' T errors can coincide: the second one dashed with open markers shows both
        ax[1].semilogx(ds.dx, d.T_vertex_error, "o-" if i == 0 else "s--", mfc=None if i == 0 else "none", label=s)
        ax[2].loglog(d.wall_time, d.volume_error, "o-", label=f"{s} (with T)")
        ax[2].loglog(d.wall_time_no_T, d.volume_error, "x:", label=f"{s} (no T)")
    ax[0].set_xlabel("dx [m]"); ax[0].set_ylabel("relative error of volume and area [-]")
    ax[1].set_xlabel("dx [m]"); ax[1].set_ylabel("max vertex T error [K]")
    ax[2].set_xlabel("wall time [s]"); ax[2].set_ylabel("relative volume error [-]")
    for a in ax:
        a.legend(fontsize=7)
        log_ticks(a)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    sph = ds.sel(shape="sphere")
    r0 = float(ds.attrs["r0_m"])
    cells = ", ".join(f"{100 * float(e):.2f} % at dx = " + ("r0" if abs(r0 / float(dx) - 1) < 1e-9 else f"r0/{r0 / float(dx):.0f}")
                      for dx, e in
                      zip(ds.dx.values, sph.volume_error.values))
    return (f"sphere volume error {cells}; sphere area within {100 * float(sph.area_error.max()):.1f} %; vertex T "
            f"within {float(ds.T_vertex_error.max()):.2f} K (Shepard bound {GRAD * ds.attrs['h_m'] / 2:g} K); "
            + ("watertight" if bool((ds.watertight == 1).all()) else "NOT watertight"))
