"""Smoke (eq 10-11, lifetime): uniform sampling of the emission cylinder, reproducible counter-based
random numbers, counts rise with emission and fall after lifetime, smoke rises, and a scene
without smoke allocates nothing for it."""
import numpy as np
import pytest
from scipy import stats

from tests.scenes import tiny_dam, tiny_hot_dam
from volcano_sph.backends.cpu import CPUBackend
from volcano_sph.physics.smoke_zhang2017 import hash01
from volcano_sph.solver import Solver

SMOKE = {"effects.smoke": {"T_smoke": 1300.0, "rate": 20.0, "lifetime": 0.15, "radius": 0.05}}


def _spawn(n, R, vel, dt, seed=7, step=3):
    b = CPUBackend()
    x = np.zeros((n, 3))
    v = np.tile(np.asarray(vel, float), (n, 1))
    offs = np.arange(n + 1, dtype=np.int64)  # every lava particle emits one
    pid = np.arange(n, dtype=np.int64)
    xs, vs, age = np.zeros((n, 3)), np.zeros((n, 3)), np.ones(n)
    b.smoke_spawn(x, v, offs, pid, seed, step, R, 0.5, (0.0, 0.0, 4.9), dt, xs, vs, age, 0)
    return xs, vs, age


def test_positions_fill_the_cylinder_uniformly():
    R, dt, vel = 0.05, 0.01, np.array([1.0, 2.0, 2.0])  # |v| = 3 m/s
    xs, vs, age = _spawn(20000, R, vel, dt)
    u = vel / 3.0
    d = xs @ u
    radial = xs - d[:, None] * u
    r2 = np.sum(radial ** 2, axis=1)
    assert np.all(d >= 0) and np.all(d <= 3.0 * dt + 1e-12) and np.all(r2 <= R * R + 1e-15)
    e1 = radial[0] / np.linalg.norm(radial[0])
    e2 = np.cross(u, e1)
    th = np.mod(np.arctan2(radial @ e2, radial @ e1), 2 * np.pi)
    # uniform in the disc: r^2 / R^2 ~ U(0, 1), theta ~ U(0, 2 pi); along the axis d / (|v| dt) ~ U(0, 1)
    assert stats.kstest(r2 / R ** 2, "uniform").pvalue > 1e-3
    assert stats.kstest(th / (2 * np.pi), "uniform").pvalue > 1e-3
    assert stats.kstest(d / (3.0 * dt), "uniform").pvalue > 1e-3
    # the test has teeth: r (not r^2) uniform is rejected
    assert stats.kstest(np.sqrt(r2) / R, "uniform").pvalue < 1e-6
    assert np.all(age == 0.0)
    # eq 11: alpha (v + spread) + a_buo dt; the mean spread vanishes
    assert np.allclose(vs.mean(axis=0), 0.5 * vel + np.array([0, 0, 4.9 * dt]), atol=0.02)


def test_random_numbers_are_reproducible_and_seeded():
    a = _spawn(100, 0.05, [0, 0, 1.0], 0.01, seed=1)[0]
    assert np.array_equal(a, _spawn(100, 0.05, [0, 0, 1.0], 0.01, seed=1)[0])
    assert not np.allclose(a, _spawn(100, 0.05, [0, 0, 1.0], 0.01, seed=2)[0])
    u = np.array([hash01(5, 9, k, 0) for k in range(20000)])
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_counts_rise_with_emission_and_fall_after_lifetime_and_smoke_rises():
    s = Solver(tiny_hot_dam(**SMOKE))
    n, made, gone = [], 0, 0
    for _ in range(100):
        r = s.step()
        n.append(r["n_smoke"])
        made += r["n_smoke_emitted"]
        gone += r["n_smoke_deleted"]
    n = np.array(n)
    assert n.max() > 20 and made > n.max() and gone > 0
    assert made - gone == n[-1]  # compaction loses nobody and keeps no dead
    h = s.smoke.host_arrays()
    assert h["age"].max() <= 0.15 + 1e-12
    assert np.mean(h["v"][:, 2]) > 0.05  # buoyancy lifts it
    # stop the emission: everything is gone one lifetime later
    s.smoke.p.rate = 0.0
    for _ in range(60):
        r = s.step()
    assert r["n_smoke"] == 0


def test_no_smoke_no_arrays(tmp_path):
    from volcano_sph.solver import run
    import netCDF4
    s = run(tiny_dam(**{"solver.end_time": 0.02}), tmp_path, progress=False)
    assert s.smoke is None and s.state().smoke == {}
    assert all(not k.startswith("smoke") for k in s.diag)
    with netCDF4.Dataset(tmp_path / "particles.nc") as d:
        assert not any(v.startswith("smoke") for v in d.variables)


def test_smoke_frames_and_checkpoint(tmp_path):
    from volcano_sph.solver import run
    from volcano_sph.state import ParticleState
    import netCDF4
    S = tiny_hot_dam(**SMOKE, **{"solver.end_time": 0.1})
    s = run(S, tmp_path, progress=False)
    with netCDF4.Dataset(tmp_path / "particles.nc") as d:
        assert d["n_smoke"][-1] == s.smoke.n > 0 and d["smoke_x"].units == "m"
    st = ParticleState.load(tmp_path / "checkpoint.npz")
    assert len(st.smoke["x"]) == s.smoke.n
    assert np.array_equal(st.smoke["x"], s.smoke.host_arrays()["x"])  # the checkpoint is the final state
    b = Solver(S, state=st)
    for _ in range(10):  # the original run and the resumed one continue identically
        s.step()
        b.step()
    assert s.smoke.n == b.smoke.n
    assert np.array_equal(s.smoke.host_arrays()["x"], b.smoke.host_arrays()["x"])


def test_smoke_needs_conduction():
    from volcano_sph import scene as sc
    with pytest.raises(sc.SceneError, match="effects.smoke"):
        tiny_dam(**{"effects.smoke": {"T_smoke": 1300.0}})
