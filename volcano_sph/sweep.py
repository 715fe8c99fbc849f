"""Parameter sweeps on Dask distributed: the accuracy-cost surface of any scene.

``volcano-sph sweep SCENE --vary KEY=V1,V2 [--vary ...] [--repeat K] --out DIR [--scheduler ADDR]``

- **Tasks.** One task per combination of the varied scene keys (their product, or with ``--zip``
  the lists side by side) and per repeat. A task loads the scene with its overrides, steps it to
  its end time on the worker (no run directory: the sweep records what it measures) and returns
  - metrics: the run's diagnostics reduced (``METRICS``: realised compression, mean and max, the
    final largest speed, the fluid front) and, with ``--metric MODULE:FUNCTION``, a named metric
    function of the finished Solver returning {name: (value, unit)};
  - costs: wall time of the run and of each solver stage [s], PCISPH iterations, neighbour pairs
    and pair evaluations (``COSTS``).
- **Storage and restart.** Each task's result is written by the worker, as it finishes, to
  ``DIR/tasks/<key>.json`` (a temporary file renamed into place: complete or absent), with the
  revision, versions and source hash that made it. The key is a hash of the solver's source
  (volcano_sph/), the scene file's text, the task's overrides and its repeat index. A sweep started again
  with the same arguments skips every task whose file exists (``--retry-failed`` reruns the failed
  ones), so an interrupted sweep loses at most the tasks that were running.
- **Faults.** A task whose scene is invalid or whose run fails is recorded as failed with its
  one-line error, and the others go on. A worker that dies mid-task (killed, out of memory) loses
  nothing: Dask's scheduler resubmits its tasks to the remaining workers (and the nanny restarts the
  worker); a task that kills workers again and again (Dask's ``allowed-failures``) is recorded as
  failed by the client. Every combination's scene is checked before anything is sent: an invalid
  one is recorded at once; when no combination is valid (a misspelled key) the sweep stops with
  that one line.
- **Cluster.** Without ``--scheduler``, a ``LocalCluster`` of ``workers`` processes with one Dask
  thread each (one task at a time per worker) and ``threads`` numba threads per task, with
  workers x threads <= the machine's cores (default: one numba thread per worker, as many workers
  as cores): nothing is oversubscribed. ``--scheduler ADDRESS`` uses any running Dask scheduler
  (a real cluster); each task then takes ``--threads`` numba threads (default 1: start the
  workers with ``--nthreads`` = cores / threads and nothing is oversubscribed). Workers must see
  DIR (a shared file system on a cluster); the scene text travels with the task, a heightfield
  file it names is read from the scene's folder.
- **Result.** ``combine`` stacks the task files into ``DIR/sweep.nc``: one dimension per varied
  key (named after the key) and ``repeat``, every metric and cost as a variable with its unit, the
  task status and error text, the scene text, overrides and versions in the attributes; and
  ``DIR/sweep.png``: accuracy against cost, the Pareto front marked.

Units: SI; wall times in s; compression (rho - rho0) / rho0 is dimensionless.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

#: the run's diagnostics, reduced: name -> (unit, long name)
METRICS = {
    "compression_mean": ("1", "realised mean compression (rho - rho0)/rho0, mean over the steps"),
    "compression_max": ("1", "realised max compression, largest over the steps"),
    "v_max_final": ("m s-1", "largest fluid speed at the end"),
    "front_x": ("m", "fluid front: 99th percentile of x at the end"),
    "t_end": ("s", "simulated time reached"),
}
#: the cost of the run: name -> (unit, long name)
COSTS = {
    "wall": ("s", "wall time of the run (steps only, the scene set-up excluded)"),
    "setup": ("s", "wall time of the set-up (scene, particles, neighbour structures)"),
    "warmup": ("s", "wall time of compiling or loading the kernels: a throwaway copy takes two steps"),
    "steps": ("1", "time steps"),
    "iterations_mean": ("1", "PCISPH iterations per step, mean"),
    "pairs_mean": ("1", "fluid-fluid neighbour pairs per step, mean"),
    "pair_evaluations": ("1", "pair evaluations of density and pressure solve: sum over steps of "
                              "P_ff (2 it + 1) + P_fb (it + 1)"),
    "n_fluid": ("1", "fluid particles at the end"),
}


class SweepError(ValueError):
    """Bad sweep arguments (the CLI prints the line and exits 2)."""


def parse_vary(items) -> dict:
    """["KEY=V1,V2", ...] -> {KEY: [v1, v2]} with each value read as TOML (number, bool, string)."""
    import tomllib
    out = {}
    for item in items or []:
        if "=" not in item:
            raise SweepError(f"--vary: expects KEY=V1,V2,... (got {item!r})")
        k, vs = item.split("=", 1)
        k = k.strip()
        if not k or k in out:
            raise SweepError(f"--vary: key {k!r} empty or given twice")
        vals = []
        for v in vs.split(","):
            v = v.strip()
            try:
                vals.append(tomllib.loads(f"v = {v}")["v"])
            except Exception:
                vals.append(v)
        if not vals or any(v == "" for v in vals):
            raise SweepError(f"--vary {k}: needs one or more values (got {vs!r})")
        out[k] = vals
    if not out:
        raise SweepError("--vary: give at least one KEY=V1,V2,...")
    return out


def combinations(vary: dict, zip_lists=False) -> list[dict]:
    """The override dicts of the sweep, in a fixed order (product: the last key varies fastest)."""
    keys = list(vary)
    if zip_lists:
        n = {len(v) for v in vary.values()}
        if len(n) != 1:
            raise SweepError(f"--zip: every --vary list needs the same length (got {sorted(n)})")
        return [dict(zip(keys, vals)) for vals in zip(*vary.values())]
    return [dict(zip(keys, vals)) for vals in itertools.product(*vary.values())]


def code_hash() -> str:
    """Source hash of volcano_sph/ (provenance): results of other code are not reused."""
    from . import provenance as pv
    return pv.source_hash(pv.package_files())


def task_key(scene_text: str, overrides: dict, repeat: int, metric: str | None, code: str = "") -> str:
    """The task's identity: scene text, overrides, repeat index, metric and the solver's source hash."""
    h = hashlib.sha256()
    h.update(code.encode())
    h.update(scene_text.encode())
    h.update(json.dumps(overrides, sort_keys=True, default=str).encode())
    h.update(f"|{repeat}|{metric or ''}".encode())
    return h.hexdigest()[:16]


def _write_json_atomic(path: Path, rec: dict):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(rec, f, indent=1, default=float)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split())
    return msg if isinstance(e, ValueError) else f"{type(e).__name__}: {msg}"


def _load_metric(spec):
    import importlib
    mod, _, fn = spec.partition(":")
    if not mod or not fn:
        raise SweepError(f"--metric: expects MODULE:FUNCTION (got {spec!r})")
    return getattr(importlib.import_module(mod), fn)


def _warm(scene):
    """Compile (or load from the cache) the solver's kernels before anything is timed: a throwaway
    copy of the scene takes two steps. Done for every task, so that no setting that selects other
    kernels (pressure variant, integrator, kernel, effects) lets compilation into the timed run;
    its time is the cost ``warmup``."""
    from .solver import Solver
    w = Solver(scene)
    for _ in range(2):
        if w.t >= scene.solver.end_time:
            break
        w.step()


def run_task(scene_path: str, overrides: dict, repeat: int, key: str, out_dir: str, metric: str | None = None,
             threads: int | None = None, scene_text: str | None = None) -> dict:
    """Run one combination (on a worker) and write DIR/tasks/<key>.json; returns the record.
    ``scene_text``: the scene as the client read it (the worker does not reread the file; relative
    heightfield paths resolve from the file's folder). ``threads``: numba threads for the task
    (default 1); the caller's thread count is restored afterwards."""
    import socket

    import numba

    from .io import git_rev, versions
    rec = {"key": key, "overrides": overrides, "repeat": repeat, "status": "failed", "error": "",
           "metrics": {}, "costs": {}, "host": socket.gethostname(), "pid": os.getpid(),
           "started": time.time(), "git_rev": git_rev(), "source_hash": code_hash(), "versions": versions()}
    tasks = Path(out_dir) / "tasks"
    tasks.mkdir(parents=True, exist_ok=True)
    (tasks / f"{key}.started").write_text(json.dumps({"pid": os.getpid(), "host": rec["host"],
                                                      "t": rec["started"]}))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(max(1, min(int(threads or 1), int(numba.config.NUMBA_NUM_THREADS))))
        rec["numba_threads"] = int(numba.get_num_threads())
        from . import scene as sc
        from .solver import Solver
        t0 = time.perf_counter()
        text = Path(scene_path).read_text() if scene_text is None else scene_text
        scene = sc.loads(text, dict(overrides), base_dir=str(Path(scene_path).resolve().parent))
        if scene.name == "scene":
            scene.name = Path(scene_path).stem
        _warm(scene)
        tw = time.perf_counter()
        s = Solver(scene)
        setup = time.perf_counter() - tw
        warmup = tw - t0
        sv = scene.solver
        ws = 1 if getattr(sv, "warm_start", False) else 0
        pairs, pairs_fb = [], []
        t1 = time.perf_counter()
        while s.t < sv.end_time - 1e-12:
            s.step()
            pairs.append(int(s.backend.to_host(s.nb[0][-1:])[0]))
            pairs_fb.append(int(s.backend.to_host(s.nb[2][-1:])[0]) if s.n_boundary else 0)
        wall = time.perf_counter() - t1
        d = {k: np.asarray(v, float) for k, v in s.diag.items()}
        it = d["iterations"][:len(pairs)]
        P, Pfb = np.asarray(pairs, float), np.asarray(pairs_fb, float)
        evals = float(np.sum(P * (2 * it + 1 + ws) + (Pfb * (it + 1) if s.use_wall else 0.0)))
        x = s.fluid_host(["x", "v"])
        speed = np.linalg.norm(x["v"], axis=1) if len(x["v"]) else np.zeros(1)
        m = {"compression_mean": float(np.mean(d["rho_err_mean"])) if len(it) else float("nan"),
             "compression_max": float(np.max(d["rho_err_max"])) if len(it) else float("nan"),
             "v_max_final": float(speed.max()),
             "front_x": float(np.percentile(x["x"][:, 0], 99)) if len(x["x"]) else float("nan"),
             "t_end": float(s.t)}
        rec["metrics"] = {k: [v, METRICS[k][0]] for k, v in m.items()}
        if metric:
            for k, (v, unit) in _load_metric(metric)(s).items():
                rec["metrics"][k] = [float(v), str(unit)]
        c = {"wall": wall, "setup": setup, "warmup": warmup, "steps": float(s.step_count),
             "iterations_mean": float(np.mean(it)) if len(it) else 0.0,
             "pairs_mean": float(np.mean(P)) if len(P) else 0.0, "pair_evaluations": evals,
             "n_fluid": float(s.n_fluid)}
        rec["costs"] = {k: [v, COSTS[k][0]] for k, v in c.items()}
        for name, t in s.timers.items():
            rec["costs"][f"time_{name}"] = [float(t), "s"]
        rec["status"] = "ok"
    except Exception as e:  # an invalid scene or a failed run: recorded, the sweep goes on
        rec["error"] = _one_line(e)
    finally:
        numba.set_num_threads(before)
    rec["finished"] = time.time()
    _write_json_atomic(tasks / f"{key}.json", rec)
    try:
        (tasks / f"{key}.started").unlink()
    except OSError:
        pass
    return rec


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except Exception:
        return os.cpu_count() or 1


def local_cluster(workers=None, threads=None):
    """(client, cluster, threads per task) of a LocalCluster sized so that workers x numba threads <=
    cores (see the module docstring)."""
    from distributed import Client, LocalCluster
    n = cores()
    threads = threads or 1
    workers = workers or max(1, n // threads)
    if workers * threads > n:
        raise SweepError(f"--workers x --threads: {workers} x {threads} exceeds the {n} cores of this machine")
    try:
        import bokeh  # noqa: F401  (the dashboard needs it)
        dash = ":0"
    except ImportError:
        dash = None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=dash,
                           silence_logs=40)
    return Client(cluster), cluster, threads


def plan_tasks(scene_path, vary, repeat=1, zip_lists=False, metric=None, fixed=None):
    """[(overrides, repeat index, key)]: ``fixed`` overrides (``--set``) apply to every task."""
    text = Path(scene_path).read_text()
    combos = combinations(vary, zip_lists)
    both = [({**(fixed or {}), **ov}) for ov in combos]
    code = code_hash()
    return [(ov, r, task_key(text, ov, r, metric, code)) for ov in both for r in range(repeat)]


def sweep(scene_path, vary, out, repeat=1, zip_lists=False, scheduler=None, workers=None, threads=None,
          metric=None, retry_failed=False, progress=True, on_result=None, client=None, fixed=None,
          accuracy="compression_mean", cost="wall"):
    """Run the sweep (module docstring); returns the combined Dataset. ``on_result(rec, client)`` is
    called after each finished task (tests use it to kill a worker mid-sweep)."""
    out = Path(out)
    (out / "tasks").mkdir(parents=True, exist_ok=True)
    if repeat < 1:
        raise SweepError(f"--repeat: must be >= 1 (got {repeat})")
    if metric:
        try:
            _load_metric(metric)
        except SweepError:
            raise
        except Exception as e:
            raise SweepError(f"--metric {metric}: {_one_line(e)}") from None
    fixed = dict(fixed or {})
    if set(fixed) & set(vary):
        raise SweepError(f"--set and --vary name the same key(s): {sorted(set(fixed) & set(vary))}")
    tasks = plan_tasks(scene_path, vary, repeat, zip_lists, metric, fixed)
    todo = []
    for ov, r, key in tasks:
        f = out / "tasks" / f"{key}.json"
        if f.exists():
            try:
                status = json.loads(f.read_text())["status"]
                if not (retry_failed and status != "ok"):
                    continue
            except Exception:
                pass  # a damaged file: run the task again
        todo.append((ov, r, key))
    # every combination's scene checked here first: an invalid one is recorded at once (not sent);
    # when none is valid the arguments are wrong (a misspelled key): one line, exit 2
    from .scene import loads
    text = Path(scene_path).read_text()
    base = str(Path(scene_path).resolve().parent)
    valid, invalid = [], {}
    for ov, r, key in todo:
        try:
            loads(text, dict(ov), base_dir=base)
            valid.append((ov, r, key))
        except Exception as e:
            invalid[key] = (ov, r, _one_line(e))
    if invalid and not valid and len(invalid) == len(tasks):
        raise SweepError(next(iter(invalid.values()))[2])
    for key, (ov, r, err) in invalid.items():
        _write_json_atomic(out / "tasks" / f"{key}.json", {"key": key, "overrides": ov, "repeat": r,
                                                           "status": "failed", "error": err, "metrics": {},
                                                           "costs": {}, "finished": time.time()})
        if progress:
            print(f"sweep: invalid, recorded: {ov} repeat {r}: {err}", file=sys.stderr)
    todo = valid
    meta = {"scene_path": str(scene_path), "vary": vary, "set": fixed, "repeat": repeat, "zip": bool(zip_lists),
            "metric": metric or ""}
    (out / "sweep.json").write_text(json.dumps(meta, indent=1, default=str))
    own = None
    if todo:
        if client is None:
            if scheduler in (None, "", "local"):
                client, own, threads = local_cluster(workers, threads)
                where = f"local cluster: {len(client.scheduler_info()['workers'])} workers x {threads} numba thread(s)"
            else:
                from distributed import Client
                try:
                    client = Client(scheduler, timeout="20s")
                except Exception as e:
                    raise SweepError(f"--scheduler {scheduler}: {_one_line(e)}") from None
                threads = threads or 1
                where = f"scheduler {scheduler} ({threads} numba thread(s) per task)"
            link = getattr(client, "dashboard_link", None) if own is None or own.dashboard_link else None
            print(f"sweep: {len(todo)} of {len(tasks)} task(s) to run ({len(tasks) - len(todo)} done or recorded "
                  f"before) on the {where}" + (f"; dashboard {link}" if link else ""), file=sys.stderr)
        try:
            _run_all(client, scene_path, todo, out, metric, threads or 1, progress, on_result,
                     len(tasks) - len(todo))
        finally:
            if own is not None:
                client.close()
                own.close()
    elif progress:
        print(f"sweep: all {len(tasks)} task(s) done before; combining", file=sys.stderr)
    return combine(out, scene_path, vary, repeat, zip_lists, metric, fixed, accuracy, cost)


def _run_all(client, scene_path, todo, out, metric, threads, progress, on_result, done_before):
    from distributed import as_completed
    text = Path(scene_path).read_text()
    futs = {}
    for ov, r, key in todo:
        f = client.submit(run_task, str(Path(scene_path).resolve()), ov, r, key, str(out.resolve()), metric,
                          threads, text, key=f"sweep-{key}", pure=False)
        futs[f] = (ov, r, key)
    n, done, failed = len(futs), 0, 0
    total = n + done_before
    t0 = time.perf_counter()
    for fut in as_completed(list(futs)):
        ov, r, key = futs[fut]
        try:
            rec = fut.result()
        except Exception as e:  # the worker died with it (killed too often, a crash): recorded here
            rec = {"key": key, "overrides": ov, "repeat": r, "status": "failed", "error": _one_line(e),
                   "metrics": {}, "costs": {}, "finished": time.time()}
            _write_json_atomic(out / "tasks" / f"{key}.json", rec)
        done += 1
        failed += rec.get("status") != "ok"
        if progress:
            el = time.perf_counter() - t0
            left = el / done * (n - done)
            try:
                running = sum(len(v) for v in client.processing().values())
            except Exception:
                running = 0
            msg = (f"sweep: {done_before + done}/{total} done ({failed} failed this session), {running} running, "
                   f"{max(0, n - done - running)} queued; {el:.0f} s elapsed, ~{left:.0f} s left")
            print(msg, file=sys.stderr, flush=True)
            if rec.get("status") != "ok":
                print(f"  failed: {rec.get('overrides')} repeat {rec.get('repeat')}: {rec.get('error')}",
                      file=sys.stderr)
        if on_result is not None:
            on_result(rec, client)


def combine(out, scene_path, vary, repeat=1, zip_lists=False, metric=None, fixed=None, accuracy="compression_mean",
            cost="wall"):
    """DIR/sweep.nc and DIR/sweep.png from the task files (module docstring)."""
    import xarray as xr

    from .io import git_rev, versions
    out = Path(out)
    tasks = plan_tasks(scene_path, vary, repeat, zip_lists, metric, fixed)
    recs = {}
    for ov, r, key in tasks:
        f = out / "tasks" / f"{key}.json"
        try:
            recs[key] = json.loads(f.read_text()) if f.exists() else None
        except Exception:  # a damaged file counts as not run (the next sweep runs it again)
            recs[key] = None
    keys = list(vary)
    if zip_lists:
        dims, shape = ["combination", "repeat"], (len(next(iter(vary.values()))), repeat)
    else:
        dims, shape = keys + ["repeat"], tuple(len(v) for v in vary.values()) + (repeat,)
    names = {}
    for rec in recs.values():
        if rec and rec["status"] == "ok":
            for group in ("metrics", "costs"):
                for k, (_, unit) in rec[group].items():
                    names.setdefault(k, (group, unit))
    data = {k: np.full(shape, np.nan) for k in names}
    status = np.full(shape, -1, np.int8)
    error = np.full(shape, "", dtype=object)
    for i, (ov, r, key) in enumerate(tasks):
        ci = i // repeat
        idx = (ci, r) if zip_lists else tuple(np.unravel_index(ci, shape[:-1])) + (r,)
        rec = recs[key]
        if rec is None:
            continue
        status[idx] = 1 if rec["status"] == "ok" else 0
        error[idx] = rec.get("error", "")
        for group in ("metrics", "costs"):
            for k, (v, _) in rec.get(group, {}).items():
                data[k][idx] = v
    dv = {}
    for k, (group, unit) in names.items():
        long = (METRICS.get(k) or COSTS.get(k) or ("", k))[1]
        if k.startswith("time_"):
            long = f"wall time of stage {k[5:]}"
        dv[k] = (dims, data[k], {"units": unit, "long_name": long, "group": group})
    dv["status"] = (dims, status, {"units": "1", "long_name": "1 ok, 0 failed, -1 not run (yet)"})
    dv["error"] = (dims, error.astype(str), {"long_name": "one-line error of a failed task"})
    coords = {"repeat": ("repeat", np.arange(repeat))}
    if zip_lists:
        for k, v in vary.items():
            coords[k] = ("combination", np.asarray(v))
        coords["combination"] = ("combination", np.arange(shape[0]))
    else:
        for k, v in vary.items():
            coords[k] = (k, np.asarray(v))
    ds = xr.Dataset(dv, coords=coords)
    ds.attrs.update({"title": f"volcano-sph sweep of {Path(scene_path).name}", "scene": Path(scene_path).read_text(),
                     "scene_path": str(scene_path), "vary": json.dumps(vary, default=str),
                     "set": json.dumps(fixed or {}, default=str), "repeat": repeat,
                     "zip": int(bool(zip_lists)), "metric": metric or "", "versions": json.dumps(versions()),
                     "git_rev": git_rev(), "n_ok": int((status == 1).sum()), "n_failed": int((status == 0).sum()),
                     "n_missing": int((status == -1).sum())})
    tmp = out / f".sweep.nc.{os.getpid()}.tmp"
    ds.to_netcdf(tmp)
    os.replace(tmp, out / "sweep.nc")
    if ds.attrs["n_ok"] and (accuracy not in ds or cost not in ds):
        print(f"warning: sweep.png: no variable {accuracy if accuracy not in ds else cost!r} "
              f"(metrics and costs: {', '.join(k for k in ds.data_vars if k not in ('status', 'error'))})",
              file=sys.stderr)
    try:
        plot(ds, out / "sweep.png", accuracy, cost)
    except Exception as e:  # the figure is a convenience: the data are written
        print(f"warning: sweep.png not drawn ({_one_line(e)})", file=sys.stderr)
    return ds


def pareto(cost, err):
    """Indices of the Pareto-optimal points (no other point is cheaper and at least as accurate),
    sorted by cost."""
    cost, err = np.asarray(cost, float), np.asarray(err, float)
    ok = np.where(np.isfinite(cost) & np.isfinite(err))[0]
    best, front = math.inf, []
    for i in ok[np.lexsort((err[ok], cost[ok]))]:
        if err[i] < best:
            front.append(int(i))
            best = err[i]
    return front


def plot(ds, path, accuracy="compression_mean", cost="wall"):
    """Accuracy against cost (medians over the repeats; colour: the first varied key, marker: the
    second), the Pareto front in red; next to it the fluid front against the first varied key."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if accuracy not in ds or cost not in ds:
        return
    vary = json.loads(ds.attrs["vary"])
    keys = list(vary)
    zipped = bool(int(ds.attrs.get("zip", 0)))
    med = ds[[accuracy, cost]].median("repeat")
    second = "front_x" in ds and not zipped
    fig, axs = plt.subplots(1, 2 if second else 1, figsize=(12.0 if second else 6.4, 4.4), squeeze=False)
    ax = axs[0, 0]
    markers = "osD^v<>ph*"
    if zipped:
        pts = [(med[cost].values[i], med[accuracy].values[i], 0, i) for i in range(med.sizes["combination"])]
    else:
        pts = []
        for idx in np.ndindex(*med[cost].shape):
            pts.append((med[cost].values[idx], med[accuracy].values[idx], idx[0], idx[1] if len(idx) > 1 else 0))
    c = np.array([p[0] for p in pts], float)
    e = np.array([p[1] for p in pts], float)
    for cc, ee, i, j in pts:
        ax.loglog(cc, ee, markers[j % len(markers)], color=f"C{i % 10}", ms=7, mfc="none" if j else None)
    front = pareto(c, e)
    if front:
        ax.loglog(c[front], e[front], "-x", color="C3", lw=2.5, ms=12, alpha=0.6, label="Pareto front")
    if not zipped:  # legend: colour = first key, marker = second key
        for i, v in enumerate(vary[keys[0]]):
            ax.plot([], [], "o", color=f"C{i % 10}", label=f"{keys[0].split('.')[-1]} = {v}")
        if len(keys) > 1:
            for j, v in enumerate(vary[keys[1]]):
                ax.plot([], [], markers[j % len(markers)], color="0.3", mfc="none" if j else None,
                        label=f"{keys[1].split('.')[-1]} = {v}")
    ax.legend(fontsize=7)
    ax.set_xlabel(f"{cost} [{ds[cost].attrs.get('units', '')}]: {ds[cost].attrs.get('long_name', '')}", fontsize=7)
    ax.set_ylabel(f"{accuracy} [{ds[accuracy].attrs.get('units', '')}]", fontsize=8)
    ax.set_title(ds[accuracy].attrs.get("long_name", ""), fontsize=8)
    ax.margins(x=0.2, y=0.15)
    if second:  # convergence: the front against the first varied key, one line per value of the next
        b = axs[0, 1]
        k1 = keys[0]
        fx = ds["front_x"].median("repeat")
        rest = [k for k in keys if k != k1]
        if rest:
            for j, v in enumerate(ds[rest[0]].values):
                sel = fx.sel({rest[0]: v})
                sel = sel.isel({k: 0 for k in rest[1:]}) if rest[1:] else sel
                b.plot(ds[k1].values, sel.values, markers[j % len(markers)] + "-", color="0.3",
                       mfc="none" if j else None, label=f"{rest[0].split('.')[-1]} = {v}")
            b.legend(fontsize=7)
        else:
            b.plot(ds[k1].values, fx.values, "o-")
        b.set_xlabel(f"{k1}", fontsize=8)
        b.set_ylabel(f"front_x [{ds['front_x'].attrs.get('units', '')}]", fontsize=8)
        b.set_title(ds["front_x"].attrs.get("long_name", "") + (
            f" (at {', '.join(f'{k} = {ds[k].values[0]}' for k in rest[1:])})" if rest[1:] else ""), fontsize=8)
    fig.suptitle(f"{ds.attrs.get('title', 'sweep')}: accuracy against cost")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
