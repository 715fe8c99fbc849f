"""The paper's Table 2 for the default Eruption run (``cases/eruption.toml``, Fig 8): particle counts and
wall times per 0.1 s frame, made by the ``volcano-sph run`` / ``surface`` / ``report`` machinery.

Runs the scene as shipped (full: to its end time, 4.5 s, three eruptions; quick: to 1.0 s, the first
eruption) with ``volcano_sph.solver.run`` into a scratch directory (after 3 steps of a throwaway
solver, so that JIT compilation stays out of the timers), extracts the lava surface of
every frame (``surface_run``, which times each frame) and builds Table 2 with
``volcano_sph.report.table2``. Added per frame: leaks (lava particles more than r0 inside the rock,
by true distance to the terrain surface, ``terrain.depth_below``) and the largest heat-stage active
set (mountain particles the heat stage visits) since the previous frame. ``write_extra`` writes
reports/eruption_table2.md (the table, every 9th frame) and reports/eruption_frame.png (the
rendered last frame).
Criterion: the run reaches its end time with lava in the scene, smoke emitted, and no lava
particle more than r0 inside the rock at any frame. Table 2 itself has no reference: the paper's
numbers are for 1.3 M lava particles on a GPU; the counts and times are reported.
"""
import shutil
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc

SOURCES = ["cases/eruption.toml"]
CASE = "eruption_table2"
ROOT = Path(__file__).resolve().parents[1]
EVERY = 9  # frames shown in the markdown table (0.9 s apart)
FIRST = 2  # frames summed for the heat share and the active-set range (frame 1 is start-up)
_EXTRA = {}  # the last run's rendered frame (PNG bytes), written by write_extra


def run(quick=False, backend="cpu") -> xr.Dataset:
    from volcano_sph.report import table2
    from volcano_sph.solver import run as run_scene
    from volcano_sph.render import render_run
    from volcano_sph.surface import surface_run
    from volcano_sph.terrain import depth_below, terrain_of
    t_end = 1.0 if quick else None
    ov = {"solver.backend": backend}
    if t_end is not None:
        ov["solver.end_time"] = t_end
    scene = sc.load(ROOT / "cases" / "eruption.toml", ov)
    from volcano_sph.solver import Solver
    warm = Solver(scene)  # JIT compilation outside the run's timers (a few steps of a throwaway copy)
    for _ in range(3):
        warm.step()
    del warm
    tmp = Path(tempfile.mkdtemp(prefix="eruption_table2_"))
    try:
        s = run_scene(scene, tmp, progress=False, checkpoint=False)
        surface_run(tmp, backend=s.backend)
        ds = table2(tmp)
        b = next(b for b in scene.boundary if b.type == "terrain")
        H, cell, origin = terrain_of(b, scene)
        with xr.open_dataset(tmp / "particles.nc") as p:
            leaks = []
            for f in range(p.sizes["time"]):
                x = p["x"].isel(time=f).values
                ok = np.all(np.isfinite(x), axis=1) & (p["kind"].isel(time=f).values == 0)
                x = x[ok]
                leaks.append(int(np.sum(depth_below(H, cell, origin, x, 2 * s.r0) > s.r0)) if len(x) else 0)
        ds["leaks"] = ("frame", np.array(leaks), {"units": "1", "long_name": "lava particles > r0 inside the rock"})
        with xr.open_dataset(tmp / "diagnostics.nc") as d:
            if "n_heat_boundary" in d:
                idx = np.searchsorted(ds.time.values, d["t"].values - 1e-12)
                act = np.zeros(ds.sizes["frame"], int)
                np.maximum.at(act, np.minimum(idx, ds.sizes["frame"] - 1), d["n_heat_boundary"].values.astype(int))
                ds["n_heat_active"] = ("frame", act, {"units": "1", "long_name": "largest heat-stage active set "
                                                                                 "(mountain particles) since the last frame"})
        last = ds.sizes["frame"] - 1
        png = [f for f in render_run(tmp, frames=[last], movie=False)[0] if str(f).endswith(".png")]
        _EXTRA["frame_png"] = png[0].read_bytes() if png else None
        reached = bool(s.t >= scene.solver.end_time - 1e-9)
        passed = int(reached and int(ds.n_lava[-1]) > 0 and int(ds.n_smoke.max()) > 0 and max(leaks) == 0)
        ds.attrs.update({
            "case": CASE, "scene_name": scene.name, "source": "cases/eruption.toml via validation/eruption_table2.py",
            "reference": "none (the paper's Table 2 is for 1.3 M lava particles on a GPU): counts and times reported",
            "criterion": "the run reaches its end time with lava and smoke in the scene; no lava particle more than "
                         "r0 inside the rock at any frame",
            "end_time_s": float(s.t), "particle_spacing_m": float(s.r0), "n_mountain": int(s.n_boundary),
            "steps": int(s.step_count), "heat_state_share": float(ds.heat_state_time[FIRST:].sum()
                                                                   / ds.simulation_time[FIRST:].sum()),
            "heat_state_share_frames": f"{FIRST}-{ds.sizes['frame'] - 1} (frame 1 holds the first steps: the heat "
                                       "active set starts full, compilation left over)",
            "device": s.backend.device, "passed": passed, "backend": backend, "quick": int(quick)})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return ds


def table_md(ds, every=EVERY):
    from volcano_sph.report import format_table
    return format_table(ds, every)


def write_extra(ds, out):
    """reports/eruption_table2.md and reports/eruption_frame.png."""
    out = Path(out)
    (out / "eruption_table2.md").write_text(table_md(ds) + "\n")
    if _EXTRA.get("frame_png"):
        (out / "eruption_frame.png").write_bytes(_EXTRA["frame_png"])


def plot(ds, path):
    from volcano_sph.report import plot as plot_table2
    plot_table2(ds, path)


def summary(ds):
    a = ds.attrs
    act = ""
    if "n_heat_active" in ds and ds.sizes["frame"] > FIRST:
        v = ds.n_heat_active.values[FIRST:]
        act = (f"; heat-stage active set {v.min():,}-{v.max():,} of {a['n_mountain']:,} mountain particles "
               f"({100 * v.min() / a['n_mountain']:.0f}-{100 * v.max() / a['n_mountain']:.0f} %)")
    return (f"to t = {a['end_time_s']:.1f} s: {int(ds.n_lava[-1]):,} lava ({int(ds.n_lava_solid[-1]):,} solid), "
            + ("no leaks at any frame" if int(ds.leaks.max()) == 0 else f"up to {int(ds.leaks.max())} leaks per frame")
            + f"; heat + state {100 * a['heat_state_share']:.1f} % of "
            f"the step time (frames {a.get('heat_state_share_frames', '').split(' ')[0]}){act}")
