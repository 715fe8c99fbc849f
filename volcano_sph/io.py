"""Run output: DIR/frames/ (one self-contained file per frame), particles.nc and diagnostics.nc
(combined from the frames), checkpoint.npz.

Crash safety. Each frame is committed on its own: ``frames/frame_NNNNNN.nc`` holds the frame's
particles and the diagnostics of the steps since the frame before, is written to a temporary name,
flushed to disk (fsync) and renamed, so a frame file either exists whole or not at all, whatever
happens mid-write (kill -9, power loss, a full disk: a failed write removes its temporary file and
leaves every earlier frame as it was). The checkpoint is committed the same way after its frame.
One growing netCDF/HDF5 file cannot give this guarantee (an HDF error mid-write can leave the whole
file unreadable), which is why the frames are separate pieces. ``particles.nc`` and
``diagnostics.nc`` are combined from the pieces when the run ends (also written to a temporary name
and renamed), and again by any reader of a run whose combined files are missing or older than its
frames (``combine``, ``open_particles``): after a crash the run reads as if it had ended at its
last frame.

Layout (CF-1.8): ``time`` is the frame dimension and a coordinate [s]; rows past a frame's particle
count (counts change with vents and smoke) are NaN / -1; ``kind`` has flag_values/flag_meanings.
Every variable carries ``units`` and ``long_name``. Compression is lossless on every variable (zlib
level 4 with the shuffle filter, one chunk per frame and variable, so a file is within a few per cent
of its compressed data); no quantisation, so values read back bit for bit.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import netCDF4
import numpy as np

from .state import FLUID_CORE, FLUID_SCRATCH

KIND_FLUID = 0  # lava fluid
KIND_SOLID = 1  # lava solid (effects.phase; the same code as physics/phase_solenthaler2007.SOLID)
LAVA_KINDS = (KIND_FLUID, KIND_SOLID)  # smoke has its own variables (smoke_x, ...)

DIAG_UNITS = {
    "t": ("s", "simulated time at the end of the step"),
    "dt": ("s", "time step"),
    "iterations": ("1", "PCISPH pressure corrections, summed over the tries of a redone step"),
    "retries": ("1", "times the step was rejected (pressure solve above eta at max_iterations) and redone at half "
                "the step"),
    "cap_hit": ("1", "1 if the accepted step's pressure solve hit the iteration cap above eta"),
    "pred_err_mean": ("1", "mean compression error max(rho*-rho0,0)/rho0 of the accepted prediction"),
    "pred_err_max": ("1", "max compression error of the accepted prediction"),
    "rho_err_mean": ("1", "mean compression error at the start of the step (fresh neighbours)"),
    "rho_err_max": ("1", "max compression error at the start of the step (fresh neighbours)"),
    "v_max": ("m s-1", "largest particle speed at the start of the step"),
    "n_clamped": ("1", "particles clamped into the domain box this step"),
    "n_fluid": ("1", "number of fluid particles"),
    "time_step": ("s", "wall time of the whole step"),
    "n_emitted": ("1", "lava particles injected by the vents this step"),
}


def versions() -> dict:
    import numba
    import scipy
    import xarray
    out = {"numpy": np.__version__, "numba": numba.__version__, "scipy": scipy.__version__,
           "xarray": xarray.__version__, "netCDF4": netCDF4.__version__}
    try:
        import numba_cuda
        out["numba_cuda"] = numba_cuda.__version__
    except Exception:
        pass
    from . import __version__
    out["volcano_sph"] = __version__
    return out


def _package_hash() -> str:
    """Source hash of volcano_sph/ (provenance.py): the code that made a run (a rendered figure
    compares it with its own, so old simulations re-rendered by new code read as stale)."""
    from . import provenance as pv
    return pv.source_hash(pv.package_files())


def git_rev() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, timeout=5).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


#: what a run directory holds that RunWriter owns (--overwrite removes exactly these)
RUN_FILES = ("frames", "particles.nc", "diagnostics.nc", "checkpoint.npz", "surface", "render")
COMPRESS = dict(zlib=True, complevel=4, shuffle=True)


class OutputError(RuntimeError):
    """Output cannot be written (full disk, permissions); the message says what survived."""


def _fsync_dir(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def commit(path, write):
    """Write a file atomically: ``write(tmp_path)`` fills a temporary file beside ``path``, which is
    flushed to disk and renamed over ``path``. On any failure the temporary file is removed and
    ``path`` is left as it was; the error is re-raised."""
    import tempfile
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)  # unique: no two
    os.close(fd)  # writers (a run and a reader combining) ever share a temporary file
    tmp = Path(tmp)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        _test_crash(path.name, "before_rename")
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)
    _test_crash(path.name, "after_rename")


def _test_crash(name, when):
    """Crash injection for the tests (tests/test_output_safety.py): VOLCANO_SPH_TEST_KILL =
    "<file name>:<before_rename|after_rename>" kills this process with SIGKILL at that point."""
    spec = os.environ.get("VOLCANO_SPH_TEST_KILL")
    if spec and spec == f"{name}:{when}":
        import signal
        os.kill(os.getpid(), signal.SIGKILL)


def remove_temporaries(run_dir):
    """Temporary files a killed writer left (never complete; safe to delete)."""
    run = Path(run_dir)
    for d in (run, run / "frames"):
        if d.is_dir():
            for f in d.glob(".*.tmp"):
                try:
                    f.unlink()
                except OSError:
                    pass


def frame_files(run_dir):
    """The committed frame files of a run, in order."""
    d = Path(run_dir) / "frames"
    return sorted(d.glob("frame_*.nc"), key=lambda f: int(f.stem[6:])) if d.is_dir() else []


def run_info(run_dir):
    """(frames, last time [s]) of the run in ``run_dir``, or None when it holds no run."""
    run = Path(run_dir)
    fr = frame_files(run)
    if fr:
        with netCDF4.Dataset(fr[-1]) as d:
            return len(fr), float(d.getncattr("time_s"))
    if (run / "particles.nc").is_file() or (run / "checkpoint.npz").is_file():
        try:
            with netCDF4.Dataset(run / "particles.nc") as d:
                t = d["time"][:]
                return len(t), float(t[-1]) if len(t) else 0.0
        except Exception:
            return 0, float("nan")
    return None


def _read(var):
    """A variable's values as a plain array (fill values kept as stored: NaN / -1)."""
    var.set_auto_mask(False)
    return np.asarray(var[:])


