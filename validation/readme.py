"""The README's validation and performance numbers and reports/summary.md, generated from the reports.

``python -m validation.readme`` rewrites the blocks of README.md between ``<!-- begin:NAME -->`` and
``<!-- end:NAME -->`` (NAME: validation, performance) from reports/*.nc and
benchmarks/results/*.nc, and rewrites reports/summary.md; ``--check`` only compares and exits 1
(printing a diff) when the README or the summary disagrees with the reports
(tests/test_reports_fresh.py). Nothing inside the blocks is typed by hand: a case's result cell
is its module's ``summary(ds)``; what each case does is ``WHAT`` below (set-up, no results).
``volcano-sph validate --readme`` does the same.
"""
from __future__ import annotations

import argparse
import difflib
import importlib
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: wall-time budget [min] of the whole full-mode validation on 2 cores (tests/test_reports_fresh.py); the four
#: lava benchmarks have issue 16's own 40 min within it
BUDGET_MIN = 45
BLOCK = re.compile(r"(<!-- begin:(?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- end:(?P=name) -->)", re.S)

#: the "what" column: each case's set-up (no results; those come from the reports)
WHAT = {
    "pcisph_density_error": "PCISPH accuracy against cost on a dam break: realised compression of the accepted "
                            "state along an eta curve and a min_iterations curve, against pair evaluations and wall "
                            "time; hydrostatic slope and floor pressure vs weight/area at 2-3 spacings",
    "heat_vs_fipy": "SPH heat term vs FiPy (slab; lava on rock, k ratio 10) and vs the heat kernel (3D pulse), "
                    "3 spacings, wall time each",
    "seeton_curves": "eq 3 fitted to water, glycerol, two lavas",
    "slope_viscosity": "Fig 6: lava on a 25 degree slope, constant vs dynamic viscosity",
    "surface_accuracy": "extracted sphere/box volume and area vs exact, linear T field on the vertices, "
                        "watertightness",
    "poiseuille_morris1997": "transient Poiseuille vs Morris 1997 series on a periodic channel (the solver's "
                             "periodic neighbour search): explicit vs implicit viscosity over r0 and dt, and the "
                             "whole solver step with moving particles",
    "friction_slowdown": "particles on inclines (10/20/30 deg, lambda 0/0.1/0.3/0.6) vs Coulomb "
                         "a = g (sin - lambda cos), flat plane and heightfield staircase; a lava tongue per lambda "
                         "(front, speed, wall time)",
    "casa_friction": "Fig 7: lava down the procedural volcano with and without friction; front extent, speed, "
                     "leaks",
    "xsph_tank_rest": "XSPH eps in {0, 0.01, 0.05, 0.1} in the hydrostatic tank: residual speed, floor "
                      "pressure, wall time per eps",
    "damping_settle": "[effects.damping] on a periodic box vs P0 exp(-c t), dt 0.5-4 ms, c = 5 and 1e4 1/s "
                      "(c dt up to 40: the hard case); error and wall time per (c, dt)",
    "stress_hydrostatic_long": "`cases/stress_hydrostatic_long.toml` held at rest (XSPH, jittered start): "
                               "residual speed, compression, clamping, leaks",
    "eruption_table2": "`cases/eruption.toml` (Fig 8, every effect): the paper's Table 2 (counts and times per "
                       "frame, below), leaks into the rock, heat-stage share",
    "huppert_bm1": "BM1 (Cordonnier 2015 / Dietterich 2017), scaled (nu 0.5 m^2/s, 30 s): 2D isoviscous viscous dam break "
                   "(periodic-y slab, no-slip ground, implicit viscosity, particle shifting with its coefficient fitted here and used by "
                   "every lava benchmark) vs Huppert 1982's fixed-area law; front "
                   "NRMSE, exponent and wall time at 3 resolutions, dt halved",
    "huppert_bm_a": "BM-A (Dietterich 2017), scaled (BM-A's fluid, Q raised to Q / (l nu) = 1, 80 tau): axisymmetric "
                    "constant-flux spreading from a vent in a no-slip plane vs Huppert 1982 (front where h = 0.3 l, "
                    "thickness at r_N / 2, delivered volume; particle shifting as BM1); NRMSE, exponent and wall time at 3 "
                    "resolutions, dt halved",
    "garel_bm3": "BM3 (Garel et al. 2012 values, scaled with BM-A's flow so that Pe, the surface and substrate Biot "
                 "numbers and T_vent / T_env are the experiment's): hot current cooling by radiation, convection and "
                 "through the substrate's resistance k_s / d; global energy budget (in = stored + radiated + convected + "
                 "conducted), cooled and contact area vs the footprint, radius vs the isothermal law, surface "
                 "temperature field; 3 resolutions",
    "lister_bm_c": "BM-C (Dietterich 2017): point source on an inclined no-slip plane vs the first four of "
                   "Lister 1992's six outlines of silicone oil on 2.5 degrees (the last two, at 12.7 and 19.1 T, "
                   "would add ~8 and ~23 min to the long run: beyond issue 16's 40 min for the four), in Lister's similarity variables (scaled: slope 10 "
                   "degrees, Q / (l nu) = 1, to 7.2 T); downslope front and half-width NRMSE at 4 resolutions, "
                   "late exponent, early half-width vs the axisymmetric law, dt halved (judged on the mean change) and quartered "
                   "(particle shifting as BM1)",
    "nusselt_film": "film down a 5 degree no-slip plane (periodic) vs Nusselt 1916: the lubrication "
                    "benchmarks' shear operator, wall and free surface; time-mean flux (judged) at 3 resolutions "
                    "and nu = 1e1-1e4 m^2/s at the 8 ms step, dt/2 on the start-up from rest (judged); the "
                    "start-up vs its series and the profile (reported); particle shifting as BM1",
}

