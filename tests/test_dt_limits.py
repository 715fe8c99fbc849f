"""Every time-step limit the solver enforces holds at the enforced value on an adversarial scene.

Each test runs a scene where that limit binds (it is the smallest of all limits), starts it with the
perturbation that limit is there to keep bounded, and checks that nothing grows; where it helps, the
same scene at the old or a larger step shows that the scene can tell (the perturbation does grow).
"""
import math

import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.physics.conduction_cleary1999 import heat_dt_limit
from volcano_sph.solver import SimulationError, Solver

HOT_BOX = """
name = "heat_limit_box"
[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
periodic = [true, true, true]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
dt_max = 0.002
jitter = 0.2
seed = 3
[material]
conductivity = 1e4             # W/m/K and
heat_capacity = 1.0            # J/kg/K: the heat limit (~4e-5 s) is far below every other one
[effects.conduction]
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
temperature = 1000.0
"""

# a periodic layer of fluid (k = 1e3) on a floor of rock (k = 1e4, lower rho c): two materials
LAYER = """
name = "heat_limit_layer"
[domain]
lower = [0.0, 0.0, -0.2]
upper = [0.4, 0.4, 0.3]
periodic = [true, true, false]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
dt_max = 0.002
[material]
conductivity = 1e3
heat_capacity = 2.0
[effects.conduction]
boundary_conductivity = 1e4
boundary_density = 500.0
boundary_heat_capacity = 1.0
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.2]
temperature = 1000.0
[[boundary]]
type = "plane"
point = [0.2, 0.2, 0.0]
normal = [0.0, 0.0, 1.0]
size = [0.4, 0.4]
layers = 3
temperature = 1000.0
"""

# the same layer with the rho c swapped round: the fluid (k = 1e3, rho c = 500) conducts worse than the
# rock (k = 1e4, rho c = 1e4) but stores heat less. The per-material bound, min(4 k_i, 2 k_max) /
# (rho c)_i, gives it 5x the step of the global pairing 2 k_max / (rho c)_min; this runs it there.
LAYER_SWAPPED = (LAYER.replace("heat_capacity = 2.0", "heat_capacity = 0.5")
                 .replace("boundary_density = 500.0", "boundary_density = 1e4"))


def test_per_material_heat_limit_is_larger_than_the_global_pairing():
    scene = sc.loads(LAYER_SWAPPED)
    from volcano_sph.kernels import KERNELS
    from volcano_sph.physics.conduction_cleary1999 import (DISORDER, gershgorin_row_sum,
                                                            lattice_laplacian_factor)
    W, F = KERNELS[scene.solver.kernel]
    r0, h = scene.solver.particle_spacing, scene.h
    S = gershgorin_row_sum(r0, h, F, W, lattice_laplacian_factor(r0, h, F, W))
    assert scene.material.rest_density * scene.material.heat_capacity == 500.0
    glob = 500.0 / (DISORDER * 2.0 * 1e4 * S)
    assert math.isclose(heat_dt_limit(scene, 1), 5.0 * glob, rel_tol=1e-12)


def _perturb(s, amp=1e-3, seed=0):
    """Checkerboard (the operator's most unstable mode on a lattice) plus noise, amp [K]."""
    rng = np.random.default_rng(seed)
    for a, x in ((s.f["T"], s.f["x"]), (s.bnd.get("T"), s.bnd["x"] if s.n_boundary else None)):
        if a is None or x is None:
            continue
        c = np.floor(np.asarray(x) / s.r0 + 1e-6).astype(np.int64).sum(axis=1) % 2 * 2 - 1
        a[:] = a + amp * (0.5 * c + 0.5 * rng.uniform(-1, 1, len(c)))


def _spread(s):
    T = np.concatenate([s.backend.to_host(s.f["T"])] + ([s.backend.to_host(s.bnd["T"])] if "T" in s.bnd else []))
    return float(T.min()), float(T.max())


