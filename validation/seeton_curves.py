"""Seeton / Walther viscosity curves (eq 3) fitted to published data, one preset per liquid.

For every preset in ``volcano_sph.physics.viscosity_seeton2006.PRESETS``: the fit (q, y, gamma)
over the preset's declared temperature range, the relative error of the fitted mu at every data
point (in range and, shown but not judged, outside it), and monotonic decrease of mu with T on a
dense grid over the range. The two lava presets have two points each, which determine (q, y)
exactly: for them the case checks the fit machinery and monotonicity, not the model's shape.
Criterion: every preset's in-range max relative error <= 5 % and mu strictly decreasing in range.
Also timed: the cost of evaluating eq 3 per particle on the CPU backend.
"""
import time

import numpy as np
import xarray as xr

from volcano_sph.physics.viscosity_seeton2006 import PRESETS, preset, seeton_mu

CASE = "seeton_curves"
SOURCES = ["validation/figures.py"]  # files besides volcano_sph/ this report depends on (provenance)


def run(quick=False, backend="cpu") -> xr.Dataset:
    names = list(PRESETS)
    npts = max(len(PRESETS[n]["T"]) for n in names)
    Td = np.full((len(names), npts), np.nan)
    mud = np.full_like(Td, np.nan)
    mufit = np.full_like(Td, np.nan)
    inr = np.zeros_like(Td, dtype=np.int8)
    q_, y_, g_, maxerr, mono = [], [], [], [], []
    grid = np.zeros((len(names), 200))
    mugrid = np.zeros_like(grid)
    for i, n in enumerate(names):
        p = PRESETS[n]
        T = np.asarray(p["T"], float)
        q, y, g, rho = preset(n)
        lo, hi = p.get("range", (T.min(), T.max()))
        m = seeton_mu(T, q, y, g, p["rho"])
        k = len(T)
        Td[i, :k], mud[i, :k], mufit[i, :k] = T, p["mu"], m
        inr[i, :k] = (T >= lo) & (T <= hi)
        rel = np.abs(m / np.asarray(p["mu"]) - 1.0)
        maxerr.append(float(rel[inr[i, :k] == 1].max()))
        grid[i] = np.linspace(lo, hi, 200)
        mugrid[i] = seeton_mu(grid[i], q, y, g, rho)
        mono.append(int(np.all(np.diff(mugrid[i]) < 0)))
        q_.append(q), y_.append(y), g_.append(g)
    # cost of eq 3 per particle (CPU backend, JIT warmed up outside the timer)
    from volcano_sph.backends.cpu import CPUBackend
    b = CPUBackend()
    T = np.linspace(1300.0, 1500.0, 200_000)
    mu = np.zeros_like(T)
    q, y, g, rho = preset("basalt_fuji1707")
    b.seeton_mu(T[:10], q, y, g, rho, 1e-6, 1e8, mu[:10])
    t0 = time.perf_counter()
    for _ in range(5):
        b.seeton_mu(T, q, y, g, rho, 1e-6, 1e8, mu)
    ns_per = (time.perf_counter() - t0) / 5 / T.size * 1e9
    ok = [int(e <= 0.05 and mo == 1) for e, mo in zip(maxerr, mono)]
    ds = xr.Dataset(
        {"T_data": (("preset", "point"), Td, {"units": "K", "long_name": "data temperature"}),
         "mu_data": (("preset", "point"), mud, {"units": "Pa s", "long_name": "published dynamic viscosity"}),
         "mu_fit": (("preset", "point"), mufit, {"units": "Pa s", "long_name": "eq 3 with the fitted (q, y, gamma)"}),
         "in_range": (("preset", "point"), inr, {"units": "1", "long_name": "point inside the fitted range"}),
         "q": ("preset", q_, {"units": "1", "long_name": "q of eq 3 (log10 log10(nu[mm2/s] + gamma) = q - y log10 T[K])"}),
         "y": ("preset", y_, {"units": "1", "long_name": "y of eq 3"}),
         "gamma": ("preset", g_, {"units": "1", "long_name": "gamma of eq 3"}),
         "max_rel_error": ("preset", maxerr, {"units": "1", "long_name": "max |mu_fit/mu_data - 1| in range"}),
         "monotonic": ("preset", mono, {"units": "1", "long_name": "mu strictly decreasing with T in range"}),
         "preset_passed": ("preset", ok, {"units": "1"}),
         "T_grid": (("preset", "g"), grid, {"units": "K"}),
         "mu_grid": (("preset", "g"), mugrid, {"units": "Pa s"}),
         "eval_ns_per_particle": ((), ns_per, {"units": "ns", "long_name": "CPU cost of eq 3 per particle"})},
        coords={"preset": names},
        attrs={"case": CASE, "reference": "; ".join(f"{n}: {PRESETS[n]['source']}" for n in names),
               "criterion": "every preset: max relative error of the fit <= 5 % over its range, mu strictly "
                            "decreasing with T",
               "passed": int(all(ok)), "backend": backend, "quick": int(quick)})
    return ds


def plot(ds, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from validation.figures import log_ticks, title
    n = ds.sizes["preset"]
    fig, ax = plt.subplots(1, n, figsize=(3.6 * n, 3.6))
    for i, p in enumerate(ds.preset.values):
        d = ds.sel(preset=p)
        inr = d.in_range.values == 1
        out = ~inr & np.isfinite(d.T_data.values)
        ax[i].semilogy(d.T_grid, d.mu_grid, "-", label=f"eq 3 fit (max error {float(d.max_rel_error):.1%})")
        ax[i].semilogy(d.T_data.values[inr], d.mu_data.values[inr], "o", label="data (fitted)")
        if out.any():
            ax[i].semilogy(d.T_data.values[out], d.mu_data.values[out], "x", label="data (out of range)")
        ax[i].set_title(str(p), fontsize=9)
        ax[i].set_xlabel("T [K]"); ax[i].set_ylabel("mu [Pa s]")
        ax[i].legend(fontsize=7)
        log_ticks(ax[i])
    title(fig, CASE, ds)
    fig.tight_layout(); fig.savefig(path, dpi=100); plt.close(fig)


def summary(ds):
    """README result cell (validation/readme.py)."""
    fitted, exact = [], []
    for p in ds.preset.values:
        d = ds.sel(preset=p)
        inr = d.in_range.values == 1
        if inr.sum() <= 2:  # two points determine (q, y): the fit machinery is checked, not the shape
            exact.append(str(p))
            continue
        T = d.T_data.values[inr] - 273.15
        fitted.append(f"{100 * float(d.max_rel_error):.2g} % ({p}, {T.min():.0f}-{T.max():.0f} C)")
    s = "max relative error " + ", ".join(fitted)
    if exact:
        s += f"; {', '.join(exact)}: two points, fitted exactly"
    return s + ("; mu decreasing with T for every preset" if bool((ds.monotonic == 1).all()) else "; NOT monotonic")
