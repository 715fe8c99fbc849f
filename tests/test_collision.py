"""Fluid-rigid collision (eq 6) and ground friction (eq 8-9): leaks through thin walls, Coulomb
friction on an incline, scene checks."""
import math

import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.physics.collision_ihmsen2010 import coulomb_incline_acceleration, exit_along
from volcano_sph.solver import Solver

JET = """
name = "jet_wall"
[domain]
lower = [-0.3, -0.3, -0.3]
upper = [1.0, 0.3, 0.3]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.02
cfl = {cfl}
dt_max = 0.002
end_time = 0.05
{collision}
[[fluid]]
lower = [0.0, -0.04, -0.04]
upper = [0.08, 0.04, 0.04]
velocity = [30.0, 0.0, 0.0]
[[boundary]]
type = "plane"
point = [0.4, 0.0, 0.0]
normal = [-1.0, 0.0, 0.0]
size = [0.5, 0.5]
layers = 2
"""


def _leaks(cfl, collision, steps=120, extra="", speed=30.0):
    txt = JET.format(cfl=cfl, collision="[effects.collision]" if collision else "")
    txt = txt.replace("end_time = 0.05", "end_time = 0.05\n" + extra).replace("[30.0,", f"[{speed},")
    s = Solver(sc.loads(txt))
    worst = 0
    for _ in range(steps):
        s.step()
        x = s.fluid_host(["x"])["x"]
        # behind the two layers and inside the wall's footprint (splash around the edge is no leak)
        behind = (x[:, 0] > 0.4 + 2 * 0.02) & (np.abs(x[:, 1]) < 0.2) & (np.abs(x[:, 2]) < 0.2)
        worst = max(worst, int(np.sum(behind)))
    return worst, s


@pytest.mark.parametrize("cfl", [0.4, 1.0])
def test_fast_particles_do_not_leak_through_a_two_layer_wall(cfl):
    leaks, s = _leaks(cfl, True)
    assert leaks == 0
    assert np.all(np.isfinite(s.fluid_host(["x", "v"])["v"]))
    assert sum(s.diag["n_contact"]) > 0  # the collision stage actually acted


HARSH = "wall_pressure = false\ndt_fixed = 0.001\ndt_fixed_unchecked = true"  # Akinci pressure only, steps of up to 5 r0


@pytest.mark.parametrize("speed", [30.0, 100.0])
def test_collision_alone_stops_a_jet_that_moves_several_r0_per_step(speed):
    """The swept collision test holds even when pressure alone cannot (next test)."""
    leaks, _ = _leaks(1.0, True, steps=40, extra=HARSH, speed=speed)
    assert leaks == 0


def test_without_collision_the_harsh_jet_leaks():
    """The leak count can fail: without eq 6 the same jet goes through the wall."""
    leaks, _ = _leaks(1.0, False, steps=40, extra=HARSH)
    assert leaks > 0


def test_exit_along_ends_the_penetration():
    rng = np.random.default_rng(1)
    for _ in range(200):
        d = rng.uniform(-1, 1, 3) * 0.02
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        s = exit_along(d[0], d[1], d[2], n[0], n[1], n[2], 0.02 ** 2)
        if np.linalg.norm(d) < 0.02:
            assert s >= 0 and np.linalg.norm(d + s * n) == pytest.approx(0.02, rel=1e-9)
        else:
            assert s == 0.0


INCLINE = """
name = "incline"
[domain]
lower = [-1.0, -0.3, -0.8]
upper = [1.0, 0.3, 0.8]
[solver]
particle_spacing = 0.02
dt_max = 0.002
end_time = 0.3
[effects.collision]
[effects.friction]
coefficient = {lam}
[[fluid]]
lower = [0.0, 0.0, 0.3]
upper = [0.02, 0.02, 0.32]
[[boundary]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [{nx}, 0.0, {nz}]
size = [0.5, 1.9]
layers = 2
"""


