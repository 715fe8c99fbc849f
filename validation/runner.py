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
         "stress_hydrostatic_long", "eruption_table2"]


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


def run_case(name, quick=False, out="reports", backend="cpu", source_attrs=None):
    """Run one case, write out/<name>.nc and .png; returns the dataset. ``source_attrs``: provenance
    computed before the case's code was imported (the hash of the code that runs)."""
    from volcano_sph import provenance as pv
    out = Path(out)
    before = source_attrs or pv.provenance(name, quick, 0.0)
    mod = importlib.import_module(f"validation.{name}")
    t0 = time.perf_counter()
    ds = mod.run(quick=quick, backend=backend)
    wall = time.perf_counter() - t0
    attrs = dict(before, wall_time_s=float(wall), quick=int(bool(quick)))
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


def _case_task(name, quick, out, backend, source_attrs, threads):
    """One case as a Dask task: ``threads`` numba threads, the report written by the worker; returns
    (name, passed, wall time [s], error line or "")."""
    import numba
    numba.set_num_threads(max(1, min(int(threads), int(numba.config.NUMBA_NUM_THREADS))))
    t0 = time.perf_counter()
    try:
        ds = run_case(name, quick=quick, out=out, backend=backend, source_attrs=source_attrs)
        return name, bool(int(ds.attrs["passed"])), time.perf_counter() - t0, ""
    except Exception as e:
        return name, False, time.perf_counter() - t0, f"{type(e).__name__}: {' '.join(str(e).split())}"


def _run_distributed(names, quick, out, backend, pre, scheduler, workers=None, threads=None):
    """The cases as tasks on Dask (volcano_sph/sweep.py's cluster rules: a local cluster of workers x
    threads <= cores; on a remote scheduler ``threads`` numba threads per case, default 1); True
    when all passed. Each case is one task (its resolution levels run inside it)."""
    from distributed import Client, as_completed

    from volcano_sph.sweep import local_cluster
    own = None
    if scheduler == "local":
        client, own, threads = local_cluster(workers, threads)
        print(f"validate: {len(names)} case(s) on a local cluster of {len(client.scheduler_info()['workers'])} "
              f"workers x {threads} numba thread(s)" + (f"; dashboard {own.dashboard_link}"
                                                         if own.dashboard_link else ""), flush=True)
    else:
        client = Client(scheduler)
        threads = threads or 1
    ok = True
    try:
        futs = [client.submit(_case_task, n, quick, str(Path(out).resolve()), backend, pre[n], threads,
                              key=f"validate-{n}", pure=False, retries=1) for n in names]
        names_of = dict(zip(futs, names))
        for f in as_completed(futs):
            try:
                name, passed, wall, err = f.result()
            except Exception as e:  # the worker died with the case (killed too often, a crash)
                name, passed, wall, err = names_of[f], False, 0.0, f"{type(e).__name__}: {' '.join(str(e).split())}"
            ok &= passed
            print(f"{name}: {'PASS' if passed else 'FAIL'} ({wall:.1f} s)" + (f": {err}" if err else ""), flush=True)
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
