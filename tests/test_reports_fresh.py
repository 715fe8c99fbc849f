"""The shipped reports match the shipped code, and the README and reports/summary.md match the reports.

Fails while any reports/*.nc is stale (its recorded source hash differs from the tree: a change to
volcano_sph/, a case file or a scene file it reads ships without a rerun report; `volcano-sph
validate --stale` lists them, `python -m validation --all` or `python -m validation CASE ...`
reruns them), while a case has no report or a shipped report is quick mode, and while the README's
generated blocks or reports/summary.md differ from what `python -m validation.readme` makes of
the reports.

The tests marked ``reports`` run in CI with the rest (``make test``); alone:
``pytest -m reports tests/test_reports_fresh.py``.
"""
from pathlib import Path

import pytest

from validation.runner import CASES
from volcano_sph import provenance as pv

ROOT = Path(__file__).resolve().parents[1]
REPORTS = ROOT / "reports"


@pytest.mark.reports
@pytest.mark.parametrize("name", CASES)
def test_shipped_report_is_fresh(name):
    f = REPORTS / f"{name}.nc"
    assert f.exists(), f"no reports/{name}.nc: run python -m validation {name}"
    st = pv.report_status(f, name)
    assert not st["stale"], (f"reports/{name}.nc is stale ({st['reason']}"
                             + (f": {', '.join(st['changed'])}" if st["changed"] else "")
                             + f"): rerun python -m validation {name}")


#: community benchmarks and verification cases scored against external theory or data (issue 16: "where
#: the solver misses, the report says so"): their shipped report may record a miss, which the README row
#: must then show as FAIL
MAY_MISS = {"huppert_bm1", "huppert_bm_a", "lister_bm_c", "nusselt_film"}


@pytest.mark.reports
@pytest.mark.parametrize("name", CASES)
def test_shipped_report_is_full_mode_and_passed(name):
    import xarray as xr
    f = REPORTS / f"{name}.nc"
    assert f.exists(), f"no reports/{name}.nc"
    with xr.open_dataset(f) as d:
        a = dict(d.attrs)
    assert int(a.get("quick", 1)) == 0, f"reports/{name}.nc is a quick-mode report"
    assert float(a.get("wall_time_s", 0)) > 0, f"reports/{name}.nc records no wall time"
    if name in MAY_MISS and int(a.get("passed", 0)) != 1:
        row = [ln for ln in (REPORTS.parent / "README.md").read_text().splitlines() if ln.startswith(f"| `{name}` |")]
        assert row and "| **FAIL**: " in row[0], f"README.md does not show the miss of reports/{name}.nc"
        return
    assert int(a.get("passed", 0)) == 1, f"reports/{name}.nc did not pass"


def test_no_report_without_a_case():
    extra = sorted(f.stem for f in REPORTS.glob("*.nc") if f.stem not in CASES)
    assert not extra, f"reports made by no validation case: {extra}"


@pytest.mark.reports
def test_full_validation_fits_its_budget():
    import xarray as xr
    from validation.readme import BUDGET_MIN
    total = 0.0
    for name in CASES:
        with xr.open_dataset(REPORTS / f"{name}.nc") as d:
            total += float(d.attrs.get("wall_time_s", 0.0))
    assert 0 < total <= BUDGET_MIN * 60, total


@pytest.mark.reports
def test_lava_benchmarks_fit_40_minutes():
    """Issue 16: the full mode of the four lava-flow benchmarks together under 40 min on 2 cores."""
    import xarray as xr
    total = 0.0
    for name in ("huppert_bm1", "huppert_bm_a", "lister_bm_c", "garel_bm3"):
        with xr.open_dataset(REPORTS / f"{name}.nc") as d:
            total += float(d.attrs["wall_time_s"])
    assert 0 < total <= 40 * 60, total


def test_readme_and_summary_agree_with_the_reports():
    from validation.readme import check
    diffs = check(ROOT / "README.md", REPORTS)
    assert not diffs, "README.md / reports/summary.md disagree with the reports (python -m validation.readme):\n" + \
        "\n".join(diffs)[:4000]


@pytest.mark.reports
@pytest.mark.parametrize("name", pv.FIGURES)
def test_shipped_figure_is_fresh(name):
    """The rendered paper figures (make figures) record their sources and runs like the reports."""
    st = pv.figure_status(REPORTS / name)
    assert not st["stale"], (f"reports/{name} is stale ({st['reason']}"
                             + (f": {', '.join(st['changed'])}" if st["changed"] else "") + "): rerun make figures")