def _slide(theta_deg, lam, t_end=0.3):
    from volcano_sph.solver import initial_state
    th = math.radians(theta_deg)
    n = np.array([math.sin(th), 0.0, math.cos(th)])
    sdir = np.array([math.cos(th), 0.0, -math.sin(th)])
    scene = sc.loads(INCLINE.format(lam=lam, nx=n[0], nz=n[2]))
    st = initial_state(scene)
    st.fluid["x"][:] = -0.5 * sdir + 0.5 * 0.02 * n  # resting on the first layer
    s = Solver(scene, "cpu", st)
    x0 = st.fluid["x"][0].copy()
    ts, ds = [], []
    while s.t < t_end - 1e-12:
        s.step()
        ts.append(s.t)
        ds.append((s.f["x"][0] - x0) @ sdir)
    ts, ds = np.array(ts), np.array(ds)
    a = np.linalg.lstsq(np.stack([np.ones_like(ts), ts, 0.5 * ts ** 2], 1), ds, rcond=None)[0][2]
    return a, np.abs(ds).max()


# measured |a - a_Coulomb| / g: 1.6e-15 (frictionless: the collision keeps the particle on the plane
# without a normal kick), 1.3e-3 and 3.7e-3 with friction; bounds ~2x that (they were 0.01 g each)
@pytest.mark.parametrize("theta,lam,tol", [(20.0, 0.0, 1e-9), (20.0, 0.1, 3e-3), (30.0, 0.3, 6e-3)])
def test_incline_acceleration_is_coulomb(theta, lam, tol):
    a, _ = _slide(theta, lam)
    ref = coulomb_incline_acceleration(math.radians(theta), lam)
    assert abs(a - ref) < tol * 9.81, (a, ref, (a - ref) / 9.81)


@pytest.mark.parametrize("theta,lam", [(10.0, 0.3), (20.0, 0.6)])
def test_particle_rests_when_lambda_exceeds_tan_theta(theta, lam):
    # static friction holds the particle exactly (measured: not moved at all; the bound was r0 / 4)
    assert lam >= math.tan(math.radians(theta))
    _, moved = _slide(theta, lam)
    assert moved < 1e-9 * 0.02, moved / 0.02


def test_friction_needs_collision():
    with pytest.raises(sc.SceneError, match="effects.friction"):
        sc.loads(INCLINE.format(lam=0.1, nx=0.0, nz=1.0).replace("[effects.collision]\n", ""))


def test_friction_coefficient_range_is_checked():
    with pytest.raises(sc.SceneError, match=r"effects.friction.coefficient: must be >= 0"):
        sc.loads(INCLINE.format(lam=-0.1, nx=0.0, nz=1.0))


def test_the_far_test_changes_no_bit():
    """Particles with no boundary particle within h and a path shorter than h - r0 skip the boundary
    grid in the collision stage (physics/collision_ihmsen2010.py). On a slow jet that has reached
    the wall (some particles touching it, most of them farther than h), with the lists rebuilt at
    the current positions (the stage's precondition) and predictions shifted towards the wall by
    0.6 r0 (the test applies) and by 1.3 r0 (longer than h - r0: the path guard must query the
    grid), the stage with the test and the stage without it (h = 0: every probe queries the grid)
    give the same positions, velocities and contacts to the bit, and the test does skip particles."""
    s = _leaks(1.0, True, steps=40, speed=8.0)[1]
    s._neighbour_search()  # lists at the current x, as at the start of a step
    ctx, b = s.ctx, s.backend
    f = ctx.f
    x = f["x"]
    dry = np.diff(ctx.nb[2][: len(x) + 1]) == 0
    assert dry.sum() > len(dry) // 2, (dry.sum(), len(dry))
    for shift in (0.012, 0.026):
        outs = []
        for h in (ctx.h, 0.0):
            xp, vp = x.copy(), f["v"].copy()
            xp[:, 0] += shift
            contact = np.zeros(len(xp), np.int32)
            b.collide(x, xp, vp, f["v"], ctx.bnd, ctx.bcell_start, ctx.grid, ctx.nb, contact, 0, 0.02, 1.0, 0.0,
                      np.zeros(3), 0.002, contact, h=h)
            outs.append((xp, vp, contact))
        assert np.array_equal(outs[0][0], outs[1][0]) and np.array_equal(outs[0][1], outs[1][1]), shift
        assert np.array_equal(outs[0][2], outs[1][2]), shift
        # some particles collide; at the long shift some of them are dry ones (only the path guard finds them)
        assert outs[0][2].sum() > 0, shift
        if shift > 0.02:
            assert (outs[0][2][dry] > 0).any()