@pytest.mark.parametrize("text", [HOT_BOX, LAYER, LAYER_SWAPPED],
                         ids=["one_material_jittered", "two_materials", "two_materials_per_material_bound"])
def test_heat_limit_keeps_a_checkerboard_inside_its_range(text):
    scene = sc.loads(text)
    s = Solver(scene)
    _perturb(s)
    lo, hi = _spread(s)
    lim = heat_dt_limit(scene, s.n_boundary)
    for _ in range(100):
        rec = s.step()
        assert rec["dt"] <= lim * (1 + 1e-12)
        a, b = _spread(s)
        assert a >= lo - 1e-9 and b <= hi + 1e-9  # maximum principle: no mode grows
    assert math.isclose(rec["dt"], lim, rel_tol=1e-12)  # the heat limit is the one that binds
    # the perturbation decays
    a, b = _spread(s)
    assert b - a < 0.5 * (hi - lo)


@pytest.mark.parametrize("text", [HOT_BOX, LAYER], ids=["one_material_jittered", "two_materials"])
def test_old_heat_limit_lets_the_checkerboard_explode_and_the_run_stops(text):
    """The old rule dt = 0.1 rho c h^2 / k with h the support radius (0.4 rho c r0^2 / k) is above the
    lattice's checkerboard limit (0.34): the same scenes blow up, and the solver says so."""
    scene = sc.loads(text)
    k = max(scene.material.conductivity, scene.effects.conduction.boundary_conductivity if scene.boundary else 0)
    rc = min([scene.material.rest_density * scene.material.heat_capacity] + (
        [scene.effects.conduction.boundary_density * scene.effects.conduction.boundary_heat_capacity]
        if scene.boundary else []))
    old = 0.1 * rc * scene.h ** 2 / k
    assert old > 2.0 * heat_dt_limit(scene, len(scene.boundary))
    s = Solver(sc.loads(text, {"solver.dt_fixed": old, "solver.dt_fixed_unchecked": True}))  # above the limit, on purpose
    _perturb(s)
    lo, hi = _spread(s)
    with pytest.raises(SimulationError, match="temperature left its range"):
        for _ in range(300):
            s.step()
    # it did not end quietly with absurd temperatures: it stopped as soon as they left the range
    a, b = _spread(s)
    assert b < hi + 3 * (hi - lo) + 10.0


# --- explicit viscosity --------------------------------------------------------------------------
SEETON_FLASH = {"material.conductivity": 1e4, "material.heat_capacity": 1.0,
                "effects.conduction": {"boundary_conductivity": 1e4, "boundary_heat_capacity": 1.0},
                "effects.viscosity": {"model": "seeton2006", "preset": "basalt_fuji1707", "mu_max": 1e5,
                                      "wall": "no_slip"},
                "fluid[0].velocity": [0.5, 0.0, 0.0]}


def _flash(steps):
    """1450 K lava sliding at 0.5 m/s into 300 K walls with a heat capacity so small that the first
    heat stage cools the wall layer by hundreds of K: mu jumps from ~440 Pa s to the 1e5 clamp
    within the step, 12x past the explicit limit of the dt chosen before it."""
    from tests.scenes import tiny_lava
    s = Solver(tiny_lava(**SEETON_FLASH))
    recs = [s.step() for _ in range(steps)]
    return s, recs


def test_seeton_explicit_limit_holds_with_the_mu_the_step_applies():
    s, recs = _flash(4)
    assert recs[0]["visc_substeps"] > 5  # the jump happened inside the first step, and was caught
    # viscosity and walls only take energy out: the speed never exceeds its start (plus g t)
    for r in recs[1:]:
        assert r["v_max"] <= 0.5 + 9.81 * r["t"] + 1e-9


