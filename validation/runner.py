"""Runs validation cases, writes reports/<case>.nc + .png and reports/summary.md."""
import importlib
import sys
from pathlib import Path

CASES = ["pcisph_density_error", "heat_vs_fipy", "seeton_curves", "slope_viscosity", "surface_accuracy",
         "poiseuille_morris1997", "friction_slowdown",
         "casa_friction", "xsph_tank_rest"]


def main(cases=None, quick=False, out="reports", backend="cpu"):
    from volcano_sph.io import git_rev, versions
    import json
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ok = True
    for name in cases or CASES:
        mod = importlib.import_module(f"validation.{name}")
        ds = mod.run(quick=quick, backend=backend)
        ds.attrs.update(git_rev=git_rev(), versions=json.dumps(versions()))
        ds.to_netcdf(out / f"{name}.nc")
        mod.plot(ds, out / f"{name}.png")
        ok &= bool(ds.attrs["passed"])
        print(f"{name}: {'PASS' if ds.attrs['passed'] else 'FAIL'}", flush=True)
    write_summary(out)
    return 0 if ok else 1


def write_summary(out="reports"):
    """reports/summary.md: every case with a report on disk (not only the ones run now), pass/fail,
    mode and commit, criterion, and its figure embedded below the table."""
    out = Path(out)
    lines = ["| case | passed | criterion | figure |", "|---|---|---|---|"]
    # the summary lists every case with a report on disk (not only the ones run now)
    import xarray as xr
    for name in CASES:
        f = out / f"{name}.nc"
        if f.exists():
            with xr.open_dataset(f) as d:
                mode = "quick" if int(d.attrs.get("quick", 0)) else "full"
                lines.append(f"| {name} | {'PASS' if d.attrs['passed'] else 'FAIL'} ({mode}, {d.attrs.get('git_rev', '?')})"
                             f" | {d.attrs['criterion']} | [{name}.png]({name}.png) |")
    # the report embeds every case's figure below the table
    figs = [f"### {name}\n\n![{name}]({name}.png)\n" for name in CASES if (out / f"{name}.png").exists()]
    (out / "summary.md").write_text("\n".join(lines) + "\n\n## Figures\n\n" + "\n".join(figs))