#: SPlisHSPlasH 2.19 reference timings (external, measured once by hand; not ours): fluid count -> cell
PEER_GOAL = 0.67  # issue 15: ours / SPlisHSPlasH, per particle-step and per simulated second
PAPER_HEAT_SHARE = "13-18 %"  # the paper's Table 2 (Zhang et al. 2017), heat + state share of the step
PAPER_SURFACE_RATIO = "9.5-16x"  # the paper's Table 2: surface extraction time / simulation time per frame
HEAT_TARGET = 0.10


def _cases():
    from validation.runner import CASES
    return CASES


def _open(path):
    import xarray as xr
    with xr.open_dataset(path) as d:
        return d.load()


def fmt_time(s):
    if s is None:
        return "-"
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min"


def _md(s):
    return str(s).replace("|", "/").replace("\n", " ")


def validation_block(reports="reports") -> str:
    reports = Path(reports)
    rows = ["| case | what | result (see `reports/summary.md`) | mode, made at | wall time |", "|---|---|---|---|---|"]
    total, timed, missing = 0.0, 0, []
    threads = set()
    for name in _cases():
        f = reports / f"{name}.nc"
        if not f.exists():
            missing.append(name)
            continue
        ds = _open(f)
        mod = importlib.import_module(f"validation.{name}")
        a = ds.attrs
        try:
            res = mod.summary(ds) if hasattr(mod, "summary") else a.get("criterion", "")
        except (KeyError, ValueError, AttributeError, IndexError) as e:  # a report older than its summary()
            res = f"report in an older format ({type(e).__name__}: {e}): rerun the case"
        res = ("" if int(a.get("passed", 0)) else "**FAIL**: ") + res
        mode = "quick" if int(a.get("quick", 0)) else "full"
        w = float(a["wall_time_s"]) if "wall_time_s" in a else None
        if w is not None:
            total += w
            timed += 1
        if "numba_threads" in a:
            threads.add(int(a["numba_threads"]))
        rows.append(f"| `{name}` | {_md(WHAT.get(name, ''))} | {_md(res)} | {mode}, {a.get('git_rev', '?')} | "
                    f"{fmt_time(w)} |")
    n = len(_cases()) - len(missing)
    thr = f" on {'/'.join(map(str, sorted(threads)))} numba thread(s)" if threads else ""
    tail = [f"Wall time of the {timed} timed report(s) of {n}: {fmt_time(total)}{thr} (budget for the whole full-mode "
            f"validation: {BUDGET_MIN} min on 2 cores)." + ("" if timed == n else " Reports without a wall time predate its "
                                                                       "recording: rerun them.")]
    if missing:
        tail.append(f"No report yet: {', '.join(missing)}.")
    return "\n".join(rows + [""] + tail)


def _bench_rows(ds):
    return json.loads(ds.attrs["rows"]) if "rows" in ds.attrs else []


def _share(r):
    st = r["stages_us"]
    return (st.get("heat", 0.0) + st.get("state_transition", 0.0)) / r["us_per_particle_step"]


def _k(n):
    return f"{n / 1000:.1f}k" if n < 10_000 else f"{n / 1000:.0f}k"


