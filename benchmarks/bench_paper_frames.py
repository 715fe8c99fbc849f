"""The paper-scale Eruption for the first frames of its Table 2, on this machine's CPU (issue 15, item 4).

    python -m benchmarks.bench_paper_frames [--frames 4] [--keep DIR]

Runs, in a fresh process, exactly what a user would run:

    volcano-sph run cases/eruption.toml --scale paper --end-time F*dt_frame --surface --no-progress

(r0 = 5 mm: 3.07 M mountain particles, the vent disc of 1257 lava particles at 500 layers/s, every
effect on, frames every ``output_interval`` = 0.05 s of the [scale.paper] table), then builds
Table 2 from that run (``volcano_sph.report.table2``, as ``volcano-sph report`` prints it). Recorded
per frame: lava, mountain and smoke counts, wall seconds of the steps since the last frame, of heat +
state and of the surface extraction, the steps, and the cost per lava particle-step (the frame's
step time over steps x the mean lava count of its two ends). For the whole run: the process's wall
time (set-up, i.e. sampling the mountain and its static tables, included) and its peak resident
memory. The first frame includes loading the JIT cache; the later ones are steady stepping.

Writes benchmarks/results/paper_frames.nc (xarray, with provenance) and prints the table. The
paper's own Table 2 (GTX 960, 1.3 M lava + 3 M mountain + 0.6 M smoke) takes 4.1 s per frame; its
frame length is not stated, so no ratio is claimed.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = "cases/eruption.toml"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=4, help="frames of the paper-scale run (>= 1)")
    p.add_argument("--keep", type=Path, default=None, help="keep the run in this directory (default: a scratch one)")
    a = p.parse_args(argv)
    if a.frames < 1:
        print("error: --frames must be >= 1", file=sys.stderr)
        return 2
    from volcano_sph import scene as sc
    scene = sc.load(ROOT / SCENE, scale="paper")
    dt_frame = float(scene.solver.output_interval)
    t_end = a.frames * dt_frame
    out = a.keep or Path(tempfile.mkdtemp(prefix="paper_frames_"))
    cmd = [sys.executable, "-m", "volcano_sph.cli", "run", SCENE, "--scale", "paper", "--end-time", repr(t_end),
           "--surface", "--no-progress", "--out", str(out), "--overwrite"]
    print("$ " + " ".join(cmd[2:]), flush=True)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024  # bytes (Linux reports KiB)
    if r.returncode != 0:
        print(r.stdout[-2000:] + r.stderr[-3000:], file=sys.stderr)
        print(f"error: the paper-scale run failed (exit {r.returncode})", file=sys.stderr)
        return 1
    from volcano_sph import provenance as pv
    from volcano_sph.report import format_table, table2
    ds = table2(out).load()
    n = ds.n_lava.values.astype(float)
    n_mean = 0.5 * (n + np.concatenate([[0.0], n[:-1]]))  # the mean lava count over each frame
    with np.errstate(divide="ignore", invalid="ignore"):
        per = ds.simulation_time.values / np.maximum(ds.steps.values, 1) / n_mean
    ds["us_per_lava_particle_step"] = ("frame", 1e6 * np.where(n_mean > 0, per, np.nan),
                                       {"units": "us", "long_name": "step time over steps x mean lava count"})
    ds["step_time"] = ("frame", ds.simulation_time.values / np.maximum(ds.steps.values, 1),
                       {"units": "s", "long_name": "mean wall time per step in the frame"})
    import numba
    ds.attrs.update({"command": "volcano-sph " + " ".join(cmd[3:-3]), "frame_interval_s": dt_frame, "end_time_s": t_end,
                     "wall_time_s": wall, "rss_peak_bytes": float(rss), "threads": os.environ.get("NUMBA_NUM_THREADS",
                                                                                                "default"),
                     "git_rev": pv.git_rev(ROOT), "machine": platform.processor() or platform.machine(),
                     "numba": numba.__version__, "numpy": np.__version__,
                     "source_hash": pv.source_hash(pv.package_files(ROOT) + ["benchmarks/bench_paper_frames.py",
                                                                            SCENE], ROOT),
                     "source": "benchmarks/bench_paper_frames.py"})
    print(format_table(ds))
    print("us per lava particle-step: " + " / ".join(f"{v:.2f}" for v in ds.us_per_lava_particle_step.values))
    print(f"whole run {wall:.1f} s wall (set-up included), peak memory {rss / 1e9:.2f} GB")
    res = ROOT / "benchmarks" / "results" / "paper_frames.nc"
    ds.to_netcdf(res)
    print(f"wrote {res.relative_to(ROOT)}")
    if a.keep is None:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
