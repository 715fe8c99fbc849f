"""Runs validation cases, writes reports/<case>.nc + .png and reports/summary.md (and, when writing the
shipped reports/, the README's generated blocks: validation/readme.py).

Every report records its provenance (volcano_sph/provenance.py): ``git_rev``, ``versions``,
``source_hash`` and ``sources`` (the volcano_sph tree, the case file and the scene files it reads),
``quick`` and ``wall_time_s``. ``python -m validation --all`` regenerates every report.
"""
import importlib
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = ["pcisph_density_error", "heat_vs_fipy", "seeton_curves", "slope_viscosity", "surface_accuracy",
         "poiseuille_morris1997", "friction_slowdown", "casa_friction", "xsph_tank_rest", "damping_settle",
         "stress_hydrostatic_long", "eruption_table2", "huppert_bm1", "huppert_bm_a", "garel_bm3", "lister_bm_c",
         "nusselt_film"]


class CaseListError(ValueError):
    """No case named, or a name that is not a validation case."""


def resolve_cases(cases=None, all_cases=False):
    """The cases to run: ``cases`` in the given order, or every case with ``all_cases``. An empty list
    without ``all_cases`` is an error (it never means 'all')."""
    cases = list(cases or [])
    if all_cases:
        if cases:
            raise CaseListError("give case names or --all, not both")
        return list(CASES)
    if not cases:
        raise CaseListError("no case given: name one or more of " + ", ".join(CASES) + " (or --all for every case)")
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise CaseListError(f"unknown case(s) {', '.join(bad)}; known: {', '.join(CASES)}")
    return cases


def case_levels(name, quick):
    """A case's independent runs (its resolution levels, configurations, repeats): a list of dicts,
    each with a ``name``, or None for a case that is one run. A case with levels defines
    ``levels(quick)``, ``run_level(level, quick, backend)`` (a picklable result) and
    ``assemble(results, quick, backend)`` (the report's dataset), and its ``run`` is
    ``assemble([run_level(lv) for lv in levels(quick)])``: the serial and the Dask path compute
    the same runs and assemble them with the same function."""
    mod = importlib.import_module(f"validation.{name}")
    return list(mod.levels(quick)) if hasattr(mod, "levels") else None


def run_case(name, quick=False, out="reports", backend="cpu", source_attrs=None,
             execution="serial: one process"):
    """Run one case, write out/<name>.nc and .png; returns the dataset. ``source_attrs``: provenance
    computed before the case's code was imported (the hash of the code that runs)."""
    from volcano_sph import provenance as pv
    before = source_attrs or pv.provenance(name, quick, 0.0)
    mod = importlib.import_module(f"validation.{name}")
    t0 = time.perf_counter()
    ds = mod.run(quick=quick, backend=backend)
    return _write_case(name, mod, ds, time.perf_counter() - t0, quick, out, backend, before, execution)


def _write_case(name, mod, ds, wall, quick, out, backend, before, execution):
    """Record provenance, cost and how it ran on the case's dataset; write out/<name>.nc and .png."""
    from volcano_sph import provenance as pv
    out = Path(out)
    attrs = dict(before, wall_time_s=float(wall), quick=int(bool(quick)), execution=execution)
    if hasattr(mod, "levels"):
        attrs["level_runs"] = len(mod.levels(quick))
    after = pv.source_hash(pv.case_sources(name))
    if after != attrs["source_hash"]:
        print(f"warning: {name}: sources changed while it ran; the report records the hash of the code it "
              f"imported and will be listed by --stale", file=sys.stderr)
    try:
        import numba
        attrs["numba_threads"] = int(numba.get_num_threads())  # what the case ran with (serial or a Dask task)
    except Exception:
        pass
    ds.attrs.update(attrs)
    ds.attrs.setdefault("backend", backend)
    if hasattr(mod, "write_extra"):  # extra shipped files (eruption_table2: the .md table and a frame)
        mod.write_extra(ds, out)
    ds.to_netcdf(out / f"{name}.nc")
    mod.plot(ds, out / f"{name}.png")
    return ds


def _one_line(e):
    return f"{type(e).__name__}: {' '.join(str(e).split())}"


def _set_threads(threads):
    import numba
    numba.set_num_threads(max(1, min(int(threads), int(numba.config.NUMBA_NUM_THREADS))))


def _case_task(name, quick, out, backend, source_attrs, threads):
    """A one-run case as a Dask task: ``threads`` numba threads, the report written by the worker;
    returns (name, passed, wall time [s], error line or "")."""
    _set_threads(threads)
    t0 = time.perf_counter()
    try:
        ds = run_case(name, quick=quick, out=out, backend=backend, source_attrs=source_attrs,
                      execution=f"dask: one task of {threads} numba thread(s)")
        return name, bool(int(ds.attrs["passed"])), time.perf_counter() - t0, ""
    except Exception as e:
        return name, False, time.perf_counter() - t0, _one_line(e)