def _peer_block(results):
    """The side-by-side table of benchmarks/bench_peer.py (ours and SPlisHSPlasH in one sitting) and the
    issue-15 verdict: per SPlisHSPlasH variant, our best time ratio among our variants whose realised
    mean and max compression (run averages) are both equal or lower."""
    f = Path(results) / "bench_peer.nc"
    if not f.exists():
        return []
    d = _open(f)
    a = d.attrs
    codes = [str(c) for c in d.code.values]
    ours = [c for c in codes if c.startswith("volcano-sph")]
    peers = [c for c in codes if c not in ours]
    if not ours or not peers:
        return []
    out = ["", f"Side by side with SPlisHSPlasH 2.19 (`python -m benchmarks.bench_peer`, "
               f"`benchmarks/results/bench_peer.nc`, made at {a.get('git_rev', '?')}; all in one sitting, "
               f"alternating, " + "/".join(str(int(v)) for v in (d.repeats.values if "repeats" in d else
                                                                   [d.sizes["repeat"]] * d.sizes["target"]))
               + f" whole runs each at {' / '.join(f'{int(t) // 1000}k' for t in d.target.values)}, median "
               f"(min-max)): {a.get('geometry', '')}. "
               f"Ours: {a.get('ours', '')}; also with SPlisHSPlasH's dt cap. SPlisHSPlasH: {a.get('peer', '')}. "
               f"Realised compression: {a.get('compression', '')}, dt-weighted run average.", "",
           "| fluid particles | code | µs per particle-step | µs per particle per simulated s | steps | "
           "iterations/step | mean compression % | max compression % |",
           "|---|---|---|---|---|---|---|---|"]

    def rng(v, k, fmt):
        return (f"{format(float(v[k + '_median']), fmt)} ({format(float(v[k + '_min']), fmt)}-"
                f"{format(float(v[k + '_max']), fmt)})")

    def med(v, k):
        return float(v[k + "_median"]) if k + "_median" in v else float(v[k].median())
    lines, verdict = [], []
    for t in d.target.values:
        x = d.sel(target=t)
        for c in codes:
            y = x.sel(code=c)
            out.append(f"| {int(y.n_fluid[0]):,} | {c} | {rng(y, 'us_per_particle_step', '.2f')} | "
                       f"{rng(y, 'us_per_particle_sim_s', '.0f')} | {float(y.steps.median()):.0f} | "
                       f"{float(y.iterations.median()):.1f} | {100 * float(y.compression_mean_avg.median()):.3f} | "
                       f"{100 * float(y.compression_max_avg.median()):.2f} |")
        for p in peers:
            y = x.sel(code=p)
            cp = float(y.compression_mean_avg.median())
            cx = float(y.compression_max_avg.median())
            best = None
            for o in ours:
                z = x.sel(code=o)
                if float(z.compression_mean_avg.median()) <= cp and float(z.compression_max_avg.median()) <= cx:
                    r = (med(z, "us_per_particle_step") / med(y, "us_per_particle_step"),
                         med(z, "us_per_particle_sim_s") / med(y, "us_per_particle_sim_s"), o)
                    best = r if best is None or max(r[:2]) < max(best[:2]) else best
            n = f"{int(y.n_fluid[0]) / 1000:.0f}k"
            if best is None:
                lines.append(f"{n} vs {p}: none of ours ends at its compression (mean {100 * cp:.3f} %, max "
                             f"{100 * cx:.2f} %) or lower")
                verdict.append((float("inf"), f"{n} vs {p}"))
            else:
                lines.append(f"{n} vs {p}: {best[0]:.2f}x per particle-step, {best[1]:.2f}x per simulated second "
                             f"({best[2]})")
                verdict.append((max(best[:2]), f"{n} vs {p}"))
    worst = max(verdict)
    out += ["", "Ours / SPlisHSPlasH where ours ends at equal or lower realised compression (mean and max; "
                f"our fastest variant that does, of {len(ours)}, on medians: taking the best of several "
                "variants favours ours somewhat where the repeats are few): " + "; ".join(lines) + ".", "",
            f"Goal (issue 15): <= {PEER_GOAL}x per particle-step and per simulated second against every variant: "
            + ("met." if worst[0] <= PEER_GOAL else f"not met (worst: {worst[1]}).")]
    return out


