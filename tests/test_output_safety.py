"""Nothing lost (issue 14): frames committed one by one survive a write failure, kill -9 and signals;
a resume into the same --out appends and equals the uninterrupted run bit for bit; an existing run is
never overwritten silently; the final state and a checkpoint are always written; the output is CF and
compact."""
import os
import random
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from tests.scenes import TINY_DAM, tiny_dam
from volcano_sph import io
from volcano_sph.cli import main
from volcano_sph.scene import SceneError
from volcano_sph.solver import run
from volcano_sph.state import ParticleState

ROOT = Path(__file__).resolve().parents[1]


def _same_frames(a, b, skip_time_vars=True):
    """Every frame variable of two particles.nc equal bit for bit (NaN == NaN); diagnostics too, but for wall times."""
    with xr.open_dataset(Path(a) / "particles.nc") as pa, xr.open_dataset(Path(b) / "particles.nc") as pb:
        assert pa.sizes == pb.sizes, (dict(pa.sizes), dict(pb.sizes))
        for k in pa.variables:
            np.testing.assert_array_equal(pa[k].values, pb[k].values, err_msg=k)
    with xr.open_dataset(Path(a) / "diagnostics.nc") as da, xr.open_dataset(Path(b) / "diagnostics.nc") as db:
        assert da.sizes == db.sizes
        for k in da.variables:
            if not (skip_time_vars and k.startswith("time_")):
                np.testing.assert_array_equal(da[k].values, db[k].values, err_msg=k)


def _scene_file(tmp_path, end_time=0.1):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY_DAM.replace("end_time = 0.1", f"end_time = {end_time}"))
    return p


# ------------------------------------------------------------------------------ write failure
class _FailingClose:
    """netCDF4 namespace whose Dataset raises the HDF error of a full disk when the file matching
    ``match`` is closed (after its data were written), as netCDF4 did on a full filesystem."""

    def __init__(self, match):
        self.match, self.failed = match, 0

    def __getattr__(self, name):
        return getattr(netCDF4, name)

    def Dataset(self, path, *a, **k):
        d = netCDF4.Dataset(path, *a, **k)
        if self.match not in str(path):
            return d
        outer = self

        class Proxy:
            def __enter__(self):
                return d

            def __exit__(self, *exc):
                d.close()
                outer.failed += 1
                raise RuntimeError("NetCDF: HDF error")
        return Proxy()


def test_a_write_failure_keeps_every_completed_frame_and_resume_appends_bit_identically(tmp_path, monkeypatch):
    ref = tmp_path / "ref"
    run(tiny_dam(), ref, progress=False)
    out = tmp_path / "out"
    fake = _FailingClose(".frame_000003.nc.")
    monkeypatch.setattr(io, "netCDF4", fake)
    with pytest.raises(io.OutputError, match=r"frame 3 .* 3 earlier frame\(s\) .* complete"):
        run(tiny_dam(), out, progress=False)
    monkeypatch.setattr(io, "netCDF4", netCDF4)
    assert fake.failed == 1
    assert [f.name for f in io.frame_files(out)] == [f"frame_{i:06d}.nc" for i in range(3)]
    assert not list((out / "frames").glob(".*tmp")) and not list(out.glob(".*tmp"))  # no half-written files
    with io.open_particles(out) as p:  # combined on read: the 3 committed frames
        assert p.sizes["time"] == 3 and np.all(np.isfinite(p["x"].values))
    ck = ParticleState.load(out / "checkpoint.npz")
    assert ck.meta["frame"] == 2 and abs(ck.t - 0.04) < 1e-9
    run(tiny_dam(), out, progress=False, resume=out / "checkpoint.npz")  # same --out: appends
    _same_frames(ref, out)