def _level_task(name, level, quick, backend, threads):
    """One level of a case as a Dask task; returns (result, wall time [s]). A failure raises (no
    retry: a run that failed fails again; a killed worker's task is rescheduled by the scheduler
    itself), and the client then cancels the case's other levels and reports the case failed."""
    _set_threads(threads)
    mod = importlib.import_module(f"validation.{name}")
    t0 = time.perf_counter()
    r = mod.run_level(level, quick=quick, backend=backend)
    return r, time.perf_counter() - t0


def _assemble_task(name, quick, out, backend, source_attrs, threads, *done):
    """A case's report from its level tasks' results (the same ``assemble`` as the serial run's);
    the report's wall_time_s is the sum of the level tasks' times and the assembly's (each worker's
    first level of a case also carries its warm-up: JIT cache load, a reference solve)."""
    _set_threads(threads)
    mod = importlib.import_module(f"validation.{name}")
    t0 = time.perf_counter()
    ds = mod.assemble([r for r, _ in done], quick=quick, backend=backend)
    wall = sum(w for _, w in done) + time.perf_counter() - t0
    ds = _write_case(name, mod, ds, wall, quick, out, backend, source_attrs,
                     f"dask: {len(done)} level tasks of {threads} numba thread(s); wall_time_s is their sum")
    return name, bool(int(ds.attrs["passed"])), wall, ""


def _run_distributed(names, quick, out, backend, pre, scheduler, workers=None, threads=None):
    """The cases as tasks on Dask (volcano_sph/sweep.py's cluster rules: a local cluster of workers x
    threads <= cores; on a remote scheduler ``threads`` numba threads per task, default 1); True
    when all passed. A case with levels (case_levels) is one task per level plus an assembly task
    that writes its report; any other case is one task. The first failing level of a case cancels
    its other levels and its report; the other cases go on."""
    from distributed import Client, as_completed

    from volcano_sph.sweep import local_cluster
    own = None
    plan = {n: case_levels(n, quick) for n in names}
    n_tasks = sum(len(lv) + 1 if lv else 1 for lv in plan.values())
    if scheduler == "local":
        client, own, threads = local_cluster(workers, threads)
        where = (f"a local cluster of {len(client.scheduler_info()['workers'])} workers x {threads} numba "
                 f"thread(s)" + (f"; dashboard {own.dashboard_link}" if own.dashboard_link else ""))
    else:
        client = Client(scheduler)
        threads = threads or 1
        where = f"{scheduler} ({threads} numba thread(s) per task)"
    print(f"validate: {len(names)} case(s), {n_tasks} task(s) on {where}", flush=True)
    ok = True
    out = str(Path(out).resolve())
    t_start = time.perf_counter()
    try:
        # futures are referenced only by their case (and by as_completed until yielded): a finished
        # case's level results are released from the workers' memory, never sent to the client
        level_of, case_futs, final_of, ended = {}, {}, {}, set()
        futs = []
        for n in names:
            if plan[n]:
                lf = []
                for j, lv in enumerate(plan[n]):
                    f = client.submit(_level_task, n, lv, quick, backend, threads, key=f"validate-{n}-{j}",
                                      pure=False)
                    level_of[f.key] = (n, lv["name"])
                    lf.append(f)
                f = client.submit(_assemble_task, n, quick, out, backend, pre[n], threads, *lf,
                                  key=f"validate-{n}-report", pure=False)
                case_futs[n] = lf + [f]
            else:
                f = client.submit(_case_task, n, quick, out, backend, pre[n], threads, key=f"validate-{n}",
                                  pure=False)
                case_futs[n] = [f]
            final_of[f.key] = n
            futs += case_futs[n]
        n_done = 0

        def cancel_rest(n):
            rest = [g for g in case_futs.pop(n, []) if not g.done()]
            client.cancel(rest)
            ended.add(n)
            return len(rest)

        seq = as_completed(futs)
        del futs
        for f in seq:
            if f.key in level_of:
                n, lv = level_of[f.key]
                if n in ended:  # a level of a failed case, cancelled or finished after the failure
                    continue
                n_done += 1
                el = time.perf_counter() - t_start
                if f.status != "error":
                    print(f"  [{n_done}/{n_tasks}, {el:.0f} s] {n} / {lv}: done", flush=True)
                    continue
                err = _one_line(f.exception())
                k = cancel_rest(n)
                n_tasks -= k
                ok = False
                print(f"  [{n_done}/{n_tasks}, {el:.0f} s] {n} / {lv}: FAILED", flush=True)
                print(f"[{n_done}/{n_tasks}, {el:.0f} s] {n}: FAIL (level {lv}: {err}; {k} other task(s) "
                      "cancelled)", flush=True)
                continue
            n = final_of[f.key]
            if n in ended:
                continue
            n_done += 1
            el = time.perf_counter() - t_start
            try:
                name, passed, wall, err = f.result()
            except Exception as e:  # a level failed (seen here first), the worker died too often, a crash
                name, passed, wall, err = n, False, 0.0, _one_line(e)
            n_tasks -= cancel_rest(n)
            ok &= passed
            print(f"[{n_done}/{n_tasks}, {el:.0f} s] {name}: {'PASS' if passed else 'FAIL'} "
                  f"({'sum of its tasks ' if plan[n] else ''}{wall:.1f} s)" + (f": {err}" if err else ""), flush=True)
    finally:
        if own is not None:
            client.close()
            own.close()
    return ok


