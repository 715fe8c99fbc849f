"""The validation suite in CI: every case in validation/runner.py CASES runs in quick mode and passes;
the PCISPH compression recomputed from positions (independent of the solver's own exit rule); the
runner records provenance; the case list and the command line behave."""
import functools
import importlib
import json

import numpy as np
import pytest

from validation.runner import CASES


@functools.lru_cache(maxsize=None)
def quick(name):
    """The quick-mode dataset of a case, run once per test session."""
    return importlib.import_module(f"validation.{name}").run(quick=True)


@pytest.mark.parametrize("name", CASES)
def test_every_case_passes_in_quick_mode(name):
    ds = quick(name)
    assert int(ds.attrs["passed"]) == 1, (name, ds.attrs.get("criterion"))
    assert int(ds.attrs["quick"]) == 1 and ds.attrs["criterion"]
    mod = importlib.import_module(f"validation.{name}")
    assert isinstance(mod.summary(ds), str) and mod.summary(ds)  # the README cell is made from it


# ----------------------------------------------------------------------------- pcisph_density_error
def _density_from_positions(x, m, xb, psi, h, W):
    """rho_i = sum_j m_j W_ij + sum_b psi_b W_ib by brute force over a k-d tree (eq 7), in numpy."""
    from scipy.spatial import cKDTree
    Wv = np.vectorize(lambda r: W(float(r), h))
    rho = np.zeros(len(x))
    for pts, wts in ((x, m), (xb, psi)):
        tree = cKDTree(pts)
        for i, nb in enumerate(tree.query_ball_point(x, h)):
            nb = np.asarray(nb, int)
            if len(nb):
                rho[i] += np.sum(wts[nb] * Wv(np.linalg.norm(x[i] - pts[nb], axis=1)))
    return rho


def test_realised_compression_recomputed_from_positions():
    """The committed state's compression, recomputed from the particle positions after each step with a
    k-d tree and the kernel formula (not the solver's neighbour lists or its PCISPH stopping rule), stays
    within 1.5 eta on the case's quick dam break, and agrees with what the solver reports."""
    from tests.scenes import tiny_dam
    from volcano_sph.kernels import KERNELS
    from volcano_sph.solver import Solver
    eta = 0.01
    s = Solver(tiny_dam(**{"solver.max_density_error": eta, "solver.end_time": 0.3}))
    W = KERNELS[s.scene.solver.kernel][0]
    xb, psi = s.bnd_host["x"], s.bnd_host["psi"]
    mine = []
    while s.t < 0.3 - 1e-12:
        s.step()
        if s.step_count % 5 == 0:
            h = s.fluid_host(["x", "m"])
            rho = _density_from_positions(h["x"], h["m"], xb, psi, s.h, W)
            mine.append((s.step_count, float(np.mean(np.maximum(rho / s.rho0 - 1.0, 0.0)))))
    s.step()  # the solver measures the committed state of step n at the start of step n + 1
    reported = np.asarray(s.diag["rho_err_mean"])
    for n, e in mine:
        assert e <= 1.5 * eta, (n, e)
        assert abs(e - reported[n]) <= 1e-9 + 1e-6 * e, (n, e, reported[n])
    assert len(mine) >= 10 and max(e for _, e in mine) > 0.1 * eta  # the dam really compresses


def test_pcisph_quick_hydrostatics_and_cost():
    ds = quick("pcisph_density_error")
    assert ds.attrs["hydrostatic_rel_error"] <= 0.02
    assert (ds.wall_per_sim_s > 0).all() and "units" in ds.wall_per_sim_s.attrs
    e = ds.tank_floor_err.values
    assert e[-1] < e[0]  # falls with resolution (the wall time is reported beside it, never asserted)


# ----------------------------------------------------------------------------- other cases' own metrics
def test_sph_heat_converges_to_fipy_and_heat_kernel():
    heat = quick("heat_vs_fipy")
    # criterion of validation/heat_vs_fipy.py: error falls with each refinement, order >= 1, and the
    # error at r0 = 5 mm within ~10-30 % of what the code achieves (lap_factor = 1 fails all three)
    from validation.heat_vs_fipy import BOUND_5MM
    for p in ["slab", "two_media", "pulse"]:
        d = heat.sel(problem=p)
        assert (d.rms_error.diff("r0") < 0).all(), p
        assert float(d.observed_order) >= 1.0, p
        assert float(d.rms_error.sel(r0=0.005, method="nearest")) <= BOUND_5MM[p], p
    assert heat.attrs["passed"] == 1


def test_eq5_as_printed_fails_across_a_conductivity_jump():
    heat = quick("heat_vs_fipy")
    # the paper's k_j T_j - k_i T_i differences drive flux at uniform T: tens of percent off FiPy
    assert float(heat.sel(problem="two_media_eq5").rms_error.min()) > 10 * float(
        heat.sel(problem="two_media").rms_error.max())


def test_seeton_presets_fit_their_data():
    ds = quick("seeton_curves")
    assert (ds.max_rel_error <= 0.05).all() and (ds.monotonic == 1).all()
    assert ds.sizes["preset"] >= 3


def test_surface_accuracy_quick():
    assert (quick("surface_accuracy").watertight == 1).all()


def test_xsph_brings_the_tank_to_rest_without_spoiling_hydrostatics():
    d = quick("xsph_tank_rest")
    v = d.v_max_last_second
    assert float(v.sel(eps=0.05)) < 0.03 and float(v.sel(eps=0.05)) < 0.5 * float(v.sel(eps=0.0))
    assert (d.floor_pressure_error < 0.05).all() and (d.compression_max < 0.05).all()
    assert (d.wall_time > 0).all() and d.wall_time.attrs["units"] == "s"


def test_eruption_table2_adds_up():
    ds = quick("eruption_table2")
    assert np.array_equal(ds.n_lava_fluid + ds.n_lava_solid, ds.n_lava)
    assert int(ds.leaks.max()) == 0 and int(ds.n_lava[-1]) > 0
    assert not str(ds.attrs["source"]).startswith("/")  # no scratch path recorded


# ----------------------------------------------------------------------------- runner, provenance, CLI
def test_runner_records_provenance(tmp_path):
    from validation.runner import main
    from volcano_sph import provenance as pv
    assert main(["seeton_curves"], quick=True, out=tmp_path) == 0
    import xarray as xr
    with xr.open_dataset(tmp_path / "seeton_curves.nc") as d:
        a = dict(d.attrs)
    for k in ("git_rev", "versions", "source_hash", "sources", "source_file_hashes", "quick", "wall_time_s"):
        assert k in a, k
    assert a["quick"] == 1 and a["wall_time_s"] > 0 and "numpy" in json.loads(a["versions"])
    src = json.loads(a["sources"])
    assert "validation/seeton_curves.py" in src and "volcano_sph/solver.py" in src
    assert not any("__pycache__" in s for s in src)
    assert a["source_hash"] == pv.source_hash(pv.case_sources("seeton_curves"))
    assert pv.stale(tmp_path) == []  # fresh against this tree
    assert (tmp_path / "summary.md").exists() and (tmp_path / "seeton_curves.png").exists()


def test_case_sources_include_scene_files():
    from volcano_sph import provenance as pv
    assert "cases/casa.toml" in pv.case_sources("casa_friction")
    assert {"cases/dam_break.toml", "tests/scenes.py"} <= set(pv.case_sources("pcisph_density_error"))
    assert "cases/eruption.toml" in pv.case_sources("eruption_table2")
    assert not any(p.startswith("cases/") for p in pv.case_sources("seeton_curves"))  # reads no scene file
    assert "validation/figures.py" in pv.case_sources("seeton_curves")  # the shared plotting conventions


