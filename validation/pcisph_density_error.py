"""PCISPH accuracy against cost on a small dam break, and hydrostatic pressure vs rho g h in a tank.

Dam break (quick: the 96-particle test dam, tests/scenes.py, 0.3 s; full: cases/dam_break.toml at
r0 = 50 mm, 800 fluid particles, 0.6 s), two sweeps over ranges where each knob binds:

* eta curve: eta (max_density_error) = 1e-2 ... 1e-4 at min_iterations = 1 (with the default
  min_iterations = 3 the loose etas never bind: eta = 0.03, 0.01 and 0.003 were one and the same run);
* min-iterations curve: min_iterations = 1, 2, 3 at the loose eta = 1e-2 (where eta does not bind).

Per run: the realised compression e_i = max(rho_i / rho0 - 1, 0) of the *accepted* state of every
step (the solver's own density stage at the start of the next step, on fresh neighbour lists: not the
loop's exit variable), its per-step mean and max, each averaged over the run (dt-weighted) and at its
peak; PCISPH iterations per step, steps where eta (not min_iterations or the cap) ended the loop,
cap hits (max_iterations = 100); a machine-independent cost, the pair evaluations of the pressure
solve, sum over steps of P (2 it + 1 [+1 warm start]) + P_fb (it + 1) (P: directed fluid-fluid plus
fluid-boundary neighbour pairs of the step, P_fb the fluid-boundary ones, swept again by the wall
density), and the wall time per simulated second over N repeats (full 3, quick 2; runs interleaved
round-robin so that load on the shared cores spreads over all points; JIT warm-up before any timer):
median, min and max, with the process CPU time beside it.
Hydrostatics in a closed tank at 2-3 spacings: the slope dp/dz fitted over the particles away from
floor and free surface against -rho0 g, and the fitted floor pressure against the fluid's weight per
floor area (exact, needs no free-surface estimate); time-averaged over the last third of the run, with
the wall time per simulated second beside each spacing.
Criterion: (1) on every step that did not hit the iteration cap the realised mean compression is
<= 1.5 eta, and its run average <= eta; (2) along each curve, sorted by the machine-independent cost,
the run-averaged realised mean and max compression never rise; (3) at the finest tank spacing the
fitted dp/dz and floor pressure within 2 %. The wall-time order is reported (attrs wall_inversions),
not asserted: it depends on the machine and its load; an inversion whose min-max ranges overlap is
timing noise. (On the shared 2-core machine one run per point inverted it even here: eta = 0.003 ran
20 % faster than eta = 0.01 at 14 % more pair evaluations; the old report's "tighter eta costs less"
was such a single-run order, between runs that min_iterations = 3 had made nearly the same.)
"""
import time
from pathlib import Path

import numpy as np
import xarray as xr

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASE = "pcisph_density_error"
# files besides volcano_sph/ this report depends on (provenance)
SOURCES = ["cases/dam_break.toml", "tests/scenes.py", "validation/figures.py"]
ROOT = Path(__file__).resolve().parents[1]

ETA_LOOSE = 0.01          # the min-iterations curve runs here: on both dams eta = 0.01 never binds (frac_eta_bound 0)
MIN_IT_ETA = 1            # the eta curve runs here (eta binds from ~3e-3 down)
ETAS = [0.01, 0.003, 0.001, 3e-4, 1e-4]
MIN_ITS = [1, 2, 3]
MAX_ITERATIONS = 100      # the cap (steps that hit it are counted, and exempt from the eta bound)


def _tank(r0, end_time):
    from tests.scenes import TANK
    return sc.loads(TANK, {"solver.particle_spacing": r0, "solver.end_time": end_time})


def _dam(quick, eta, min_it, t_end):
    ov = {"solver.max_density_error": eta, "solver.min_iterations": min_it, "solver.error_norm": "mean",
          "solver.max_iterations": MAX_ITERATIONS, "solver.end_time": t_end}
    if quick:  # 96 particles
        from tests.scenes import tiny_dam
        return tiny_dam(**ov)
    ov["solver.particle_spacing"] = 0.05  # the shipped dam break coarsened to 800 fluid particles
    return sc.load(ROOT / "cases" / "dam_break.toml", ov)


