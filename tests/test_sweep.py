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
    """One sweep, a worker SIGKILLed as soon as the first task reports (while the other runs)."""
    out = tmp_path_factory.mktemp("sweep")
    killed = []

    def kill_a_busy_worker(rec, client):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys] or list(client.scheduler_info()["workers"])
        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    ds = sw.sweep(scene_file, VARY, out, workers=2, threads=1, progress=False, on_result=kill_a_busy_worker)
    return ds, out, killed


def test_the_sweep_has_one_dimension_per_key_and_records_failures(swept):
    ds, out, killed = swept
    assert killed, "no worker was killed"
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


def test_a_restarted_sweep_skips_what_is_done(swept, scene_file):
    ds, out, _ = swept
    before = {p.name: p.stat().st_mtime_ns for p in (out / "tasks").glob("*.json")}
    assert len(before) == 4
    started = []
    # no cluster is started when nothing is left: the client argument would be used otherwise
    ds2 = sw.sweep(scene_file, VARY, out, progress=False, client="no cluster needed",
                   on_result=lambda rec, c: started.append(rec))
    assert not started
    assert {p.name: p.stat().st_mtime_ns for p in (out / "tasks").glob("*.json")} == before
    assert ds2["compression_mean"].equals(ds["compression_mean"])
    # a task file lost (a crash before its rename): only that task runs again
    victim = next(iter(sorted((out / "tasks").glob("*.json"))))
    rec = json.loads(victim.read_text())
    victim.unlink()
    todo = [k for ov, r, k in sw.plan_tasks(scene_file, VARY) if not (out / "tasks" / f"{k}.json").exists()]
    assert todo == [rec["key"]]


def test_bad_sweep_arguments_give_one_line_and_exit_2(scene_file, tmp_path, capsys):
    from volcano_sph.cli import main
    for argv, key in ((["--vary", "solver.particle_spacing"], "--vary"), (["--vary", "a=1", "--repeat", "0"], "--repeat"),
                      (["--vary", "a=1,2", "--vary", "b=1", "--zip"], "--zip"),
                      (["--vary", "a=1", "--workers", "64", "--threads", "64"], "--workers")):
        assert main(["sweep", str(scene_file), "--out", str(tmp_path / "s"), "--no-progress"] + argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and key in err[0], err


def test_pareto_front():
    cost = [1.0, 2.0, 3.0, 4.0, 2.5]
    err = [0.5, 0.3, 0.31, 0.1, 0.2]
    assert sw.pareto(cost, err) == [0, 1, 4, 3]


def test_validate_on_dask_writes_the_reports_of_a_serial_run(tmp_path):
    from validation.runner import main
    cases = ["seeton_curves", "damping_settle"]
    a, b = tmp_path / "serial", tmp_path / "dask"
    assert main(cases, quick=True, out=a, readme=False) == 0
    assert main(cases, quick=True, out=b, readme=False, scheduler="local", workers=2, threads=1) == 0
    for c in cases:
        da, db = xr.load_dataset(a / f"{c}.nc"), xr.load_dataset(b / f"{c}.nc")
        # measured times differ run to run: every variable in a time unit is left out
        timed = [k for k in da.data_vars if da[k].attrs.get("units") in ("s", "ms", "us", "ns")]
        for k in da.data_vars:
            if k not in timed:
                assert np.array_equal(da[k].values, db[k].values, equal_nan=True), (c, k)
        assert (b / f"{c}.png").exists()
        skip = {"wall_time_s", "numba_threads"}  # serial: the test process's threads; a task: 1
        assert {k: v for k, v in da.attrs.items() if k not in skip} == {k: v for k, v in db.attrs.items()
                                                                         if k not in skip}