def _alt_paragraph(runs):
    """The paragraph of bench_scale's alternating runs: two revisions measured in turn (old, new, old, new ...)
    at one lava count, each file one run. Every ratio is computed: within each pair (the two revisions'
    runs next to each other) and between the pairs (one revision against its own run of the next pair:
    the machine's drift), for the whole step and for the stages the change touched."""
    runs = sorted(runs, key=lambda d_: d_.attrs.get("started_utc", ""))
    revs = list(dict.fromkeys(d_.attrs.get("git_rev", "?") for d_ in runs))
    if len(revs) != 2 or any(d_.n.size != 1 for d_ in runs):
        return "The alternating runs (benchmarks/results/bench_scale_alt_*.nc) are not two revisions at one count each."
    old, new = revs
    stages = [k for k in ("cooling", "collision") if all(k in d_.stage.values for d_ in runs)]
    pairs = [(runs[i], runs[i + 1]) for i in range(0, len(runs) - 1, 2)
             if runs[i].attrs.get("git_rev") == old and runs[i + 1].attrs.get("git_rev") == new]

    def val(d_, k):
        return float(d_.step_s.values[0]) if k == "step" else float(d_.stage_s.sel(stage=k).values[0])

    def pct(x):
        return f"{100 * (x - 1):+.0f} %"

    names = ["step"] + stages
    s = (f"Alternating runs at {_k(int(runs[0].n.values[0]))} lava, {old} and {new} in turn ("
         + ", ".join(d_.attrs.get("git_rev", "?") for d_ in runs) + f"; each the median of "
         f"{int(runs[0].attrs['steps'])} steps after {int(runs[0].attrs['warmup'])} warm-up steps; measured "
         f"{runs[0].attrs.get('started_utc', '?')} to {runs[-1].attrs.get('finished_utc', '?')}): the step took "
         + " / ".join(f"{1e3 * val(d_, 'step'):.0f}" for d_ in runs) + " ms"
         + "".join(f", {k} " + " / ".join(f"{1e3 * val(d_, k):.0f}" for d_ in runs) + " ms" for k in stages)
         + ". Within each pair " + new + " against " + old + ": "
         + "; ".join(f"{k} " + " / ".join(pct(val(b_, k) / val(a_, k)) for a_, b_ in pairs) for k in names))
    if len(pairs) >= 2:
        s += ("; between the pairs (each revision against its own next run, the machine's drift): "
              + "; ".join(f"{k} " + " / ".join(pct(val(pairs[i + 1][j], k) / val(pairs[i][j], k))
                                                 for i in range(len(pairs) - 1) for j in (0, 1)) for k in names))
    s += (f". {old} ran first in each pair, so a machine that speeds up in run order favours {new}; a difference "
          "is the revision's only where it is larger than the drift.")
    return s


def _weak_block(results):
    """The paragraph of benchmarks/bench_weak.py's result (10k to 1M at one spacing, whole runs)."""
    f = results / "bench_weak.nc"
    if not f.exists():
        return []
    d = _open(f).sortby("n")
    a = d.attrs
    n = d.n.values
    lab = " / ".join(_k(int(k)) for k in n)
    us = " / ".join(f"{float(v):.2f}" + (f" ({float(lo):.2f}-{float(hi):.2f})" if int(k) > 1 else "")
                    for v, lo, hi, k in zip(d.us_per_particle_step.values, d.us_per_particle_step_min.values,
                                            d.us_per_particle_step_max.values, d.repeats.values))
    al, al_w = float(a["alpha_step"]), float(a["alpha_wall"])
    big = d.isel(n=-1)
    st = sorted(((float(v), str(k)) for k, v in zip(d.stage.values, big.stage_us_per_particle_step.values)
                 if float(v) >= 0.005), reverse=True)
    s = (f"From {_k(int(n[0]))} to {_k(int(n[-1]))} fluid particles at one spacing (`python -m benchmarks.bench_weak`, "
         f"`benchmarks/results/bench_weak.nc`, made at {a.get('git_rev', '?')}: the dam break at the spacing of "
         f"{_k(int(a['base']))} fluid particles, column and tank widened in y, so every run does the same flow per "
         f"unit width; whole runs from rest to {float(a['end_time_s']):.2f} s, stepping loop "
         f"only; repeats " + " / ".join(str(int(v)) for v in d.repeats.values) + f") with {lab} fluid particles "
         f"(+ " + " / ".join(_k(int(v)) for v in d.n_boundary.values) + " boundary) a whole run costs "
         f"{us} µs per fluid particle-step (median (min-max) where repeated) in " + " / ".join(str(int(v)) for v in d.steps.values)
         + " steps of " + " / ".join(f"{float(v):.2f}" for v in d.iterations.values) + " PCISPH corrections each: "
         f"the time per step grows as N^{al:.3f}"
         + (f" (standard error {float(a['alpha_step_se']):.3f}, {len(n) - 2} degree(s) of freedom; least squares "
            f"over the counts; the fastest run of each: N^{float(a['alpha_step_fastest']):.3f}; against the "
            f"neighbour-list entries per step, " + " / ".join(_k(int(v)) for v in (d.pairs_fluid + d.pairs_boundary).values)
            + f", instead of N: ^{float(a['alpha_pairs']):.3f})" if "alpha_step_se" in a else " (least squares over the counts)")
         + "; issue 15 asks at most N^1.05 for the whole-run cost per particle-step: "
         + ("met" if al <= 1.05 else "not met")
         + f". The whole-run time, with the wider runs' extra steps, grows as N^{al_w:.3f}. At {_k(int(n[-1]))}: "
         + ", ".join(f"{k} {v:.2f}" for v, k in st) + " µs per particle-step; peak memory "
         + " / ".join(f"{float(v) / 1e9:.2f}" for v in d.rss_peak_bytes.values) + " GB, "
         + " / ".join(f"{float(v):.0f}" for v in d.bytes_per_particle.values)
         + " B per fluid or boundary particle (the first run's high-water mark over the resident memory just "
         "before its solver was built).")
    if a.get("started_utc"):
        s += f" Measured {a['started_utc']} to {a['finished_utc']}."
    return ["", s]


