"""Sweeps on Dask (volcano_sph/sweep.py) on a 2-worker LocalCluster: the combined Dataset has one
dimension per varied key, values computed on the workers equal a serial run of the same
combination bit for bit, a worker killed mid-sweep loses no task, a restarted sweep skips what is
done, an invalid combination is recorded with its one-line error while the rest run; and
``validate --scheduler local`` writes the same reports as a serial run."""
import json
import os
import signal

import numpy as np
import pytest
import xarray as xr

pytest.importorskip("distributed")

from tests.scenes import TINY_DAM  # noqa: E402
from volcano_sph import sweep as sw  # noqa: E402

VARY = {"solver.particle_spacing": [0.05, 0.06], "solver.max_density_error": [0.01, -1.0]}


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("scene") / "tiny.toml"
    p.write_text(TINY_DAM.replace("end_time = 0.1", "end_time = 0.04"))
    return p


@pytest.fixture(scope="module")
def swept(scene_file, tmp_path_factory):
    """One sweep on a 2-worker LocalCluster; as soon as any task reports, the worker process of a
    valid task that has started and not finished (its DIR/tasks/<key>.started marker names the
    pid) is SIGKILLed: that task is lost mid-run and must come back from another process."""
    out = tmp_path_factory.mktemp("sweep")
    killed = {}

    def kill_a_running_task(rec, client):
        if killed:
            return
        for m in sorted((out / "tasks").glob("*.started")):
            key = m.name.split(".")[0]
            if (out / "tasks" / f"{key}.json").exists():
                continue
            pid = json.loads(m.read_text())["pid"]
            os.kill(pid, signal.SIGKILL)
            killed[key] = pid
            return

    ds = sw.sweep(scene_file, VARY, out, workers=2, threads=1, progress=False, on_result=kill_a_running_task)
    return ds, out, killed


def test_the_sweep_has_one_dimension_per_key_and_records_failures(swept):
    ds, out, killed = swept
    # the invalid combinations were recorded by the client without running, so the one task that
    # was running when the first valid one reported is the other valid one: it was killed mid-run
    assert len(killed) == 1, "no task was running when the first one reported"
    (key, pid), = killed.items()
    rec = json.loads((out / "tasks" / f"{key}.json").read_text())
    assert rec["status"] == "ok" and rec["pid"] != pid  # rerun to the end by another process
    assert ds["compression_mean"].dims == ("solver.particle_spacing", "solver.max_density_error", "repeat")
    assert ds["wall"].attrs["units"] == "s" and ds["compression_mean"].attrs["units"] == "1"
    st = ds["status"].values[..., 0]
    assert st[:, 0].tolist() == [1, 1]  # eta = 0.01: ran (one of them on the killed worker's retry)
    assert st[:, 1].tolist() == [0, 0]  # eta = -1: invalid, recorded
    err = ds["error"].values[0, 1, 0]
    assert "solver.max_density_error" in err and "\n" not in err
    assert np.all(ds["compression_mean"].values[:, 0] > 0) and np.all(np.isnan(ds["wall"].values[:, 1]))
    assert ds.attrs["n_failed"] == 2 and ds.attrs["n_missing"] == 0 and "tiny_dam" in ds.attrs["scene"]
    assert (out / "sweep.png").stat().st_size > 5000
    back = xr.open_dataset(out / "sweep.nc")
    assert back["status"].values.tolist() == ds["status"].values.tolist()


def test_worker_results_equal_a_serial_run_bit_for_bit(swept, scene_file, tmp_path):
    ds, _, _ = swept
    ov = {"solver.particle_spacing": 0.06, "solver.max_density_error": 0.01}
    rec = sw.run_task(str(scene_file), ov, 0, "serial", str(tmp_path), threads=1)
    got = ds.sel({"solver.particle_spacing": 0.06, "solver.max_density_error": 0.01}).isel(repeat=0)
    for k in ("compression_mean", "compression_max", "v_max_final", "front_x"):
        assert float(got[k]) == rec["metrics"][k][0], k
    assert float(got["steps"]) == rec["costs"]["steps"][0]


