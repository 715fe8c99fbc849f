"""Heat transfer (eq 4-5): Laplacian consistency, exact energy conservation, maximum principle,
zero flux at uniform temperature across a conductivity jump, allocation only when asked."""
import numpy as np
import pytest

from tests.scenes import tiny_dam, tiny_hot_dam
from volcano_sph import scene as sc
from volcano_sph.solver import Solver

BLOCK = """
[domain]
lower = [-0.1, -0.1, -0.1]
upper = [0.3, 0.3, 0.3]
gravity = [0, 0, 0]
[solver]
particle_spacing = {r0}
[effects.conduction]
[[fluid]]
lower = [0, 0, 0]
upper = [0.2, 0.2, 0.2]
"""


def thermal_energy(s):
    """sum m c T over fluid + sum rho_b c_b V_b T_b over boundary [J]."""
    e = next(e for e in s.effects if e.key == "conduction")
    h = s.fluid_host(["T", "m"])
    total = float(np.sum(h["m"] * e.c * h["T"]))
    if s.n_boundary:
        total += float(np.sum(e.rho_b * e.c_b * s.backend.to_host(s.bnd["Vb"]) * s.backend.to_host(s.bnd["T"])))
    return total


@pytest.mark.parametrize("r0", [0.02, 0.01])
def test_sph_laplacian_of_quadratics_on_a_lattice(r0):
    # lap(x^2) = 2 and lap(|x|^2) = 6: the raw pair sum is 0.84 % low at both spacings (the 0.01 h^2
    # regulariser, scale invariant on a lattice); with the effect's lattice factor it is exact
    s = Solver(sc.loads(BLOCK.format(r0=r0)))
    s._neighbour_search()
    b, f = s.backend, s.f
    b.density(f["x"], f["m"], s.nb, s.bnd, s.h, s.s["rho"])
    x = f["x"]
    inner = np.all((x > 0.06) & (x < 0.14), axis=1)
    for T, lap in [(x[:, 0] ** 2, 2.0), ((x ** 2).sum(axis=1), 6.0)]:
        f["T"][:] = T
        b.heat_rate(f["x"], f["m"], s.s["rho"], f["T"], f["k"], s.nb, s.bnd, s.h, 0, s.s["q"],
                    np.zeros(max(s.nb[3].shape[0], 1)))
        est = s.s["q"][inner] / f["k"][inner]
        assert 0.005 < np.max(np.abs(est / lap - 1.0)) < 0.012  # the raw bias, as documented
        lam = s.effects[0].lap_factor
        assert np.max(np.abs(lam * est / lap - 1.0)) < 1e-9


@pytest.mark.parametrize("form", ["cleary1999", "paper"])
def test_energy_conserved_to_round_off_and_maximum_principle(form):
    s = Solver(tiny_hot_dam(**{"effects.conduction": {"form": form, "boundary_conductivity": 20.0}}))
    e0 = thermal_energy(s)
    lo, hi = 300.0, 1400.0
    for _ in range(1000):
        s.step()
    drift = abs(thermal_energy(s) - e0) / e0
    assert drift <= 1e-10, drift
    T, Tb = s.fluid_host(["T"])["T"], s.state().boundary["T"]
    assert T.min() < hi - 50.0 and Tb.max() > lo + 1.0  # heat did flow
    if form == "cleary1999":  # the paper form has no maximum principle across a k jump (next test)
        assert T.min() >= lo - 1e-9 and T.max() <= hi + 1e-9
        assert Tb.min() >= lo - 1e-9 and Tb.max() <= hi + 1e-9


def test_uniform_temperature_across_a_conductivity_jump_stays_uniform_for_cleary_not_for_eq5():
    out = {}
    for form in ("cleary1999", "paper"):
        sc_ = tiny_dam(**{"effects.conduction": {"form": form, "boundary_conductivity": 2.0},
                          "material.conductivity": 50.0})
        sc_.fluid[0].temperature = 1000.0
        sc_.boundary[0].temperature = 1000.0
        s = Solver(sc_)
        for _ in range(20):
            s.step()
        T = np.concatenate([s.fluid_host(["T"])["T"], s.state().boundary["T"]])
        out[form] = np.max(np.abs(T - 1000.0))
    assert out["cleary1999"] == 0.0  # exactly: every pair difference is zero
    assert out["paper"] > 1.0  # eq 5 as printed drives 2 (k_j - k_i) T between the materials


