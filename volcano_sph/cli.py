"""Command line: ``volcano-sph run | combine | surface | render | compare | sweep | plan | report | validate | bench | schema``.

Exit status: 0 done; 2 bad input (scene, options, --out, --resume), one line
``error: <key path>: <what is allowed>``; 3 the simulation failed (NaN, time step collapse; the
frames and checkpoint before it are kept); 4 output could not be written (full disk, I/O error; every
completed frame is kept); 130 Ctrl-C and 143 SIGTERM (after writing the state reached as the last
frame and checkpoint).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _overrides(pairs):
    import tomllib
    out = {}
    for item in pairs or []:
        if "=" not in item:
            from .scene import SceneError
            raise SceneError(f"--set: expects KEY=VALUE (got {item!r})")
        k, v = item.split("=", 1)
        try:
            out[k] = tomllib.loads(f"v = {v}")["v"]
        except Exception:
            out[k] = v
    return out


def cmd_run(args):
    from .scene import load
    from .solver import run
    overrides = _overrides(args.set)
    if args.backend:
        overrides["solver.backend"] = args.backend
    if args.end_time is not None:
        overrides["solver.end_time"] = args.end_time
    scene = load(args.scene, overrides, scale=args.scale)
    solver = run(scene, args.out, progress=not args.no_progress, resume=args.resume,
                 max_steps=args.max_steps, overwrite=args.overwrite)
    tot = sum(solver.timers.values())
    print(f"{scene.name}: {solver.step_count} steps to t = {solver.t:.4f} s, {solver.n_fluid} fluid + "
          f"{solver.n_boundary} boundary particles on {solver.backend.device}; "
          f"{tot:.2f} s in stages; wrote {args.out}/particles.nc, diagnostics.nc, checkpoint.npz")
    if args.surface:  # on the run's own backend: a CUDA run extracts with the CUDA field pass
        _surface(args.out, backend=solver.backend)
    return 0


def _surface(run_dir, dx_factor=0.5, backend=None):
    from .surface import surface_run
    files = surface_run(run_dir, dx_factor=dx_factor, backend=backend)
    name = getattr(backend, "device", None) or "CPU"
    print(f"wrote {sum(str(f).endswith('.ply') for f in files)} surface meshes (PLY, per-vertex temperature and colour) and particle files "
          f"(VTU) to {run_dir}/surface/ (field pass on {name})")


def _no_run(run_dir):
    """True (after printing the error line) when run_dir holds no run's frames."""
    from pathlib import Path

    from .io import frame_files
    run = Path(run_dir)
    if frame_files(run) or (run / "particles.nc").is_file():
        return False
    print(f"error: {run}: run not found (no frames/ or particles.nc; run a scene with --out {run} first)",
          file=sys.stderr)
    return True


def cmd_combine(args):
    from .io import combine, frame_files
    if not frame_files(args.run_dir):
        return 0 if not _no_run(args.run_dir) else 2
    n = combine(args.run_dir)
    print(f"combined {n} frames into {args.run_dir}/particles.nc and diagnostics.nc")
    return 0


def _camera_args(args):
    return dict(elev=args.elev, azim=args.azim, zoom=args.zoom, view=args.view)


def _render_ready():
    """None, or the exit status 2 after one line: PyVista missing, or no off-screen OpenGL here."""
    from .render import RenderUnavailable, _pyvista, probe_opengl
    try:
        _pyvista()
        probe_opengl()
    except RenderUnavailable as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return None


def _dx_factor(v):
    if not (0.1 <= v <= 4.0):
        raise ValueError(f"--dx-factor: lava surface grid spacing / r0 must be in [0.1, 4] (got {v})")
    return v


def cmd_render(args):
    if _no_run(args.run_dir):
        return 2
    from .render import camera_for, render_run
    if (rc := _render_ready()) is not None:
        return rc
    from .io import open_particles
    try:
        camera_for("", **_camera_args(args))
        size = _size(args.size)
        _dx_factor(args.dx_factor)
        frames = None
        if args.frames:
            n = open_particles(args.run_dir).sizes["time"]
            try:
                frames = [int(f) for f in args.frames.split(",")]
            except ValueError:
                raise ValueError(f"--frames: comma-separated frame numbers, e.g. 0,10,20 (got {args.frames!r})")
            bad = [f for f in frames if not 0 <= f < n]
            if bad:
                raise ValueError(f"--frames: the run has frames 0-{n - 1} (got {bad})")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    files, times = render_run(args.run_dir, args.dx_factor, frames=frames, window=size, movie=not args.no_movie,
                              **_camera_args(args))
    sim = times["simulation_s_per_frame_median"]
    movie = ("PNG only" if args.no_movie else "with MP4" if any(str(f).endswith(".mp4") for f in files)
             else "no MP4: pip install imageio-ffmpeg")
    print(f"wrote {len(files)} files to {args.run_dir}/render/ ({movie}); "
          f"render {times['render_s_median']:.2f} s per frame (median; set-up {times['setup_s']:.1f} s once)"
          + (f", simulation {sim:.2f} s per frame (median)" if sim is not None else ""))
    return 0


