"""PCISPH accuracy against cost (validation/pcisph_density_error.py, quick sweep, one timing repeat):
along the eta curve and the min_iterations curve the realised compression of the accepted state (the
solver's density stage at the start of the next step, not the PCISPH loop's exit variable) never rises
as the machine-independent cost (pair evaluations) rises, tighter knobs cost more, and the realised
mean compression stays within its bound wherever the iteration cap was not hit."""
import numpy as np
import pytest


@pytest.fixture(scope="module")
def sweep():
    from validation import pcisph_density_error as case
    return case.sweep(quick=True, repeats=1)


def _curve(ds, name):
    idx = np.flatnonzero(ds[f"on_{name}_curve"].values)
    knob = -ds.eta.values[idx] if name == "eta" else ds.min_iterations.values[idx]
    return idx[np.argsort(knob)]  # loose to tight


@pytest.mark.parametrize("name", ["eta", "min_iterations"])
def test_accuracy_monotone_in_machine_independent_cost(sweep, name):
    idx = _curve(sweep, name)
    assert len(idx) >= 3
    cost = sweep.pair_evals.values[idx]
    assert np.all(np.diff(cost) > 0), cost  # tighter knob: more pair evaluations (the knob binds)
    for var in ("err_real_mean_avg", "err_real_max_avg"):
        e = sweep[var].values[idx]  # already in cost order
        assert np.all(np.diff(e) < 0), (var, e)
    e = sweep.err_real_mean_avg.values[idx]
    assert e[-1] < 0.5 * e[0]  # the curve spans a real accuracy range


def test_realised_compression_bound(sweep):
    ok = sweep.cap_hits.values == 0
    eta = sweep.eta.values
    assert ok.all()  # quick sweep: the cap (100) is never hit
    assert np.all(sweep.err_real_mean_avg_nocap.values <= eta)
    assert np.all(sweep.err_real_mean_nocap.values <= 1.5 * eta)
    # where eta binds, the accepted state sits close to eta: the bound is tight, not vacuous
    tight = sweep.frac_eta_bound.values > 0.9
    assert tight.any() and np.all(sweep.err_real_mean_avg.values[tight] > 0.5 * eta[tight])


def test_units_and_determinism(sweep):
    for k, v in sweep.variables.items():
        assert "units" in v.attrs and "long_name" in v.attrs, k
    assert int(sweep.attrs["error_bound_ok"]) == 1 and int(sweep.attrs["monotone_ok"]) == 1
    assert (sweep.steps.values == sweep.steps.values[0]).all()  # same steps: the cost differences are iterations