def test_thermal_fields_allocated_only_with_conduction():
    s = Solver(tiny_dam())
    assert "T" not in s.f and "k" not in s.f and "q" not in s.s and "T" not in s.bnd
    assert "heat" not in s.stage_names
    h = Solver(tiny_hot_dam())
    assert {"T", "k"} <= set(h.f) and "q" in h.s and "T" in h.bnd and "heat" in h.stage_names


def test_thermal_scene_errors_name_the_key():
    with pytest.raises(sc.SceneError, match=r"effects.conduction.form"):
        tiny_dam(**{"effects.conduction": {"form": "fourier"}})
    with pytest.raises(sc.SceneError, match=r"material.heat_capacity"):
        tiny_dam(**{"material.heat_capacity": 0.0})
    with pytest.raises(sc.SceneError, match=r"fluid\[0\].temperature|fluid.0.temperature"):
        sc.loads(BLOCK.format(r0=0.02).replace('upper = [0.2, 0.2, 0.2]', 'upper = [0.2, 0.2, 0.2]\ntemperature = -5.0'))


def _cooling_block(**cool):
    text = BLOCK.format(r0=0.02) + "[effects.cooling]\n" + "".join(f"{k} = {v}\n" for k, v in cool.items())
    sc_ = sc.loads(text.replace("[effects.conduction]", "[effects.conduction]\n"), {"material.conductivity": 0.0})
    sc_.fluid[0].temperature = 1400.0
    return sc_


def test_air_cooling_removes_the_surface_heat_loss_exactly():
    s = Solver(_cooling_block(T_air=300.0, h_conv=50.0, emissivity=0.9))
    e0 = thermal_energy(s)
    r = s.step()
    rho = s.fluid_host(["rho"])["rho"]
    surf = rho < 0.9 * 1000.0
    assert 0 < surf.sum() < len(rho)  # faces and edges of the block, not its interior
    A, T = 0.02 ** 2, 1400.0
    q = A * (50.0 * (T - 300.0) + 0.9 * 5.670374419e-8 * (T ** 4 - 300.0 ** 4))
    expected = -q * r["dt"] * surf.sum()
    assert abs((thermal_energy(s) - e0) - expected) <= 1e-9 * abs(expected)
    T1 = s.fluid_host(["T"])["T"]
    assert np.all(T1[~surf] == 1400.0) and np.all(T1[surf] < 1400.0)


def test_air_cooling_never_passes_the_air_temperature():
    # with dt = 0.05 s one explicit step would remove A h dt / (m c) ~ 2x the excess temperature:
    # without the limit the surface would overshoot below the air temperature
    sc_ = _cooling_block(T_air=1399.9, h_conv=1e6, emissivity=1.0)
    sc_.solver.dt_fixed = 0.05
    s = Solver(sc_)
    for _ in range(5):
        s.step()
    T = s.fluid_host(["T"])["T"]
    assert T.min() == 1399.9 and T.max() == 1400.0


def test_boundary_active_set_gives_the_full_update_and_skips_far_rock(tmp_path):
    # the heat stage's active set (physics/conduction_cleary1999.py) against every boundary
    # particle every step: same temperatures; far walls skipped; exact resume with its flags
    from tests.scenes import tiny_hot_dam
    from volcano_sph.state import ParticleState
    full = {"effects.conduction": {"boundary_conductivity": 20.0, "active_set": False}}
    a, b = Solver(tiny_hot_dam()), Solver(tiny_hot_dam(**full))
    for _ in range(30):
        a.step()
        b.step()
    ta, tb = a.state().boundary["T"], b.state().boundary["T"]
    assert tb.max() > 300.0 + 0.1  # the walls heated up (0.58 K in 30 steps)
    assert np.allclose(ta, tb, rtol=0, atol=1e-9), np.abs(ta - tb).max()
    assert np.allclose(a.fluid_host(["T"])["T"], b.fluid_host(["T"])["T"], rtol=0, atol=1e-9)
    n_act = np.asarray(a.diag["n_heat_boundary"])
    assert n_act[0] == a.n_boundary and 0 < n_act[-1] < 0.8 * a.n_boundary, (n_act[-1], a.n_boundary)
    # exact resume: the flags travel in the checkpoint
    c = Solver(tiny_hot_dam())
    for _ in range(15):
        c.step()
    c.state().save(tmp_path / "ck.npz")
    d = Solver(tiny_hot_dam(), state=ParticleState.load(tmp_path / "ck.npz"))
    for _ in range(15):
        d.step()
    assert np.array_equal(d.state().boundary["T"], ta) and np.array_equal(d.fluid_host(["T"])["T"],
                                                                        a.fluid_host(["T"])["T"])