def test_seeton_step_at_the_pre_heat_mu_is_unstable(monkeypatch):
    """The same scene without the check (one viscous update at the pre-heat limit) gains speed:
    the scene tells a violated limit from a kept one."""
    import volcano_sph.physics.viscosity_seeton2006 as vs
    _flash(1)  # compile every jitted function first: they must see the real math module

    class OneStep:
        ceil = staticmethod(lambda x: 1)
        isfinite = staticmethod(math.isfinite)
    monkeypatch.setattr(vs, "math", OneStep)
    s, recs = _flash(3)
    assert max(r["v_max"] for r in recs) > 1.0


MORRIS_BOX = """
name = "viscous_limit_box"
[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
periodic = [true, true, true]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
dt_max = 0.01
[material]
viscosity = 50.0               # Pa s: the viscous limit (~6e-4 s) binds
[effects.viscosity]
model = "morris1997"
wall = "free_slip"
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
"""


def test_morris_limit_damps_particle_noise_at_the_enforced_step():
    """Random particle velocities (the stiffest viscous modes) in a periodic box: at the enforced
    step the kinetic energy falls every step; at 3x the step it grows."""
    from volcano_sph.physics.viscosity_morris1997 import Morris1997Viscosity  # noqa: F401 (the effect under test)

    def run(dt_fixed):
        s = Solver(sc.loads(MORRIS_BOX, {"solver.dt_fixed": dt_fixed, "solver.dt_fixed_unchecked": True} if dt_fixed else None))
        rng = np.random.default_rng(1)
        s.f["v"][:] = rng.normal(0.0, 0.01, s.f["v"].shape)
        ke = [float(np.sum(s.f["v"] ** 2))]
        dts = []
        for _ in range(15):
            dts.append(s.step()["dt"])
            ke.append(float(np.sum(s.f["v"] ** 2)))
        return np.array(ke), dts, s

    ke, dts, s = run(0.0)
    lim = s.effects[0].dt_limit(s.ctx)
    assert math.isclose(dts[-1], lim, rel_tol=1e-12)  # the viscous limit binds
    assert np.all(np.diff(ke) < 0)
    ke3, _, _ = run(3.0 * lim)
    assert ke3[-1] > ke3[0]


# --- XSPH: damping per unit time independent of the step ------------------------------------------
XSPH_BOX = MORRIS_BOX.replace("""[effects.viscosity]
model = "morris1997"
wall = "free_slip"
""", """[effects.xsph]
epsilon = 0.05
time_scale = 0.002
""")


def _xsph_decay(dt, monkeypatch=None):
    s = Solver(sc.loads(XSPH_BOX, {"solver.dt_fixed": dt}))
    rng = np.random.default_rng(2)
    s.f["v"][:] = rng.normal(0.0, 1e-3, s.f["v"].shape)
    ke0 = float(np.sum(s.f["v"] ** 2))
    for _ in range(round(0.02 / dt)):
        s.step()
    return float(np.sum(s.f["v"] ** 2)) / ke0


def test_xsph_damping_per_second_does_not_depend_on_the_step(monkeypatch):
    a, b = _xsph_decay(1e-3), _xsph_decay(5e-4)
    assert a < 0.9  # it does damp
    assert abs(math.log(a) / math.log(b) - 1.0) < 0.05  # same decay per second (measured 0.99)
    # the per-step form (blend eps per step whatever the step) decays twice as fast at half the step
    from volcano_sph.physics import xsph_monaghan1989 as xm
    monkeypatch.setattr(xm.XSPH, "correct_velocity", lambda self, s: s.backend.xsph(
        s.f["x"], s.f["v"], s.f["m"], s.s["rho"], s.nb, s.h, self.eps / s.dt_next, s.s["a_np"]))
    a2, b2 = _xsph_decay(1e-3), _xsph_decay(5e-4)
    assert math.log(b2) / math.log(a2) > 1.4  # measured 1.63 (the noise spectrum: not quite 2)



