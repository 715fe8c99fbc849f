"""Periodic domains (``[domain] periodic``): the minimum-image neighbour search inside the solver.

The neighbour search itself is checked against cKDTree with ``boxsize`` in test_neighbors.py; here
the physics across the seams: a full periodic lattice is exactly at rest density, the density of a
disordered box does not depend on where the seams lie, a flowing periodic box conserves momentum and
keeps every particle inside, and the transient Poiseuille flow of Morris 1997 comes out of the whole
solver step in a periodic channel.
"""
import numpy as np
import pytest

from tests.scenes import tiny_periodic
from volcano_sph import scene as sc
from volcano_sph.solver import Solver, initial_state

BOX = """
name = "periodic_box"
[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
periodic = [true, true, true]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
dt_max = 0.002
[material]
viscosity = 0.01
[effects.viscosity]
model = "morris1997"
wall = "free_slip"
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
"""


def _density(solver):
    b, f = solver.backend, solver.f
    solver._neighbour_search()
    b.density(f["x"], f["m"], solver.nb, solver.bnd, solver.h, solver.s["rho"])
    pid = b.to_host(f["pid"])
    rho = np.empty(len(pid))
    rho[pid] = b.to_host(solver.s["rho"])
    return rho


def test_full_periodic_lattice_is_at_rest_density_and_stays_at_rest():
    s = Solver(sc.loads(BOX))
    rho = _density(s)
    assert np.abs(rho / s.rho0 - 1).max() < 1e-12  # every particle sees the whole lattice
    for _ in range(10):
        d = s.step()
    assert d["v_max"] < 1e-10 and d["n_clamped"] == 0
    # the same box without the periodic seams: the faces are under-dense (the test can tell)
    rho_open = _density(Solver(sc.loads(BOX, {"domain.periodic": [False, False, False]})))
    assert rho_open.min() / 1000.0 < 0.9


def test_density_does_not_depend_on_where_the_seams_lie():
    scene = sc.loads(BOX, {"solver.jitter": 0.25})
    st = initial_state(scene)
    rho_a = _density(Solver(scene, state=st))
    x = st.fluid["x"]
    st.fluid["x"] = np.mod(x + np.array([0.137, 0.291, 0.053]), 0.4)  # every seam moves through the fluid
    rho_b = _density(Solver(scene, state=st))
    assert np.abs(rho_a - rho_b).max() < 1e-9 * rho_a.max()
    assert rho_a.std() > 1e-3 * rho_a.mean()  # disordered: the comparison is not trivial


def test_flowing_periodic_box_conserves_momentum_and_wraps():
    scene = sc.loads(BOX, {"solver.jitter": 0.1})
    scene.fluid[0].upper = [0.4, 0.4, 0.2]  # a slab with free surfaces, periodic in z across the gap too
    scene.fluid[0].velocity = [1.5, -0.7, 0.4]
    s = Solver(scene)
    m = s.backend.to_host(s.f["m"])
    P0 = (m[:, None] * s.backend.to_host(s.f["v"])).sum(axis=0)
    x0 = s.fluid_host(["x"])["x"].copy()
    for _ in range(40):
        d = s.step()
        assert d["n_clamped"] == 0
    h = s.fluid_host(["x", "v"])
    P = (m[:, None] * h["v"]).sum(axis=0)
    assert np.abs(P - P0).max() < 1e-10 * np.abs(P0).max()  # pair forces antisymmetric across the seams
    assert s.n_fluid == len(x0)
    assert np.all((h["x"] >= 0.0) & (h["x"] < 0.4))
    assert np.sum(np.abs(h["x"] - x0) > 0.2) > 20  # particles did cross the faces (and were wrapped)
    assert d["rho_err_max"] < 0.05  # no hole or pile-up at a seam


def test_periodic_layer_on_a_floor_runs_with_every_pair_stage():
    """Heat (fluid-fluid, fluid-wall, in the wall), collision and friction, XSPH across the seams."""
    s = Solver(tiny_periodic(**{"effects.collision": {"epsilon": 0.9}, "effects.friction": {"coefficient": 0.3},
                                "effects.xsph": {"epsilon": 0.05}}))
    T0 = s.fluid_host(["T"])["T"].copy()
    for _ in range(25):
        d = s.step()
        assert d["n_clamped"] == 0
    h = s.fluid_host(["x", "T"])
    assert np.all(np.isfinite(h["x"])) and h["x"][:, 2].min() > 0.0  # nobody fell through the floor
    assert np.all((h["x"][:, :2] >= 0.0) & (h["x"][:, :2] < [0.4, 0.3]))
    assert h["T"].min() < T0.min() - 1.0 and h["T"].max() <= T0.max() + 1e-9  # cooled by the floor, bounded


@pytest.mark.parametrize("override, match", [
    ({"domain.upper": [0.25, 0.4, 0.4]}, r"domain.periodic\[0\].*>= 3 h"),
    ({"domain.periodic": [1, 0, 0]}, r"domain.periodic: must be a list of 3 booleans"),
    ({"domain.periodic": [True, False]}, r"domain.periodic: must be a list of 3 booleans"),
])
def test_bad_periodic_settings_name_the_key(override, match):
    with pytest.raises(sc.SceneError, match=match):
        sc.loads(BOX, override)


def test_smoke_is_refused_in_a_periodic_domain():
    with pytest.raises(sc.SceneError, match="effects.smoke: not available with a periodic domain"):
        tiny_periodic(**{"effects.smoke": {"T_smoke": 1300.0}})


def test_poiseuille_from_the_whole_solver_step_in_a_periodic_channel():
    """Morris 1997 transient Poiseuille, r0 = L/10, particles moving, PCISPH on: RMS error against the
    series at 0.05 s and 0.5 s below 1 % and 2 % of u_max (validation/poiseuille_morris1997.py)."""
    from validation import poiseuille_morris1997 as case
    r0 = case.L / 10
    out, _, _ = case._run(r0, 0.125 * r0 ** 2 / case.NU, 0.5, "solver", [0.05, 0.5])
    assert out[0.05][0] < 0.01 and out[0.5][0] < 0.02, out
