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


def test_hydrostatic_pressure_within_2_percent(ds):
    assert ds.attrs["hydrostatic_rel_error"] <= 0.02


def test_hydrostatic_error_falls_with_resolution(ds):
    e = ds.tank_floor_err.values
    assert e[-1] < e[0]  # (the wall time is reported beside it, never asserted)


@pytest.fixture(scope="module")
def heat():
    from validation import heat_vs_fipy
    return heat_vs_fipy.run(quick=True)


def test_sph_heat_converges_to_fipy_and_heat_kernel(heat):
    # criterion of validation/heat_vs_fipy.py: error falls with each refinement, order >= 1, finest <= 2 %
    for p in ["slab", "two_media", "pulse"]:
        d = heat.sel(problem=p)
        assert (d.rms_error.diff("r0") < 0).all(), p
        assert float(d.observed_order) >= 1.0, p
        assert float(d.rms_error[-1]) <= 0.02, p
    assert heat.attrs["passed"] == 1


def test_eq5_as_printed_fails_across_a_conductivity_jump(heat):
    # the paper's k_j T_j - k_i T_i differences drive flux at uniform T: tens of percent off FiPy
    assert float(heat.sel(problem="two_media_eq5").rms_error.min()) > 10 * float(
        heat.sel(problem="two_media").rms_error.max())


def test_seeton_presets_fit_their_data():
    from validation import seeton_curves
    ds = seeton_curves.run(quick=True)
    assert ds.attrs["passed"] == 1
    assert (ds.max_rel_error <= 0.05).all() and (ds.monotonic == 1).all()
    assert ds.sizes["preset"] >= 3


def test_surface_accuracy_quick():
    from validation import surface_accuracy
    ds = surface_accuracy.run(quick=True)
    assert ds.attrs["passed"] == 1 and (ds.watertight == 1).all()


def test_xsph_brings_the_tank_to_rest_without_spoiling_hydrostatics():
    from validation import xsph_tank_rest
    d = xsph_tank_rest.run(quick=True)
    v = d.v_max_last_second
    assert float(v.sel(eps=0.05)) < 0.03 and float(v.sel(eps=0.05)) < 0.5 * float(v.sel(eps=0.0))
    assert (d.floor_pressure_error < 0.05).all() and (d.compression_max < 0.05).all()
    assert (d.wall_time > 0).all() and d.wall_time.attrs["units"] == "s"
    assert d.attrs["passed"] == 1