def performance_block(reports="reports", results=None) -> str:
    import tomllib

    import numpy as np
    reports = Path(reports)
    results = Path(results) if results else ROOT / "benchmarks" / "results"
    out = []
    f = results / "bench_cpu.nc"
    if f.exists():
        ds = _open(f)
        rows = _bench_rows(ds)
        min_it = tomllib.loads((ROOT / "cases" / "dam_break.toml").read_text()).get("solver", {}).get(
            "min_iterations")
        eta = tomllib.loads((ROOT / "cases" / "dam_break.toml").read_text()).get("solver", {}).get(
            "max_density_error")
        a = ds.attrs
        whole = "us_min" in (rows[0] if rows else {})
        out += [f"Dam break (`cases/dam_break.toml`), PCISPH with the wall constraint, eta = "
                f"{100 * eta:g} % (mean compression), {a.get('device', '')} "
                f"(`benchmarks/results/bench_cpu.nc`"
                + (f", made at {a['git_rev']}" if "git_rev" in a else "") + "). "
                + (f"Each number is the median repeat (min-max) of whole runs to "
                   f"{float(a.get('end_time_s', 1.0)):.2f} s (collapse, run-up and splash), stepping loop only; "
                   "setup and the JIT compile (or cache load) are timed apart:" if whole else
                   "20 steps after 3 warm-up steps (the quiet start of the run):"), "",
                "| fluid + boundary particles | µs per fluid particle-step | repeats | steps | PCISPH iterations/step | "
                "setup / JIT [s] |", "|---|---|---|---|---|---|"]
        for r in rows:
            it = f"{r['iterations']:.1f}" + (f" (min {min_it})" if min_it and r["iterations"] <= min_it else "")
            us = f"{r['us_per_particle_step']:.2f}" + (f" ({r['us_min']:.2f}-{r['us_max']:.2f})" if whole else "")
            extra = (f"{r['repeats']} | {r['steps']} | {it} | {r['setup_s']:.1f} / {r['jit_s']:.1f}" if whole
                     else f"1 | 20 | {it} | -")
            out.append(f"| {r['n_fluid']:,} + {r['n_boundary']:,} | {us} | {extra} |")
        if rows:
            r = min(rows, key=lambda r: abs(r["n_fluid"] - 30_000))
            st = r["stages_us"]
            names = {"neighbour_search": "neighbour search", "pressure": "pressure loop"}
            out += ["", f"Per stage at {_k(r['n_fluid'])} (µs/particle-step): "
                    + ", ".join(f"{names.get(k, k)} {v:.2f}" for k, v in st.items() if v >= 0.005) + "."]
    out += _peer_block(results)
    th, ts = results / "bench_cpu_thermal.nc", results / "bench_cpu_thermal_tspread.nc"
    if th.exists():
        rows = _bench_rows(_open(th))
        sh = [_share(r) for r in rows]
        mode = ("whole runs, median of the repeats" if rows and "us_min" in rows[0] else
                "measured on 20 steps after 3 warm-up steps, before bench_step timed whole runs: not rerun since")
        s = (f"With heat transfer and the state transition (`--thermal`, {mode}; 1400 K fluid on 300 K walls; each "
             "fluid-boundary pair evaluated once, the heat stage's active set on, pairs at equal temperature "
             "skipped in the Cleary form): heat + state is "
             + " and ".join(f"{100 * x:.1f} % of the step at {_k(r['n_fluid'])}" for x, r in zip(sh, rows))
             + " (heat " + " / ".join(f"{r['stages_us'].get('heat', 0):.3f}" for r in rows) + " µs per particle-step).")
        worst = None
        if ts.exists():
            d = _open(ts)
            rw = _bench_rows(d)
            sw = [_share(r) for r in rw]
            worst = max(sw)
            s += (f" When every pair carries heat (`--t-spread {d.attrs.get('t_spread_K', 0):g}`: the fluid starts at "
                  f"1400 ± {d.attrs.get('t_spread_K', 0):g} K, so nothing is skipped) it is "
                  + " and ".join(f"{100 * x:.1f} %" for x in sw) + " at "
                  + " and ".join(_k(r["n_fluid"]) for r in rw) + ".")
        s += f" The paper's Table 2 has {PAPER_HEAT_SHARE}; our target of {100 * HEAT_TARGET:.0f} % is "
        s += ("met" if max(sh) <= HEAT_TARGET else "not met") + " in the first bench"
        if worst is not None:
            s += " and " + ("met" if worst <= HEAT_TARGET else "not met") + " in the worst case"
        out += ["", s + "."]
    bi = results / "bench_implicit.nc"
    if bi.exists():  # written by benchmarks/bench_implicit.py when it records its result
        a = _open(bi).attrs
        out += ["", f"Implicit viscosity (`python -m benchmarks.bench_implicit`, `{a.get('scene', '')}`): "
                f"{a.get('steps')} steps in {float(a.get('wall_s', float('nan'))):.2f} s, viscosity stage "
                f"{float(a.get('viscosity_s', float('nan'))):.2f} s, {float(a.get('cg_iterations_per_step', float('nan'))):.0f} "
                f"CG iterations per step."]
    er = reports / "eruption_table2.nc"
    if er.exists():
        ds = _open(er)
        a = ds.attrs
        first = 2  # frame 1 is start-up (validation/eruption_table2.py FIRST)
        default = f"{first}-{ds.sizes['frame'] - 1}"
        share = float(a["heat_state_share"]) if "heat_state_share" in a else float(
            ds.heat_state_time[first:].sum() / ds.simulation_time[first:].sum())
        s = "In the Eruption run, where most of the mountain is far from lava, "
        if "n_heat_active" in ds:
            v = ds.n_heat_active.values[first:]
            nm = int(ds.n_mountain[0])
            s += (f"the heat stage's active set holds {v.min():,}-{v.max():,} of the {nm:,} mountain particles "
                  f"({100 * v.min() / nm:.0f}-{100 * v.max() / nm:.0f} %; the set grows as the hot rock spreads) and ")
        s += (f"heat + state is {100 * share:.1f} % of the step time (frames "
              f"{str(a.get('heat_state_share_frames', default)).split(' ')[0]}; table below).")
        out += ["", s]
    bs = results / "bench_surface.nc"
    if bs.exists():
        d = _open(bs)
        n = d.n.values
        ratio = d.surface_s / d.frame_sim_s
        tpass = d.surface_s / d.surface_no_T_s - 1
        s = (f"Surface extraction (`python -m benchmarks.bench_surface`, dx = {d.attrs.get('dx', 'r0/2')}): "
             + " / ".join(f"{v:.3f}" for v in d.surface_s.values) + " s for the "
             + " / ".join(_k(int(k)) for k in n) + f" frames, {float(ratio.min()):.2f}-{float(ratio.max()):.2f}x "
             f"the time to simulate that frame (Table 2: {PAPER_SURFACE_RATIO}); the eq 12 temperature pass adds "
             f"{100 * float(tpass.min()):.0f}-{100 * float(tpass.max()):.0f} %")
        if "splashsurf_s" in d and np.all(np.isfinite(d.splashsurf_s.values)):
            rel = d.surface_s / d.splashsurf_s
            ver = d.attrs.get("splashsurf_version")
            s += (f"; pysplashsurf{' ' + ver if ver else ''} (same support, cube size, iso-level; no temperature) "
                  "takes " + " / ".join(f"{v:.3f}" for v in d.splashsurf_s.values)
                  + f" s, so ours with temperature is {float(rel.min()):.2f}-{float(rel.max()):.2f}x its time")
        out += ["", s + "."]
    sc_after = results / "bench_scale.nc"
    if sc_after.exists():
        d = _open(sc_after)
        d = d.sortby("n")
        a = d.attrs
        n = d.n.values
        lab = " / ".join(_k(int(k)) if k else "0" for k in n)
        rows = " / ".join(f"{1e3 * float(v):.0f}" for v in d.step_s.values)
        st0 = d.stage_s.isel(n=0)  # sorted by n: the smallest count (0 when measured)
        top = sorted(((float(v), str(k)) for k, v in zip(d.stage.values, st0.values) if float(v) > 0.002), reverse=True)
        rest = float(d.step_s.values[0]) - float(st0.sum())
        big = [i for i, k in enumerate(n) if k >= 90_000]  # ~1e5 and more
        t0 = float(d.step_s.values[0])
        share = t0 / float(d.step_s.values[big[0]]) if big and n[0] == 0 else float("nan")
        wet = "n_wall_active" in d and int(d.n_wall_active.max()) > 0
        s = (f"At the paper's scale (`python -m benchmarks.bench_scale`, `benchmarks/results/bench_scale.nc`, made at "
             f"{a.get('git_rev', '?')}: cases/eruption.toml --scale paper, {int(d.n_boundary[0]):,} mountain particles, "
             f"a {float(a['grid_cells']):.3g}-cell grid, every effect on, "
             + ("the lava standing in the crater on its rock (columns within 0.3 m of the centre up to one level "
                "top)" if a.get("placement") == "pond" else "the lava placed as a block above the crater floor (a "
                "cube up to 300k, a 0.34 m wide column beyond)")
             + f"; median of {int(a['steps'])} steps after {int(a['warmup'])} warm-up steps) a step takes {rows} ms "
             f"with {lab} lava particles: the least-squares line has its intercept at "
             f"{1e3 * float(a['intercept_s']):.0f} ms ({100 * float(a['intercept_fraction']):.2g} % of the step at "
             f"{_k(int(n.max()))}) and a slope of {1e6 * float(a['slope_s_per_particle']):.2f} µs per lava "
             f"particle-step; with no lava the step takes {1e3 * t0:.0f} ms"
             + (f", {100 * share:.0f} % of the step at {_k(int(n[big[0]]))}" if share == share else "")
             + (" (so the cost follows the lava" if share < 0.1 else " (so the cost does not yet follow the lava alone")
             + ("" if wet else ", with the rock dry: the wetted wall's cost is not in these numbers") + "): "
             + ", ".join(f"{k} {1e3 * v:.0f} ms" for v, k in top) + f", outside the stage timers {1e3 * rest:.0f} ms"
             + (". PCISPH corrections per step: " + " / ".join(str(int(v)) for v in d.iterations.values)
                + (", boundary particles in the wall constraint's active set: "
                   + " / ".join(f"{int(v):,}" for v in d.n_wall_active.values)
                   + (" (the placed lava does not reach the rock within the timed steps)"
                      if int(d.n_wall_active.max()) == 0 else "")
                   if "n_wall_active" in d and int(d.n_wall_active.min()) >= 0 else "")
                if "iterations" in d and int(d.iterations.min()) >= 0 else "")
             + f". Peak memory {float(d.rss_peak_bytes.values[0]) / 1e9:.2f} GB with no lava "
             f"({float(a['bytes_per_mountain_particle']):.0f} B per mountain particle), "
             f"{float(a['bytes_per_lava_particle']):.0f} B more per lava particle. At {_k(int(n.max()))} lava a step "
             f"costs {1e6 * float(d.step_s.values[-1]) / max(int(n.max()), 1):.2f} µs per lava particle (goal of issue "
             "15: 1.6 µs).")
        if a.get("started_utc"):
            s += f" Measured {a['started_utc']} to {a['finished_utc']}."
        for label, what in (("last", "the revision before the measured one"),
                            ("prev", "the hashed cell table, the wall constraint over the whole mountain"),
                            ("before", "the dense grid")):
            other = results / f"bench_scale_{label}.nc"
            if not other.exists():
                continue
            b = _open(other).sortby("n")
            common = [k for k in n if k in set(b.n.values)]
            if common:
                when = (f"measured {b.attrs['started_utc']} to {b.attrs['finished_utc']}" if b.attrs.get("started_utc")
                        else "this machine, run just before the runs above")
                s += (f" The same runs on {b.attrs.get('git_rev', 'an earlier revision')} ({b.attrs.get('what') or what}; "
                      f"{when}) "
                      f"with " + " / ".join(_k(int(k)) if k else "0" for k in common) + " lava: "
                      + " / ".join(f"{1e3 * float(b.step_s.sel(n=k)):.0f}" for k in common) + " ms per step, peak "
                      + " / ".join(f"{float(b.rss_peak_bytes.sel(n=k)) / 1e9:.2f}" for k in common) + " GB (now "
                      + " / ".join(f"{float(d.rss_peak_bytes.sel(n=k)) / 1e9:.2f}" for k in common) + " GB)")
                if label == "last":  # a sweep of the revision before, run just before: how much of it is the machine
                    top_n = max(common)
                    touched = [k for k in ("cooling", "collision") if k in d.stage.values and k in b.stage.values]
                    rest = [k for k in d.stage.values if k not in touched and k in b.stage.values]
                    r_rest = float(d.stage_s.sel(n=top_n, stage=rest).sum() / b.stage_s.sel(n=top_n, stage=rest).sum())
                    s += (f"; at {_k(int(top_n))} lava the stages the change does not touch took {r_rest:.2f}x their time "
                          f"in that sweep, the machine's drift between the two sittings, so the whole-step difference is "
                          "not the revision's alone (alternating runs below)")
                s += "."
        out += ["", s]
        alt = sorted(results.glob("bench_scale_alt_*.nc"))  # alternating runs of two revisions at one count
        if alt:
            out += ["", _alt_paragraph([_open(f) for f in alt])]
    out += _weak_block(results)
    pf = results / "paper_frames.nc"
    if pf.exists():
        d = _open(pf)
        a = d.attrs
        nf = d.sizes["frame"]
        later = slice(2, nf)  # frame 0 is the initial state, frame 1 includes the JIT cache load
        s = (f"The paper-scale Eruption itself (`python -m benchmarks.bench_paper_frames`, "
             f"`benchmarks/results/paper_frames.nc`, made at {a.get('git_rev', '?')}: "
             f"`{a['command'].replace('volcano_sph.cli', 'volcano-sph')}`, then its "
             f"Table 2): {nf - 1} frames of {float(a['frame_interval_s']):.2f} s with "
             + " / ".join(f"{int(v):,}" for v in d.n_lava.values[1:]) + " lava, "
             + " / ".join(f"{int(v):,}" for v in d.n_smoke.values[1:]) + " smoke and "
             f"{int(d.n_mountain.values[0]):,} mountain particles take "
             + " / ".join(f"{float(v):.1f}" for v in d.simulation_time.values[1:]) + " s of stepping per frame ("
             + " / ".join(str(int(v)) for v in d.steps.values[1:]) + " steps; surface "
             + " / ".join(f"{float(v):.1f}" for v in d.surface_time.values[1:]) + " s), "
             + " / ".join(f"{float(v):.2f}" for v in d.us_per_lava_particle_step.values[later])
             + f" µs per lava particle-step after the first frame; the whole run {float(a['wall_time_s']):.0f} s "
             f"(set-up included), peak memory {float(a['rss_peak_bytes']) / 1e9:.2f} GB. The paper's GTX 960 "
             "takes 4.1 s per frame at 1.3 M lava (its frame length is not stated).")
        out += ["", s]
    if er.exists():
        mod = importlib.import_module("validation.eruption_table2")
        ds = _open(er)
        a = ds.attrs
        every = getattr(mod, "EVERY", 9)
        out += ["", f"The paper's Table 2 for the default Eruption run (`python -m validation eruption_table2`, also "
                    f"`reports/eruption_table2.md`; wall seconds per {float(ds.time[1] - ds.time[0]):.1f} s frame, "
                    f"{a.get('device', 'CPU')}, every {every}th frame; {'quick' if int(a.get('quick', 0)) else 'full'} "
                    f"mode, made at {a.get('git_rev', '?')}):", ""]
        from volcano_sph.report import format_table
        lines = format_table(ds, every).splitlines()
        out += [lines[0], lines[1]] + [ln for ln in lines[2:] if not ln.startswith("| 0 |")]
        if (reports / "eruption_frame.png").exists():
            out += ["", "![eruption](reports/eruption_frame.png)", "",
                    f"The Eruption scene at t = {float(ds.time[-1]):.1f} s (lava coloured by temperature, smoke as "
                    "dark points, mountain particles grey)."]
    return "\n".join(out)


