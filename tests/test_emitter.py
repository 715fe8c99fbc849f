"""Eruption vents: rate, intermittent schedule, growth without per-step reallocation, unique ids,
no stacking at a blocked vent, exact checkpoint/resume."""
import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.emitter import disc_template
from volcano_sph.solver import Solver
from volcano_sph.state import ParticleState
from tests.scenes import TINY_DAM

VENT = """
[[emitter]]
position = [0.3, 0.1, 0.25]
direction = [0.0, 0.0, 1.0]
radius = {R}
speed = 1.0
duration = 0.1
period = 0.25
count = 2
"""


def _scene(R=0.06, **ov):
    return sc.loads(TINY_DAM + VENT.format(R=R), ov)


def test_disc_template_is_a_lattice_disc():
    t = disc_template(0.1, 0.02, [0.0, 0.0, 1.0])
    assert np.allclose(t[:, 2], 0.0) and np.all(np.linalg.norm(t, axis=1) <= 0.1 + 1e-12)
    assert len(t) == pytest.approx(np.pi * 0.1 ** 2 / 0.02 ** 2, rel=0.1)
    t2 = disc_template(0.1, 0.02, [1.0, 1.0, 0.0])
    assert np.allclose(t2 @ np.array([1.0, 1.0, 0.0]) / np.sqrt(2), 0.0)


def test_schedule_rate_growth_and_ids():
    s = Solver(_scene())
    n0, k = s.n_fluid, len(s.vents[0].template_host)
    counts, reallocs, cap = [], 0, s.fa.capacity
    while s.t < 0.6:
        s.step()
        counts.append((s.t, s.n_fluid))
        if s.fa.capacity != cap:
            reallocs += 1
            cap = s.fa.capacity
    t, n = np.array(counts).T
    # particles appear only during the two eruptions [0, 0.1) and [0.25, 0.35) (+ one step)
    grew = np.diff(n) > 0
    tg = t[1:][grew]
    assert np.all(((tg >= 0) & (tg < 0.11)) | ((tg >= 0.25) & (tg < 0.36)))
    # volume: each eruption emits speed * duration / r0 layers (+1 for the layer at its start) unless blocked
    layers = (n[-1] - n0) / k
    assert 2 * (0.1 / 0.05) <= layers + 2 * s.vents[0].n_blocked and layers <= 2 * (0.1 / 0.05 + 1)
    assert reallocs <= 3  # 1.5x growth, not one reallocation per emission
    pid = s.fluid_host(["pid"])["pid"]
    assert len(np.unique(pid)) == len(pid) == n[-1]
    assert np.all(np.isfinite(s.fluid_host(["x", "v"])["v"]))


def test_blocked_vent_does_not_stack_particles():
    """A vent inside a pool of lava: the pool is lifted to make room, and no layer is ever injected
    closer than r0/2 to a particle already there."""
    from scipy.spatial import cKDTree
    txt = TINY_DAM.replace("upper = [0.2, 0.2, 0.3]", "upper = [0.5, 0.2, 0.1]") + VENT.format(R=0.06).replace(
        "position = [0.3, 0.1, 0.25]", "position = [0.3, 0.1, 0.05]").replace("speed = 1.0", "speed = 3.0")
    s = Solver(sc.loads(txt))
    emit, layers = s._emit, []

    def checked_emit():  # look at the new rows right after the emission stage, before the step moves them
        n0 = s.n_fluid
        out = emit()
        if s.n_fluid > n0:
            x = s.backend.to_host(s.f["x"])
            layers.append(cKDTree(x[:n0]).query(x[n0:])[0].min())
        return out
    s._emit = checked_emit
    for _ in range(60):
        s.step()
    assert len(layers) >= 3 and min(layers) >= 0.5 * 0.05, layers  # the submerged vent erupted, unstacked
    # the realised compression at each step's start (after the emission) stays at the pool's level:
    # measured 0.0068; the bound fails when the disc is sampled at 0.9 r0 (emitter spacing bug): 0.107
    assert max(s.diag["rho_err_max"]) < 0.02, max(s.diag["rho_err_max"])
    assert np.all(np.isfinite(s.fluid_host(["x"])["x"]))


def test_checkpoint_resume_with_emission_is_exact(tmp_path):
    a = Solver(_scene())
    for _ in range(20):
        a.step()
    a.state().save(tmp_path / "c.npz")
    b = Solver(_scene(), state=ParticleState.load(tmp_path / "c.npz"))
    for _ in range(40):
        a.step()
        b.step()
    ha, hb = a.fluid_host(["x", "v", "pid"]), b.fluid_host(["x", "v", "pid"])
    assert a.n_fluid == b.n_fluid > 100
    for k in ha:
        assert np.array_equal(ha[k], hb[k])


def test_emitter_scene_errors():
    with pytest.raises(sc.SceneError, match=r"emitter\[0\].period: must be > 0"):
        sc.loads(TINY_DAM + VENT.format(R=0.06).replace("period = 0.25", "period = 0.0"))
    with pytest.raises(sc.SceneError, match=r"emitter\[0\]: vent radius"):
        sc.loads(TINY_DAM + VENT.format(R=0.01))
    with pytest.raises(sc.SceneError, match=r"emitter\[0\].position: must lie inside the domain"):
        sc.loads(TINY_DAM + VENT.format(R=0.06).replace("position = [0.3, 0.1, 0.25]", "position = [9.0, 0.1, 0.25]"))