def _total(s, a):
    """Last entry of a CSR start array (the number of pairs), host or device."""
    return int(s.backend.to_host(a[-1:])[0])


def _one_run(scene, backend):
    """Run a scene to its end time; returns per-step arrays and the timed cost."""
    s = Solver(scene, backend)
    sv = s.scene.solver
    t_end = sv.end_time
    ws = 1 if sv.warm_start else 0
    pairs, pairs_fb = [], []
    c0, t0 = time.process_time(), time.perf_counter()
    while s.t < t_end - 1e-12:
        s.step()
        pairs.append(_total(s, s.nb[0]))  # the lists this step used (built at its start)
        pairs_fb.append(_total(s, s.nb[2]) if s.n_boundary else 0)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t_sim = s.t
    s.step()  # outside the timer: its density stage measures the state that the last timed step accepted
    d = {k: np.asarray(v, float) for k, v in s.diag.items()}
    n = len(pairs)
    it = d["iterations"][:n]
    P, Pfb = np.asarray(pairs, float), np.asarray(pairs_fb, float)
    evals = P * (2 * it + 1 + ws) + (Pfb * (it + 1) if s.use_wall else 0.0)
    return dict(t_sim=t_sim, wall=wall, cpu=cpu, n_fluid=s.n_fluid, dt=d["dt"][:n], it=it, cap=d["cap_hit"][:n],
                pred_mean=d["pred_err_mean"][:n], pred_max=d["pred_err_max"][:n],
                real_mean=d["rho_err_mean"][1:n + 1], real_max=d["rho_err_max"][1:n + 1],  # state after step k
                pairs=P, evals=evals, min_it=sv.min_iterations, eta=sv.max_density_error)


def _row(r):
    ok = r["cap"] == 0
    w = r["dt"]
    it = r["it"]
    return dict(
        steps=len(it), iterations=float(it.mean()), iterations_max=int(it.max()), cap_hits=int((~ok).sum()),
        frac_eta_bound=float(np.mean(ok & (it > r["min_it"]))),
        err_pred_mean=float(r["pred_mean"].max()), err_pred_max=float(r["pred_max"].max()),
        err_real_mean=float(r["real_mean"].max()), err_real_max=float(r["real_max"].max()),
        err_real_mean_avg=float(np.sum(w * r["real_mean"]) / np.sum(w)),
        err_real_max_avg=float(np.sum(w * r["real_max"]) / np.sum(w)),
        err_real_mean_avg_nocap=float(np.sum((w * r["real_mean"])[ok]) / max(np.sum(w[ok]), 1e-300)),
        err_real_mean_nocap=float(r["real_mean"][ok].max()) if ok.any() else 0.0,
        pairs=float(r["pairs"].mean()), pair_evals=float(r["evals"].sum()),
        pair_evals_per_sim_s=float(r["evals"].sum() / r["t_sim"]), n_fluid=r["n_fluid"])


def _curves(eta, min_it):
    """Index arrays of the two curves, each sorted by its knob from loose to tight."""
    e_idx = [i for i in np.argsort(-eta) if min_it[i] == MIN_IT_ETA]
    m_idx = [i for i in np.argsort(min_it) if eta[i] == ETA_LOOSE]
    return {"eta": e_idx, "min_iterations": m_idx}


def _monotone(cost, err):
    """err never rises as cost rises (ties in cost must tie in err)."""
    o = np.lexsort((-err, cost))
    e = err[o]
    return bool(np.all(np.diff(e) <= 1e-12 * np.abs(e[:-1]) + 1e-15))


CFG = [(e, MIN_IT_ETA) for e in ETAS] + [(ETA_LOOSE, m) for m in MIN_ITS if m != MIN_IT_ETA]  # (eta, min_it)
_WARM = set()  # (quick, backend) this process has compiled (once: serial run or Dask worker)


