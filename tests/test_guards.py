"""The run-time guards stop a run that has gone wrong, with a SimulationError, on every path.

A NaN anywhere in the velocities, a temperature far below (or above) every source, and a non-finite
viscosity each stop the step that meets them; a field derived from the initial state (mu of T) is
written at t = 0 already, not after the first step.
"""
import re
import math

import numpy as np
import pytest

from tests.scenes import tiny_dam, tiny_hot_dam, tiny_lava
from volcano_sph.backends.cpu import max_norm, min_max
from volcano_sph.solver import SimulationError, Solver


def test_max_norm_keeps_a_nan_that_a_later_row_would_hide():
    a = np.zeros((5, 3))
    a[1, 2] = np.nan
    a[3, 0] = 2.0  # a finite row after the NaN one
    assert math.isnan(max_norm(a))
    a[1, 2] = 0.0
    assert max_norm(a) == 2.0
    a[4, 1] = 1e200  # the square overflows
    assert math.isnan(max_norm(a))


def test_min_max_sees_both_ends_and_nan():
    assert min_max(np.array([3.0, -1.0, 7.0])) == (-1.0, 7.0)
    lo, hi = min_max(np.array([3.0, np.nan, 7.0]))
    assert math.isnan(lo) and math.isnan(hi)


@pytest.mark.parametrize("where", [0, "middle", -1])
def test_a_nan_velocity_stops_the_step(where):
    s = Solver(tiny_dam())
    s.step()
    i = s.n_fluid // 2 if where == "middle" else where
    s.f["v"][i, 1] = np.nan  # rows are re-sorted by the next neighbour search: the row is where it lands
    with pytest.raises(SimulationError, match="non-finite velocity"):
        s.step()


def test_the_step_sees_the_velocities_a_vent_drives():
    """v_max of a step (its CFL limit) is max |v| as the step starts, after the vent has driven its
    inflow zone, on every step, emitting or not (the end-of-step value is reused only without vents)."""
    from tests.scenes import tiny_vent
    s = Solver(tiny_vent(**{"solver.end_time": 0.2}))
    seen = []
    orig = s._choose_dt

    def spy(v_max, cap_hit_last):
        seen.append((v_max, max_norm(s.f["v"])))
        return orig(v_max, cap_hit_last)
    s._choose_dt = spy
    recs = [s.step() for _ in range(40)]
    assert sum(r["n_emitted"] > 0 for r in recs) > 0 and sum(r["n_emitted"] == 0 for r in recs) > 0
    for a, b in seen:
        assert a == b


