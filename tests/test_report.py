"""Table 2 analogue (volcano-sph report): per-frame counts and times add up to the run's own totals."""
import numpy as np
import xarray as xr

from tests.scenes import tiny_lava
from volcano_sph.cli import main
from volcano_sph.solver import run


def test_table2_counts_and_times(tmp_path, capsys):
    S = tiny_lava(**{"effects.phase": {"T_solidify": 1449.9, "T_melt": 1460.0},
                     "effects.smoke": {"T_smoke": 1300.0, "rate": 20.0}, "solver.end_time": 0.08})
    s = run(S, tmp_path, progress=False)
    assert main(["surface", str(tmp_path)]) == 0
    assert main(["report", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| Frame |" in out and "#Smoke" in out
    ds = xr.open_dataset(tmp_path / "table2.nc")
    assert np.array_equal(ds.n_lava_fluid + ds.n_lava_solid, ds.n_lava)
    assert int(ds.n_lava[-1]) == s.n_fluid and int(ds.n_mountain[0]) == s.n_boundary
    assert int(ds.n_smoke[-1]) == s.smoke.n > 0 and int(ds.n_lava_solid[-1]) > 0
    assert int(ds.steps.sum()) == s.step_count
    d = xr.open_dataset(tmp_path / "diagnostics.nc")
    assert np.isclose(float(ds.simulation_time.sum()), float(d.time_step.sum()))
    assert np.isclose(float(ds.heat_state_time.sum()), float(d.time_heat.sum() + d.time_state_transition.sum()))
    assert np.all(np.isfinite(ds.surface_time)) and ds.surface_time.attrs["units"] == "s"


def test_report_without_run_is_one_clear_error(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err