def _t_end(quick):
    return 0.3 if quick else 0.6


def _repeats(quick):
    return 2 if quick else 3


def _tank_spacings(quick):
    return [0.025, 0.0125] if quick else [0.025, 0.01667, 0.0125]


def _dam_levels(quick, repeats):
    # round-robin (repeat outermost): load on the shared cores spreads over all points
    return [{"name": f"dam eta={e:g} min_it={m} repeat {k}", "part": "dam", "run": i, "repeat": k}
            for k in range(repeats) for i, (e, m) in enumerate(CFG)]


def levels(quick=False):
    """The case's independent runs: each dam-break configuration x timing repeat, then the tank at each
    spacing; the tasks of ``validate --scheduler`` (validation/runner.py); ``run`` runs them in this
    order and assembles them."""
    return _dam_levels(quick, _repeats(quick)) + [{"name": f"tank r0={r0:g} m", "part": "tank", "r0": r0}
                                                  for r0 in _tank_spacings(quick)]


def run_level(level, quick=False, backend="cpu"):
    """One dam-break run (per-step arrays and timed cost: _one_run) or one tank run (_tank_run)."""
    if level["part"] == "tank":
        return _tank_run(level["r0"], quick, backend)
    if (quick, backend) not in _WARM:  # JIT warm-up, outside every timer
        w0 = Solver(_dam(quick, ETAS[-1], 1, _t_end(quick)), backend)
        for _ in range(3):
            w0.step()
        _WARM.add((quick, backend))
    e, m = CFG[level["run"]]
    return _one_run(_dam(quick, e, m, _t_end(quick)), backend)


def sweep(quick=False, backend="cpu", repeats=None) -> xr.Dataset:
    """The dam-break accuracy-cost sweep alone (both curves), run serially."""
    repeats = repeats or _repeats(quick)
    lv = _dam_levels(quick, repeats)
    return _sweep_dataset(lv, [run_level(x, quick, backend) for x in lv], quick, repeats)


