"""Seeton dynamic viscosity (eq 3): the fit, the presets, the explicit time-step limit, scene errors."""
import numpy as np
import pytest

from tests.scenes import tiny_dam, tiny_lava
from volcano_sph import scene as sc
from volcano_sph.physics.viscosity_seeton2006 import fit_seeton, preset, seeton_mu
from volcano_sph.solver import Solver


def test_fit_recovers_known_parameters():
    # synthetic data from known (q, y, gamma): the fit must return those parameters (not merely pass
    # through its own points), and so the curve away from the points. Measured: 1e-10 with gamma free.
    q, y, g, rho = 9.5, 3.6, 0.7, 950.0
    T = np.linspace(280.0, 420.0, 8)
    mu = seeton_mu(T, q, y, g, rho)
    q2, y2, g2 = fit_seeton(T, mu, rho, 0.7)
    assert abs(q2 - q) < 1e-8 and abs(y2 - y) < 1e-8 and g2 == 0.7
    q3, y3, g3 = fit_seeton(T, mu, rho, None)  # gamma free in 0.6-0.9: still the generating one
    assert abs(q3 - q) < 1e-6 and abs(y3 - y) < 1e-6 and abs(g3 - g) < 1e-6, (q3, y3, g3)
    Tg = np.linspace(260.0, 450.0, 40)  # between and beyond the fitted temperatures
    assert np.allclose(seeton_mu(Tg, q3, y3, g3, rho), seeton_mu(Tg, q, y, g, rho), rtol=1e-6)


@pytest.mark.parametrize("name,bound", [("water", 0.012), ("glycerol", 0.035)])
def test_fit_predicts_held_out_data(name, bound):
    """Eq 3 fitted to every other published point of a preset's range (ends kept) predicts the points
    it never saw. Measured max error at the held-out points: water 0.80 % (283-363 K), glycerol
    2.4 % (313, 333, 353 K); the presets' own criterion (validation/seeton_curves.py) is 5 %."""
    from volcano_sph.physics.viscosity_seeton2006 import PRESETS
    p = PRESETS[name]
    T, mu = np.asarray(p["T"], float), np.asarray(p["mu"], float)
    rho = np.broadcast_to(np.asarray(p["rho"], float), T.shape)
    lo, hi = p.get("range", (T.min(), T.max()))
    inr = np.flatnonzero((T >= lo) & (T <= hi))
    held = inr[1:-1:2]
    fit = np.setdiff1d(inr, held)
    q, y, g = fit_seeton(T[fit], mu[fit], rho[fit], None)
    err = np.abs(seeton_mu(T[held], q, y, g, rho[held]) / mu[held] - 1.0)
    assert len(held) >= 3 and err.max() < bound, (name, T[held], err)


def test_fit_rejects_bad_data():
    with pytest.raises(ValueError, match="two distinct"):
        fit_seeton([300.0], [1.0], 1000.0)
    with pytest.raises(ValueError, match="> 0"):
        fit_seeton([300.0, 310.0], [1.0, -1.0], 1000.0)


def test_mu_follows_temperature_and_clamps():
    q, y, g, rho = preset("basalt_fuji1707")
    mu = seeton_mu(np.linspace(1300.0, 1600.0, 61), q, y, g, rho, 1e-3, 1e6)
    assert np.all(np.diff(mu) < 0)  # hotter is runnier
    # (a two-point preset passes through its two points by construction, which tests nothing: the
    # fit is tested on synthetic parameters and on held-out data above)
    cold = seeton_mu([200.0, 1.0], q, y, g, rho, 1e-3, 1e6)
    assert np.all(cold == 1e6)  # clamped, no overflow or NaN


def test_explicit_viscous_time_step_limit_is_enforced():
    # cold lava: mu near the clamp 1e5 Pa s -> dt <= 0.125 rho (h/2)^2 / mu (Morris 1997 eq 23)
    s = Solver(tiny_lava(**{"effects.viscosity": {"model": "seeton2006", "wall": "no_slip",
                                                  "preset": "basalt_fuji1707", "mu_max": 1e5}}))
    s.state0  # noqa: B018
    T = s.f["T"]
    T[:] = 1250.0  # well below the data range: mu hits the clamp
    for _ in range(5):
        r = s.step()
        mu_max = float(np.max(s.f["mu"]))
        assert r["dt"] <= 0.125 * 2700.0 * (0.5 * s.h) ** 2 / mu_max * (1 + 1e-12)
        assert np.isfinite(r["v_max"])