def test_source_hash_sees_one_changed_byte(tmp_path):
    from volcano_sph import provenance as pv
    (tmp_path / "volcano_sph" / "physics").mkdir(parents=True)
    (tmp_path / "volcano_sph" / "__pycache__").mkdir()
    (tmp_path / "validation").mkdir()
    (tmp_path / "cases").mkdir()
    (tmp_path / "volcano_sph" / "physics" / "a.py").write_text("x = 1\n")
    (tmp_path / "volcano_sph" / "__pycache__" / "a.py").write_text("ignored\n")
    (tmp_path / "cases" / "s.toml").write_text('[[boundary]]\ntype = "terrain"\nfile = "h.npy"\n')
    (tmp_path / "cases" / "h.npy").write_bytes(b"\x00\x01")
    (tmp_path / "validation" / "c.py").write_text('SOURCES = ["cases/s.toml"]\n')
    paths = pv.case_sources("c", tmp_path)
    assert paths == ["cases/h.npy", "cases/s.toml", "validation/c.py", "volcano_sph/physics/a.py"]
    h0 = pv.source_hash(paths, tmp_path)
    (tmp_path / "volcano_sph" / "__pycache__" / "a.py").write_text("changed\n")
    assert pv.source_hash(pv.case_sources("c", tmp_path), tmp_path) == h0
    for f, data in (("volcano_sph/physics/a.py", b"x = 2\n"), ("cases/h.npy", b"\x00\x02")):
        old = (tmp_path / f).read_bytes()
        (tmp_path / f).write_bytes(data)
        assert pv.source_hash(pv.case_sources("c", tmp_path), tmp_path) != h0, f
        (tmp_path / f).write_bytes(old)
    assert pv.source_hash(pv.case_sources("c", tmp_path), tmp_path) == h0


def test_empty_case_list_is_an_error(capsys):
    from validation.__main__ import cli
    from volcano_sph.cli import main
    assert cli([]) == 2 and cli(["--backend", "cpu", "--quick"]) == 2
    assert "no case given" in capsys.readouterr().err
    assert cli(["no_such_case"]) == 2
    assert main(["validate"]) == 2 and main(["validate", "--backend", "cpu"]) == 2
    assert "no case given" in capsys.readouterr().err


def test_the_multi_run_cases_declare_their_levels():
    """The cases with several resolutions / configurations declare them as levels (one Dask task each in
    ``validate --scheduler``): unique names, picklable, and the three functions of the protocol."""
    import pickle

    from validation.runner import case_levels
    multi = {"heat_vs_fipy", "pcisph_density_error", "surface_accuracy", "poiseuille_morris1997", "damping_settle",
             "huppert_bm1", "huppert_bm_a", "garel_bm3", "lister_bm_c", "nusselt_film"}
    # quick: huppert_bm1 one resolution and its dt / 2, the other benchmarks one resolution (full: 3)
    fewest = {"huppert_bm1": 2, "huppert_bm_a": 1, "garel_bm3": 1, "lister_bm_c": 1, "nusselt_film": 4}
    for name in CASES:
        mod = importlib.import_module(f"validation.{name}")
        for quick in (True, False):
            lv = case_levels(name, quick)
            if name not in multi:
                assert lv is None, name
                continue
            assert len(lv) >= fewest.get(name, 4) and hasattr(mod, "run_level") and hasattr(mod, "assemble"), name
            names = [x["name"] for x in lv]
            assert len(set(names)) == len(names), (name, names)
            assert pickle.loads(pickle.dumps(lv)) == lv


def _tagged(name, i, lv):
    """A synthetic result of level i of a case, with the value i + 1 in one field (no computation)."""
    t = float(i + 1)
    if name == "damping_settle":
        return (t, 0.01, 0.1, 10)
    if name == "heat_vs_fipy":
        return dict(rms=t, max=t, wall=0.1, steps=10, particles=100)
    if name == "surface_accuracy":
        return dict(vol=t, area=t, T=t, tight=1, wall=0.1, wall_noT=0.1)
    if name == "poiseuille_morris1997":
        return dict(rms=[t, t], wall=0.1)


@pytest.mark.parametrize("name", ["damping_settle", "heat_vs_fipy", "surface_accuracy", "poiseuille_morris1997"])
def test_assemble_puts_each_level_at_its_coordinates(name):
    """``assemble`` fed tagged results (level i carries i + 1): every level's value lands at the
    coordinates its level names (a swapped or transposed axis fails here, though both the serial and the
    Dask path would share the mistake)."""
    mod = importlib.import_module(f"validation.{name}")
    lv = mod.levels(quick=False)
    ds = mod.assemble([_tagged(name, i, x) for i, x in enumerate(lv)], quick=False)
    for i, x in enumerate(lv):
        if name == "damping_settle":
            v = ds.momentum_error.sel(rate=x["rate"], dt_max=x["dt"])
        elif name == "heat_vs_fipy":
            v = ds.rms_error.sel(problem=x["problem"], r0=x["r0"])
        elif name == "surface_accuracy":
            v = ds.volume_error.sel(shape=x["shape"], dx=x["dx"])
        elif x["sweep"] == "r0":
            v = ds.rms_error_r0.sel(form=x["form"], r0=x["r0"], time=0.5)
        else:
            v = ds.rms_error_dt.sel(form=x["form"], dt_factor=x["factor"], time=0.5)
        assert float(v) == i + 1, (name, x, float(v))


def test_pcisph_assemble_puts_each_run_and_repeat_in_place():
    """pcisph_density_error's ``assemble`` with tagged synthetic runs: level i's wall time i + 1 lands at
    its (run, repeat), each tank spacing's error at its r0."""
    from validation import pcisph_density_error as case
    lv = case.levels(quick=True)
    res = []
    for i, x in enumerate(lv):
        if x["part"] == "tank":
            res.append(dict(r0=x["r0"], n=100, slope_err=float(i + 1), floor_err=0.0, p_floor=1.0, p_ref=1.0,
                            wall_per_sim_s=1.0))
            continue
        one = np.ones(4)
        res.append(dict(t_sim=1.0, wall=float(i + 1), cpu=1.0, n_fluid=10, dt=one, it=one, cap=0 * one,
                        pred_mean=one, pred_max=one, real_mean=one, real_max=one, pairs=one, evals=one,
                        min_it=1, eta=0.01))
    ds = case.assemble(res, quick=True)
    for i, x in enumerate(lv):
        if x["part"] == "tank":
            assert float(ds.tank_slope_err.sel(r0=x["r0"])) == i + 1
        else:
            assert float(ds.wall_per_sim_s_all.isel(run=x["run"], repeat=x["repeat"])) == i + 1


def test_huppert_eta_n_from_the_similarity_profile():
    """eta_N = 1.411 of the fixed-area 2D current, rederived from Huppert's profile h ~ (1 - (x/x_N)^2)^(1/3)
    and the volume integral (independent of the case's constant): eta_N = (10 / (3 I^3))^(1/5),
    I = int_0^1 (1 - y^2)^(1/3) dy."""
    from scipy.integrate import quad

    from validation import huppert_bm1 as c
    i = quad(lambda y: (1.0 - y * y) ** (1.0 / 3.0), 0.0, 1.0)[0]
    eta = (10.0 / (3.0 * i ** 3)) ** 0.2
    assert abs(eta - c.ETA_N) < 5e-4
    # and the law's own numbers for BM1 proper (LAVA_BENCHMARKS.md: 10.7 m at 100 s, 15.1 m at 550 s for
    # A = 6.6 m^2, nu = 1e4 / 2700 m^2/s)
    x = eta * (9.81 * 6.6 ** 3 * np.array([100.0, 550.0]) / (3 * 1e4 / 2700)) ** 0.2
    assert np.allclose(x, [10.7, 15.1], atol=0.05)


def _huppert_results(scale):
    """Synthetic level results of validation/huppert_bm1.py: fronts = reference x scale[i] for level i."""
    from validation import huppert_bm1 as c
    t = np.arange(0.0, c.T_END + 0.5 * c.EVERY, c.EVERY)
    ref = c.huppert_front(t)
    return t, ref, [dict(front=ref * f, height=np.full(t.size, 0.5), speed=np.full(t.size, 0.05), wall=1.0, steps=10,
                         n_fluid=100, n_boundary=10, iterations=3.0, cg_iterations=5.0, dt_mean=0.004) for f in scale]