def test_submerged_vent_delivers_its_rate():
    """A vent in the floor under its own pool of viscous lava (validation/huppert_bm_a.py at r0 = l/3):
    the volume in the domain is rate x time within two layers of the disc (the layer due but blocked
    and the debt below one layer, volcano_sph/emitter.py) at every 2 tau; measured: at most 1.08
    layers short. Before the debt, every blocked layer's 5 waiting steps were lost: 0.70 of the rate."""
    import math

    from validation import huppert_bm_a as c
    r0 = c.ELL / 3
    s = Solver(sc.loads(c.scene_text(r0, c.DT_FACTOR * math.sqrt(r0 / c.G), 16 * c.TAU)))
    layer = len(s.vents[0].template_host) * r0 ** 3
    checked = 0
    for k in range(2, 9):
        while s.t < 2 * k * c.TAU - 1e-12:
            s.step()
        assert abs(s.n_fluid * r0 ** 3 - c.Q * s.t) <= 2 * layer + 1e-12, (s.t / c.TAU, s.n_fluid * r0 ** 3 / (c.Q * s.t))
        checked += 1
    assert checked == 7 and s.vents[0].n_blocked > 0  # the vent was blocked (submerged) and still kept the rate


def test_a_vents_debt_ends_with_its_eruption():
    """The travel a blocked vent owes (``debt``) is not carried into the next eruption of the schedule:
    set a debt during the first eruption [0, 0.1) s, step the vent's clock into the pause."""
    s = Solver(_scene())
    v = s.vents[0]
    assert v.layers_due(0.05, 0.002) is not None and v.on(0.05)
    v.debt = 1.5 * s.r0
    assert v.layers_due(0.06, 0.002) is not None and v.debt == 1.5 * s.r0  # still erupting: still owed
    assert v.layers_due(0.15, 0.002) == [] and v.debt == 0.0  # the pause: the debt is gone


def _zone_moves(s, steps=6):
    """Per step: (zone particles, the largest |x_end - (x_start + dt w)| over them [m]) of a one-vent
    solver, the zone (emitter.drive_i's: within R + r0 / 2 of the axis, -r0 / 2 < a < r0 along the jet)
    taken from the positions the step starts its pressure solve from (after emission)."""
    v = s.vents[0]
    c, d = np.asarray(v.e.position, float), np.asarray(v.dir, float)
    w = v.e.speed * d
    out, grab = [], {}
    pcisph_solve = s.pcisph.solve

    def solve(ctx, dt, restart):  # the start-of-step positions and the vent's state for this step
        grab["x"] = s.backend.to_host(ctx.f["x"]).copy()
        grab["on"] = v.blocked_run == 0 and v.on(s.t)
        return pcisph_solve(ctx, dt, restart)
    s.pcisph.solve = solve
    for _ in range(steps):
        rec = s.step()
        x0, x1 = grab["x"], s.backend.to_host(s.f["x"])  # persistent order is unchanged within a step
        r = x0 - c
        a = r @ d
        q = (r * r).sum(axis=1) - a * a
        zone = (a > -0.5 * s.r0) & (a < s.r0) & (q < (v.radius + 0.5 * s.r0) ** 2)
        err = np.abs(x1[zone] - (x0[zone] + rec["dt"] * w)).max() if zone.any() and grab["on"] else np.nan
        out.append((int(zone.sum()), float(err)))
    return out


def test_inflow_zone_moves_at_jet_speed_through_the_step():
    """emitter.InflowPiston: every particle of an erupting vent's inflow zone ends the step at x + dt w
    (jet velocity w), whatever the pressure, viscosity and collision do; without the piston the
    same zone falls behind that (the step slows it), so the check can fail."""
    s = Solver(sc.loads(TINY_DAM + VENT.format(R=0.06).replace("period = 0.25\ncount = 2\n", "")))
    assert s.piston is not None
    rows = _zone_moves(s)
    done = [e for n, e in rows if n > 0 and np.isfinite(e)]
    assert len(done) >= 4 and max(done) < 1e-12, rows
    s2 = Solver(sc.loads(TINY_DAM + VENT.format(R=0.06).replace("period = 0.25\ncount = 2\n", "")))
    s2.pcisph.after_predict.remove(s2.piston)
    s2.piston = None
    slowed = [e for n, e in _zone_moves(s2) if n > 0 and np.isfinite(e)]
    assert max(slowed) > 1e-4 * s2.r0, slowed


def test_inflow_piston_is_off_with_phase_and_while_the_vent_waits():
    """No piston in a scene with [effects.phase] (a piston would drive lava into a solid seal), and none
    for a vent that waits for room (blocked_run > 0): the prediction is left as PCISPH made it."""
    ph = {"effects.phase": {"T_solidify": 1449.99, "T_melt": 1460.0}, "effects.conduction": {}}
    assert Solver(_scene(**ph)).piston is None
    s = Solver(_scene())
    s.step()
    v = s.vents[0]
    xp = s.backend.to_host(s.s["x_pred"]).copy()
    v.blocked_run = 1
    s.piston.after_predict(s.ctx)
    assert np.array_equal(s.backend.to_host(s.s["x_pred"]), xp)
    v.blocked_run = 0
    s.piston.after_predict(s.ctx)
    assert not np.array_equal(s.backend.to_host(s.s["x_pred"]), xp)
