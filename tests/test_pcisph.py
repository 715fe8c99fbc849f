"""PCISPH physics: compression bounded by eta, hydrostatic pressure, stability, reproducibility."""
import math

import numpy as np
import pytest

from tests.scenes import TANK, tiny_dam
from volcano_sph import scene as sc
from volcano_sph.solver import Solver, run
from volcano_sph.state import ParticleState



def inside_box(x, lo, hi, tol):
    return np.all((x > np.asarray(lo) - tol) & (x < np.asarray(hi) + tol), axis=1)


def test_delta_and_mass_from_prototype():
    s = Solver(tiny_dam())
    # interior particle on the initial lattice has exactly rest density
    s.step()
    rho = s.backend.to_host(s.s["rho"])
    assert np.max(np.abs(np.sort(rho)[len(rho) // 2] - 1000.0)) < 20.0
    assert s.delta_unit > 0


def sph_density(s):
    """Density of every fluid particle at its committed position, eq 7 summed here over fresh
    neighbours (cKDTree, r < h), with the Akinci volumes V_b = 1 / sum_k W_bk recomputed the same
    way (gamma, the layer calibration, taken from the solver). Returns (rho, psi)."""
    from scipy.spatial import cKDTree
    from volcano_sph.kernels import KERNELS
    W = np.vectorize(KERNELS[s.scene.solver.kernel][0])
    h, rho0 = s.h, s.rho0

    def pair_sum(ta, tb, weight, out, self_pairs):
        P = ta.sparse_distance_matrix(tb, h, output_type="ndarray")
        keep = (P["i"] != P["j"]) if self_pairs else np.ones(len(P), bool)
        keep &= P["v"] < h
        np.add.at(out, P["i"][keep], weight[P["j"][keep]] * W(P["v"][keep], h))

    xb = s.bnd_host["x"]
    tb = cKDTree(xb)
    ksum = np.full(len(xb), float(W(0.0, h)))
    pair_sum(tb, tb, np.ones(len(xb)), ksum, True)
    psi = s.bnd_host["gamma"] * rho0 / ksum
    f = s.fluid_host(["x", "m"])
    tf = cKDTree(f["x"])
    rho = f["m"] * W(0.0, h)
    pair_sum(tf, tf, f["m"], rho, True)
    pair_sum(tf, tb, psi, rho, False)
    return rho, psi


@pytest.mark.parametrize("norm,eta", [("max", 0.003), ("mean", 0.001)])
def test_committed_state_compression_below_eta(norm, eta):
    """The compression of the state each step commits, recomputed from its positions (not the loop's
    own predicted error), stays within eta wherever the iteration cap was not hit. eta is chosen so
    that the bound binds (steps need up to 14 iterations). Measured over 60 steps: max realised /
    eta = 1.0042 (max norm, eta 0.003) and 0.99998 (mean, 0.001); realised / predicted <= 1.009
    (neighbours entering during the step). The bound 1.02 eta fails if the prediction loop sees
    the walls 1 % too light (a stale or uncalibrated psi_b): 2.3 / 2.0 eta (12.5 / 11.8 at 10 %)."""
    s = Solver(tiny_dam(**{"solver.max_density_error": eta, "solver.error_norm": norm}))
    worst, iters = 0.0, []
    for _ in range(60):
        r = s.step()
        rho, psi = sph_density(s)
        e = np.maximum(rho / s.rho0 - 1.0, 0.0)  # compression error of pressure_pcisph2009.compression_i
        e = e.max() if norm == "max" else e.mean()
        if not r["cap_hit"]:
            worst = max(worst, e / eta)
        iters.append(r["iterations"])
    assert np.allclose(psi, s.bnd_host["psi"], rtol=1e-12, atol=0)  # the Akinci volumes, independently
    assert worst <= 1.02, worst
    assert worst > 0.9 and max(iters) > s.scene.solver.min_iterations + 3  # the bound was binding


def _tank_after(steps, **ov):
    s = Solver(sc.loads(TANK, ov))
    for _ in range(steps):
        r = s.step()
        assert math.isfinite(r["v_max"])
    return s, s.fluid_host(["x", "v", "p"])


def test_hydrostatic_tank_pressure_and_no_wall_penetration():
    s, h = _tank_after(400)  # 0.8 s
    x, p = h["x"], h["p"]
    r0 = 0.025
    z_top = np.max(x[:, 2]) + 0.5 * r0
    bottom = x[:, 2] < 2 * r0
    expected = 1000.0 * 9.81 * (z_top - x[bottom, 2])
    rel = abs(np.mean(p[bottom]) - np.mean(expected)) / np.mean(expected)
    assert rel < 0.05, rel  # the 2% criterion is checked at finer resolution in validation
    # nobody crosses an inner wall face into the boundary layers (they did before the wall
    # constraint: the first layer sank to the face and beyond)
    assert np.all(inside_box(x, [0, 0, 0], [0.2, 0.2, 0.4], 0.0)), np.min(x, axis=0)
    # pressure peaks stay near the hydrostatic scale (they were 3-10x rho g H)
    assert np.max(p) < 2.0 * 1000.0 * 9.81 * z_top


def test_xsph_removes_relative_motion_and_conserves_momentum():
    from volcano_sph.backends.cpu import CPUBackend
    from volcano_sph.sampling import lattice_block
    from scipy.spatial import cKDTree
    r0, h = 0.02, 0.04
    x = lattice_block([0, 0, 0], [0.2, 0.2, 0.2], r0)
    n = len(x)
    rng = np.random.default_rng(1)
    m = np.full(n, 1000.0 * r0 ** 3)
    rho = np.full(n, 1000.0)
    tree = cKDTree(x)
    lists = [sorted(set(tree.query_ball_point(p, h * (1 - 1e-12))) - {i}) for i, p in enumerate(x)]
    start = np.concatenate([[0], np.cumsum([len(l) for l in lists])]).astype(np.int64)
    idx = np.concatenate(lists).astype(np.int64)
    b = CPUBackend("cubic_spline")
    nb = (start, idx)
    # a uniform velocity is left alone
    a = np.zeros((n, 3))
    b.xsph(x, np.tile([1.0, -2.0, 0.5], (n, 1)), m, rho, nb, h, 0.05 / 1e-3, a)
    assert np.abs(a).max() < 1e-9
    # random motion: total momentum kept, relative kinetic energy removed
    v = rng.normal(size=(n, 3))
    a = np.zeros((n, 3))
    b.xsph(x, v, m, rho, nb, h, 0.05 / 1e-3, a)
    assert np.abs((m[:, None] * a).sum(axis=0)).max() < 1e-9 * np.abs(m[:, None] * a).sum()
    v1 = v + 1e-3 * a
    ke = lambda u: 0.5 * (m[:, None] * (u - u.mean(axis=0)) ** 2).sum()
    assert ke(v1) < 0.97 * ke(v)


def test_dam_break_conserves_particles_and_stays_in_tank():
    scene = tiny_dam(**{"solver.end_time": 0.4})
    s = Solver(scene)
    m0 = s.backend.to_host(s.f["m"]).sum()
    while s.t < 0.4:
        s.step()
    h = s.fluid_host(["x", "v", "m"])
    assert h["m"].sum() == m0  # mass exact
    assert np.all(np.isfinite(h["x"])) and np.all(np.isfinite(h["v"]))
    # no leak: nobody crosses the outer face of the 2 wall layers (2 r0 = 0.1 m outside the inner face)
    assert np.all(inside_box(h["x"], [-0.1, -0.1, -0.1], [0.6, 0.3, 10.0], 0.0))
    assert s.n_clamped_total == 0
    assert np.all(np.asarray(s.diag["rho_err_max"]) < 0.2)


def test_same_seed_same_result_and_exact_resume(tmp_path):
    scene = tiny_dam(**{"solver.jitter": 0.1, "solver.seed": 7})
    a = Solver(scene)
    for _ in range(12):
        a.step()
    b = Solver(scene)
    for _ in range(6):
        b.step()
    b.state().save(tmp_path / "ck.npz")
    c = Solver(scene, state=ParticleState.load(tmp_path / "ck.npz"))
    for _ in range(6):
        c.step()
    ha, hc = a.fluid_host(["x", "v", "p"]), c.fluid_host(["x", "v", "p"])
    for k in ha:
        assert np.array_equal(ha[k], hc[k]), k  # bit for bit on the CPU
    assert a.t == c.t and a.step_count == c.step_count


def test_stress_dam_break_near_cfl_quick():
    # dt forced at ~0.9 of r0/v_max (no adaptive shrink): must finish without NaN, no leaks
    scene = tiny_dam(**{"solver.dt_fixed": 0.009, "solver.end_time": 0.5})
    s = Solver(scene)
    while s.t < 0.5 - 1e-12:
        s.step()
    h = s.fluid_host(["x", "v"])
    assert np.all(np.isfinite(h["x"]))
    vmax = np.max(s.diag["v_max"])
    assert vmax * 0.009 / 0.05 > 0.3  # it really ran near the CFL limit (Courant number)


def test_stress_dam_break_near_cfl_no_leak():
    s = Solver(tiny_dam(**{"solver.dt_fixed": 0.009, "solver.end_time": 0.5}))
    while s.t < 0.5 - 1e-12:
        s.step()
    h = s.fluid_host(["x"])
    assert np.all(inside_box(h["x"], [-0.1, -0.1, -0.1], [0.6, 0.3, 10.0], 0.0))


def test_dam_break_no_penetration_of_inner_wall_face():
    s = Solver(tiny_dam(**{"solver.end_time": 0.4}))
    while s.t < 0.4:
        s.step()
    h = s.fluid_host(["x"])
    assert np.all(inside_box(h["x"], [0, 0, 0], [0.5, 0.2, 10.0], 1e-9))


def test_stress_hydrostatic_long_quick():
    # the short CI version of cases/stress_hydrostatic_long.toml (which holds 6,000 steps): 2000 steps
    # (4 s) with the scene's XSPH (eps = 0.05) and jittered start. At the physical viscosity alone
    # the motion left by the start lattice rearranging under load stays ~0.1 m/s, and on the exact
    # cubic lattice XSPH alone sees bursts to 0.06 m/s (measured; physics/xsph_monaghan1989.py).
    s, h = _tank_after(2000, **{"effects.xsph": {"epsilon": 0.05}, "solver.jitter": 0.1, "solver.seed": 1})
    d = s.diag
    vmax = np.asarray(d["v_max"])
    assert vmax[-500:].max() < 0.03, vmax[-500:].max()  # at rest: < 2 % of sqrt(g H) = 1.7 m/s
    # no energy pumped in: the kinetic energy late in the run is not above its level after loading
    ke = 0.5 * s.mass * vmax ** 2  # upper bound per particle [J]
    assert np.max(ke[-500:]) <= 2.0 * np.max(ke[200:500])
    assert np.max(ke[-250:]) <= 2.0 * np.max(ke[-500:-250]) + 1e-9  # not growing again
    assert max(d["rho_err_max"][-500:]) < 0.05
    assert np.all(inside_box(h["x"], [0, 0, 0], [0.2, 0.2, 0.4], 0.0))  # no wall penetration, no leak
    assert s.n_clamped_total == 0


def test_run_writes_readable_netcdf(tmp_path):
    import xarray as xr
    scene = tiny_dam(**{"solver.end_time": 0.06})
    run(scene, tmp_path, progress=False)
    p = xr.open_dataset(tmp_path / "particles.nc")
    d = xr.open_dataset(tmp_path / "diagnostics.nc")
    assert p.sizes["time"] >= 3 and p["x"].attrs["units"] == "m" and p["p"].attrs["units"] == "Pa"
    assert "kind" in p and "scene" in p.attrs and "versions" in p.attrs
    assert d.sizes["step"] == len(d["t"]) and "time_pressure" in d and d["dt"].attrs["units"] == "s"
    assert float(d["iterations"].min()) >= 3


def test_pure_pcisph_scene_builds_only_its_stages():
    s = Solver(tiny_dam(**{"effects": {}}))
    assert s.stage_names == ["neighbour_search", "density", "pressure", "integrate"]
    assert set(s.f) == {"x", "v", "p", "m", "pid"}


def _wetted(xb, xf, h):
    """Boundary particles with a fluid particle closer than h [m] (brute force over all pairs)."""
    d2 = ((xb[:, None, :] - xf[None, :, :]) ** 2).sum(axis=-1)
    return (d2 < h * h).any(axis=1)


def test_wall_constraint_works_on_the_wetted_boundary_only():
    """The wall constraint (physics/pressure_pcisph2009.py) runs over the boundary particles with
    fluid closer than h, found here by brute force over all pairs; every other boundary particle
    carries p_b = 0: also one that starts with a pressure (set here by hand, as if left from an
    earlier contact) and whose packing alone would violate its constraint (sigma_b < 0, by hand),
    and the wall does push where it is wetted."""
    s = Solver(tiny_dam())
    xb = s.bnd_host["x"]
    far = ~_wetted(xb, s.backend.to_host(s.f["x"]), 2.5 * s.h)
    assert far.sum() > 100
    s.wall["sigma"][far] = -50.0  # kg/m^3: iterated, p_b would grow by delta_b * 50 per correction
    s.bnd["pb"][far] = 1.0e3  # Pa
    for _ in range(8):
        xf = s.backend.to_host(s.f["x"]).copy()
        s.step()
        wet = _wetted(xb, xf, s.h)
        n = int(s.wall["cnt"][0])
        assert n == wet.sum()
        assert np.array_equal(np.sort(s.wall["act"][:n]), np.flatnonzero(wet))
        pb = s.backend.to_host(s.bnd["pb"])
        assert np.all(pb[~wet] == 0.0)
        assert pb[wet].max() > 0.0
        assert not wet[far].any()


def test_wall_active_set_gives_the_fluid_what_iterating_every_boundary_particle_gives():
    """The same tiny dam with the wall constraint iterated over every boundary particle (the
    active set replaced by all of them, as before the active set existed): the fluid's positions,
    velocities and pressures agree bit for bit over 12 steps, while that run does iterate more."""
    def all_active(bf, pb, act, cnt):
        act[:] = np.arange(len(act))
        cnt[0] = len(act)
    a, b = Solver(tiny_dam()), Solver(tiny_dam())
    b.backend.wall_active = all_active
    for _ in range(12):
        a.step(), b.step()
        for k in ("x", "v", "p"):
            assert np.array_equal(a.f[k], b.f[k]), k
    assert int(b.wall["cnt"][0]) == b.n_boundary > 2 * int(a.wall["cnt"][0]) > 0