def test_huppert_assemble_scores_known_fronts():
    """``assemble`` fed fronts of the reference times (1 + eps_i) (level i: eps = 0.01 (i + 1)): each
    level's relative error lands at its run, the exponent of a pure power law is 0.2 and the fitted
    eta_N is 1.411 (1 + eps) with t0 = 0, NRMSE is RMSE / range of the reference over the window, and
    the dt / 2 change is the dt / 2 level's (the fourth) against the first."""
    from validation import huppert_bm1 as c
    lv = c.levels(quick=False)
    t, ref, res = _huppert_results([1 + 0.01 * (i + 1) for i in range(len(lv))])
    ds = c.assemble(res, quick=False)
    win = ref >= 2 * c.L
    span = ref[win].max() - ref[win].min()
    for i, x in enumerate(lv):
        e = 0.01 * (i + 1)
        assert abs(float(ds.relative_rms_error.sel(run=x["name"])) - e) < 1e-12
        assert abs(float(ds.nrmse.sel(run=x["name"])) - e * np.sqrt(np.mean(ref[win] ** 2)) / span) < 1e-12
        assert abs(float(ds.exponent.sel(run=x["name"])) - 0.2) < 1e-9
        assert abs(float(ds.eta_fit.sel(run=x["name"])) - 1.411 * (1 + e)) < 1e-6
        assert abs(float(ds.time_origin.sel(run=x["name"]))) < 1e-6
    assert abs(float(ds.dt_halving_change) - (1.04 / 1.01 - 1)) < 1e-12
    assert int(ds.attrs["passed"]) == 0


@pytest.mark.parametrize("what", ["exact", "finest_off", "dt_off", "thick", "fast", "exponent", "too_few_across"])
def test_huppert_criterion_fails_on_each_part(what):
    """The exact law passes; each part of the criterion alone fails it: the finest 3 % off (NRMSE ~13 %),
    the dt / 2 run 2 % off, a current too thick for lubrication, a flow too fast (inertia), the finest's
    exponent 0.225 (x (t / t_end)^0.025: NRMSE ~6 %, within the 10 %), 5.5 particles across the finest's
    central thickness."""
    from validation import huppert_bm1 as c
    lv = c.levels(quick=False)
    scale = [1.0] * len(lv)
    if what == "finest_off":
        scale[len(c._res(False)) - 1] = 1.03
    if what == "dt_off":
        scale[next(i for i, x in enumerate(lv) if x["name"].endswith("dt/2"))] = 1.02
    t, ref, res = _huppert_results(scale)
    if what == "thick":
        res[0]["height"] = np.full(t.size, 1.2)
    if what == "fast":
        res[0]["speed"] = np.full(t.size, 10.0)
    fin = len(c._res(False)) - 1
    if what == "exponent":
        res[fin]["front"] = ref * np.where(t > 0, t / t[-1], 1.0) ** 0.025
    if what == "too_few_across":
        res[fin]["height"] = np.full(t.size, 5.5 * lv[fin]["r0"])
    ds = c.assemble(res, quick=False)
    assert int(ds.attrs["passed"]) == (1 if what == "exact" else 0), what
    if what == "exponent":
        assert float(ds.nrmse.isel(run=fin)) < c.NRMSE_GOOD
    if what == "exact":
        assert float(ds.particles_across.isel(run=fin)) >= 6


def test_bm_a_similarity_solution_against_the_table():
    """The axisymmetric constant-flux solution that validation/huppert_bm_a.py solves by shooting:
    eta_N = 0.7150 (LAVA_BENCHMARKS.md: ODE 0.7150), the volume integral 2 pi int xi psi = 1, the ODE
    (xi psi^3 psi')' + xi^2 psi' / 2 = 0 by finite differences on the returned profile, and the table's
    BM-A radii (Q = 2.2e-8 m^3/s, nu = 3.56e-3 m^2/s: 0.0175, 0.0247, 0.0349, 0.0440 m at 60, 120, 240,
    380 s)."""
    from scipy.integrate import trapezoid

    from validation import huppert_bm_a as c
    en, xi, psi = c.similarity_profile()
    assert abs(en - 0.7150) < 2e-4
    e = xi * en
    assert abs(2 * np.pi * trapezoid(e * psi, e) - 1.0) < 0.01  # the trapezoid misses the front's last 0.25 %
    d = np.gradient(psi, e)
    res = np.gradient(e * psi ** 3 * d, e) + 0.5 * e ** 2 * d
    inner = slice(40, 360)  # away from the log singularity at 0 and the front's cube root
    assert np.max(np.abs(res[inner])) < 5e-3 * np.max(np.abs(0.5 * e[inner] ** 2 * d[inner]))
    r = en * (9.81 * 2.2e-8 ** 3 / (3 * 3.56e-3)) ** 0.125 * np.sqrt([60.0, 120.0, 240.0, 380.0])
    assert np.allclose(r, [0.0175, 0.0247, 0.0349, 0.0440], atol=1.5e-4)


def test_bm_a_threshold_front_of_the_exact_current():
    """Particles on a lattice of spacing r0 = l/6 filling Huppert's profile h = l psi(r / r_N): the measured
    front (where the annulus thickness falls to 0.3 l) is xi* r_N within 1.5 %, also for a current 5 %
    wider, and the thickness over 0.4-0.6 r_N is l psi(0.5) within 3 %."""
    from validation import huppert_bm_a as c
    r0 = c.ELL / 6
    for widen in (1.0, 1.05):
        rn = 6.0 * c.ELL * widen
        g = np.arange(-rn, rn + r0, r0)
        X, Y = np.meshgrid(g, g, indexing="ij")
        R = np.hypot(X, Y).ravel()
        h = c.ELL * np.array([c.psi_at(min(v / rn, 0.9975)) if v < rn else 0.0 for v in R])
        cols = [np.column_stack([np.full(int(round(hh / r0)), x), np.full(int(round(hh / r0)), y),
                                 (np.arange(int(round(hh / r0))) + 0.5) * r0])
                for x, y, hh in zip(X.ravel(), Y.ravel(), h) if hh >= 0.5 * r0]
        x = np.concatenate(cols)
        rc, hp = c.thickness_profile(x, r0)
        front = c.threshold_front(rc, hp, c.H_STAR * c.ELL)
        assert abs(front / (c.xi_star() * rn) - 1.0) < 0.015, (widen, front / (c.xi_star() * rn))
        if widen == 1.0:  # measure() takes the time at which the law's r_N is rn
            m = c.measure(x, np.zeros_like(x), (rn / c.huppert_radius(1.0)) ** 2, r0)
            assert abs(m["h_mid"] / (c.ELL * c.psi_at(0.5)) - 1.0) < 0.03


def _bm_a_runs(quick, scale, h=1.0, vol=1.0, h_power=0.0, f_power=0.0, re=0.05, centre=1.5, clamped=0):
    """Synthetic runs of validation/huppert_bm_a.py from the law: front = ref x scale[i] x (t/t_m)^f_power,
    thickness at r_N/2 = h l psi(0.5) (t/t_m)^h_power, volume = vol Q t."""
    from validation import huppert_bm_a as c
    t = c.sample_times(quick)
    tm = np.sqrt(t[t >= c.T_WINDOW].min() * t.max())
    ref = c.xi_star() * c.huppert_radius(t)
    return [dict(front=ref * f * (t / tm) ** f_power, outer_front=ref * f / c.xi_star(), anisotropy=np.zeros(t.size),
                 h_mid=h * c.ELL * c.psi_at(0.5) * (t / tm) ** h_power, re_mid=np.full(t.size, re),
                 h_centre=np.full(t.size, centre * c.ELL), vent_speed=np.full(t.size, 0.3), volume=vol * c.Q * t,
                 beyond=np.zeros(t.size), wall=1.0, steps=10, n_fluid=100, n_boundary=10, iterations=3.0,
                 cg_iterations=5.0, dt_mean=1e-3, profile_r=np.arange(3.0), profile_h=np.ones(3), clamped=clamped)
            for f in scale]


@pytest.mark.parametrize("what", ["exact", "finest_off", "dt_off", "volume_short", "thickness_off", "exponent_off",
                                  "thickness_grows", "inertia", "too_few_across", "clamped"])