def _var_attrs(var, unit, long):
    var.units, var.long_name = unit, long


class RunWriter:
    """Writes a run directory frame by frame (module docstring): DIR/frames/frame_NNNNNN.nc per frame,
    DIR/checkpoint.npz after it, and the combined DIR/particles.nc and diagnostics.nc at ``close``.

    ``append``: continue the run already in DIR (a resume from its own checkpoint, which names the
    last frame it covers): later frames (written after that checkpoint) are dropped, numbering goes on.
    """

    def __init__(self, out_dir, solver, fields=None, append=False):
        self.dir = Path(out_dir)
        self.frames_dir = self.dir / "frames"
        try:
            self.frames_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"--out {self.dir}: cannot create the run directory ({e.strerror or e})") from None
        self.solver = solver
        self.fields = list(fields or solver.scene.output.fields)
        for name in solver.field_spec:  # every enabled effect's fields (T, k, mu, phase) are written too
            if name not in self.fields and name not in ("m", "pid"):
                self.fields.append(name)
        from .scene import scene_hash
        self.attrs = {"scene": solver.scene.source_text, "scene_name": solver.scene.name,
                      # what rebuilds the effective scene from the text (volcano_sph/render.py: terrain)
                      "scene_base_dir": solver.scene.base_dir, "scene_scale": solver.scene.scale,
                      "scene_overrides": json.dumps(solver.scene.overrides, default=str),
                      "source_hash": _package_hash(),
                      "scene_hash": scene_hash(solver.scene),
                      "backend": solver.backend.name, "device": solver.backend.device,
                      "versions": json.dumps(versions()), "git_rev": git_rev(),
                      "Conventions": "CF-1.8", "title": f"volcano-sph run of scene {solver.scene.name}",
                      "particle_spacing_m": solver.r0, "support_radius_m": solver.h,
                      "n_boundary": solver.n_boundary,
                      "rest_density_kg_m3": solver.rho0, "particle_mass_kg": solver.mass,
                      "kernel": solver.scene.solver.kernel}
        self.output_effects = [e for e in solver.effects if hasattr(e, "frame_output")]
        self.kind_field = next((e.kind_field for e in solver.effects if getattr(e, "kind_field", None)), None)
        spec = {**FLUID_CORE, **FLUID_SCRATCH, **solver.field_spec}
        self.spec = {name: spec[name] for name in self.fields}
        for name in solver.diag_names():  # every diagnostic has a unit (an effect's or DIAG_UNITS), checked now
            diag_unit(name, solver)
        self.diag_units = {name: diag_unit(name, solver) for name in solver.diag_names()}
        remove_temporaries(self.dir)
        existing = frame_files(self.dir)
        if append:
            keep = int(solver.state0.meta.get("frame", len(existing) - 1)) + 1
            for f in existing[keep:]:  # written after the checkpoint we resume from: redone identically
                f.unlink()
            self.n_frames = min(keep, len(existing))
        else:
            for f in existing:
                f.unlink()
            self.n_frames = 0
        self.n_steps_written = 0
        self.last_t = None  # time [s] of the last frame written
        self.last_step = solver.step_count if append else None  # and its step
        self.ckpt_frame = self.n_frames - 1 if append else None  # the frame the checkpoint covers
        self._write_header()

    # -------------------------------------------------------------------------- pieces
    def _write_header(self):
        """frames/header.nc: attributes and the static boundary particles (written once per run)."""
        s = self.solver
        bh = s.bnd_host

        def write(tmp):
            with netCDF4.Dataset(tmp, "w", format="NETCDF4") as d:
                d.setncatts(self.attrs)
                d.createDimension("vec", 3)
                d.createDimension("boundary_particle", s.n_boundary)
                for name, data, unit, long in (("boundary_x", bh["x"], "m", "boundary particle position"),
                                               ("boundary_n", bh["n"], "1", "boundary particle normal"),
                                               ("boundary_volume", bh["V"], "m3", "Akinci boundary volume V_b")):
                    dims = ("boundary_particle", "vec") if data.ndim == 2 else ("boundary_particle",)
                    var = d.createVariable(name, "f8", dims, **(COMPRESS if len(data) else {}))
                    _var_attrs(var, unit, long)
                    if len(data):
                        var[:] = data
        self._commit(self.frames_dir / "header.nc", write, "the run header")

    def _commit(self, path, write, what):
        try:
            commit(path, write)
        except (OSError, RuntimeError) as e:
            done = self.n_frames
            last = f" (t = 0 to {self.last_t:.6g} s)" if self.last_t is not None and done else ""
            raise OutputError(f"cannot write {what} to {path.parent} ({getattr(e, 'strerror', None) or e}); "
                              f"{done} earlier frame(s){last} are complete in {self.frames_dir}"
                              + (f" and {self.dir / 'checkpoint.npz'}" if (self.dir / 'checkpoint.npz').exists() else "")
                              + ": free space or fix the path, then resume from the checkpoint") from None

    def frame(self):
        """Commit the current state as the next frame, with the diagnostics of the steps since the last one."""
        s = self.solver
        data = s.fluid_host(self.fields)
        n = s.n_fluid
        # the particle kind: the field an effect names as kind_field (phase: 0 fluid, 1 solid), else fluid
        kind = (np.asarray(s.fluid_host([self.kind_field])[self.kind_field]).astype(np.int8) if self.kind_field
                else np.full(n, KIND_FLUID, np.int8))
        extra = {}  # variables an effect adds to each frame (smoke: its particles), see effects.py
        for e in self.output_effects:
            extra.update(e.frame_output(s.ctx))
        n0, n1 = self.n_steps_written, len(s.diag["t"])
        diag = {name: np.asarray(values[n0:n1], float) for name, values in s.diag.items()}
        i = self.n_frames

        def write(tmp):
            with netCDF4.Dataset(tmp, "w", format="NETCDF4") as d:
                d.setncatts({"frame": i, "time_s": s.t, "step": s.step_count, "scene_hash": self.attrs["scene_hash"]})
                d.createDimension("particle", n)
                d.createDimension("vec", 3)
                z = COMPRESS if n else {}
                k = d.createVariable("kind", "i1", ("particle",), **z)
                k[:] = kind
                for name, (comps, dtype, unit, long) in self.spec.items():
                    dims = ("particle", "vec") if comps == 3 else ("particle",)
                    isf = np.dtype(dtype).kind == "f"
                    var = d.createVariable(name, "f8" if isf else "i8", dims, **z)
                    _var_attrs(var, unit, long)
                    if n:
                        var[:] = data[name]
                for name, (dims, arr, unit, long) in extra.items():
                    arr = np.asarray(arr)
                    for dn, size in zip(dims, arr.shape):
                        if dn not in d.dimensions:
                            d.createDimension(dn, size)
                    var = d.createVariable(name, arr.dtype if arr.dtype.kind != "f" else "f8", dims,
                                           **(COMPRESS if dims and arr.size else {}))
                    _var_attrs(var, unit, long)
                    if arr.size or not dims:
                        var[...] = arr
                # the steps since the last frame, one row each (one variable: small per-frame overhead)
                d.createDimension("step", n1 - n0)
                d.createDimension("diagnostic", len(diag))
                var = d.createVariable("diagnostics", "f8", ("step", "diagnostic"), **(COMPRESS if n1 > n0 else {}))
                var.names = json.dumps(list(diag))
                var.units_json = json.dumps([self.diag_units[k] for k in diag])
                if n1 > n0:
                    var[:] = np.stack([diag[k] for k in diag], axis=1)
                d.setncattr("stage_time_totals_s", json.dumps(s.timers))
        self._commit(self.frames_dir / f"frame_{i:06d}.nc", write, f"frame {i} (t = {s.t:.6g} s)")
        self.last_t, self.last_step = s.t, s.step_count
        self.n_frames += 1
        self.n_steps_written = n1

    def checkpoint(self, next_out):
        """Commit the solver state as DIR/checkpoint.npz, naming the last frame it covers."""
        st = self.solver.state()
        from .scene import scene_plain
        plain = json.loads(json.dumps(scene_plain(self.solver.scene), default=str))
        st.meta.update(frame=self.n_frames - 1, next_out=next_out, scene_hash=self.attrs["scene_hash"],
                       scene_plain=plain)
        self._commit(self.dir / "checkpoint.npz", st.save, "the checkpoint")
        self.ckpt_frame = self.n_frames - 1

    def close(self):
        """Combine the frames into particles.nc and diagnostics.nc."""
        try:
            combine(self.dir)
        except Exception as e:
            raise OutputError(f"cannot combine the frames into {self.dir}/particles.nc, diagnostics.nc "
                              f"({getattr(e, 'strerror', None) or e}); the {self.n_frames} frames are complete in "
                              f"{self.frames_dir}: `volcano-sph combine {self.dir}` once there is space") from None