def test_a_restarted_sweep_runs_only_what_is_missing(swept, scene_file):
    """Restart after a crash lost one task's file and damaged another's: exactly those two run
    again (on an in-process cluster: the kernels are compiled here already), nothing else."""
    from distributed import Client
    ds, out, _ = swept
    files = sorted((out / "tasks").glob("*.json"))
    ok = [f for f in files if json.loads(f.read_text())["status"] == "ok"]
    assert len(files) == 4 and len(ok) == 2
    before = {f.name: f.stat().st_mtime_ns for f in files}
    lost, damaged = ok
    lost.unlink()
    damaged.write_text('{"key": "trunc')  # a file cut short (not by us: we rename complete files)
    ran = []
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as c:
        ds2 = sw.sweep(scene_file, VARY, out, progress=False, client=c, on_result=lambda rec, cl: ran.append(rec))
    assert sorted(r["key"] for r in ran) == sorted(f.name[:-5] for f in (lost, damaged))
    after = {f.name: f.stat().st_mtime_ns for f in sorted((out / "tasks").glob("*.json"))}
    assert {k: v for k, v in after.items() if k not in (lost.name, damaged.name)} == \
        {k: v for k, v in before.items() if k not in (lost.name, damaged.name)}
    assert np.array_equal(ds2["compression_mean"].values, ds["compression_mean"].values, equal_nan=True)
    # and with everything in place nothing runs at all (no cluster is needed: a string stands in)
    ran.clear()
    sw.sweep(scene_file, VARY, out, progress=False, client="no cluster", on_result=lambda rec, cl: ran.append(rec))
    assert not ran


def test_bad_sweep_arguments_give_one_line_and_exit_2(scene_file, tmp_path, capsys):
    from volcano_sph.cli import main
    for argv, key in ((["--vary", "solver.particle_spacing"], "--vary"), (["--vary", "a=1", "--repeat", "0"], "--repeat"),
                      (["--vary", "a=1,2", "--vary", "b=1", "--zip"], "--zip"),
                      (["--vary", "solver.particle_spacing=0.05", "--workers", "64", "--threads", "64"], "--workers"),
                      (["--vary", "solver.particle_spaceing=0.05,0.06"], "particle_spaceing"),
                      (["--vary", "solver.particle_spacing=0.05", "--metric", "no_such_module:f"], "--metric")):
        assert main(["sweep", str(scene_file), "--out", str(tmp_path / "s"), "--no-progress"] + argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and key in err[0], err


def test_pareto_front():
    cost = [1.0, 2.0, 3.0, 4.0, 2.5]
    err = [0.5, 0.3, 0.31, 0.1, 0.2]
    assert sw.pareto(cost, err) == [0, 1, 4, 3]


def test_validate_on_dask_writes_the_reports_of_a_serial_run(tmp_path, capsys):
    from validation.runner import main
    cases = ["seeton_curves", "damping_settle"]
    a, b = tmp_path / "serial", tmp_path / "dask"
    assert main(cases, quick=True, out=a, readme=False) == 0
    capsys.readouterr()
    assert main(cases, quick=True, out=b, readme=False, scheduler="local", workers=2, threads=1) == 0
    out = capsys.readouterr().out
    # one task per level of damping_settle (2 rates x 2 dt), its assembly, and seeton_curves
    assert "6 task(s)" in out.splitlines()[0], out
    assert sum("] damping_settle / c=" in x and x.endswith(": done") for x in out.splitlines()) == 4, out
    d = xr.load_dataset(b / "damping_settle.nc")
    for dt in d.dt_max.values:  # each level's result at its own coordinates: the steps follow from dt alone
        assert (d.steps.sel(dt_max=dt) == round(0.15 / dt)).all(), d.steps.values
    for c in cases:
        da, db = xr.load_dataset(a / f"{c}.nc"), xr.load_dataset(b / f"{c}.nc")
        # measured times differ run to run: every variable in a time unit is left out
        timed = [k for k in da.data_vars if da[k].attrs.get("units") in ("s", "ms", "us", "ns")]
        for k in da.data_vars:
            if k not in timed:
                assert np.array_equal(da[k].values, db[k].values, equal_nan=True), (c, k)
        assert (b / f"{c}.png").exists()
        levels = {"damping_settle": 4}.get(c)  # quick: 2 rates x 2 dt, each its own task
        assert db.attrs["execution"].startswith(f"dask: {levels} level tasks" if levels else "dask: one task")
        assert da.attrs["execution"].startswith("serial")
        skip = {"wall_time_s", "numba_threads", "execution"}  # serial: the test process's threads; a task: 1
        assert {k: v for k, v in da.attrs.items() if k not in skip} == {k: v for k, v in db.attrs.items()
                                                                         if k not in skip}


def test_validate_on_dask_reports_a_failing_level_as_the_case_failing(tmp_path, capsys):
    """Every level of damping_settle fails (a backend no scene accepts): the case is reported FAIL with
    the level's one-line error, no report is written, and the exit status is 1."""
    from validation.runner import main
    assert main(["damping_settle"], quick=True, out=tmp_path, readme=False, scheduler="local", workers=2,
                threads=1, backend="no-such-backend") == 1
    out = capsys.readouterr().out
    line = [x for x in out.splitlines() if x.split("] ")[-1].startswith("damping_settle: FAIL")]
    assert len(line) == 1 and "backend" in line[0] and "cancelled" in line[0], out
    assert "Traceback" not in out and not (tmp_path / "damping_settle.nc").exists()