def test_bm_a_criterion_fails_on_each_part(what):
    """validation/huppert_bm_a.py fed runs made from the law passes; each part of the criterion alone fails
    it: the finest 4 % off, the dt / 2 run 2 % off, a volume 3 % short, a thickness 20 % off, a front growing
    as t^0.54 (within 1 % of the law over the window), a thickness growing as t^0.15, thin-film inertia
    (Re 1), 5.4 particles across the centre, particles held at the domain's box. (The aspect ratio of a current with the law's front and volume
    is set by t / tau: it cannot fail alone; it fails with a front that lags.)"""
    from validation import huppert_bm_a as c
    n = len(c.levels(quick=False))
    scale = [1.0] * n
    kw = {}
    if what == "finest_off":
        scale[n - 2] = 1.04
    if what == "dt_off":
        scale[-1] = 1.02
    kw = {"volume_short": dict(vol=0.97), "thickness_off": dict(h=1.2), "exponent_off": dict(f_power=0.04),
          "thickness_grows": dict(h_power=0.15), "inertia": dict(re=1.0), "too_few_across": dict(centre=0.9),
          "clamped": dict(clamped=2)}.get(what, {})
    ds = c.assemble(_bm_a_runs(False, scale, **kw))
    assert int(ds.attrs["passed"]) == (1 if what in ("exact", "dt_reported") else 0), (what, float(ds.nrmse.isel(run=n - 2)),
                                                                      float(ds.exponent.isel(run=n - 2)))
    if what == "exponent_off":
        assert float(ds.nrmse.isel(run=n - 2)) < 0.1 and abs(float(ds.exponent.isel(run=n - 2)) - 0.54) < 0.005


def test_bm_a_quick_criterion():
    """Quick mode (one run): the law passes, a front 4 % off fails, and so does a volume 3 % short."""
    from validation import huppert_bm_a as c
    assert int(c.assemble(_bm_a_runs(True, [1.0]), quick=True).attrs["passed"]) == 1
    assert int(c.assemble(_bm_a_runs(True, [1.04]), quick=True).attrs["passed"]) == 0
    assert int(c.assemble(_bm_a_runs(True, [1.0], vol=0.97), quick=True).attrs["passed"]) == 0


# ----------------------------------------------------------------------------- lister_bm_c
def test_bm_c_scales_make_the_slope_equation_universal():
    """Lister's scales (validation/lister_bm_c.py ``slope_scales``): with them every coefficient of
    h_t + (g sin / 3 nu) (h^3)_x = (g cos / 3 nu) div(h^3 grad h) and the flux balance Q T = H L^2 are 1, at
    the experiment's 2.5 degrees and the runs' 10; the experiment's L = 0.109 m, T = 38.1 s (the module
    docstring) from LAVA_BENCHMARKS.md's Q and nu; the table's late exponent (~0.76 over the last three
    outlines) and the one over the third to fourth outline that the case compares (0.748)."""
    from validation import lister_bm_c as c
    g = 9.81
    for deg, q, nu in ((2.5, 1.48e-6, 1.13e-3), (10.0, c.Q, c.NU)):
        th = np.radians(deg)
        L, H, T = c.slope_scales(th, q, nu)
        unit = H / T  # h_t in these scales
        assert abs(g * np.sin(th) * H ** 3 / (3 * nu) / L / unit - 1) < 1e-12
        assert abs(g * np.cos(th) * H ** 4 / (3 * nu) / L ** 2 / unit - 1) < 1e-12
        assert abs(q * T / (H * L ** 2) - 1) < 1e-12
    assert abs(c.L_EXP - 0.109) < 5e-4 and abs(c.T_EXP - 38.1) < 0.1
    d = c.LISTER
    late = np.polyfit(np.log(d[3:, 0]), np.log(d[3:, 1]), 1)[0]
    assert abs(late - 0.76) < 0.01
    ds = c.assemble(_bm_c_runs(False))
    assert abs(float(ds.data_late_exponent) - 0.748) < 0.001


def _stacked(r0, a, b, xc, h0, yc=0.0):
    """Particles stacked on an r0 lattice to h = h0 (1 - rho^2)^(1/3) inside the ellipse rho^2 = ((x - xc) /
    a)^2 + ((y - yc) / b)^2 < 1 (the lubrication nose shape), round(h / r0) per column."""
    from validation import lister_bm_c as c
    g = np.arange(-6 * c.L_S, 6 * c.L_S, r0) + 0.5 * r0
    X, Y = np.meshgrid(g, g, indexing="ij")
    rho2 = ((X - xc) / a) ** 2 + ((Y - yc) / b) ** 2
    k = np.round(np.where(rho2 < 1, h0 * np.clip(1 - rho2, 0, None) ** (1 / 3), 0.0) / r0).astype(int)
    keep = k.ravel() > 0
    n = k.ravel()[keep]
    z = np.concatenate([(np.arange(m) + 0.5) * r0 for m in n])
    return np.column_stack([np.repeat(X.ravel()[keep], n), np.repeat(Y.ravel()[keep], n), z])


@pytest.mark.parametrize("div", [3, 4, 5])
def test_bm_c_outline_of_a_known_current(div):
    """Particles stacked to a known current (``_stacked``, three shapes: a / L, b / L, xc / L, h0 / H, yc / L =
    3 / 1.5 / 1 / 1.6 / 0, 2 / 1 / 0.7 / 1.3 / -0.4 (off the axis: y_max is on the far side), 4 / 1.8 / 1.5 /
    2 / 0.25) at r0 = l / 3, l / 4, l / 5: the outline where
    the 2 r0 columns hold 0.3 H lies on the exact contour rho* = (1 - (0.3 H / h0)^3)^(1/2) within 0.75 r0
    downslope, upslope and across (measured: up to 0.61 r0, the particle columns quantise the thickness
    in steps of r0), and the sample's volume, outermost particle, thickness, Re and speed."""
    from validation import lister_bm_c as c
    r0 = c.ELL / div
    for af, bf, cf, hf, yf in ((3.0, 1.5, 1.0, 1.6, 0.0), (2.0, 1.0, 0.7, 1.3, -0.4), (4.0, 1.8, 1.5, 2.0, 0.25)):
        a, b, xc, h0, yc = af * c.L_S, bf * c.L_S, cf * c.L_S, hf * c.H_S, yf * c.L_S
        x = _stacked(r0, a, b, xc, h0, yc)
        rs = np.sqrt(1 - (c.H_STAR * c.H_S / h0) ** 3)
        xn, up, ym = c.outline(x, r0, c.H_STAR * c.H_S)
        err = np.array([xn - (xc + a * rs), up - (xc - a * rs), ym - (abs(yc) + b * rs)]) / r0
        assert np.all(np.abs(err) < 0.75), (af, err)
    v = np.zeros_like(x)
    v[:, 0] = 0.01
    m = c.measure(x, v, r0)
    assert m["volume"] == len(x) * r0 ** 3 and abs(m["x_front_outer"] - (x[:, 0].max() + 0.5 * r0)) < 1e-15
    assert c.H_STAR * c.H_S < m["h_mean"] < h0 and m["h_max"] <= h0 + r0
    assert m["reynolds"] > 0 and abs(m["speed_max"] - 0.01) < 1e-15


def _power_through(tp, yp, tq):
    """The piecewise power law through the points (tp, yp) at tq, its end pieces extended."""
    lt, ly, lq = np.log(tp), np.log(yp), np.log(tq)
    i = np.clip(np.searchsorted(lt, lq) - 1, 0, len(lt) - 2)
    return np.exp(ly[i] + (ly[i + 1] - ly[i]) / (lt[i + 1] - lt[i]) * (lq - lt[i]))