def test_a_temperature_far_below_every_source_stops_the_run():
    s = Solver(tiny_hot_dam())  # sources at 300 K (walls) and 1400 K (fluid): lower limit 300 - 1100 - 1 K
    s.step()
    s.f["T"][s.n_fluid // 3] = -900.0
    with pytest.raises(SimulationError, match=r"fluid temperature left its range \[300, 1400\] K \(min -8\d\d"):
        s.step()


def test_a_nan_temperature_stops_the_run_in_the_viscosity_limit():
    # the Seeton dt limit (before the heat stage) meets mu(NaN) first; the CPU's mean_max would skip it
    s = Solver(tiny_lava())
    s.step()
    s.f["T"][2] = np.nan
    with pytest.raises(SimulationError, match=r"effects.viscosity: time-step limit nan s"):
        s.step()


def test_a_nan_temperature_stops_the_run_in_the_heat_check():
    s = Solver(tiny_hot_dam())
    s.step()
    s.f["T"][2] = np.nan
    with pytest.raises(SimulationError, match="fluid temperature left its range"):
        s.step()


def test_a_nan_smoke_velocity_stops_the_run():
    s = Solver(tiny_hot_dam(**{"effects.smoke": {"T_smoke": 1300.0, "rate": 20.0, "lifetime": 0.15,
                                                  "radius": 0.05}}))
    while s.smoke.n < 5:
        s.step()
    s.smoke.arr["v"][1, 0] = np.nan
    with pytest.raises(SimulationError, match=r"effects.smoke: time-step limit nan s"):
        s.step()


def test_seeton_viscosity_is_set_before_the_first_step():
    s = Solver(tiny_lava())
    eff = next(e for e in s.effects if e.stage == "viscosity")
    mu = s.fluid_host(["mu", "T"])
    assert np.all(mu["mu"] > 0)
    np.testing.assert_allclose(mu["mu"], eff.mu_of(mu["T"]), rtol=1e-12)


# --- issue 14: inputs that used to run silently wrong ----------------------------------------------
@pytest.mark.parametrize("dt,msg", [(1.0, r"solver.dt_fixed: must be <= the force criterion"), (1e30, "solver.dt_fixed: must be"),
                                    (1e-300, r"must be 0 \(adaptive\) or >= 1e-12 s")])
def test_a_forced_step_above_the_stability_limits_is_refused(dt, msg):
    from tests.scenes import tiny_dam
    from volcano_sph.scene import SceneError
    from volcano_sph.solver import Solver
    with pytest.raises(SceneError, match=msg):
        Solver(tiny_dam(**{"solver.dt_fixed": dt})).step()
    # within the limits it runs; forcing it past them is explicit
    Solver(tiny_dam(**{"solver.dt_fixed": 1e-3})).step()
    Solver(tiny_dam(**{"solver.dt_fixed": 0.03, "solver.dt_fixed_unchecked": True})).step()
    # below the force criterion (0.025 s) but above the Courant-number-1 limit once the block moves:
    # the step that outgrows it stops the run
    s = Solver(tiny_dam(**{"solver.dt_fixed": 0.024, "solver.end_time": 1.0}))
    with pytest.raises(SimulationError, match="exceeds the Courant-number-1 limit"):
        for _ in range(200):
            s.step()


@pytest.mark.parametrize("case,over,msg", [
    ("dam_break", {"fluid[0].lower": [-0.05, 0.0, -0.05]}, r"fluid\[0\]: 992 of its particles lie inside the walls of boundary\[0\]"),
    ("dam_break", {"boundary[0].upper": [0.3, 0.2, 1.2]}, r"fluid\[0\]: \d+ of its particles lie inside the walls"),
    ("eruption", {"emitter[0].position": [3.0, 3.0, 0.2]}, r"emitter\[0\].position: .* inside the rock of boundary\[0\]"),
    ("eruption", {"boundary[0].lower": [0.0, 0.0, 0.0]}, r'boundary\[0\].lower: does not apply to type = "terrain"'),
    ("dam_break", {"boundary[0].height": 2.0}, r'boundary\[0\].height: does not apply to type = "box"'),
    ("dam_break", {"solver.particle_spacing": 1e-3}, r"scene size: about 236 GB .* raise solver.particle_spacing"),
    ("dam_break", {"solver.particle_spacing": 1e-5}, r"domain: about 1.26e\+14 grid cells .* exceed"),
    ("eruption", {"emitter[0].rate": 1e6}, r"scene size: .* the vents"),
    ("eruption", {"domain.upper": [1e300, 10.0, 10.0]}, r"domain: about .* grid cells"),
    ("eruption", {"boundary[0].cell_size": 1e-5}, r"boundary\[0\].cell_size: the generated heightfield would have"),
])
def test_geometry_and_size_are_checked_before_anything_runs(case, over, msg, capsys):
    # the checks run in `plan` as in `run` (one line, exit 2), before any large allocation
    from volcano_sph.cli import main
    args = ["plan", f"cases/{case}.toml"] + [a for k, v in over.items() for a in ("--set", f"{k}={v}")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(msg, err[0]), err


@pytest.mark.parametrize("content", [b"", b"garbage", b"\x93NUMPY\x01\x00"])
@pytest.mark.parametrize("suffix", [".npy", ".png"])
def test_a_corrupt_heightfield_is_one_line(tmp_path, capsys, content, suffix):
    from volcano_sph.cli import main
    f = tmp_path / f"h{suffix}"
    f.write_bytes(content)
    assert main(["plan", "cases/stress_steep_slope.toml", "--set", f'boundary[0].file="{f}"']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: boundary[0].file:"), err


def test_non_utf8_and_deeply_nested_scene_files_are_one_line(tmp_path, capsys):
    from volcano_sph.cli import main
    (tmp_path / "a.toml").write_bytes(b'name = "x"\n# \xff\n')
    (tmp_path / "b.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    for name, msg in (("a.toml", "is not UTF-8 text (byte 0xff"), ("b.toml", "nested too deeply")):
        assert main(["plan", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and msg in err[0], err
