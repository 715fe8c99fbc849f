"""State transition (Algorithm 1, intended semantics): solidify, melt, hysteresis band, solid lava as
a boundary for fluid lava, counts in the diagnostics, scene errors."""
import numpy as np
import pytest

from tests.scenes import tank_with_phase, tiny_dam
from volcano_sph import scene as sc
from volcano_sph.solver import Solver


def _set_T(s, fn):
    """Sets fluid temperatures from a function of position (device arrays are numpy on the CPU)."""
    s.f["T"][:] = fn(s.f["x"])


def test_cooled_block_solidifies_and_stops_then_melts_when_reheated():
    s = Solver(tank_with_phase())
    s.step()
    assert np.all(s.f["phase"] == 0)
    _set_T(s, lambda x: np.full(len(x), 1300.0))  # below T_solidify
    s.step()
    assert np.all(s.f["phase"] == 1)
    x0 = s.fluid_host(["x"])["x"].copy()
    for _ in range(20):
        s.step()
    h = s.fluid_host(["x", "v"])
    assert np.array_equal(h["x"], x0) and np.all(h["v"] == 0.0)  # frozen
    _set_T(s, lambda x: np.full(len(x), 1450.0))  # above T_melt
    s.step()
    assert np.all(s.f["phase"] == 0)
    for _ in range(5):
        s.step()
    assert not np.array_equal(s.fluid_host(["x"])["x"], x0)  # moving again


def test_particles_inside_the_band_keep_their_state():
    s = Solver(tank_with_phase())
    n = s.n_fluid
    _set_T(s, lambda x: np.where(x[:, 2] < 0.1, 1300.0, 1450.0))  # lower part solid, upper fluid
    s.step()
    solid0 = s.fluid_host(["phase"])["phase"].copy()
    assert 0 < solid0.sum() < n
    _set_T(s, lambda x: np.full(len(x), 1375.0))  # everybody inside the band
    for _ in range(30):
        s.step()
        assert np.array_equal(s.fluid_host(["phase"])["phase"], solid0)
    assert s.diag["n_intermediate"][-1] == n - s.diag["n_solid"][-1]
    assert s.diag["n_solid"][-1] == solid0.sum()


def test_conductivity_interpolated_linearly_in_the_band():
    s = Solver(tank_with_phase(**{"effects.phase": {"T_solidify": 1350.0, "T_melt": 1400.0, "k_solid": 3.0,
                                                    "k_liquid": 1.0}, "solver.dt_fixed": 1e-9}))
    T = np.linspace(1300.0, 1450.0, s.n_fluid)
    s.f["T"][:] = T
    s.backend.phase_update(s.f["T"], s.f["phase"], s.f["k"], 1350.0, 1400.0, 3.0, 1.0, s.s["melted"])
    k = s.f["k"]
    want = np.interp(T, [1350.0, 1400.0], [3.0, 1.0])
    assert np.allclose(k, want, rtol=0, atol=1e-12)


def test_solid_lava_is_a_boundary_for_fluid_lava():
    s = Solver(tank_with_phase())
    _set_T(s, lambda x: np.where(x[:, 2] < 0.05, 1300.0, 1450.0))  # a 2-layer solid floor
    for _ in range(300):
        s.step()
    h = s.fluid_host(["x", "phase", "v"])
    solid, fluid = h["phase"] == 1, h["phase"] == 0
    assert solid.sum() == 128 and np.all(h["v"][solid] == 0.0)
    assert h["x"][fluid, 2].min() > h["x"][solid, 2].max()  # nobody passed into the solid floor
    assert np.all(np.isfinite(h["x"]))


def test_phase_scene_errors():
    with pytest.raises(sc.SceneError, match=r"effects.phase.T_melt: must be > effects.phase.T_solidify"):
        tank_with_phase(**{"effects.phase": {"T_solidify": 1400.0, "T_melt": 1300.0}})
    with pytest.raises(sc.SceneError, match=r"effects.phase: the state transition needs"):
        tiny_dam(**{"effects.phase": {}})
    assert "phase" not in Solver(tiny_dam()).f


def test_remelting_is_counted():
    s = Solver(tank_with_phase(**{"effects.phase": {"T_solidify": 1350.0, "T_melt": 1400.0}, "solver.dt_fixed": 1e-9}))
    s.f["T"][:] = 1300.0
    s.step()  # all solid
    assert s.diag["n_solid"][-1] == s.n_fluid and s.diag["n_melted"][-1] == 0
    s.f["T"][: s.n_fluid // 2] = 1450.0
    s.step()
    assert s.diag["n_melted"][-1] == s.n_fluid // 2
    s.step()
    assert s.diag["n_melted"][-1] == 0  # a transition is counted once