def _bm_c_runs(quick, x_scale=None, y_scale=None, late=None, early=None, vol=1.0, re=0.1, clamped=None, h_max=1.5,
               x_noise=None):
    """Synthetic runs of validation/lister_bm_c.py (one per level, each to its own t_end) that follow
    Lister's outlines (a piecewise power law through them) and, before the first, the axisymmetric law
    across the slope. x_scale / y_scale: per level factors (y's from t / T = 0.8); late: an extra
    (t / t_3)^late on x_N from the third outline (the long run); early: a factor on y_max before 0.7 T
    (the finest); clamped: per level counts; h_max: the thickest column in H; x_noise: per level amplitude
    of a sample-to-sample alternation of x_N, x (1 + a (-1)^k)."""
    from validation import lister_bm_c as c
    lv = c.levels(quick)
    d = c.data_scaled()
    tq_all = c.sample_times(quick)
    out = []
    for i, level in enumerate(lv):
        t = tq_all[tq_all <= level.get("t_end", tq_all[-1]) + 1e-9]
        tt = t / c.T_S
        x = _power_through(d[:, 0], d[:, 1], tt) * c.L_S
        ta = np.array([0.05, 0.6])
        y = _power_through(np.r_[ta, d[:, 0]], np.r_[c.axisymmetric_half_width(ta * c.T_S) / c.L_S, d[:, 3]], tt) * c.L_S
        x = x * (x_scale[i] if x_scale else 1.0)
        if x_noise:
            x = x * (1.0 + x_noise[i] * (-1.0) ** np.arange(t.size))
        y = np.where(tt >= 0.8, y * (y_scale[i] if y_scale else 1.0), y)
        if late is not None and i == c.LONG:
            x = np.where(tt > d[2, 0], x * (tt / d[2, 0]) ** late, x)
        if early is not None and i == len(c._res(quick)) - 1:
            y = np.where(tt < 0.7, y * early, y)
        n = t.size
        out.append(dict(x_front=x, x_back=np.full(n, -0.5 * c.L_S), y_half=y, x_front_outer=x + 0.1 * c.ELL,
                        x_back_outer=np.full(n, -0.6 * c.L_S), y_half_outer=y + 0.1 * c.ELL,
                        h_max=np.full(n, h_max * c.H_S), h_mean=np.full(n, 0.7 * c.H_S), reynolds=np.full(n, re),
                        volume=vol * c.Q * t, speed_max=np.full(n, 0.05), wall=1.0, steps=10, n_fluid=100,
                        n_boundary=10, clamped=(clamped[i] if clamped else 0), iterations=3.0, cg_iterations=8.0,
                        dt_mean=1e-3))
    return out


@pytest.mark.parametrize("what", ["exact", "dt_long", "dt_split", "dt_noise", "dt_quarter", "control", "finest_x", "finest_y",
                                  "long_x", "long_y", "late", "early", "dt", "dt_low", "volume", "clamped",
                                  "clamped_control", "clamped_quarter", "inertia", "thin_film_inertia", "too_few_across"])
def test_bm_c_criterion_fails_on_each_part(what):
    """validation/lister_bm_c.py fed runs that follow Lister's outlines passes; each part alone fails it:
    the finest run's x_N 12 % or its y_max 10 % off (NRMSE over three outlines > 10 %), the long run's x_N
    15 % or y_max 20 % off (over four), a late x_N exponent 0.07 above the data's (its NRMSE still < 10 %),
    the early half-width 15 % narrow, the coarsest's dt / 2 run 1.5 % ahead or behind on average, l / 4's
    1.5 % ahead (both pairs are judged; a change of +1.5 % before 1.6 T and -1.5 % after it averages to ~0
    and passes, with the two halves in the report: dt_split); the coarsest's alternating +-2 % from
    sample to sample, RMS 2 % and mean ~0, passes: the mean change is judged; its dt / 4 run 1.5 % off is
    reported, not judged), a volume 3 % short (over 1 % once 3 vent
    layers are less than 1 % of Q t), a particle held at the box (in a dt / 2 run, or in the control: every run must hold the regime), Re 0.5, Re 0.25 (below 0.3, but aspect x Re
    above 0.05 in the early window), a thickest column of 0.95 H (5.7 particles at l / 6, the finest)."""
    from validation import lister_bm_c as c
    n = len(c.levels(False))
    fin = len(c._res(False)) - 1
    half = len(c._res(False))  # the judged dt / 2 run
    one = [1.0] * n
    assert [lv["name"] for lv in c.levels(False)][-2:] == ["r0=l/3 dt/4", f"r0=l/3 dt*{c.CONTROL:g}"]
    assert c.levels(False)[fin]["name"] == "r0=l/6"  # the finest: >= 6 particles across its thickest column
    halves = [lv for lv in c.levels(False) if lv["name"].endswith(" dt/2")]  # both judged over 0.4-3.3 T
    assert [lv["name"] for lv in halves] == ["r0=l/3 dt/2", "r0=l/4 dt/2"]
    assert all(abs(lv["t_end"] - c.SHORT_END * c.T_S) < 1e-12 for lv in halves)
    kw = {"finest_x": dict(x_scale=[1.12 if i == fin else 1.0 for i in range(n)]),
          "finest_y": dict(y_scale=[1.10 if i == fin else 1.0 for i in range(n)]),
          "long_x": dict(x_scale=[1.15 if i == c.LONG else 1.0 for i in range(n)]),
          "long_y": dict(y_scale=[1.20 if i == c.LONG else 1.0 for i in range(n)]),
          "late": dict(late=0.07), "early": dict(early=0.85), "dt": dict(x_scale=[1.015 if i == half else 1.0 for i in range(n)]),
          "dt_low": dict(x_scale=[0.985 if i == half else 1.0 for i in range(n)]),
          "dt_noise": dict(x_noise=[0.02 if i == half else 0.0 for i in range(n)]),
          "dt_quarter": dict(x_scale=[1.015 if i == n - 2 else 1.0 for i in range(n)]),
          "clamped_quarter": dict(clamped=[1 if i == n - 2 else 0 for i in range(n)]),
          "dt_long": dict(x_scale=[1.015 if i == len(c._res(False)) + 1 else 1.0 for i in range(n)]),
          "control": dict(x_scale=one[:-1] + [1.015]),
          "volume": dict(vol=0.97), "clamped": dict(clamped=[1 if i == len(c._res(False)) else 0 for i in range(n)]),
          "clamped_control": dict(clamped=[0] * (n - 1) + [1]), "inertia": dict(re=0.5),
          "thin_film_inertia": dict(re=0.25), "too_few_across": dict(h_max=0.95)}.get(what, {})
    runs = _bm_c_runs(False, **kw)
    if what == "dt_split":
        tt = c.sample_times(False)[:len(runs[half]["x_front"])] / c.T_S
        runs[half]["x_front"] = runs[half]["x_front"] * np.where(tt <= c.DT_SPLIT + 1e-9, 1.015, 0.985)
    ds = c.assemble(runs)
    assert int(ds.attrs["passed"]) == (1 if what in ("exact", "dt_split", "dt_noise", "dt_quarter", "control") else 0), (
        what, ds.nrmse_x_front.values, ds.nrmse_y_half.values, ds.late_exponent.values, ds.early_half_width_ratio.values)
    if what == "exact":
        assert np.all(ds.nrmse_x_front.values < 1e-9) and np.all(ds.nrmse_y_half.values < 1e-9)
        assert abs(float(ds.early_half_width_ratio.isel(run=fin)) - 1) < 0.01
    if what == "dt_split":
        assert abs(float(ds.dt_halving_bias_early.isel(dt_pair=0)) - 0.015) < 1e-9
        assert abs(float(ds.dt_halving_bias_late.isel(dt_pair=0)) + 0.015) < 1e-9
        assert abs(float(ds.dt_halving_bias.isel(dt_pair=0))) < 0.01
    if what in ("dt", "dt_low", "dt_long"):
        assert list(ds.dt_pair.values) == ["r0=l/3", "r0=l/4"]
        k = 1 if what == "dt_long" else 0
        sign = -1.0 if what == "dt_low" else 1.0
        assert abs(float(ds.dt_halving_change.isel(dt_pair=k)) - 0.015) < 1e-9
        assert abs(float(ds.dt_halving_bias.isel(dt_pair=k)) - sign * 0.015) < 1e-9
        assert float(ds.dt_halving_change.isel(dt_pair=1 - k)) < 1e-12
        assert np.nanmax(np.abs(ds.dt_halving_relative.isel(dt_pair=k).values - sign * 0.015)) < 1e-9
    if what == "dt_noise":  # RMS 2 %, mean within 0.1 %: passes
        assert abs(float(ds.dt_halving_change.isel(dt_pair=0)) - 0.02) < 1e-3
        assert abs(float(ds.dt_halving_bias.isel(dt_pair=0))) < 1e-3
    # dt / 4 is compared with the dt / 2 run: 1.5 % off there when the dt / 4 run is, or when dt / 2 is
    q = {"dt_quarter": 0.015, "dt": 1 / 1.015 - 1, "dt_low": 1 / 0.985 - 1}.get(what, 0.0)
    if what not in ("dt_noise", "dt_split"):
        assert abs(float(ds.dt_quarter_bias) - q) < 1e-9 and abs(float(ds.dt_quarter_change) - abs(q)) < 1e-9
    assert list(ds.run.values[-1:]) == [f"r0=l/3 dt*{c.CONTROL:g}"]
    ctrl = 0.015 if what == "control" else 0.0  # the control's change is reported, not judged (its regime is)
    assert abs(float(ds.dt_control_change) - ctrl) < 1e-9 and abs(float(ds.dt_control_bias) - ctrl) < 1e-9
    assert abs(float(ds.dt_control_change_fit) - ctrl) < 1e-9
    if what == "late":
        assert float(ds.nrmse_x_front.isel(run=c.LONG)) < 0.1
    if what == "long_x":  # *_common: over the three outlines every resolution reaches (not cut by a dt / 2 run)
        x3 = c.data_scaled()[:3, 1]
        assert abs(float(ds.nrmse_x_front_common.isel(run=c.LONG)) - 0.15 * np.sqrt(np.mean(x3 ** 2)) / np.ptp(x3)) < 1e-9
        assert abs(float(ds.nrmse_x_front.isel(run=c.LONG)) - 0.15 * np.sqrt(np.mean(c.data_scaled()[:4, 1] ** 2))
                   / np.ptp(c.data_scaled()[:4, 1])) < 1e-9
    assert c.summary(ds)


