"""[effects.damping] (physics/damping.py): a fully periodic body whose pair forces conserve momentum
loses it only to the damping, as exp(-c t) (the analytic solution of dv/dt = -c v), at any step;
after ``until`` the momentum is conserved again."""
import math

import numpy as np
import pytest

from volcano_sph import scene as sc
from volcano_sph.solver import Solver

from validation.damping_settle import BOX, momentum  # the validation case's scene


@pytest.mark.parametrize("dt_max", [0.004, 0.001])
def test_momentum_decays_as_exp_minus_ct_then_is_conserved(dt_max):
    s = Solver(sc.loads(BOX, {"solver.dt_max": dt_max}), "cpu")
    assert [e.key for e in s.effects] == ["viscosity", "damping"] and "damping" in s.timers
    P0 = momentum(s)
    checked = 0
    while s.t < 0.1 - 1e-12:
        s.step()
        P = momentum(s)
        ref = P0 * math.exp(-5.0 * s.t)
        assert np.allclose(P, ref, rtol=1e-9, atol=1e-12 * np.abs(P0).max()), (s.t, P, ref)
        checked += 1
    assert checked >= 20 and np.linalg.norm(P) < 0.7 * np.linalg.norm(P0)  # it did decay (e^-0.5 = 0.61)
    P1 = momentum(s)
    for _ in range(10):  # after `until`: no damping, momentum conserved
        s.step()
    assert np.allclose(momentum(s), P1, rtol=1e-9, atol=1e-12 * np.abs(P0).max())


def test_a_scene_without_damping_runs_no_damping_stage():
    s = Solver(sc.loads(BOX.replace("[effects.damping]\nrate = 5.0\nuntil = 0.1\n", "")), "cpu")
    assert "damping" not in s.timers and all(e.key != "damping" for e in s.effects)


def test_bad_rate_is_one_line():
    with pytest.raises(sc.SceneError, match=r"effects.damping.rate: must be > 0.0"):
        sc.loads(BOX, {"effects.damping": {"rate": 0.0}})