# --- CFL and collision: a block slammed head-on into a wall ----------------------------------------
SLAM = """
name = "cfl_slam"
[domain]
lower = [0.0, 0.0, -0.2]
upper = [0.3, 0.3, 0.6]
periodic = [true, true, false]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
dt_max = 0.05
jitter = 0.1
seed = 1
[effects.collision]
[[fluid]]
lower = [0.0, 0.0, 0.05]
upper = [0.3, 0.3, 0.35]
velocity = [0.0, 0.0, -10.0]
[[boundary]]
type = "plane"
point = [0.15, 0.15, 0.0]
normal = [0.0, 0.0, 1.0]
size = [0.3, 0.3]
layers = 3
"""


def _slam(**over):
    """A periodic slab of fluid moving at 10 m/s onto a wall, no gravity: nothing adds energy, so the
    kinetic energy can only fall. Returns (KE / KE0 per step, records, solver) up to t = 0.03 s."""
    s = Solver(sc.loads(SLAM, over or None))
    ke0 = float(np.sum(s.f["v"] ** 2))
    ke, recs = [], []
    while s.t < 0.03:
        recs.append(s.step())
        ke.append(float(np.sum(s.f["v"] ** 2)) / ke0)
        assert np.min(s.f["x"][:, 2]) > 0.0, "a fluid particle passed the wall surface"
    return np.array(ke), recs, s


def test_cfl_step_holds_when_a_block_slams_into_a_wall():
    """At the enforced CFL step (0.4 r0 / v, the only limit here) the first contact step must remove a
    compression of 0.4 r0 in one step: the PCISPH solve then diverges (100 iterations, error 24 %)
    and, applied, multiplied the kinetic energy by 81 within two steps. The solver rejects such a step
    and redoes it at half the step (solver.max_retries); then energy only falls, nothing passes the
    wall (collision, eq 6) and nothing is clamped at the domain."""
    ke, recs, s = _slam()
    assert math.isclose(recs[0]["dt"], 0.4 * 0.05 / 10.0, rel_tol=1e-12)  # the CFL limit binds
    assert sum(r["retries"] for r in recs) >= 1  # the scene is adversarial: a step was redone
    assert ke.max() < 1.02  # measured 1.005 (the jitter's compression relaxing in the first step)
    assert ke[-1] < 0.2  # the slam is inelastic (measured 0.09 at 0.03 s)
    assert sum(r["n_clamped"] for r in recs) == 0
    assert sum(r["n_contact"] for r in recs) > 0  # the collision projection (eq 6) did act


def test_cfl_step_without_the_retry_lets_the_slam_explode():
    ke, recs, _ = _slam(**{"solver.max_retries": 0})
    assert ke.max() > 10.0  # measured 81: the scene tells a kept limit from a violated one


# --- force criterion: a column under 100 g ------------------------------------------------------------
def _edit(text, *pairs):
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


HEAVY_COLUMN = _edit(SLAM, ('name = "cfl_slam"', 'name = "force_limit_column"'),
                     ("gravity = [0.0, 0.0, 0.0]", "gravity = [0.0, 0.0, -1000.0]"), ("dt_max = 0.05", "dt_max = 1.0"),
                     ("lower = [0.0, 0.0, 0.05]\nupper = [0.3, 0.3, 0.35]\nvelocity = [0.0, 0.0, -10.0]",
                      "lower = [0.0, 0.0, 0.0]\nupper = [0.3, 0.3, 0.3]"))


def _heavy(steps, dt_fixed=0.0):
    s = Solver(sc.loads(HEAVY_COLUMN, {"solver.dt_fixed": dt_fixed, "solver.dt_fixed_unchecked": True,
                                        "solver.jitter": 0.0}))
    return [s.step() for _ in range(steps)], s


