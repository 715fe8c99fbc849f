"""Table 2 analogue (volcano-sph report): per-frame counts and times against what the run itself
showed while it ran (live solver state at each frame, wall clocks around the steps and around the
heat / cooling / state-transition stages), not against the diagnostics the table is summed from."""
import time

import numpy as np
import xarray as xr

from tests.scenes import TINY_DAM, VENT
from volcano_sph import io
from volcano_sph import scene as sc
from volcano_sph.cli import main
from volcano_sph.solver import Solver, run
from volcano_sph.effects import SLOTS, slot_of

HEAT_STAGES = ("heat", "cooling", "state_transition")


def _lava_with_vent():
    """tiny_lava (Seeton lava at 1450 K on 300 K walls) with air cooling, a hysteresis band just below
    the lava temperature (the lava solidifies where the walls cool it), smoke, and a vent, so that the
    lava count changes from frame to frame (rows past a frame's count are fill values in the file)."""
    ov = {"material.rest_density": 2700.0, "material.conductivity": 50.0,
          "effects.conduction": {"boundary_conductivity": 20.0},
          "effects.viscosity": {"model": "seeton2006", "preset": "basalt_fuji1707", "mu_max": 1e5,
                                "wall": "no_slip"},
          "effects.cooling": {"h_conv": 50.0},
          "effects.phase": {"T_solidify": 1449.9, "T_melt": 1460.0},
          "effects.smoke": {"T_smoke": 1300.0, "rate": 20.0}, "solver.end_time": 0.08}
    S = sc.loads(TINY_DAM + VENT, ov)
    S.fluid[0].temperature = 1450.0
    return S


def test_table2_counts_and_times_match_the_live_run(tmp_path, capsys, monkeypatch):
    live = []  # per frame: what the solver held when the frame was written
    steps = []  # per step: (frame it belongs to, outside wall time of the step, of its heat stages)
    stage_wall = [0.0]
    orig_frame, orig_step = io.RunWriter.frame, Solver.step

    def frame(self):
        s = self.solver
        ph = s.fluid_host(["phase"])["phase"]
        live.append(dict(t=s.t, n_lava=s.n_fluid, n_solid=int(np.sum(ph == 1)), n_smoke=s.smoke.n,
                         n_boundary=s.n_boundary))
        return orig_frame(self)

    def step(self):
        if not steps:  # first step: wrap the stage functions of the heat + state group with a clock
            for e in self.effects:
                if e.stage in HEAT_STAGES:
                    name = SLOTS[slot_of(e)]

                    def timed(ctx, _work=getattr(e, name)):
                        t0 = time.perf_counter()
                        _work(ctx)
                        stage_wall[0] += time.perf_counter() - t0
                    setattr(e, name, timed)
        stage_wall[0] = 0.0
        t0 = time.perf_counter()
        rec = orig_step(self)
        steps.append((len(live), time.perf_counter() - t0, stage_wall[0]))
        return rec

    monkeypatch.setattr(io.RunWriter, "frame", frame)
    monkeypatch.setattr(Solver, "step", step)
    s = run(_lava_with_vent(), tmp_path, progress=False)
    monkeypatch.undo()
    assert main(["surface", str(tmp_path)]) == 0
    assert main(["report", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| Frame |" in out and "#Smoke" in out
    ds = xr.open_dataset(tmp_path / "table2.nc")
    nf = len(live)
    assert ds.sizes["frame"] == nf >= 4
    L = {k: np.array([f[k] for f in live]) for k in live[0]}
    assert np.allclose(ds.time, L["t"], rtol=0, atol=1e-12)
    # counts: the table (read back from particles.nc) against the solver's own arrays at each frame
    assert np.array_equal(ds.n_lava, L["n_lava"]) and len(set(L["n_lava"])) >= 3  # the vent added lava
    assert np.array_equal(ds.n_lava_solid, L["n_solid"]) and L["n_solid"][-1] > 0
    assert np.array_equal(ds.n_lava_fluid, L["n_lava"] - L["n_solid"]) and L["n_lava"][-1] > L["n_solid"][-1]
    assert np.array_equal(ds.n_smoke, L["n_smoke"]) and L["n_smoke"][-1] > 0
    assert np.all(ds.n_mountain == L["n_boundary"]) and L["n_boundary"][0] > 0
    # steps and times per frame: a step belongs to the first frame written after it
    fr = np.array([k for k, _, _ in steps])
    wall = np.bincount(fr, [w for _, w, _ in steps], minlength=nf)
    heat = np.bincount(fr, [w for _, _, w in steps], minlength=nf)
    assert np.array_equal(ds.steps, np.bincount(fr, minlength=nf)) and int(ds.steps[0]) == 0
    assert ds.steps.sum() == s.step_count == len(steps)
    sim, hs = ds.simulation_time.values, ds.heat_state_time.values
    # the solver's clock runs inside ours: never above it, and within the bookkeeping of a step below it
    n = ds.steps.values
    assert np.all(sim <= wall) and np.all(wall - sim <= 0.1 * wall + 2e-3 * n), (sim, wall)
    assert np.all(hs >= heat) and np.all(hs - heat <= 0.1 * heat + 2e-4 * n), (hs, heat)
    assert np.all(hs[1:] > 0) and np.all(hs <= sim)
    assert np.all(np.isfinite(ds.surface_time)) and ds.surface_time.attrs["units"] == "s"


def test_report_without_run_is_one_clear_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err
