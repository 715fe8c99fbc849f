"""The validation frame: the PCISPH density-error case in quick mode."""
import pytest

from validation import pcisph_density_error as case


@pytest.fixture(scope="module")
def ds():
    return case.run(quick=True)


def test_error_stays_below_eta_when_cap_not_hit(ds):
    assert ds.attrs["error_bound_ok"] == 1
    assert (ds.err_pred_mean <= ds.eta).all()
    assert (ds.wall_per_sim_s > 0).all() and "units" in ds.wall_per_sim_s.attrs


@pytest.mark.xfail(strict=True, reason="KNOWN DEFECT (open in issue 2): hydrostatic bottom pressure is ~58% "
                   "above rho0 g depth in the quick tank (wall-adjacent penetration, see test_pcisph)")
def test_hydrostatic_pressure_within_2_percent(ds):
    assert ds.attrs["hydrostatic_rel_error"] <= 0.02