def test_force_criterion_holds_for_a_column_under_100_g():
    """A 0.3 m column released at rest under 1000 m/s^2: the force criterion dt = 0.25 sqrt(h / g)
    binds (the CFL step is 100x larger); the column settles and stays at rest."""
    recs, s = _heavy(30)
    lim = 0.25 * math.sqrt(s.h / 1000.0)
    assert all(math.isclose(r["dt"], lim, rel_tol=1e-12) for r in recs)
    v_scale = math.sqrt(1000.0 * 0.3)  # sqrt(g H) = 17 m/s
    assert max(r["v_max"] for r in recs[5:]) < 0.01 * v_scale  # measured 0.08 m/s
    assert max(r["rho_err_max"] for r in recs[5:]) < 0.05  # measured 3.1 %
    assert np.min(s.f["x"][:, 2]) > 0.0 and sum(r["n_clamped"] for r in recs) == 0


def test_four_times_the_force_criterion_blows_the_column_up():
    """dt_fixed: a forced step is never redone, so this is the force criterion without the retry."""
    recs, s = _heavy(20, 4.0 * 0.25 * math.sqrt(0.1 / 1000.0))
    assert max(r["v_max"] for r in recs) > 10.0  # measured 440 m/s


# --- smoke: a closed box full of compressed smoke -------------------------------------------------------
SMOKE_BOX = """
name = "smoke_limit_box"
[domain]
lower = [-0.15, -0.15, -0.15]
upper = [0.65, 0.65, 0.65]
[solver]
particle_spacing = 0.05
dt_max = 0.01
[material]
conductivity = 0.0
[effects.conduction]
boundary_conductivity = 0.0
[effects.smoke]
T_smoke = 5000.0               # K: no new smoke (the lava is at 300 K)
rate = 0.0
buoyancy = 0.0                 # no body force, no drag, no confinement: pressure only, nothing to add energy
drag = 0.0
vorticity = 0.0
sound_speed = 20.0             # m/s: 0.4 h / c = 2 ms, the smallest limit
lifetime = 100.0
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.1, 0.1, 0.1]
[[boundary]]
type = "box"
lower = [0.0, 0.0, 0.0]
upper = [0.5, 0.5, 0.5]
open_top = false
layers = 2
"""


def _smoke_energy(rho, m, c, rho0):
    """Internal energy [J] of the smoke's equation of state p = c^2 rho0 min(max(rho/rho0 - 1, 0), 1)
    (physics/smoke_zhang2017.py), integrated by hand: u = int p / rho^2 d rho per unit mass."""
    r = rho / rho0
    u = np.where(r > 1.0, np.log(np.minimum(r, 2.0)) + 1.0 / np.minimum(r, 2.0) - 1.0, 0.0)
    u += np.where(r > 2.0, 0.5 - 1.0 / r, 0.0)  # the capped branch: p = c^2 rho0
    return float(np.sum(m * c * c * u))


def _smoke_box(steps, factor=1.0, monkeypatch=None):
    """1304 smoke particles packed at 0.85 r0 (about 1.2 rho0, jittered) filling a closed 0.5 m box
    (a cold lava block in one corner). Returns the steps' dt, the smoke limits and the total smoke
    energy (kinetic + internal) per step."""
    from volcano_sph.physics import smoke_zhang2017 as smz
    from volcano_sph.solver import initial_state
    scene = sc.loads(SMOKE_BOX)
    st = initial_state(scene)
    d = 0.85 * 0.05
    g = np.arange(d / 2, 0.5 - d / 2 + 1e-9, d)
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    x = x[~np.all(x < 0.125, axis=1)]
    x = x + np.random.default_rng(1).uniform(-0.1, 0.1, x.shape) * d
    st.smoke = {"x": x, "v": np.zeros_like(x), "age": np.zeros(len(x))}
    if factor != 1.0:
        orig = smz.Smoke.dt_limit
        monkeypatch.setattr(smz.Smoke, "dt_limit", lambda self, ctx: factor * orig(self, ctx))
    s = Solver(scene, None, st)
    smoke = next(e for e in s.effects if e.key == "smoke")
    dts, lims, energy = [], [], []
    for _ in range(steps):
        lims.append(smoke.dt_limit(s.ctx))
        dts.append(s.step()["dt"])
        v = smoke.arr["v"]
        energy.append(0.5 * smoke.mass * float(np.sum(v * v))
                      + _smoke_energy(smoke.sc["rho"][:smoke.n], smoke.mass, 20.0, 1.0))
    return np.array(dts), np.array(lims), np.array(energy), smoke