def test_bm_c_quick_criterion():
    """Quick mode (one run, two outlines): the outlines pass; x_N 10 % off fails, y_max 8 % off fails."""
    from validation import lister_bm_c as c
    assert int(c.assemble(_bm_c_runs(True), quick=True).attrs["passed"]) == 1
    assert int(c.assemble(_bm_c_runs(True, x_scale=[1.10]), quick=True).attrs["passed"]) == 0
    assert int(c.assemble(_bm_c_runs(True, y_scale=[1.08]), quick=True).attrs["passed"]) == 0


def _bm3_results(quick=False, **bad):
    """Synthetic runs of validation/garel_bm3.py that meet its criterion: the front on the law, an energy
    budget that closes (losses 5 / 2 / 8 % of the input), surface theta falling outward; ``bad`` replaces
    one part (see the test)."""
    from validation import garel_bm3 as c
    t = c.sample_times(quick)
    ref = c.bma.xi_star() * c.bma.huppert_radius(t)
    out = []
    for lv in c.levels(quick):
        r0 = lv["r0"]
        edges = np.arange(0.0, c.bma.HALF + r0, r0)
        rc = 0.5 * (edges[1:] + edges[:-1])
        rn = c.bma.huppert_radius(t)[:, None]
        theta = np.where(rc[None, :] < rn, 1.0 - 0.6 * rc[None, :] / rn, np.nan)
        e_in = 1e3 * t
        r = dict(front=ref.copy(), outer_front=1.05 * ref / c.bma.xi_star(), volume=c.bma.Q * t,
                 re_mid=np.full(t.size, 0.05), h_mid=np.full(t.size, 4.5 * r0), h_centre=np.full(t.size, 7.0 * r0), e_in=e_in, e_rad=0.05 * e_in,
                 e_conv=0.02 * e_in, e_ground=0.08 * e_in, e_sub=np.zeros(t.size), e_stored=0.85 * e_in,
                 n_surface=np.full(t.size, 1100.0), n_ground=np.full(t.size, 1000.0), n_columns=np.full(t.size, 1000.0),
                 theta_mean=np.full(t.size, 0.7), T_surf_min=np.full(t.size, c.T_ENV + 1.0),
                 T_surf_max=np.full(t.size, c.T_VENT - 1.0), n_emitted=np.full(t.size, 500.0),
                 n_clamped=np.zeros(t.size), wall=1.0, steps=10, n_fluid=500, n_boundary=100, layers=4,
                 theta=theta, edges=edges, dt_mean=1e-3, retries=0)
        r.update(bad)
        out.append(r)
    return out


@pytest.mark.parametrize("part", [None, "budget", "budget_small", "leak", "lost", "clamped", "bounds", "rises",
                                  "no_loss", "cooled_area", "cooled_area_high", "contact_area", "contact_area_high",
                                  "start_up_areas", "radius", "exponent", "thick", "inertia", "too_few_across"])
def test_bm3_criterion_fails_on_each_part(part):
    """validation/garel_bm3.py fed runs that meet every part passes; each part alone broken fails it
    (the regime as huppert_bm_a's: aspect 0.16, aspect x Re 0.06, 5.5 particles across the central
    thickness at the finest)."""
    from validation import garel_bm3 as c
    t = c.sample_times(False)
    ref = c.bma.xi_star() * c.bma.huppert_radius(t)
    e_in = 1e3 * t
    bad = {None: {}, "budget": dict(e_stored=0.87 * e_in),  # 2 % of the input unaccounted for
           "budget_small": dict(e_stored=(0.85 + 1e-8) * e_in),  # 1e-7 of the losses: above round-off
           "leak": dict(e_sub=1e-6 * e_in, e_stored=(0.85 - 1e-6) * e_in),  # counted, but the floor conducts nothing
           "lost": dict(n_emitted=np.full(t.size, 501.0), e_in=e_in * 501.0 / 500.0),  # the emitted heat counts it
           "clamped": dict(n_clamped=np.full(t.size, 3.0)),
           "cooled_area": dict(n_surface=np.full(t.size, 300.0)),  # the density test's 15-30 % of the top
           "cooled_area_high": dict(n_surface=np.full(t.size, 1400.0)),
           "contact_area": dict(n_ground=np.full(t.size, 850.0)),
           "contact_area_high": dict(n_ground=np.full(t.size, 1150.0)),
           "start_up_areas": dict(n_surface=np.where(t < c.bma.T_WINDOW, 3000.0, 1100.0),
                                  n_ground=np.where(t < c.bma.T_WINDOW, 500.0, 1000.0)),  # outside the window: ignored
           "bounds": dict(T_surf_max=np.full(t.size, c.T_VENT + 0.5)),
           "no_loss": dict(e_rad=0.002 * e_in, e_conv=0.001 * e_in, e_ground=0.004 * e_in, e_stored=0.993 * e_in),
           "radius": dict(front=1.12 * ref), "exponent": dict(front=ref * (t / t[-1]) ** 0.05),
           "thick": dict(volume=0.16 * np.pi * ref ** 3), "inertia": dict(re_mid=np.full(t.size, 0.06 * np.pi * ref[-1] ** 3 / (c.bma.Q * t[-1])))}
    if part == "too_few_across":
        res = _bm3_results()
        res[-1]["h_centre"] = np.full(t.size, 5.5 * c.levels(False)[-1]["r0"])
    if part == "rises":
        res = _bm3_results()
        for r in res:
            rc = 0.5 * (r["edges"][1:] + r["edges"][:-1])
            rn = c.bma.huppert_radius(t)[:, None]
            r["theta"] = np.where(rc[None, :] < rn, 0.4 + 0.6 * rc[None, :] / rn, np.nan)
    elif part != "too_few_across":
        res = _bm3_results(**bad[part])
    ds = c.assemble(res, quick=False)
    assert ds.attrs["passed"] == int(part in (None, "start_up_areas")), (part, float(ds.budget_closure_max.max()))
    if part in ("no_loss", "leak"):  # balanced: each fails on its own part, not on the budget
        assert float(ds.budget_closure_of_losses_max.max()) < 1e-9
    if part is None:
        assert float(ds.budget_closure_max.max()) < 1e-12 and np.all(ds.surface_theta_slope.values < 0)
        assert np.all(ds.aspect_ratio.values < 0.15) and np.all(ds.reduced_reynolds.values < 0.05)
        assert abs(float(ds.particles_across_centre.isel(run=-1)) - 7.0) < 1e-9
        assert abs(float(ds.particles_across_mid.isel(run=-1)) - 4.5) < 1e-9
        assert c.summary(ds)