def _sweep_dataset(lv, results, quick, repeats) -> xr.Dataset:
    """The sweep's dataset from its dam levels and their results."""
    t_end = _t_end(quick)
    cfg = CFG
    res = [[None] * repeats for _ in cfg]
    for x, r in zip(lv, results):
        res[x["run"]][x["repeat"]] = r
    rows = [_row(r[0]) for r in res]
    wall = np.array([[x["wall"] / x["t_sim"] for x in r] for r in res])
    cpu = np.array([[x["cpu"] / x["t_sim"] for x in r] for r in res])
    same = all(np.array_equal(x["it"], r[0]["it"]) and x["evals"].sum() == r[0]["evals"].sum() for r in res for x in r)
    eta = np.array([c[0] for c in cfg])
    min_it = np.array([c[1] for c in cfg])
    spec = [
        ("steps", "1", "time steps to the end time"),
        ("iterations", "1", "mean PCISPH iterations (pressure corrections) per step"),
        ("iterations_max", "1", "most PCISPH iterations in one step"),
        ("cap_hits", "1", "steps that hit the iteration cap max_iterations"),
        ("frac_eta_bound", "1", "fraction of steps that eta ended (iterations > min_iterations, cap not hit)"),
        ("err_pred_mean", "1", "peak per-step mean compression of the accepted prediction (the loop's exit variable)"),
        ("err_pred_max", "1", "peak per-step max compression of the accepted prediction"),
        ("err_real_mean", "1", "peak per-step mean compression of the accepted state (realised)"),
        ("err_real_max", "1", "peak per-step max compression of the accepted state (realised)"),
        ("err_real_mean_avg", "1", "run-averaged (dt-weighted) per-step mean compression of the accepted state"),
        ("err_real_max_avg", "1", "run-averaged (dt-weighted) per-step max compression of the accepted state"),
        ("err_real_mean_avg_nocap", "1", "run-averaged realised mean compression over steps without a cap hit"),
        ("err_real_mean_nocap", "1", "peak realised mean compression over steps without a cap hit"),
        ("pairs", "1", "mean directed fluid-fluid + fluid-boundary neighbour pairs per step"),
        ("pair_evals", "1", "pair evaluations of the pressure solve over the run (machine-independent cost)"),
        ("pair_evals_per_sim_s", "1/s", "pair evaluations of the pressure solve per simulated second"),
        ("n_fluid", "1", "fluid particles")]
    ds = xr.Dataset({k: ("run", [r[k] for r in rows], {"units": u, "long_name": ln}) for k, u, ln in spec},
                    coords={"run": ("run", np.arange(len(cfg)), {"units": "1", "long_name": "run index"}),
                            "eta": ("run", eta, {"units": "1", "long_name": "max_density_error (eta)"}),
                            "min_iterations": ("run", min_it, {"units": "1", "long_name": "solver.min_iterations"}),
                            "repeat": ("repeat", np.arange(repeats), {"units": "1", "long_name": "timing repeat"})})
    ds["wall_per_sim_s_all"] = (("run", "repeat"), wall, {"units": "s/s", "long_name": "wall time per simulated "
                                                                                          "second, each repeat"})
    ds["wall_per_sim_s"] = ("run", np.median(wall, 1), {"units": "s/s", "long_name": "median wall time per "
                                                                                      "simulated second"})
    ds["wall_per_sim_s_min"] = ("run", wall.min(1), {"units": "s/s", "long_name": "fastest repeat, wall time per "
                                                                                  "simulated second"})
    ds["wall_per_sim_s_max"] = ("run", wall.max(1), {"units": "s/s", "long_name": "slowest repeat, wall time per "
                                                                                  "simulated second"})
    ds["cpu_per_sim_s"] = ("run", np.median(cpu, 1), {"units": "s/s", "long_name": "median process CPU time per "
                                                                                   "simulated second"})
    curves = _curves(eta, min_it)
    for name, idx in curves.items():
        flag = np.zeros(len(cfg), np.int8)
        flag[idx] = 1
        ds[f"on_{name}_curve"] = ("run", flag, {"units": "1", "long_name": f"1: point of the {name} curve"})
    # criterion (1): realised compression bound on steps without a cap hit
    bound = (ds.err_real_mean_nocap <= 1.5 * ds.eta) & (ds.err_real_mean_avg_nocap <= ds.eta)
    ds["bound_ok"] = ("run", bound.values.astype(np.int8), {"units": "1", "long_name": "1: realised mean "
                      "compression <= 1.5 eta on every step without a cap hit and <= eta on run average"})
    # criterion (2): accuracy never worse at higher machine-independent cost; the wall-time order, reported
    cost = ds.pair_evals.values
    mono, notes, inv = {}, [], []
    for name, idx in curves.items():
        for var in ("err_real_mean_avg", "err_real_max_avg"):
            mono[(name, var)] = _monotone(cost[idx], ds[var].values[idx])
            if not mono[(name, var)]:
                notes.append(f"{name} curve: {var} rises with cost")
        if np.any(np.diff(cost[idx]) < 0):
            notes.append(f"{name} curve: cost not monotone in the knob")
        o = [idx[j] for j in np.argsort(cost[idx], kind="stable")]
        for a, b in zip(o[:-1], o[1:]):
            if cost[b] > cost[a] and ds.wall_per_sim_s.values[b] < ds.wall_per_sim_s.values[a]:
                overlap = ds.wall_per_sim_s_max.values[b] >= ds.wall_per_sim_s_min.values[a]
                inv.append(f"{name} curve: eta={eta[a]:g}/min_it={min_it[a]} -> eta={eta[b]:g}/min_it={min_it[b]}: "
                           f"cost +{100 * (cost[b] / cost[a] - 1):.0f} %, median wall "
                           f"{100 * (ds.wall_per_sim_s.values[b] / ds.wall_per_sim_s.values[a] - 1):+.0f} %"
                           + (" (one repeat: no spread to judge it by)" if repeats == 1 else
                              " (min-max ranges overlap: timing noise)" if overlap else " (min-max ranges disjoint)"))
    ds.attrs.update({
        "sweep_scene": "tests/scenes.py tiny_dam" if quick else "cases/dam_break.toml, particle_spacing 0.05 m",
        "end_time_s": t_end, "repeats": repeats, "max_iterations": MAX_ITERATIONS, "error_norm": "mean",
        "eta_curve": f"eta in {ETAS} at min_iterations = {MIN_IT_ETA}",
        "min_iterations_curve": f"min_iterations in {MIN_ITS} at eta = {ETA_LOOSE}",
        "cost_definition": "pair evaluations of the pressure solve: sum over steps of P (2 it + 1 + warm_start) + "
                           "P_fb (it + 1) with the wall constraint; P = directed fluid-fluid + fluid-boundary pairs "
                           "of the step (solver.nb CSR totals), P_fb the fluid-boundary ones",
        "error_bound_ok": int(bool(bound.all())), "monotone_ok": int(all(mono.values())),
        "monotone_notes": "; ".join(notes) or "every curve monotone",
        "wall_monotone": int(not inv), "wall_inversions": "; ".join(inv) or "none",
        "repeats_identical": int(same)})
    return ds