def _size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except Exception:
        raise ValueError(f"--size: expects WIDTHxHEIGHT in pixels, e.g. 960x640 (got {text!r})")
    if not (64 <= w <= 8192 and 64 <= h <= 8192):
        raise ValueError(f"--size: width and height must be in [64, 8192] px (got {text!r})")
    return w, h


def cmd_compare(args):
    for r in args.runs:
        if _no_run(r):
            return 2
    from .render import camera_for, compare_runs
    if (rc := _render_ready()) is not None:
        return rc
    import numpy as np

    from .io import open_particles
    labels = args.labels or [str(r) for r in args.runs]
    try:
        if len(labels) != len(args.runs):
            raise ValueError(f"--labels: one label per run ({len(args.runs)}), got {len(labels)}")
        if not args.times or any(not (t >= 0) for t in args.times) or len(set(args.times)) != len(args.times):
            raise ValueError(f"--times: distinct simulated times >= 0 [s] (got {args.times})")
        dss = [open_particles(r) for r in args.runs]
        names = {d.attrs.get("scene_name", "") for d in dss}
        if len(names) > 1:
            raise ValueError(f"compare: the runs are of different scenes ({', '.join(sorted(names))}); "
                             f"a comparison shows one scene with different settings")
        for r, d in zip(args.runs, dss):
            t = d["time"].values
            late = [x for x in args.times if x > float(t[-1]) + 0.5 * float(np.diff(t).min() if len(t) > 1 else 0)]
            if late:
                raise ValueError(f"--times: {r} ends at t = {float(t[-1]):.3g} s (got {late})")
        for f in args.source or ():
            if not Path(f).is_file():
                raise ValueError(f"--source: {f}: file not found")
        camera_for("", **_camera_args(args))
        _dx_factor(args.dx_factor)
        size = _size(args.size)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rec = compare_runs(args.runs, labels, list(args.times), args.out, layout=args.layout, window=size,
                       dx_factor=args.dx_factor, sources=args.source or (), **_camera_args(args))
    print(f"wrote {args.out} and {args.out}.json ({len(rec['panels'])} panels, {rec['wall_time_s']:.1f} s)")
    return 0


