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
    fake = _FailingClose(".frame_000003.nc.tmp")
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
    monkeypatch.setattr(io, "netCDF4", _FailingClose(".frame_000002.nc.tmp"))
    rc = main(["run", str(scene), "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 4 and len(err) == 1 and err[0].startswith("error: output: cannot write frame 2"), err


# ------------------------------------------------------------------------------ kill -9, SIGTERM
def _cli(args, **kw):
    env = dict(os.environ, NUMBA_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "volcano_sph.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(path, proc, timeout=240):
    t0 = time.time()
    while not Path(path).exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


def test_kill_9_at_random_points_then_resume_equals_the_uninterrupted_run(tmp_path):
    scene = _scene_file(tmp_path, 0.16)
    ref = tmp_path / "ref"
    p = _cli(["run", str(scene), "--out", str(ref), "--no-progress"])
    assert p.wait() == 0, p.communicate()
    rnd = random.Random(14)
    out = tmp_path / "out"
    args = ["run", str(scene), "--out", str(out), "--no-progress"]
    for attempt in range(3):  # killed at a random moment after a random frame, then resumed (appending)
        proc = _cli(args)
        k = min(max(2, len(io.frame_files(out))) + rnd.randint(0, 2), 7)
        _wait_for(out / "frames" / f"frame_{k:06d}.nc", proc)
        time.sleep(rnd.uniform(0.0, 0.3))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert proc.returncode == -signal.SIGKILL
        for f in io.frame_files(out):  # every committed frame reads
            with netCDF4.Dataset(f) as d:
                assert np.all(np.isfinite(d["x"][:]))
        args = ["run", str(scene), "--out", str(out), "--no-progress", "--resume", str(out / "checkpoint.npz")]
    proc = _cli(args)
    assert proc.wait() == 0, proc.communicate()
    _same_frames(ref, out)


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


def test_files_are_within_1_2x_of_their_compressed_data(tmp_path):
    # 2,400 particles, 6 frames: the file against zlib (level 4, byte-shuffled) of each frame's arrays,
    # the same compression the writer asks netCDF for, i.e. chunking and metadata cost < 20 %
    s = run(tiny_dam(**{"solver.particle_spacing": 0.015, "solver.end_time": 0.01,
                        "solver.output_interval": 0.002}), tmp_path, progress=False)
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
    assert n > 2000 and size <= 1.2 * comp, (size, comp, size / comp)
    assert size / (n * nf) < 100  # bytes per particle-frame, 8 float64 values each (64 raw)


def test_surface_writes_paraview_collections(tmp_path):
    from volcano_sph.surface import surface_run
    run(tiny_dam(**{"solver.end_time": 0.04}), tmp_path, progress=False)
    surface_run(tmp_path)
    pvd = (tmp_path / "surface" / "particles.pvd").read_text()
    assert pvd.count("<DataSet") == 3 and 'file="particles_0002.vtu"' in pvd and 'timestep="0.04' in pvd
    assert (tmp_path / "surface" / "surface.pvd").exists()