def _tank_run(r0, quick, backend):
    """Closed tank at rest at spacing r0: dp/dz and floor pressure vs rho0 g and weight/area."""
    tank_end = 0.6 if quick else 1.5
    s = Solver(_tank(r0, tank_end), backend)
    s.step()
    t0 = time.perf_counter()
    samples = []
    while s.t < tank_end:
        s.step()
        if s.t > 2 * tank_end / 3:
            h = s.fluid_host(["x", "p", "m"])
            z = h["x"][:, 2]
            inner = (z > 1.5 * r0) & (z < z.max() - 1.5 * r0)  # away from floor and free surface
            slope, p_floor = np.polyfit(z[inner], h["p"][inner], 1)
            g = 9.81
            samples.append((slope, p_floor, g * h["m"].sum() / (0.2 * 0.2)))
    wall = time.perf_counter() - t0
    slope, p_floor, p_ref = np.mean(samples, axis=0)
    return dict(r0=r0, n=s.n_fluid, slope_err=abs(slope / (-s.rho0 * 9.81) - 1.0),
                floor_err=abs(p_floor / p_ref - 1.0), p_floor=p_floor, p_ref=p_ref,
                wall_per_sim_s=wall / (s.t - s.diag["t"][0]))


def run(quick=False, backend="cpu") -> xr.Dataset:
    return assemble([run_level(lv, quick, backend) for lv in levels(quick)], quick, backend)


