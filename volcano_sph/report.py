"""The paper's Table 2 for any run: per output frame, particle counts (lava fluid, lava solid, lava,
mountain, smoke) and wall times (heat transfer + state transition, total simulation, surface
extraction when ``volcano-sph surface`` has run).

Times are wall seconds spent on the steps between the previous frame and this one (the paper
reports seconds per frame); ``volcano-sph report RUN_DIR`` prints the table and writes
RUN_DIR/table2.nc and RUN_DIR/table2.png (counts and times over frames).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HEAT_STAGES = ("time_heat", "time_cooling", "time_state_transition")


def table2(run_dir):
    """xarray Dataset indexed by frame (module docstring)."""
    import xarray as xr
    run = Path(run_dir)
    from .io import open_diagnostics, open_particles
    with open_particles(run) as p:
        t_frame = p["time"].values.astype(float)
        kind = p["kind"].values
        n_lava = np.sum((kind == 0) | (kind == 1), axis=1)  # lava fluid + lava solid (io.LAVA_KINDS)
        n_solid = np.sum(kind == 1, axis=1)  # lava solid (io.KIND_SOLID)
        n_smoke = p["n_smoke"].values.astype(int) if "n_smoke" in p else np.zeros(len(t_frame), int)
        n_mountain = int(p.attrs.get("n_boundary", p.sizes.get("boundary_particle", 0)))
        name = p.attrs.get("scene_name", run.name)
    with open_diagnostics(run) as d:
        t_step = d["t"].values
        heat = sum((d[k].values for k in HEAT_STAGES if k in d), np.zeros(len(t_step)))
        total = d["time_step"].values
    idx = np.searchsorted(t_frame, t_step - 1e-12)  # step at time t belongs to the first frame with t_f >= t
    nf = len(t_frame)
    heat_f = np.bincount(idx, heat, minlength=nf)[:nf]
    total_f = np.bincount(idx, total, minlength=nf)[:nf]
    steps_f = np.bincount(idx, minlength=nf)[:nf]
    surf = np.full(nf, np.nan)
    sfile = run / "surface" / "surface_times.json"
    if sfile.exists():
        for k, v in json.loads(sfile.read_text()).items():
            if int(k) < nf:
                surf[int(k)] = v
    n_fluid = n_lava - n_solid
    ds = xr.Dataset(
        {"n_lava_fluid": ("frame", n_fluid, {"units": "1", "long_name": "lava fluid particles"}),
         "n_lava_solid": ("frame", n_solid, {"units": "1", "long_name": "lava solid particles"}),
         "n_lava": ("frame", n_lava, {"units": "1", "long_name": "lava particles"}),
         "n_mountain": ("frame", np.full(nf, n_mountain), {"units": "1", "long_name": "mountain particles"}),
         "n_smoke": ("frame", n_smoke, {"units": "1", "long_name": "smoke particles"}),
         "heat_state_time": ("frame", heat_f, {"units": "s", "long_name": "wall time of heat transfer, cooling and "
                                                                          "state transition since the last frame"}),
         "simulation_time": ("frame", total_f, {"units": "s", "long_name": "wall time of the steps since the last frame"}),
         "surface_time": ("frame", surf, {"units": "s", "long_name": "wall time of the frame's surface extraction"}),
         "steps": ("frame", steps_f, {"units": "1", "long_name": "steps since the last frame"})},
        coords={"frame": np.arange(nf), "time": ("frame", t_frame, {"units": "s"})},
        attrs={"scene_name": name, "source": str(run)})
    return ds


def format_table(ds, every=1):
    """Markdown rows in the layout of the paper's Table 2."""
    head = ("| Frame | t [s] | #Lava fluid | #Lava solid | #Lava | #Mountain | #Smoke | Heat + state [s] | "
            "Simulation [s] | Surface [s] |")
    rows = [head, "|" + "---|" * 10]
    for f in range(0, ds.sizes["frame"], every):
        d = ds.isel(frame=f)
        st = float(d.surface_time)
        rows.append(f"| {f} | {float(d.time):.3f} | {int(d.n_lava_fluid):,} | {int(d.n_lava_solid):,} | {int(d.n_lava):,} | "
                    f"{int(d.n_mountain):,} | {int(d.n_smoke):,} | {float(d.heat_state_time):.3f} | "
                    f"{float(d.simulation_time):.3f} | {'-' if np.isnan(st) else f'{st:.3f}'} |")
    return "\n".join(rows)


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for k in ("n_lava_fluid", "n_lava_solid", "n_smoke"):
        ax[0].plot(ds.time, ds[k], label=ds[k].attrs["long_name"])
    ax[0].set_xlabel("t [s]"); ax[0].set_ylabel("particles [-]"); ax[0].legend(fontsize=7)
    ax[1].plot(ds.time, ds.simulation_time, label="simulation")
    ax[1].plot(ds.time, ds.heat_state_time, label="heat + state transition")
    if np.isfinite(ds.surface_time).any():
        ax[1].plot(ds.time, ds.surface_time, label="surface extraction")
    ax[1].set_xlabel("t [s]"); ax[1].set_ylabel("wall time per frame [s]"); ax[1].legend(fontsize=7)
    a = ds.attrs  # one message: the validation case and its verdict, or the run's scene
    fig.suptitle(f"{a['case']}: {'PASS' if int(a.get('passed', 0)) else 'FAIL'}" if "case" in a
                 else f"Table 2 of the run: {a.get('scene_name', '')}")
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def report(run_dir, every=1):
    ds = table2(run_dir)
    run = Path(run_dir)
    ds.to_netcdf(run / "table2.nc")
    plot(ds, run / "table2.png")
    return ds, format_table(ds, every)