def cmd_sweep(args):
    from .scene import SceneError
    from .sweep import SweepError, parse_vary, sweep
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("error: sweep needs Dask distributed: pip install 'volcano-sph[sweep]'", file=sys.stderr)
        return 2
    try:
        if not Path(args.scene).is_file():
            raise SweepError(f"{args.scene}: scene file not found")
        vary = parse_vary(args.vary)
        ds = sweep(args.scene, vary, args.out, repeat=args.repeat, zip_lists=args.zip, scheduler=args.scheduler,
                   workers=args.workers, threads=args.threads, metric=args.metric, retry_failed=args.retry_failed,
                   progress=not args.no_progress, fixed=_overrides(args.set), accuracy=args.accuracy,
                   cost=args.cost)
    except (SweepError, SceneError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    a = ds.attrs
    print(f"wrote {args.out}/sweep.nc and sweep.png: {a['n_ok']} ok, {a['n_failed']} failed, "
          f"{a['n_missing']} not run")
    return 0 if a["n_failed"] == 0 and a["n_missing"] == 0 else 3


def cmd_surface(args):
    from pathlib import Path
    if _no_run(args.run_dir):
        return 2
    from .backends import get_backend
    _surface(args.run_dir, args.dx_factor, backend=get_backend(args.backend))
    return 0


def cmd_report(args):
    from pathlib import Path

    from .report import report
    run = Path(args.run_dir)
    if _no_run(run):
        return 2
    ds, table = report(run, args.every)
    print(table)
    print(f"wrote {run}/table2.nc and {run}/table2.png")
    return 0


def cmd_plan(args):
    from .plan import plan
    from .scene import load
    scene = load(args.scene, _overrides(args.set), scale=args.scale)
    c = plan(scene)
    print(f"{scene.name}{' (scale ' + args.scale + ')' if args.scale else ''}: r0 = {c['particle_spacing_m']} m; "
          f"lava {c['lava_initial']:,} at start + {c['lava_from_vents']:,} from vents = {c['lava_total']:,}; "
          f"mountain {c['mountain']:,}; smoke cap {c['smoke_cap']:,}; grid cells {c['grid_cells']:,}; "
          f"memory estimate {c['memory_bytes'] / 1e9:.3g} GB (checks passed: the same as run's)")
    return 0


def cmd_validate(args):
    if args.readme:  # rewrite the README's generated blocks and reports/summary.md from the reports
        from validation.readme import main as rmain
        return rmain(["--reports", args.out] + (["--check"] if args.check else []))
    from validation.runner import main as vmain
    from validation.runner import print_stale
    if args.stale:
        return print_stale(args.out)
    try:
        if args.scheduler:
            import distributed  # noqa: F401
    except ImportError:
        print("error: --scheduler needs Dask distributed: pip install 'volcano-sph[sweep]'", file=sys.stderr)
        return 2
    try:
        return vmain(args.cases, quick=args.quick, out=args.out, backend=args.backend, all_cases=args.all,
                     scheduler=args.scheduler, workers=args.workers, threads=args.threads)
    except ValueError as e:  # SweepError: workers x threads above the cores
        print(f"error: {e}", file=sys.stderr)
        return 2


def cmd_bench(args):
    from benchmarks.bench_step import main as bmain
    return bmain(["--counts", *map(str, args.counts)] + (["--backend", args.backend] if args.backend else []))


def cmd_schema(args):
    from .schema import main as smain
    return smain()


def main(argv=None):
    p = argparse.ArgumentParser(prog="volcano-sph", description="SPH volcano eruptions (Zhang et al. 2017)")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene")
    r.add_argument("scene")
    r.add_argument("--out", default="runs/out")
    r.add_argument("--backend", choices=("cpu", "cuda", "auto"))
    r.add_argument("--end-time", type=float, help="override solver.end_time [s]")
    r.add_argument("--max-steps", type=int)
    r.add_argument("--resume", help="checkpoint.npz to continue from (a run's own checkpoint appends to its --out)")
    r.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key")
    r.add_argument("--no-progress", action="store_true")
    r.add_argument("--surface", action="store_true", help="also extract the lava surface of every frame")
    r.add_argument("--scale", help="apply the scene's [scale.NAME] table (e.g. paper)")
    r.set_defaults(func=cmd_run)
    cb = sub.add_parser("combine", help="(re)write particles.nc and diagnostics.nc from a run's frames")
    cb.add_argument("run_dir")
    cb.set_defaults(func=cmd_combine)
    sf = sub.add_parser("surface", help="surface meshes (PLY) and particle files (VTU) of a finished run")
    sf.add_argument("run_dir")
    sf.add_argument("--dx-factor", type=float, default=0.5, help="grid spacing as a fraction of r0")
    sf.add_argument("--backend", default="cpu", choices=("cpu", "cuda", "auto"),
                    help="where the field + temperature pass runs (marching cubes runs on the CPU)")
    sf.set_defaults(func=cmd_surface)
    def camera_opts(p):
        p.add_argument("--elev", type=float, help="camera height angle above the horizontal [deg] (scene preset)")
        p.add_argument("--azim", type=float, help="camera direction in the x-y plane from +x [deg] (scene preset)")
        p.add_argument("--zoom", type=float, help="> 1 moves the camera in (scene preset)")
        p.add_argument("--view", choices=("lava", "scene"), help="frame the lava's reach or the whole boundary")
        p.add_argument("--dx-factor", type=float, default=0.75, help="lava surface grid spacing / r0")

    rd = sub.add_parser("render", help="PNG frames and an MP4 of a finished run: terrain, lava surface, smoke "
                                       "(PyVista, off screen; extra 'render')")
    rd.add_argument("run_dir")
    camera_opts(rd)
    rd.add_argument("--frames", help="comma-separated frame numbers (default: all)")
    rd.add_argument("--size", default="960x640", help="image size WIDTHxHEIGHT [px]")
    rd.add_argument("--no-movie", action="store_true", help="PNG frames only")
    rd.set_defaults(func=cmd_render)
    cp = sub.add_parser("compare", help="runs side by side at the same times in one figure (the paper's Fig 6 / 7)")
    cp.add_argument("runs", nargs="+")
    cp.add_argument("--labels", nargs="+", help="one label per run")
    cp.add_argument("--times", nargs="+", type=float, required=True, help="simulated times [s] (nearest frame)")
    cp.add_argument("--layout", choices=("rows", "columns"), default="rows",
                    help="rows: one run per row (Fig 6); columns: one run per column (Fig 7)")
    cp.add_argument("--out", required=True, help="PNG path (a .json record is written next to it)")
    cp.add_argument("--size", default="720x480", help="panel size WIDTHxHEIGHT [px]")
    cp.add_argument("--source", action="append", help="a file the figure depends on besides volcano_sph/ "
                                                      "(scene files; recorded for --stale)")
    camera_opts(cp)
    cp.set_defaults(func=cmd_compare)
    sw = sub.add_parser("sweep", help="a scene over combinations of keys, as tasks on Dask (local cluster "
                                      "or --scheduler): DIR/sweep.nc and sweep.png (accuracy against cost)")
    sw.add_argument("scene")
    sw.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...",
                    help="a scene key and its values (repeatable; the sweep is their product)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE", help="a fixed override for every task")
    sw.add_argument("--zip", action="store_true", help="pair the --vary lists element by element instead")
    sw.add_argument("--repeat", type=int, default=1, help="runs per combination (timing spread)")
    sw.add_argument("--out", required=True, help="sweep directory (tasks/, sweep.nc, sweep.png)")
    sw.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786); default: a local cluster")
    sw.add_argument("--workers", type=int, help="local cluster: worker processes (default: cores / --threads)")
    sw.add_argument("--threads", type=int, help="numba threads per task (default 1 locally)")
    sw.add_argument("--metric", help="MODULE:FUNCTION of the finished Solver -> {name: (value, unit)}")
    sw.add_argument("--accuracy", default="compression_mean", help="the figure's error axis: a metric name")
    sw.add_argument("--cost", default="wall", help="the figure's cost axis: a cost name (e.g. pair_evaluations)")
    sw.add_argument("--retry-failed", action="store_true", help="run the failed tasks of an earlier sweep again")
    sw.add_argument("--no-progress", action="store_true")
    sw.set_defaults(func=cmd_sweep)
    pl = sub.add_parser("plan", help="particle counts a scene builds, without running it")
    pl.add_argument("scene")
    pl.add_argument("--scale", help="apply the scene's [scale.NAME] table (e.g. paper)")
    pl.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key")
    pl.set_defaults(func=cmd_plan)
    rp = sub.add_parser("report", help="the paper's Table 2 (counts and times per frame) of a finished run")
    rp.add_argument("run_dir")
    rp.add_argument("--every", type=int, default=1, help="print every k-th frame")
    rp.set_defaults(func=cmd_report)
    v = sub.add_parser("validate", help="run validation cases, write reports/ (python -m validation)")
    v.add_argument("cases", nargs="*", help="case names (none: an error; --all for every case)")
    v.add_argument("--all", action="store_true", help="run every case, then rewrite README blocks and summary.md")
    v.add_argument("--quick", action="store_true")
    v.add_argument("--out", default="reports")
    v.add_argument("--backend", default="cpu", choices=("cpu", "cuda", "auto"))
    v.add_argument("--stale", action="store_true", help="list reports whose recorded source hash differs from the tree")
    v.add_argument("--readme", action="store_true", help="rewrite the README's generated blocks from the reports")
    v.add_argument("--check", action="store_true", help="with --readme: only check that README agrees (exit 1 if not)")
    v.add_argument("--scheduler", help="run the cases as Dask tasks: 'local' (a local cluster) or a scheduler address")
    v.add_argument("--workers", type=int, help="local cluster: worker processes (default: cores / --threads)")
    v.add_argument("--threads", type=int, help="numba threads per case task (default 1)")
    v.set_defaults(func=cmd_validate)
    b = sub.add_parser("bench", help="time per particle per step")
    b.add_argument("--counts", type=int, nargs="+", default=[10_000, 30_000])
    b.add_argument("--backend", choices=("cpu", "cuda"))
    b.set_defaults(func=cmd_bench)
    sc_ = sub.add_parser("schema", help="JSON Schema of scene files (for editors: completion, units, ranges)")
    sc_.set_defaults(func=cmd_schema)
    args = p.parse_args(argv)
    from .backends import BackendError
    from .io import OutputError
    from .scene import SceneError
    from .solver import SimulationError, Terminated
    try:
        return args.func(args)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BackendError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"error: simulation failed: {e}", file=sys.stderr)
        return 3
    except OutputError as e:
        print(f"error: output: {e}", file=sys.stderr)
        return 4
    except (KeyboardInterrupt, Terminated) as e:
        sig = "SIGTERM" if isinstance(e, Terminated) else "interrupted (SIGINT)"
        out = getattr(args, "out", None)
        if args.cmd != "run":
            where = ""
        elif getattr(e, "saved", False):
            where = (f": the state reached is the last frame of {out} and its checkpoint; continue with "
                     f"--resume {out}/checkpoint.npz --out {out}")
        else:
            where = ": stopped before or while writing; every frame committed before is kept"
        print(f"{sig}{where}", file=sys.stderr)
        return 143 if isinstance(e, Terminated) else 130


if __name__ == "__main__":
    sys.exit(main())
