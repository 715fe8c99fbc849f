"""Shared conventions of the validation figures (each case's ``plot(ds, path)``).

- ``title``: the figure title says one thing, the case and its verdict (``<case>: PASS``, with
  ``(quick)`` on a quick-mode report); numbers go into legends, annotations or axis labels.
- ``log_ticks``: log axes carry only as many labelled ticks as fit (1-2-5 or decades, never the
  crowded minor labels matplotlib puts on short log ranges), all in one notation per axis.
- Axis labels carry units in brackets, ``[-]`` for a dimensionless quantity.

A case that imports this module names ``validation/figures.py`` in its ``SOURCES`` (provenance).
"""
import math

import numpy as np

# mantissa sets per decade for ranges too short for three decade labels, in order of preference
# where two give as many labels
_SUBS = ((1, 2, 5), (1, 2, 3, 5), (1, 2, 4, 6, 8), (1, 2, 3, 4, 6, 8), (1, 2, 3, 4, 5, 6, 7, 8, 9))


def title(fig, case, ds):
    """One message: the case and its verdict."""
    a = ds.attrs
    verdict = "PASS" if int(a.get("passed", 0)) else "FAIL"
    fig.suptitle(f"{case}: {verdict}" + (" (quick)" if int(a.get("quick", 0)) else ""))


def _label(v, plain):
    if plain:
        return f"{v:g}"
    m, e = f"{v:.0e}".split("e")
    return f"$10^{{{int(e)}}}$" if m == "1" else f"${m}\\times10^{{{int(e)}}}$"


def _fits(ax, axis, ticks, lo, hi, length_px, renderer):
    """Whether the labels of ``ticks`` keep a gap between neighbours on an axis ``length_px`` long."""
    if len(ticks) < 2:
        return True
    plain = all(1e-3 <= v < 1e4 for v in ticks)
    size = axis.get_ticklabels()[0].get_fontsize() if axis.get_ticklabels() else 10
    pos = np.log10(ticks)
    px = (pos - np.log10(lo)) / (np.log10(hi) - np.log10(lo)) * length_px
    ext = []
    for v in ticks:
        t = ax.figure.text(0, 0, _label(v, plain), fontsize=size)
        bb = t.get_window_extent(renderer)
        t.remove()
        ext.append(bb.width if axis is ax.xaxis else bb.height)
    ext = np.asarray(ext)
    pad = size * ax.figure.dpi / 72  # one em between labels
    return bool(np.all(np.diff(px) >= 0.5 * (ext[1:] + ext[:-1]) + pad))


def _next_step(step):
    """1, 2, 5, 10, 20, 50, ..."""
    m = step / 10 ** math.floor(math.log10(step))
    return round(step * (2 if m in (1, 5) else 2.5))


def log_ticks(ax):
    """Legible major ticks on every log axis of ``ax``: decades where three or more are in view (every
    n-th decade where they would touch), else the most labels that keep clear of each other (1-2-5
    preferred); one notation per axis; minor ticks unlabelled. Call after the data and limits are
    set and before tight_layout (which shrinks the axes a little: the check allows for it)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter
    renderer = ax.figure.canvas.get_renderer()
    bbox = ax.get_window_extent(renderer)
    for axis, scale, length in ((ax.xaxis, ax.get_xscale(), bbox.width),
                                (ax.yaxis, ax.get_yscale(), bbox.height)):
        if scale != "log":
            continue
        lo, hi = sorted(axis.get_view_interval())
        if not (lo > 0 and np.isfinite(hi) and hi > lo):
            continue
        length *= 0.85
        k0, k1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
        inside = lambda vs: [v for v in vs if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9)]
        decades = inside([10.0 ** k for k in range(k0, k1 + 1)])
        best = decades if len(decades) >= 3 and _fits(ax, axis, decades, lo, hi, length, renderer) else None
        for subs in (_SUBS if len(decades) < 3 else ()):
            ticks = inside([float(f"{s}e{k}") for k in range(k0, k1 + 1) for s in subs])
            if _fits(ax, axis, ticks, lo, hi, length, renderer) and (best is None or len(ticks) > len(best)):
                best = ticks
        step = 1
        while best is None:  # whole decades are still too close: every step-th decade (1, 2, 5, 10, ...)
            ticks = inside([10.0 ** k for k in range(k0, k1 + 1) if k % step == 0])
            if _fits(ax, axis, ticks, lo, hi, length, renderer):
                best = ticks
            step = _next_step(step)
        plain = all(1e-3 <= v < 1e4 for v in best)
        axis.set_major_locator(FixedLocator(best))
        axis.set_major_formatter(FuncFormatter(lambda v, _, plain=plain: _label(v, plain)))
        axis.set_minor_locator(LogLocator(base=10, subs="auto", numticks=12))
        axis.set_minor_formatter(NullFormatter())
