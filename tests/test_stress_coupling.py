"""Hard cases of the coupling issue (cases/stress_*.toml), run briefly: a 30 m/s vent jet at the
crater wall, a smoke burst (>= 1.6e4 particles in CI; the case's >= 10^5 is marked slow), lava on
a 55 degree face with lambda = 0, and solid lava melting again under new lava. Each: no NaN, zero
leaks, bounded density error."""
from pathlib import Path

import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.solver import Solver
from volcano_sph.terrain import depth_below, terrain_of

CASES = Path(__file__).resolve().parents[1] / "cases"


def _terrain_leaks(s):
    """Lava particles more than r0 inside the rock (true distance to the surface: at a vertical
    pipe wall z - H is no measure of penetration)."""
    b = next(b for b in s.scene.boundary if b.type == "terrain")
    H, cell, origin = terrain_of(b, s.scene)
    x = s.fluid_host(["x"])["x"]
    return int(np.sum(depth_below(H, cell, origin, x, 2 * s.r0) > s.r0))


def _run(name, t_end, check, **ov):
    s = Solver(sc.load(CASES / f"{name}.toml", {"solver.end_time": t_end, **ov}))
    worst = 0
    while s.t < t_end - 1e-12:
        s.step()
        if s.step_count % 10 == 0:
            worst = max(worst, check(s))
    h = s.fluid_host(["x", "v"])
    assert np.all(np.isfinite(h["x"])) and np.all(np.isfinite(h["v"]))
    return s, max(worst, check(s))


def test_vent_jet_at_30_m_per_s_hits_the_crater_wall_without_leaks():
    s, leaks = _run("stress_vent_jet", 0.12, _terrain_leaks)
    assert leaks == 0
    assert s.n_fluid > 500 and max(s.diag["v_max"]) > 29.0  # the jet was fired
    assert max(s.diag["pred_err_max"]) < 0.1 and max(s.diag["n_contact"]) > 5  # it hit the wall


def test_lava_on_a_55_degree_face_without_friction():
    s, leaks = _run("stress_steep_slope", 0.5, _terrain_leaks)
    assert leaks == 0
    x = s.fluid_host(["x"])["x"]
    assert x[:, 0].max() > 0.6  # it went over the edge and down the face
    # measured 0.036 (predicted max compression of the committed state; eta = 0.01 on the mean)
    assert max(s.diag["pred_err_max"]) < 0.05 and sum(s.diag["cap_hit"]) == 0, max(s.diag["pred_err_max"])


def _smoke_burst(n_target, **ov):
    s = Solver(sc.load(CASES / "stress_smoke_burst.toml", ov))
    while s.smoke.n < n_target:
        s.step()
        assert s.step_count < 80
    for _ in range(5):
        s.step()
    h = s.smoke.host_arrays()
    lo, hi = np.asarray(s.lo), np.asarray(s.hi)
    assert len(h["x"]) >= n_target and np.all(np.isfinite(h["x"])) and np.all(np.isfinite(h["v"]))
    assert np.all((h["x"] >= lo) & (h["x"] <= hi))
    assert h["v"][:, 2].mean() > 0.0  # rising
    assert min(s.diag["dt"]) > 2e-4  # the time step did not collapse
    # the lava under it is untouched: its predicted compression stays at the level of a pool at rest
    # (measured 0.0065 with 1e5 and with 1.6e4 smoke particles; eta = 0.01 on the mean). The bound
    # fails with uncalibrated multi-layer walls (psi_b = rho0 V_b, akinci_gamma = 1): 0.030
    assert max(s.diag["pred_err_max"]) < 0.01, max(s.diag["pred_err_max"])


def test_smoke_burst_stays_stable():
    """The burst of cases/stress_smoke_burst.toml over a 0.4 m x 0.4 m pool: the same emission per
    area (every hot surface particle every step), >= 1.6e4 smoke particles; ~20 s."""
    _smoke_burst(16_000, **{"domain.upper": [0.5, 0.5, 2.0], "fluid[0].upper": [0.4, 0.4, 0.06],
                            "boundary[0].upper": [0.4, 0.4, 0.3]})


@pytest.mark.slow
def test_smoke_burst_of_1e5_particles_stays_stable():
    """The full case, >= 1e5 smoke particles (~130 s on one core; the claims are those of the CI
    version above, at the case's scale)."""
    _smoke_burst(100_000)


def test_solid_lava_melts_again_under_new_lava():
    def below_plate(s):
        x = s.fluid_host(["x"])["x"]
        return int(np.sum((x[:, 2] < -s.r0) | (x[:, 0] < -s.r0) | (x[:, 0] > 0.4 + s.r0)
                          | (x[:, 1] < -s.r0) | (x[:, 1] > 0.4 + s.r0)))
    s, leaks = _run("stress_remelt", 1.2, below_plate)
    assert leaks == 0
    assert s.diag["n_solid"][0] == 800 and sum(s.diag["n_melted"]) > 50
    assert max(s.diag["pred_err_max"]) < 0.1


def test_eruption_vent_pipe_holds_the_lava():
    """cases/eruption.toml with a 0.2 m vent pipe, erupting from its bottom. Before the cliff normals
    were fixed (volcano_sph/terrain.py) the first particle went > 0.5 r0 into the pipe floor at 0.84 s
    and 45 were > r0 deep at 1.6 s (second eruption); now none, to 1.7 s."""
    S = sc.load(CASES / "eruption.toml", {"solver.end_time": 1.7})
    b = next(b for b in S.boundary if b.type == "terrain")
    b.vent_depth = 0.2
    S.emitter[0].position[2] = 0.906  # 1.5 r0 above the pipe bottom
    s = Solver(S)
    worst = 0
    while s.t < 1.7 - 1e-12:
        s.step()
        if s.step_count % 10 == 0:
            worst = max(worst, _terrain_leaks(s))
    assert worst == 0 and s.n_fluid > 600