def diag_unit(name, solver=None):
    """(unit, long name) of a diagnostic: an effect's own (its ``diag_units``), the core's (DIAG_UNITS),
    or a stage's wall time."""
    for e in (solver.effects if solver is not None else ()):
        if name in getattr(e, "diag_units", {}):
            return tuple(e.diag_units[name])
    if name in DIAG_UNITS:
        return DIAG_UNITS[name]
    if name.startswith("time_"):
        return "s", f"wall time of stage {name[5:]}"
    raise KeyError(f"diagnostic {name!r} has no unit: add it to the effect's diag_units")


def _stale(run):
    """True when the combined files are missing or older than the frames."""
    fr = frame_files(run)
    if not fr:
        return False
    newest = max(f.stat().st_mtime_ns for f in fr + [run / "frames" / "header.nc"] if f.exists())
    for name in ("particles.nc", "diagnostics.nc"):
        p = run / name
        if not p.exists() or p.stat().st_mtime_ns < newest:
            return True
    with netCDF4.Dataset(run / "particles.nc") as d:
        return d.dimensions["time"].size != len(fr)


def combine(run_dir):
    """(Re)write RUN/particles.nc and RUN/diagnostics.nc from the committed frames (atomically, one
    frame in memory at a time). Returns the number of frames."""
    run = Path(run_dir)
    fr = frame_files(run)
    header = run / "frames" / "header.nc"
    if not fr or not header.exists():
        raise OutputError(f"{run}: no committed frames (frames/frame_*.nc) to combine")
    n_steps = 0
    size = {"particle": 0, "vec": 3}  # largest size of each dimension over the frames
    fvars, dunits = {}, {}  # the union over the frames (a resume may change output.fields)
    for f in fr:  # sizes first: one chunk per frame and variable, exactly the largest frame
        with netCDF4.Dataset(f) as d:
            for dn, dim in d.dimensions.items():
                if dn not in ("step", "diagnostic"):
                    size[dn] = max(size.get(dn, 0), dim.size)
            n_steps += d.dimensions["step"].size
            for k in d.variables:
                if k != "diagnostics" and k not in fvars:
                    v = d[k]
                    fvars[k] = (v.dtype, v.dimensions, getattr(v, "units", "1"), getattr(v, "long_name", k))
            dg = d["diagnostics"]
            for k, u in zip(json.loads(dg.names), json.loads(dg.units_json)):
                dunits.setdefault(k, tuple(u))
    dnames = list(dunits)
    with netCDF4.Dataset(header) as h:
        attrs = {k: h.getncattr(k) for k in h.ncattrs()}
        bnd = {k: (_read(h[k]), h[k].units, h[k].long_name, h[k].dimensions) for k in h.variables}
        nb = h.dimensions["boundary_particle"].size

    def write_particles(tmp):
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as p:
            p.setncatts(attrs)
            p.createDimension("time", len(fr))
            for dn, n in size.items():
                p.createDimension(dn, n)
            p.createDimension("boundary_particle", nb)
            t = p.createVariable("time", "f8", ("time",))
            t.units, t.long_name, t.standard_name, t.axis = "s", "simulated time", "time", "T"
            c = p.createVariable("n_particles", "i8", ("time",))
            _var_attrs(c, "1", "number of lava particles in the frame")
            for k, (dtype, dims, unit, long) in fvars.items():
                full = ("time",) + dims
                shape = [1] + [size[x] for x in dims]
                isf = np.dtype(dtype).kind == "f"
                fill = np.nan if isf else (np.int8(-1) if np.dtype(dtype) == np.int8 else np.int64(-1))
                z = dict(COMPRESS, chunksizes=shape) if all(shape) else {}
                var = p.createVariable(k, dtype, full, fill_value=fill, **z)
                if k == "kind":
                    var.long_name, var.units = "particle kind", "1"
                    var.flag_values, var.flag_meanings = np.int8(LAVA_KINDS), "lava_fluid lava_solid"
                else:
                    _var_attrs(var, unit, long)
            for k, (data, unit, long, dims) in bnd.items():
                var = p.createVariable(k, "f8", dims, **(COMPRESS if nb else {}))
                _var_attrs(var, unit, long)
                if nb:
                    var[:] = data
            for i, f in enumerate(fr):
                with netCDF4.Dataset(f) as d:
                    p["time"][i] = d.getncattr("time_s")
                    n = d.dimensions["particle"].size
                    p["n_particles"][i] = n
                    for k in fvars:
                        if k not in d.variables:
                            continue
                        if not d[k].dimensions:  # a scalar per frame (n_smoke)
                            p[k][i] = _read(d[k])
                        elif d[k].shape[0]:
                            p[k][i, :d[k].shape[0]] = _read(d[k])
    commit(run / "particles.nc", write_particles)

    def write_diag(tmp):
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as p:
            p.setncatts(attrs)
            p.createDimension("step", n_steps)
            with netCDF4.Dataset(fr[-1]) as last:
                p.setncattr("stage_time_totals_s", last.getncattr("stage_time_totals_s"))
            for k in dnames:
                var = p.createVariable(k, "f8", ("step",), fill_value=np.nan,
                                       **(dict(COMPRESS, chunksizes=(n_steps,)) if n_steps else {}))
                _var_attrs(var, *dunits[k])
            cols = {k: [] for k in dnames}
            for f in fr:
                with netCDF4.Dataset(f) as d:
                    m = d.dimensions["step"].size
                    if m:
                        rows, names = _read(d["diagnostics"]), json.loads(d["diagnostics"].names)
                        for k in dnames:
                            cols[k].append(rows[:, names.index(k)] if k in names else np.full(m, np.nan))
            if n_steps:
                for k in dnames:
                    p[k][:] = np.concatenate(cols[k])
    commit(run / "diagnostics.nc", write_diag)
    return len(fr)


def ensure_combined(run_dir):
    """Combine a run's frames into particles.nc / diagnostics.nc when those are missing or older (a
    run that crashed or is still going). Returns the run directory as a Path."""
    run = Path(run_dir)
    if _stale(run):
        combine(run)
    return run


def open_particles(run_dir):
    """particles.nc of a run as an xarray Dataset (combined first if needed)."""
    import xarray as xr
    return xr.open_dataset(ensure_combined(run_dir) / "particles.nc")


def open_diagnostics(run_dir):
    """diagnostics.nc of a run as an xarray Dataset (combined first if needed)."""
    import xarray as xr
    return xr.open_dataset(ensure_combined(run_dir) / "diagnostics.nc")


def clear_run(run_dir):
    """Remove what a run wrote in DIR (RUN_FILES), nothing else."""
    run = Path(run_dir)
    for name in RUN_FILES:
        p = run / name
        if name in ("frames", "surface", "render") and p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.is_file() or p.is_symlink():
            p.unlink()
    remove_temporaries(run)