def wrap(text, width=100):
    """Paragraphs (not tables, headings, images) filled to ``width`` columns, as the README is."""
    import textwrap
    out = []
    for para in text.split("\n\n"):
        if para.lstrip().startswith(("|", "!", "#", "<")):
            out.append(para)
        else:
            out.append(textwrap.fill(" ".join(para.split("\n")), width, break_long_words=False, break_on_hyphens=False))
    return "\n\n".join(out)


def blocks(reports="reports", results=None) -> dict:
    return {"validation": wrap(validation_block(reports)), "performance": wrap(performance_block(reports, results))}


def render(text: str, new: dict) -> str:
    """``text`` with the body of every block named in ``new`` replaced (markers kept)."""
    found = set()

    def sub(m):
        name = m.group("name")
        if name not in new:
            return m.group(0)
        found.add(name)
        return m.group(1) + new[name].rstrip("\n") + "\n" + m.group(4)
    out = BLOCK.sub(sub, text)
    missing = set(new) - found
    if missing:
        raise ValueError(f"README has no block(s) {', '.join(sorted(missing))} (<!-- begin:NAME --> ... <!-- end:NAME -->)")
    return out


def expected(readme=None, reports="reports", results=None):
    """(README text as generated, summary.md text as generated) from the reports."""
    from validation.runner import summary_lines
    readme = Path(readme) if readme else ROOT / "README.md"
    return render(readme.read_text(), blocks(reports, results)), "\n".join(summary_lines(reports)) + "\n"


