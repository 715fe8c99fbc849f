"""Thermal hard cases (quick versions of cases/stress_*.toml): thermal shock, a 1e8 viscosity
contrast, repeated melt/solidify cycles. No NaN, temperatures in bounds, no leaks, dt above floor."""
from pathlib import Path

import numpy as np

from tests.scenes import tank_with_phase
from volcano_sph import scene as sc
from volcano_sph.solver import Solver

CASES = Path(__file__).resolve().parents[1] / "cases"
WALL_OUT_LO, WALL_OUT_HI = [-0.1, -0.1, -0.1], [0.7, 0.4, 10.0]  # outer faces of 2 layers of 0.05 m


def _run(case, t_end, **ov):
    s = Solver(sc.load(CASES / case, {"solver.particle_spacing": 0.05, "solver.end_time": t_end, **ov}))
    while s.t < t_end - 1e-12:
        r = s.step()
        assert np.isfinite(r["v_max"])
    return s


def _inside(x, lo, hi):
    return np.all((x > np.asarray(lo)) & (x < np.asarray(hi)))


def test_thermal_shock_1500K_lava_on_300K_rock():
    s = _run("stress_thermal_shock.toml", 0.5)
    h = s.fluid_host(["x", "T", "mu"])
    Tb = s.state().boundary["T"]
    assert np.all(np.isfinite(h["x"])) and _inside(h["x"], WALL_OUT_LO, WALL_OUT_HI)
    assert 300.0 - 1e-9 <= min(h["T"].min(), Tb.min()) and max(h["T"].max(), Tb.max()) <= 1500.0 + 1e-9
    assert min(s.diag["dt"]) >= 1e-4
    assert h["T"].min() < 1400.0 and Tb.max() > 301.0  # the shock did act
    assert max(s.diag["n_solid"]) > 0  # lava touching the rock solidified


def test_viscosity_contrast_1e8_keeps_dt():
    s = Solver(sc.load(CASES / "stress_viscosity_contrast.toml", {"solver.particle_spacing": 0.05}))
    s.step()
    mu = s.fluid_host(["mu"])["mu"]
    assert mu.max() / mu.min() >= 1e7
    explicit_dt = 0.125 * 2700.0 * (0.5 * s.h) ** 2 / mu.max()
    assert explicit_dt < 1e-6  # what the explicit form would need
    while s.t < 0.3:
        r = s.step()
        assert np.isfinite(r["v_max"]) and r["cg_residual"] <= 1e-6
    h = s.fluid_host(["x", "T"])
    assert min(s.diag["dt"]) >= 1e-4
    assert 1250.0 - 1e-9 <= h["T"].min() and h["T"].max() <= 1800.0 + 1e-9
    assert _inside(h["x"], WALL_OUT_LO, WALL_OUT_HI)


def test_three_melt_solidify_cycles():
    s = Solver(tank_with_phase(**{"effects.viscosity": {"model": "seeton2006", "preset": "basalt_fuji1707",
                                                        "mu_max": 1e8, "integration": "implicit",
                                                        "wall": "no_slip"}}))
    for cycle in range(3):
        s.f["T"][:] = 1300.0  # below T_solidify: all solid
        for _ in range(15):
            s.step()
        assert np.all(s.f["phase"] == 1), cycle
        s.f["T"][:] = 1450.0  # above T_melt: all fluid again
        for _ in range(15):
            r = s.step()
            assert np.isfinite(r["v_max"])
        assert np.all(s.f["phase"] == 0), cycle
    h = s.fluid_host(["x"])
    assert np.all(np.isfinite(h["x"])) and _inside(h["x"], [0, 0, 0], [0.2, 0.2, 0.4])
    assert min(s.diag["dt"]) >= s.scene.solver.dt_min