def test_cli_reports_an_output_failure_in_one_line_with_exit_4(tmp_path, monkeypatch, capsys):
    scene = _scene_file(tmp_path, 0.05)
    monkeypatch.setattr(io, "netCDF4", _FailingClose(".frame_000002.nc."))
    rc = main(["run", str(scene), "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 4 and len(err) == 1 and err[0].startswith("error: output: cannot write frame 2"), err


# ------------------------------------------------------------------------------ kill -9, SIGTERM
def _cli(args, env_extra=None, **kw):
    env = dict(os.environ, NUMBA_NUM_THREADS="1", PYTHONPATH=str(ROOT), **(env_extra or {}))
    return subprocess.Popen([sys.executable, "-m", "volcano_sph.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(path, proc, timeout=240):
    t0 = time.time()
    while not Path(path).exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


def test_kill_9_at_every_commit_point_then_resume_equals_the_uninterrupted_run(tmp_path):
    # SIGKILL injected (io._test_crash) where a crash is hardest: a frame written but not renamed, a
    # frame committed before its checkpoint, a checkpoint written but not renamed; then once at a
    # random moment; each time the run is resumed into the same --out, and the end result equals the
    # uninterrupted run bit for bit
    scene = _scene_file(tmp_path, 0.16)
    ref = tmp_path / "ref"
    p = _cli(["run", str(scene), "--out", str(ref), "--no-progress"])
    assert p.wait() == 0, p.communicate()
    out = tmp_path / "out"
    fresh = ["run", str(scene), "--out", str(out), "--no-progress"]
    resume = fresh + ["--resume", str(out / "checkpoint.npz")]
    for spec, args in (("frame_000003.nc:before_rename", fresh), ("frame_000005.nc:after_rename", resume),
                       ("checkpoint.npz:before_rename", resume)):
        n0 = len(io.frame_files(out))
        proc = _cli(args, env_extra={"VOLCANO_SPH_TEST_KILL": spec})
        proc.wait()
        assert proc.returncode == -signal.SIGKILL, (spec, proc.communicate())
        fr = io.frame_files(out)
        assert len(fr) > n0 or spec.startswith("checkpoint"), spec  # it got further each time
        if spec.endswith("before_rename"):  # the half-done file is a temporary, never a frame/checkpoint
            assert list(out.glob(".checkpoint.npz.*.tmp")) or list((out / "frames").glob(".frame_*.tmp")), spec
        if spec == "frame_000005.nc:after_rename":  # frame 5 committed, its checkpoint not: redone on resume
            assert fr[-1].name == "frame_000005.nc" and ParticleState.load(out / "checkpoint.npz").meta["frame"] == 4
        for f in fr:  # every committed frame reads
            with netCDF4.Dataset(f) as d:
                assert np.all(np.isfinite(d["x"][:]))
    proc = _cli(resume)  # a kill at a random moment of the run
    _wait_for(out / "frames" / "frame_000007.nc", proc)
    time.sleep(random.Random(14).uniform(0.0, 0.2))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc = _cli(resume)
    assert proc.wait() == 0, proc.communicate()
    _same_frames(ref, out)
    assert not list(out.glob(".*.tmp")) and not list((out / "frames").glob(".*.tmp"))


def test_sigterm_writes_the_state_reached_and_says_how_to_continue(tmp_path):
    scene = _scene_file(tmp_path, 5.0)
    out = tmp_path / "out"
    proc = _cli(["run", str(scene), "--out", str(out), "--no-progress"])
    _wait_for(out / "frames" / "frame_000002.nc", proc)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1].startswith("SIGTERM: the state reached is the last frame"), err
    ck = ParticleState.load(out / "checkpoint.npz")
    with xr.open_dataset(out / "particles.nc") as p:  # combined at the stop
        assert float(p["time"][-1]) == ck.t and ck.meta["frame"] == p.sizes["time"] - 1


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_inside_a_step_stops_after_that_step_and_the_resume_is_exact(tmp_path, monkeypatch, sig):
    # the signal arrives in the middle of step 7 (inside the pressure solve): the run finishes the
    # step, writes it as the last frame and checkpoint, and a resume continues exactly as the
    # uninterrupted run (same diagnostics for every step, same particles at every common frame time)
    from volcano_sph.physics import pressure_pcisph2009 as pp
    from volcano_sph.solver import Terminated
    ref = tmp_path / "ref"
    run(tiny_dam(), ref, progress=False)
    real = pp.PCISPH.solve
    calls = {"n": 0}

    def solve(self, ctx, dt, restart):
        calls["n"] += 1
        if calls["n"] == 7:
            os.kill(os.getpid(), sig)
        return real(self, ctx, dt, restart)
    monkeypatch.setattr(pp.PCISPH, "solve", solve)
    out = tmp_path / "out"
    with pytest.raises(Terminated if sig == signal.SIGTERM else KeyboardInterrupt) as e:
        run(tiny_dam(), out, progress=False)
    assert e.value.saved
    monkeypatch.setattr(pp.PCISPH, "solve", real)
    ck = ParticleState.load(out / "checkpoint.npz")
    assert ck.step == 7  # the whole step, not part of it
    run(tiny_dam(), out, progress=False, resume=out / "checkpoint.npz")
    with xr.open_dataset(ref / "particles.nc") as pr, xr.open_dataset(out / "particles.nc") as po:
        assert po.sizes["time"] == pr.sizes["time"] + 1  # plus the state at the signal
        po = po.sel(time=pr["time"].values)
        for k in pr.data_vars:
            np.testing.assert_array_equal(pr[k].values, po[k].values, err_msg=k)
    with xr.open_dataset(ref / "diagnostics.nc") as dr, xr.open_dataset(out / "diagnostics.nc") as do:
        for k in dr.data_vars:
            if not k.startswith("time_"):
                np.testing.assert_array_equal(dr[k].values, do[k].values, err_msg=k)


# ------------------------------------------------------------------------------ re-runs and resumes
def test_an_existing_run_is_refused_unless_overwrite(tmp_path, capsys):
    scene = _scene_file(tmp_path, 0.04)
    out = tmp_path / "o"
    assert main(["run", str(scene), "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--max-steps", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds a run (3 frame(s), to t = 0.04 s)" in err[0] and "--overwrite" in err[0]
    assert len(io.frame_files(out)) == 3  # untouched
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--max-steps", "2", "--overwrite"]) == 0
    ck = ParticleState.load(out / "checkpoint.npz")
    assert len(io.frame_files(out)) == 2 and ck.step == 2  # the old t = 0.04 s checkpoint is gone


def test_resume_from_an_older_checkpoint_copy_does_not_cut_the_history(tmp_path):
    import shutil
    out = tmp_path / "o"
    run(tiny_dam(**{"solver.end_time": 0.04}), out, progress=False)
    shutil.copy(out / "checkpoint.npz", out / "day1.npz")  # frame 2 at t = 0.04 s
    run(tiny_dam(**{"solver.end_time": 0.08}), out, progress=False, resume=out / "checkpoint.npz")
    n = len(io.frame_files(out))
    with pytest.raises(SceneError, match="goes on past this checkpoint"):
        run(tiny_dam(), out, progress=False, resume=out / "day1.npz")
    assert len(io.frame_files(out)) == n == 5


def test_a_second_run_into_the_same_directory_is_refused_while_the_first_writes(tmp_path):
    import fcntl
    out = tmp_path / "o"
    out.mkdir()
    with open(out / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running run holds it
        with pytest.raises(SceneError, match="another run is writing there"):
            run(tiny_dam(), out, progress=False)


def test_overwrite_clears_nothing_when_the_new_scene_is_refused(tmp_path):
    out = tmp_path / "o"
    run(tiny_dam(**{"solver.end_time": 0.04}), out, progress=False)
    with pytest.raises(SceneError, match="lie inside the walls"):
        run(tiny_dam(**{"fluid[0].lower": [-0.05, 0.0, 0.0]}), out, progress=False, overwrite=True)
    with pytest.raises(SceneError, match="Courant|force criterion|limit"):  # a forced step refused at step 1
        run(tiny_dam(**{"solver.dt_fixed": 0.02, "material.viscosity": 50.0}), out, progress=False, overwrite=True)
    assert len(io.frame_files(out)) == 3  # the earlier run is intact


def test_the_final_state_and_a_checkpoint_are_always_written(tmp_path):
    # a frame interval longer than the run, and a step limit that ends between frames
    s = run(tiny_dam(**{"solver.output_interval": 10.0, "solver.end_time": 0.03}), tmp_path / "a", progress=False)
    with xr.open_dataset(tmp_path / "a" / "particles.nc") as p:
        assert list(p["time"].values) == [0.0, s.t] and s.t >= 0.03
    assert ParticleState.load(tmp_path / "a" / "checkpoint.npz").t == s.t
    s = run(tiny_dam(), tmp_path / "b", progress=False, max_steps=7)
    with xr.open_dataset(tmp_path / "b" / "particles.nc") as p:
        assert p["time"].values[-1] == s.t and s.step_count == 7
        assert list(p["time"].values[:2]) == [0.0, pytest.approx(0.02)]
    assert ParticleState.load(tmp_path / "b" / "checkpoint.npz").step == 7


def test_resume_refuses_a_checkpoint_of_another_scene_naming_the_keys(tmp_path):
    run(tiny_dam(), tmp_path / "a", progress=False, max_steps=2)
    ck = tmp_path / "a" / "checkpoint.npz"
    with pytest.raises(SceneError, match=r"another scene \(differs in solver.particle_spacing\)"):
        run(tiny_dam(**{"solver.particle_spacing": 0.04}), tmp_path / "b", progress=False, resume=ck)
    # what may change on resume: end time, frame interval, fields, backend
    s = run(tiny_dam(**{"solver.end_time": 0.03, "solver.output_interval": 0.01}), tmp_path / "a",
            progress=False, resume=ck)
    assert s.t >= 0.03


@pytest.mark.parametrize("what", ["missing", "directory", "not_npz", "foreign_npz"])
def test_resume_of_something_that_is_not_a_checkpoint_is_one_line(tmp_path, capsys, what):
    scene = _scene_file(tmp_path, 0.04)
    p = tmp_path / "ck.npz"
    if what == "directory":
        p.mkdir()
    elif what == "not_npz":
        p.write_text("hello")
    elif what == "foreign_npz":
        np.savez(p, a=np.zeros(3))
    rc = main(["run", str(scene), "--out", str(tmp_path / "o"), "--no-progress", "--resume", str(p)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: --resume {p}:"), err


@pytest.mark.parametrize("args,msg", [
    (["--max-steps", "0"], "--max-steps: must be >= 1 (got 0)"),
    (["--max-steps", "-1"], "--max-steps: must be >= 1 (got -1)"),
    (["--set", "solver.cfl"], "--set: expects KEY=VALUE"),
])
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, args, msg):
    scene = _scene_file(tmp_path, 0.04)
    rc = main(["run", str(scene), "--out", str(tmp_path / "o"), "--no-progress", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and msg in err[0], err


@pytest.mark.parametrize("what", ["file", "readonly", "particles_dir"])
def test_an_unusable_out_is_one_line_exit_2(tmp_path, capsys, what):
    scene = _scene_file(tmp_path, 0.04)
    out = tmp_path / "o"
    if what == "file":
        out.write_text("x")
    elif what == "readonly":
        out.mkdir()
        out.chmod(0o500)
        if os.access(out, os.W_OK):  # root ignores the mode
            pytest.skip("running as root: a read-only directory is still writable")
    else:
        (out / "particles.nc").mkdir(parents=True)
    rc = main(["run", str(scene), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"error: --out {out}"), err


# ------------------------------------------------------------------------------ CF and size
def test_particles_nc_is_cf_with_time_as_coordinate(tmp_path):
    run(tiny_dam(), tmp_path, progress=False)
    with xr.open_dataset(tmp_path / "particles.nc") as p:
        assert p.attrs["Conventions"] == "CF-1.8" and "time" in p.coords and p["time"].attrs["units"] == "s"
        np.testing.assert_array_equal(p.sel(time=0.04, method="nearest")["x"].values, p["x"].values[2])
        for k in p.variables:
            assert "units" in p[k].attrs and "long_name" in p[k].attrs, k
        assert list(p["kind"].attrs["flag_meanings"].split()) == ["lava_fluid", "lava_solid"]
    with xr.open_dataset(tmp_path / "diagnostics.nc") as d:
        for k in d.variables:
            assert "units" in d[k].attrs and "long_name" in d[k].attrs, k


@pytest.mark.parametrize("case", ["dam", "vent"])
def test_files_are_within_1_2x_of_their_compressed_data(tmp_path, case):
    # the file against zlib (level 4, byte-shuffled) of each frame's arrays, the compression the
    # writer asks netCDF for, i.e. chunking, padding and metadata cost < 20 %: a dam of 2,400
    # particles (6 frames), and a vent whose particle count grows frame by frame (ragged frames)
    from tests.scenes import tiny_vent
    if case == "dam":
        run(tiny_dam(**{"solver.particle_spacing": 0.015, "solver.end_time": 0.01,
                        "solver.output_interval": 0.002}), tmp_path, progress=False)
    else:
        run(tiny_vent(**{"solver.particle_spacing": 0.02, "solver.end_time": 0.1, "emitter[0].radius": 0.08,
                         "solver.output_interval": 0.01}), tmp_path, progress=False)
    with xr.open_dataset(tmp_path / "particles.nc") as p:
        nf, n = p.sizes["time"], p.sizes["particle"]
        comp = 0
        for k in p.data_vars:
            a = p[k].values
            if "time" in p[k].dims:
                for i in range(nf):
                    b = np.ascontiguousarray(a[i])
                    if b.dtype.kind == "f" and np.dtype(p[k].encoding["dtype"]) == np.int8:
                        b = np.nan_to_num(b, nan=-1).astype(np.int8)
                    comp += len(zlib.compress(b.view(np.uint8).reshape(-1, b.itemsize).T.tobytes(), 4))
            else:
                comp += len(zlib.compress(a.view(np.uint8).reshape(-1, a.itemsize).T.tobytes(), 4))
    size = (tmp_path / "particles.nc").stat().st_size
    print("file / compressed data:", size / comp, "bytes per particle-frame:", size / (n * nf))
    assert size <= 1.2 * comp, (size, comp, size / comp)
    if case == "dam":  # x, v, rho, p (8 float64) and kind (int8): 65 raw bytes per particle-frame
        assert n > 2000 and size / (n * nf) < 50
    else:
        with xr.open_dataset(tmp_path / "particles.nc") as p:
            counts = p["n_particles"].values
        assert counts[0] < counts[-1] and len(set(counts)) > 3  # ragged


def test_surface_writes_paraview_collections(tmp_path):
    from volcano_sph.surface import surface_run
    run(tiny_dam(**{"solver.end_time": 0.04}), tmp_path, progress=False)
    surface_run(tmp_path)
    pvd = (tmp_path / "surface" / "particles.pvd").read_text()
    assert pvd.count("<DataSet") == 3 and 'file="particles_0002.vtu"' in pvd and 'timestep="0.04' in pvd
    srf = (tmp_path / "surface" / "surface.pvd").read_text()
    assert srf.count("<DataSet") == 3 and (tmp_path / "surface" / "surface_0002.vtu").exists()
    import meshio
    m = meshio.read(tmp_path / "surface" / "surface_0002.vtu")
    assert len(m.cells_dict.get("triangle", [])) > 0