def write_readme(readme=None, reports="reports", results=None):
    readme = Path(readme) if readme else ROOT / "README.md"
    text, summ = expected(readme, reports, results)
    readme.write_text(text)
    (Path(reports) / "summary.md").write_text(summ)


def check(readme=None, reports="reports", results=None) -> list[str]:
    """Unified diffs (README.md, summary.md) between the files on disk and what the reports give; [] if none."""
    readme = Path(readme) if readme else ROOT / "README.md"
    text, summ = expected(readme, reports, results)
    diffs = []
    for path, want in ((readme, text), (Path(reports) / "summary.md", summ)):
        have = path.read_text() if path.exists() else ""
        if have != want:
            diffs.append("".join(difflib.unified_diff(have.splitlines(True), want.splitlines(True),
                                                      f"{path} (on disk)", f"{path} (from the reports)")))
    return diffs


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m validation.readme", description=__doc__.splitlines()[0])
    p.add_argument("--reports", default=str(ROOT / "reports"))
    p.add_argument("--readme", default=str(ROOT / "README.md"))
    p.add_argument("--check", action="store_true", help="compare only; exit 1 with a diff if they disagree")
    a = p.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if a.check:
        d = check(a.readme, a.reports)
        for x in d:
            print(x)
        print("README.md and summary.md agree with the reports" if not d else
              "README.md / summary.md disagree with the reports: run python -m validation.readme")
        return 1 if d else 0
    write_readme(a.readme, a.reports)
    print(f"rewrote the generated blocks of {a.readme} and {a.reports}/summary.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