def test_smoke_step_conserves_the_energy_of_a_confined_smoke_gas():
    """Nothing adds energy to this smoke (no buoyancy, drag or confinement; walls only project), so
    after the jittered start has settled (20 steps) its kinetic + internal energy must stay put. At
    the enforced step, where the smoke limit sets every step, it does (measured +3.4 % from step 20 to
    100); at 2x the step it gains 28 %, at 3x 43 %."""
    dts, lims, e, smoke = _smoke_box(100)
    assert np.allclose(dts, lims, rtol=1e-12, atol=0.0)  # the smoke limit binds on every step
    assert smoke.n == 1304  # none lost
    assert e[-1] / e[20] < 1.08


def test_three_times_the_smoke_step_heats_the_confined_smoke(monkeypatch):
    dts, lims, e, _ = _smoke_box(100, 3.0, monkeypatch)
    assert e[-1] / e[20] > 1.2  # measured 1.43: the scene tells a kept limit from a violated one


# --- a rejected step is undone completely ----------------------------------------------------------------
def _hot_step(**over):
    """One step of the tiny lava (heat with the boundary active set, air cooling, phase, Seeton) with
    a pressure solve that cannot converge (one iteration, eta = 1e-9)."""
    from tests.scenes import tiny_lava
    ov = {"solver.max_iterations": 1, "solver.min_iterations": 1, "solver.max_density_error": 1e-9,
          # T_solidify a hair below the start: the lava next to the 300 K walls solidifies within the step
          "effects.cooling": {}, "effects.phase": {"T_solidify": 1449.9999, "T_melt": 1460.0, "k_solid": 2.0,
                                                   "k_liquid": 1.0},
          "solver.jitter": 0.2, "fluid[0].velocity": [0.5, 0.0, -0.5]}
    ov.update(over)
    s = Solver(tiny_lava(**ov))
    s.bnd_T0 = np.array(s.backend.to_host(s.bnd["T"]))
    return s.step(), s


@pytest.mark.parametrize("field", ["x", "v", "T", "k", "phase", "mu", "bnd_T", "bnd_heat_flag"])
def test_a_redone_step_is_the_step_taken_at_half_the_step(field):
    """Rejected once (max_retries = 1), the step is redone at dt / 2 from its start: every field, the
    walls' temperatures and heat flags included, equals bit for bit one step taken at dt / 2 directly.
    (Without the boundary arrays in the undo, the redo heated the walls from the rejected try's
    temperatures: the walls took heat for 1.5 dt while the lava gave it for 0.5 dt.)"""
    ra, a = _hot_step(**{"solver.max_retries": 1, "solver.dt_max": 4e-4})
    rb, b = _hot_step(**{"solver.max_retries": 0, "solver.dt_max": 2e-4})
    assert ra["retries"] == 1 and rb["retries"] == 0 and ra["dt"] == rb["dt"] == 2e-4
    get = (lambda s: s.backend.to_host(s.bnd[field[4:]])) if field.startswith("bnd_") else (lambda s: s.f[field])
    assert np.array_equal(get(a), get(b))
    if field == "bnd_T":
        assert not np.array_equal(get(a), a.bnd_T0)  # the walls did take heat in this step
    if field in ("phase", "k"):
        assert 0 < int(np.sum(a.f["phase"] == 1)) < a.n_fluid  # some lava froze in this step, not all