def main(cases=None, quick=False, out="reports", backend="cpu", all_cases=False, readme=None, scheduler=None,
         workers=None, threads=None):
    """Run the cases; exit status 0 when every case passed, 1 otherwise, 2 for a bad case list.
    ``readme``: rewrite the README's generated blocks afterwards (default: when ``out`` is the
    repository's reports/)."""
    from volcano_sph import provenance as pv
    try:
        names = resolve_cases(cases, all_cases)
    except CaseListError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    sys.path.insert(0, str(ROOT))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shipped = out.resolve() == (ROOT / "reports").resolve()
    if quick and shipped:
        print("warning: quick-mode reports written to reports/ (the shipped reports are full mode)", file=sys.stderr)
    # hash every case's sources before any case code is imported: the code that runs
    pre = {n: pv.provenance(n, quick, 0.0) for n in names}
    ok = True
    t_all = time.perf_counter()
    if scheduler:  # the same reports, written by Dask workers
        ok = _run_distributed(names, quick, out, backend, pre, scheduler, workers, threads)
        names_serial = []
    else:
        names_serial = names
    for name in names_serial:
        t0 = time.perf_counter()
        try:
            ds = run_case(name, quick=quick, out=out, backend=backend, source_attrs=pre[name])
            passed = bool(int(ds.attrs["passed"]))
        except Exception:
            traceback.print_exc()
            passed = False
        ok &= passed
        print(f"{name}: {'PASS' if passed else 'FAIL'} ({time.perf_counter() - t0:.1f} s)", flush=True)
    print(f"{len(names)} case(s) in {time.perf_counter() - t_all:.1f} s ({'quick' if quick else 'full'} mode)")
    write_summary(out)
    if readme if readme is not None else shipped:
        from validation.readme import write_readme
        write_readme(reports=out)
        print("rewrote the generated blocks of README.md and reports/summary.md")
    return 0 if ok else 1


def print_stale(out="reports"):
    """``--stale``: list every report whose recorded source hash differs from the tree (and every case
    without a report). Exit status 1 when any is stale."""
    from volcano_sph import provenance as pv
    st = pv.stale(out, cases=CASES) + pv.stale_figures(out)
    for s in st:
        extra = f": {', '.join(s['changed'])}" if s.get("changed") else ""
        print(f"{s['case']}: stale ({s['reason']}{extra}; made at {s.get('git_rev', '?')})")
    n = len(list(Path(out).glob("*.nc"))) + len(pv.FIGURES)
    print(f"{len(st)} stale of {n} report(s) and figure(s) in {out}"
          + (" (rerun: python -m validation CASE ..., make figures)" if st else ""))
    return 1 if st else 0


def _fmt_time(s):
    if s is None:
        return "-"
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min"


def summary_lines(out="reports"):
    """The lines of reports/summary.md: a pure function of the reports on disk."""
    import xarray as xr
    out = Path(out)
    lines = ["# Validation summary", "",
             "Generated from reports/*.nc by `python -m validation.readme` (never edited by hand).", "",
             "| case | passed | mode | made at | wall time | criterion | figure |", "|---|---|---|---|---|---|---|"]
    total, n_timed = 0.0, 0
    for name in CASES:
        f = out / f"{name}.nc"
        if not f.exists():
            continue
        with xr.open_dataset(f) as d:
            a = d.attrs
            mode = "quick" if int(a.get("quick", 0)) else "full"
            w = float(a["wall_time_s"]) if "wall_time_s" in a else None
            if w is not None:
                total += w
                n_timed += 1
            passed = "PASS" if int(a.get("passed", 0)) else "FAIL"
            crit = str(a.get("criterion", "")).replace("|", "/").replace("\n", " ")
            lines.append(f"| {name} | {passed} | {mode} | {a.get('git_rev', '?')} | {_fmt_time(w)} | {crit} | "
                         f"[{name}.png]({name}.png) |")
    lines += ["", f"Wall time of the {n_timed} timed case(s): {_fmt_time(total)}.", "", "## Figures", ""]
    lines += [f"### {name}\n\n![{name}]({name}.png)\n" for name in CASES if (out / f"{name}.png").exists()]
    return lines


def write_summary(out="reports"):
    """reports/summary.md: every case with a report on disk (not only the ones run now): pass/fail,
    mode, commit, wall time, criterion, and its figure embedded below the table."""
    out = Path(out)
    (out / "summary.md").write_text("\n".join(summary_lines(out)) + "\n")