# ----------------------------------------------------------------------------- nusselt_film
def test_nusselt_mean_is_the_profile_averaged_over_the_film():
    """validation/nusselt_film.py's reference: u_bar = g sin(theta) h^2 / (3 nu) is the thickness average
    of u(z) (scipy quad), u(h) = 1.5 u_bar is the free-surface speed, and du/dz vanishes there."""
    from scipy.integrate import quad

    from validation import nusselt_film as c
    for nu, h in ((1.0, 0.5), (1e4, 0.2)):
        avg = quad(lambda z: float(c.nusselt_u(z, nu, h)), 0.0, h)[0] / h
        assert avg == pytest.approx(c.nusselt_mean(nu, h), rel=1e-12)
        assert float(c.nusselt_u(h, nu, h)) == pytest.approx(1.5 * c.nusselt_mean(nu, h), rel=1e-12)
        eps = 1e-6 * h
        assert abs(float(c.nusselt_u(h, nu, h) - c.nusselt_u(h - eps, nu, h))) / eps < 1e-5 * c.nusselt_mean(nu, h) / h


def _film_results(quick, err=None, dt_change=0.0):
    """Synthetic runs of validation/nusselt_film.py: a time-mean flux error err(level), layers at
    (k + 1/2) r0 moving as Nusselt's profile times (1 + err), a start-up that follows the series exactly
    (times 1 + dt_change for the dt / 2 runs)."""
    from validation import nusselt_film as c
    out = []
    for lv in c.levels(quick):
        if lv["series"] == "dt":  # as its dt = 8 ms partner
            base = {**lv, "series": "res" if lv["nu"] == c.NU_RES else "nu", "dt": c.DT}
            e, f = (err(base) if err else 0.0), 1.0 + dt_change
        else:
            e, f = (err(lv) if err else 0.0), 1.0
        r0 = c.H / lv["n"]
        z = (np.arange(lv["n"]) + 0.5) * r0
        u = c.nusselt_u(z, lv["nu"]) * (1 + e)
        ref = [float(np.mean(c.nusselt_transient(z, t, lv["nu"]))) for t in c.T_TRANS]
        out.append({"flux_error": e, "flux_error_min": e - 0.01, "flux_error_max": e + 0.01,
                    "history": [e] * len(c.T_HIST), "t_trans": list(c.T_TRANS), "u_trans": [f * v for v in ref], "u_trans_ref": ref,
                    "z_layer": z.tolist(), "u_layer": u.tolist(), "top": c.H, "wall": 1.0, "steps": 250,
                    "dt_mean": lv["dt"], "iterations": 3.0, "cg_iterations": 10.0, "n_fluid": 100})
    return out


def test_nusselt_film_criterion_fails_on_each_part():
    """validation/nusselt_film.py: runs that follow Nusselt's profile with a first-order error
    (0.04 / (h / r0)) pass; each part alone fails, and only that part: the finest 0.6 % off (h / 4 2 %,
    so it still falls), an error that does not fall with r0 (0.4 % at every resolution, within the finest
    bound), one viscosity 2.5 % off, dt / 2 moving the start-up 2 % (its RMS / u_N ~1.6 %).
    Quick mode: its own bounds (h / 8 within 3 %, nu = 1e4 within 2 %, dt / 2)."""
    from validation import nusselt_film as c
    first = lambda lv: 0.04 / lv["n"]  # noqa: E731
    ds = c.assemble(_film_results(False, first), quick=False)
    assert int(ds.attrs["passed"]) == 1, ds.attrs["criterion_parts_passed"]
    assert float(ds.flux_error.sel(run="h/16 nu=1")) == pytest.approx(0.04 / 16, rel=1e-9)
    assert ds.attrs["order_flux_error"] == pytest.approx(1.0, abs=1e-9)
    assert float(ds.profile_rms.max()) < 0.01 and float(ds.dt_half_change_startup.max()) < 1e-12
    assert float(ds.startup_rms.max()) < 1e-12
    fails = {"h/16 within": lambda lv: 0.006 if lv["n"] == 16 else (0.02 if lv["n"] == 4 else first(lv)),
             "error at h/16": lambda lv: 0.004 if lv["series"] == "res" else first(lv),
             "nu = 1e1": lambda lv: 0.025 if lv["series"] == "nu" and lv["nu"] == 100.0 else first(lv)}
    for what, fn in fails.items():
        parts = c.assemble(_film_results(False, fn), quick=False).attrs["criterion_parts_passed"].split("; ")
        assert [p for p in parts if p.endswith(": 0")] == [p for p in parts if p.startswith(what)], (what, parts)
        assert parts[[p.startswith(what) for p in parts].index(True)].endswith(": 0"), (what, parts)
    ds_dt = c.assemble(_film_results(False, first, dt_change=0.02), quick=False)  # the start-up moved 2 %
    assert ds_dt.attrs["criterion_parts_passed"].count(": 0") == 1, ds_dt.attrs["criterion_parts_passed"]
    assert "dt/2 moves the start-up < 1 %: 0" in ds_dt.attrs["criterion_parts_passed"]
    # quick: passes at the measured state (h / 8 2.3 % high), fails at 3.5 %
    q = lambda lv: 0.032 if lv["n"] == 4 else (0.021 if lv["nu"] == 1.0 else 0.013)  # noqa: E731
    assert int(c.assemble(_film_results(True, q), quick=True).attrs["passed"]) == 1
    q2 = lambda lv: 0.035 if lv["n"] == 8 and lv["nu"] == 1.0 else q(lv)  # noqa: E731
    q3 = lambda lv: 0.025 if lv["nu"] == 1e4 else q(lv)  # noqa: E731
    for what, fn, dc in (("h/8 within 3 %", q2, 0.0), ("nu = 1e4", q3, 0.0), ("dt/2 moves", q, 0.02)):
        parts = c.assemble(_film_results(True, fn, dt_change=dc), quick=True).attrs["criterion_parts_passed"].split("; ")
        assert [p for p in parts if p.endswith(": 0")] == [p for p in parts if p.startswith(what)], (what, parts)
        assert any(p.startswith(what) for p in parts), (what, parts)
    assert "h/16" in c.summary(ds) and "+0.25 %" in c.summary(ds) and "{" not in c.summary(ds)


def test_nusselt_start_up_series_solves_the_film_equation():
    """validation/nusselt_film.py ``nusselt_transient``, checked against its problem rather than its
    formula: u = 0 at t = 0 (to 1e-5 u_N, the k^-3 series' truncation), u -> Nusselt's u for t >> h^2 /
    nu, u(0, t) = 0 and u_z(h, t) = 0, and u_t = nu u_zz + g sin(theta) by finite differences (residual
    < 1e-4 g sin(theta)) at two times; and an independent Crank-Nicolson solve of that equation (400
    cells) agrees to 2e-4 u_N at t = 0.064 s."""
    import math

    from validation import nusselt_film as c
    nu, h = 1.0, c.H
    gs = c.G * math.sin(c.THETA)
    un = c.nusselt_mean(nu)
    z = np.linspace(0.0, h, 201)
    assert np.abs(c.nusselt_transient(z, 0.0, nu)).max() < 1e-5 * un
    assert np.abs(c.nusselt_transient(z, 50 * h * h / nu, nu) - c.nusselt_u(z, nu)).max() < 1e-9 * un
    for t in (0.02, 0.2):
        assert abs(float(c.nusselt_transient(0.0, t, nu))) < 1e-12
        dz, dt = 1e-4, 1e-6
        assert abs(float(c.nusselt_transient(h, t, nu) - c.nusselt_transient(h - dz, t, nu))) / dz < 1e-3 * un / h
        zi = np.linspace(0.1, 0.4, 7)
        ut = (c.nusselt_transient(zi, t + dt, nu) - c.nusselt_transient(zi, t - dt, nu)) / (2 * dt)
        uzz = (c.nusselt_transient(zi + dz, t, nu) - 2 * c.nusselt_transient(zi, t, nu)
               + c.nusselt_transient(zi - dz, t, nu)) / dz ** 2
        assert np.abs(ut - nu * uzz - gs).max() < 1e-4 * gs
    # Crank-Nicolson on cell centres, u = 0 below z = 0 (ghost -u), zero gradient at z = h (ghost u)
    n = 400
    dzc = h / n
    zc = (np.arange(n) + 0.5) * dzc
    lap = (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1))
    lap[0, 0], lap[-1, -1] = -3.0, -1.0
    lap *= nu / dzc ** 2
    steps, tend = 640, 0.064
    k = tend / steps
    a_m = np.eye(n) - 0.5 * k * lap
    b_m = np.eye(n) + 0.5 * k * lap
    u = np.zeros(n)
    for _ in range(steps):
        u = np.linalg.solve(a_m, b_m @ u + k * gs)
    assert np.abs(u - c.nusselt_transient(zc, tend, nu)).max() < 2e-4 * un