def assemble(results, quick=False, backend="cpu") -> xr.Dataset:
    """The report from the results of ``levels(quick)``, in that order."""
    lv = levels(quick)
    dam = [(x, r) for x, r in zip(lv, results) if x["part"] == "dam"]
    ds = _sweep_dataset([x for x, _ in dam], [r for _, r in dam], quick, _repeats(quick))
    spacings = _tank_spacings(quick)
    hyd = [r for x, r in zip(lv, results) if x["part"] == "tank"]
    fin = hyd[-1]
    hydro_err = max(fin["slope_err"], fin["floor_err"])
    for k, u, ln in [("n", "1", "fluid particles"), ("slope_err", "1", "relative error of fitted dp/dz vs -rho0 g"),
                     ("floor_err", "1", "relative error of the fitted floor pressure vs weight/area"),
                     ("wall_per_sim_s", "s/s", "wall time per simulated second")]:
        ds[f"tank_{k}"] = ("r0", [r[k] for r in hyd], {"units": u, "long_name": "tank: " + ln})
    ds.coords["r0"] = ("r0", spacings, {"units": "m", "long_name": "particle spacing of the tank"})
    passed = int(ds.attrs["error_bound_ok"] and ds.attrs["monotone_ok"] and hydro_err <= 0.02)
    ds.attrs.update({
        "case": CASE,
        "reference": "realised compression of the accepted state vs eta; accuracy vs machine-independent cost; "
                     "hydrostatics: dp/dz = -rho0 g and floor pressure = fluid weight / tank floor area",
        "criterion": "on steps without a cap hit the realised mean compression <= 1.5 eta and its run average <= "
                     "eta; along the eta and min_iterations curves, sorted by pair evaluations, the run-averaged "
                     "realised mean and max compression never rise; at the finest tank spacing the fitted dp/dz "
                     "and the floor pressure within 2 % of the reference",
        "hydrostatic_p_sim_Pa": float(fin["p_floor"]), "hydrostatic_p_ref_Pa": float(fin["p_ref"]),
        "hydrostatic_rel_error": float(hydro_err), "passed": passed, "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    fig, ax = plt.subplots(2, 2, figsize=(12.5, 9.5))
    (a0, a1), (a2, a3) = ax
    curves = [("eta", f"eta curve (min_iterations = {MIN_IT_ETA})", "C0", "o"),
              ("min_iterations", f"min_iterations curve (eta = {ETA_LOOSE:g})", "C1", "s")]
    cost = 1e-6 * ds.pair_evals_per_sim_s.values
    wall, wmin, wmax = ds.wall_per_sim_s.values, ds.wall_per_sim_s_min.values, ds.wall_per_sim_s_max.values
    both = ds.on_eta_curve.values.astype(bool) & ds.on_min_iterations_curve.values.astype(bool)
    for name, lab, col, mk in curves:
        idx = np.flatnonzero(ds[f"on_{name}_curve"].values)
        idx = idx[np.argsort(cost[idx])]
        for var, ls, fill, tag in (("err_real_mean_avg", "-", col, "mean"), ("err_real_max_avg", "--", "none", "max")):
            y = ds[var].values[idx]
            a0.loglog(cost[idx], y, ls, color=col, marker=mk, mfc=fill, label=f"{tag} compression, {lab}")
            a1.errorbar(wall[idx], y, xerr=[wall[idx] - wmin[idx], wmax[idx] - wall[idx]], fmt=ls, color=col,
                        marker=mk, mfc=fill, capsize=3)
        for i in idx:  # knob labels beside the mean-compression points
            e_, m_ = ds.eta.values[i], int(ds.min_iterations.values[i])
            if both[i] and name != "eta":
                continue
            txt = (f"eta={e_:g}, min_it={m_}" if both[i] else f"eta={e_:g}" if name == "eta" else f"min_it={m_}")
            off, ha = ((6, 4), "left") if name == "eta" else ((-8, -13), "right")
            for a, xv in ((a0, cost[i]), (a1, wall[i])):
                a.annotate(txt, (xv, ds.err_real_mean_avg.values[i]), textcoords="offset points", xytext=off,
                           fontsize=7, color=col, ha=ha)
    a1.set_xscale("log"); a1.set_yscale("log")
    a0.set_xlabel("pair evaluations of the pressure solve per simulated second [$10^6$ s$^{-1}$]")
    a1.set_xlabel(f"wall time per simulated second [s/s], median and min-max of {ds.sizes['repeat']} "
                  + ("repeats" if ds.sizes["repeat"] > 1 else "run"))
    for a in (a0, a1):
        a.set_ylabel("realised compression, run average [-]")
    a0.legend(fontsize=7, loc="lower left")
    a1.text(0.02, 0.03, "markers and lines as on the left" + (
        "" if int(ds.attrs.get("wall_monotone", 1)) else
        f"; wall order inverts the cost order {ds.attrs['wall_inversions'].count(';') + 1}x (attrs wall_inversions)"),
        transform=a1.transAxes, fontsize=7)
    a0.set_title("Accuracy vs machine-independent cost")
    a1.set_title("Accuracy vs measured wall time")
    # realised vs eta on the eta curve
    idx = np.flatnonzero(ds.on_eta_curve.values)
    idx = idx[np.argsort(ds.eta.values[idx])]
    e = ds.eta.values[idx]
    a2.loglog(e, ds.err_real_mean_avg.values[idx], "o-", color="C0", label="mean compression, run average")
    a2.loglog(e, ds.err_real_mean.values[idx], "^--", color="C0", mfc="none", label="mean compression, peak step")
    a2.loglog(e, ds.err_real_max_avg.values[idx], "s-", color="C3", label="max compression, run average")
    a2.loglog(e, e, "k:", label="eta")
    a2.loglog(e, 1.5 * e, color="0.6", ls=":", label="1.5 eta (per-step bound)")
    for i in idx:
        a2.annotate(f"{ds.iterations.values[i]:.1f} it/step" + (f", {int(ds.cap_hits.values[i])} cap hits"
                    if ds.cap_hits.values[i] else ""), (ds.eta.values[i], ds.err_real_mean_avg.values[i]),
                    textcoords="offset points", xytext=(5, -12), fontsize=7)
    a2.set_xlabel(f"eta = max_density_error [-] (min_iterations = {MIN_IT_ETA})")
    a2.set_ylabel("realised compression [-]")
    a2.set_title("Realised compression of the accepted state vs eta")
    a2.legend(fontsize=7, loc="upper left")
    # tank: hydrostatic error vs wall time per simulated second
    tw = ds.tank_wall_per_sim_s.values
    a3.loglog(tw, 100 * ds.tank_slope_err.values, "o-", label="|dp/dz| vs rho0 g")
    a3.loglog(tw, 100 * ds.tank_floor_err.values, "s-", label="floor pressure vs weight/area")
    for r0, w, er in zip(ds.r0.values, tw, 100 * ds.tank_floor_err.values):
        a3.annotate(f"r0 = {1e3 * r0:g} mm", (w, er), textcoords="offset points", xytext=(5, 5), fontsize=7)
    a3.axhline(2.0, color="k", ls=":", label="2 % criterion")
    a3.set_xlabel("tank: wall time per simulated second [s/s] (1 run)")
    a3.set_ylabel("hydrostatic relative error [%]")
    a3.set_title("Hydrostatic tank: error vs resolution and its cost")
    a3.legend(fontsize=7)
    mono = bool(int(ds.attrs["monotone_ok"]))
    a0.text(0.98, 0.97, "realised compression " + ("falls" if mono else "does NOT fall")
            + "\nmonotonically with cost on both curves", transform=a0.transAxes, ha="right", va="top", fontsize=8)
    for a in ax.flat:
        a.margins(x=0.18, y=0.12)
        log_ticks(a)
        a.grid(True, which="major", alpha=0.3)
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    fin = ds.isel(r0=-1)
    hyd = (f"floor pressure within {100 * float(fin.tank_floor_err):.2f} %, slope within "
           f"{100 * float(fin.tank_slope_err):.2f} % at r0 = {1e3 * float(fin.r0):g} mm")
    if "err_real_mean_avg_nocap" not in ds:  # a report from before the accuracy-cost sweep
        return f"realised mean compression <= {float((ds.err_real_mean / ds.eta).max()):.2f} eta; {hyd}"
    avg = float((ds.err_real_mean_avg_nocap / ds.eta).max())
    peak = float((ds.err_real_mean_nocap / ds.eta).max())
    eta = ds.eta.values
    return (f"realised mean compression (eta {eta.min():g}-{eta.max():g}): run average <= {avg:.2f} eta, every step "
            f"<= {peak:.2f} eta ({int(ds.cap_hits.sum())} cap hits); accuracy "
            + ("never falls" if int(ds.attrs.get("monotone_ok", 0)) else "FALLS somewhere")
            + f" as the pair evaluations rise along the eta and min_iterations curves; {hyd}")