def test_viscosity_fields_only_when_asked_and_scene_errors():
    assert "mu" not in Solver(tiny_dam()).f
    with pytest.raises(sc.SceneError, match=r"effects.viscosity.model: 'seeton2006' needs"):
        tiny_dam(**{"effects.viscosity": {"model": "seeton2006", "wall": "no_slip", "preset": "water"}})
    with pytest.raises(sc.SceneError, match=r"effects.viscosity: seeton2006 needs preset"):
        tiny_lava(**{"effects.viscosity": {"model": "seeton2006", "wall": "no_slip"}})
    with pytest.raises(sc.SceneError, match=r"effects.viscosity.mu_min"):
        tiny_lava(**{"effects.viscosity": {"model": "seeton2006", "wall": "no_slip", "preset": "water",
                                           "mu_min": 10.0, "mu_max": 1.0}})
    with pytest.raises(sc.SceneError, match=r"effects.viscosity.preset: unknown value"):
        tiny_lava(**{"effects.viscosity": {"model": "seeton2006", "wall": "no_slip", "preset": "honey"}})


def _lava_run(integration, dt, steps, mu=None):
    vis = {"model": "seeton2006", "wall": "no_slip", "preset": "basalt_fuji1707", "integration": integration}
    if mu is not None:
        vis.update(mu_min=mu, mu_max=mu * (1 + 1e-12))
    s = Solver(tiny_lava(**{"effects.viscosity": vis, "solver.dt_fixed": dt}))
    for _ in range(steps):
        r = s.step()
        assert np.isfinite(r["v_max"])
    return s, r


def test_implicit_matches_explicit_at_small_dt():
    a, _ = _lava_run("explicit", 2e-4, 200)
    b, rb = _lava_run("implicit", 2e-4, 200)
    va, vb = a.fluid_host(["v"])["v"], b.fluid_host(["v"])["v"]
    # backward vs forward Euler of the same operator: they differ by O(dt), small against the flow
    assert np.linalg.norm(va - vb) / np.linalg.norm(va) < 0.02
    assert rb["cg_residual"] <= 1e-6


def test_implicit_is_stable_far_beyond_the_explicit_limit():
    mu = 1e6  # Pa s
    s, r = _lava_run("implicit", 2e-3, 100, mu=mu)
    explicit_dt = 0.125 * 2700.0 * (0.5 * s.h) ** 2 / mu
    assert 2e-3 > 1000 * explicit_dt  # three orders of magnitude beyond the explicit limit
    assert r["cg_iterations"] < 200 and r["cg_residual"] <= 1e-6
    # a 1e6 Pa s lava column barely moves under gravity within 0.2 s
    assert np.max(np.linalg.norm(s.fluid_host(["v"])["v"], axis=1)) < 0.05


def _spread(coupling, dt, t_end=3.0):
    """Front [m] at t_end of validation/huppert_bm1.py's viscous dam break at r0 = H/6 (coarse, short)."""
    from validation import huppert_bm1 as c
    text = c.scene_text(1.0 / 6.0, dt, t_end).replace('"incremental"', f'"{coupling}"')
    s = Solver(sc.loads(text))
    while s.t < t_end - 1e-9:
        s.step()
    x = s.fluid_host(["x"])["x"][:, 0]
    return 0.5 * (x.max() - x.min())


def test_incremental_pressure_coupling_removes_the_dt_proportional_creep_error():
    """Creeping flow driven by the pressure (a viscous current, nu = 0.5 m^2/s, 3 s): with the split
    order the velocity carries dt times the net force undamped, so the front moves with dt; the
    incremental coupling takes the last pressure into the implicit solve and the front changes far
    less when dt halves (physics/viscosity_implicit.py INCREMENTAL)."""
    split = [_spread("split", dt) for dt in (0.008, 0.004)]
    incr = [_spread("incremental", dt) for dt in (0.008, 0.004)]
    d_split = abs(split[0] - split[1]) / split[1]
    d_incr = abs(incr[0] - incr[1]) / incr[1]
    assert d_split > 0.005 and d_incr < 0.4 * d_split, (split, incr)


def test_incremental_coupling_needs_implicit_viscosity():
    from validation import huppert_bm1 as c
    text = c.scene_text(1.0 / 6.0, 0.004, 1.0).replace('integration = "implicit"', 'integration = "explicit"')
    with pytest.raises(sc.SceneError, match="pressure_coupling"):
        sc.loads(text)