def test_morris_laplacian_lattice_sums_quoted_by_nusselt_film():
    """The numbers validation/nusselt_film.py quotes for the Morris operator at h = 2 r0 (its 0.01 h^2
    regulariser): applied to u = z^2 / 2 (Laplacian 1) at a particle of a cubic lattice it gives 0.9916,
    and 0.9830 / 0.9769 when the layers above and below are shifted by 0.25 / 0.5 r0 along x (the
    arrangement a shear flow makes), from kernels.cubic_f; the lattice's own density sum is 1 within 3e-5."""
    from volcano_sph.kernels import cubic_f, cubic_w
    h = 2.0
    g = np.arange(-3, 4)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3).astype(float)
    assert sum(cubic_w(float(r), h) for r in np.linalg.norm(pts, axis=1)) == pytest.approx(1.0, abs=3e-5)
    for shift, want in ((0.0, 0.9916), (0.25, 0.9830), (0.5, 0.9769)):
        q = pts.copy()
        q[:, 0] += shift * np.sign(q[:, 2])
        r = np.linalg.norm(q, axis=1)
        m = r > 0
        F = np.array([cubic_f(float(a), h) for a in r[m]])
        # Morris: sum_j 2 V_j F_ij r^2 / (r^2 + 0.01 h^2) (u_i - u_j), u_i = 0 at the origin, V_j = 1
        lap = np.sum(2.0 * F * r[m] ** 2 / (r[m] ** 2 + 0.01 * h * h) * (-q[m, 2] ** 2 / 2.0))
        assert lap == pytest.approx(want, abs=1e-4), shift


@pytest.mark.parametrize("k", [1.0, 0.8])
def test_huppert_bulk_speed_against_continuity(k):
    """``bulk_speed`` against the similarity solution's kinematics, not its own formula: a fixed-area
    current that keeps its shape while x_N grows as t^(1/5) stretches uniformly, so mass conservation
    alone gives the depth-mean velocity u_bar = (x / x_N) dx_N/dt = x / (5 t); with the lubrication
    profile in z (3 u_bar (h z - z^2 / 2) / h^2) and speeds scaled by k, the ratio is k and the
    particles' top follows the similarity shape."""
    from validation import huppert_bm1 as c
    from scipy.integrate import quad
    r0, t = 0.02, 20.0
    quad_shape = quad(lambda y: (1.0 - y * y) ** (1.0 / 3.0), 0.0, 1.0)[0]
    x, hs, xn, hc = _similarity_lattice(c, r0, t)
    ub = x[:, 0] / (5.0 * t)
    z = x[:, 2]
    v = np.zeros_like(x)
    v[:, 0] = k * 3.0 * ub * (hs * z - 0.5 * z * z) / hs ** 2
    m = np.full(len(x), c.RHO * r0 ** 3)
    ratio, shape = c.bulk_speed(x, v, m, r0)
    assert abs(ratio - k) < 0.02 * k, ratio
    assert abs(shape - 1.0) < 0.03, shape
    assert abs(quad_shape - 0.841309) < 1e-6


def _similarity_lattice(c, r0, t):
    """Particles on a cubic lattice of spacing r0 under Huppert's similarity profile at time t [s]
    (the one-sided current's area c.A, the slab 6 r0 wide in y), and h(x) at each of them."""
    xn = float(c.huppert_front(t))
    hc = c.A / (c.I_SHAPE * xn)
    pts, hs = [], []
    for xc in np.arange(-xn + 0.5 * r0, xn, r0):
        hh = hc * (1.0 - (xc / xn) ** 2) ** (1.0 / 3.0)
        for zc in np.arange(0.5 * r0, hh, r0):
            for yc in np.arange(0.5 * r0, 6 * r0, r0):
                pts.append((xc, yc, zc))
                hs.append(hh)
    return np.array(pts), np.array(hs), xn, hc


def test_huppert_layer_drive_against_a_direct_stokes_integration():
    """``layer_drive``'s flux weighting against the flow the drive produces, integrated directly: for
    a drive f(z) = 2 g |h_x| below h / 2 and 0 above, nu u'' = -f with u(0) = 0, u'(h) = 0 is
    integrated twice on a fine grid (no reciprocity argument) and its flux set against the uniform
    drive's; the diagnostic must give that ratio (0.625 in the continuum), 1 for the uniform drive,
    and the per-layer drive and speed ratios it was given. Using h^2 instead of h z - z^2 / 2 as the
    weight, dropping the sign of x, or binning the layers by 2 r0 turns it red."""
    from validation import huppert_bm1 as c
    r0, t = 0.01, 20.0
    x, hs, xn, hc = _similarity_lattice(c, r0, t)
    m = np.full(len(x), c.RHO * r0 ** 3)
    e = np.abs(x[:, 0]) / xn
    unit = c.G * hc * 2.0 * e / (3.0 * xn) * (1.0 - e * e) ** (-2.0 / 3.0)  # g |h_x| [m/s^2]
    sg = np.sign(x[:, 0])
    z = x[:, 2]
    u_lub = unit / c.NU * (hs * z - 0.5 * z * z)
    a = np.zeros_like(x)
    v = np.zeros_like(x)
    a[:, 0] = sg * unit
    v[:, 0] = sg * 0.7 * u_lub
    flux, drive, speed = c.layer_drive(x, v, a, m, r0)
    # the diagnostic's own x_N and h_c (from the lattice's extent and mass) differ from the law's by ~1e-4
    assert flux == pytest.approx(1.0, abs=1e-3)
    assert np.allclose(drive, 1.0, rtol=1e-3) and np.allclose(speed, 0.7, rtol=1e-3)
    # the step drive, integrated directly on a fine grid in units of g |h_x| h^2 / nu
    zz = np.linspace(0.0, 1.0, 200001)
    f = np.where(zz < 0.5, 2.0, 0.0)
    tail = np.concatenate([np.cumsum((f[1:] + f[:-1])[::-1] * 0.5 * (zz[1] - zz[0]))[::-1], [0.0]])  # u' = int_z^1 f
    u = np.concatenate([[0.0], np.cumsum(0.5 * (tail[1:] + tail[:-1]) * (zz[1] - zz[0]))])
    q_step = np.trapezoid(u, zz)
    assert q_step / (1.0 / 3.0) == pytest.approx(0.625, abs=1e-4)  # against the uniform drive's flux 1/3
    a[:, 0] = sg * unit * np.where(z < 0.5 * hs, 2.0, 0.0)
    flux, drive, speed = c.layer_drive(x, v, a, m, r0)
    assert flux == pytest.approx(q_step / (1.0 / 3.0), abs=1e-3)  # the lattice's discrete layers: ~4e-5
    assert np.allclose(drive, 2.0, rtol=1e-3)  # the wall layers lie below h / 2 everywhere in the band
    # the layers: a drive of (1 + k) in layer k (k r0 <= z < (k + 1) r0) comes back per layer
    a[:, 0] = sg * unit * (1.0 + np.floor(z / r0))
    flux, drive, speed = c.layer_drive(x, v, a, m, r0)
    assert np.allclose(drive, 1.0 + np.arange(c.N_LAYERS), rtol=1e-3)
