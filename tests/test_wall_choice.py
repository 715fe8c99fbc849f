"""The viscous wall term is an explicit scene choice for every viscosity model (issue 12).

A fluid layer sliding uniformly over a floor in a periodic channel, without gravity: fluid-fluid
viscous pairs carry nothing (uniform velocity), so any loss of momentum comes from the wall term.
"free_slip" keeps the speed (up to the wall pressure lattice); "no_slip" drags the layer; a scene without the key is refused.
"""
import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

LAYER = """
name = "sliding_layer"
[domain]
lower = [0.0, 0.0, -0.2]
upper = [0.4, 0.4, 0.3]
periodic = [true, true, false]
gravity = [0.0, 0.0, 0.0]
[solver]
particle_spacing = 0.05
dt_max = 0.001
[material]
viscosity = 1.0
boundary_viscosity = {mu_b}
[effects.conduction]
[effects.viscosity]
model = "{model}"
{wall}
[[fluid]]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.15]
velocity = [1.0, 0.0, 0.0]
temperature = 1450.0
[[boundary]]
type = "plane"
point = [0.2, 0.2, 0.0]
normal = [0.0, 0.0, 1.0]
size = [0.4, 0.4]
layers = 2
temperature = 1450.0
"""

EXTRA = {"morris1997": "", "seeton2006": 'preset = "basalt_fuji1707"\n'}


def _mean_vx(model, wall, steps=20):
    text = LAYER.format(model=model, wall=EXTRA[model] + (f'wall = "{wall}"' if wall else ""),
                        mu_b=1.0 if wall == "no_slip" else 0.0)
    s = Solver(sc.loads(text))
    for _ in range(steps):
        s.step()
    return float(np.mean(s.fluid_host(["v"])["v"][:, 0]))


@pytest.mark.parametrize("model", ["morris1997", "seeton2006"])
def test_free_slip_has_no_wall_drag_and_no_slip_has(model):
    free = _mean_vx(model, "free_slip")
    stuck = _mean_vx(model, "no_slip")
    # free slip: only the wall's pressure lattice acts tangentially (measured 8e-6 in 20 steps);
    # no slip: 5e-3 (Morris, mu = 1 Pa s) and 0.22 (Seeton, mu(1450 K) ~ 100 Pa s)
    assert abs(free - 1.0) < 1e-4
    assert stuck < 1.0 - 2e-3


@pytest.mark.parametrize("model", ["morris1997", "seeton2006"])
def test_scene_without_a_wall_choice_is_refused(model):
    with pytest.raises(sc.SceneError, match=r'effects.viscosity.wall: required \(allowed "no_slip"'):
        sc.loads(LAYER.format(model=model, wall=EXTRA[model], mu_b=0.0))
    with pytest.raises(sc.SceneError, match=r"effects.viscosity.wall: unknown value 'sticky'"):
        sc.loads(LAYER.format(model=model, wall=EXTRA[model] + 'wall = "sticky"', mu_b=0.0))


@pytest.mark.parametrize("model", ["morris1997", "seeton2006"])
def test_free_slip_with_a_wall_viscosity_is_refused(model):
    # a boundary viscosity that no term uses would be a silent no-op: the scene is refused instead
    with pytest.raises(sc.SceneError, match=r'material.boundary_viscosity: must be 0 with effects.viscosity.wall'):
        sc.loads(LAYER.format(model=model, wall=EXTRA[model] + 'wall = "free_slip"', mu_b=1.0))


def _wall_limited(steps, ignore_mu_b=False, monkeypatch=None):
    """The sliding layer (Seeton, mu(1450 K) ~ 100 Pa s) on a no-slip floor of mu_b = 1e4 Pa s: the
    wall pairs, with mu_i + mu_b, set the explicit viscous limit (~3e-5 s, against ~3e-3 s from mu)."""
    from volcano_sph.physics import viscosity_seeton2006 as vs
    if ignore_mu_b:  # the limit as it was: the fluid's mu only
        monkeypatch.setattr(vs.Seeton2006Viscosity, "_limit", lambda self, solver, mu:
                            0.125 * self.rho0 * (0.5 * solver.h) ** 2 / max(mu, 1e-300))
    text = LAYER.format(model="seeton2006", wall=EXTRA["seeton2006"] + 'wall = "no_slip"', mu_b=1e4)
    s = Solver(sc.loads(text))
    vmax = []
    for _ in range(steps):
        vmax.append(s.step()["v_max"])
    return s, np.array(vmax + [float(np.max(np.linalg.norm(s.fluid_host(["v"])["v"], axis=1)))])


def test_seeton_limit_includes_the_wall_viscosity(monkeypatch):
    s, vmax = _wall_limited(30)
    assert np.all(np.diff(vmax) <= 1e-12) and vmax[-1] <= 1.0  # the wall only ever brakes
    mean_vx = float(np.mean(s.fluid_host(["v"])["v"][:, 0]))
    assert 0.0 < mean_vx < 1.0
    _, bad = _wall_limited(30, ignore_mu_b=True, monkeypatch=monkeypatch)
    assert bad.max() > 2.0  # 30x past the wall pairs' limit: the wall layer's velocity oscillates and grows
