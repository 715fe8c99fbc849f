"""Neighbour search against a brute-force oracle (scipy cKDTree)."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from volcano_sph.backends.cpu import CPUBackend
from volcano_sph.neighbors import Grid


def search(xq, xs, lo, hi, h, same, periodic=(False, False, False)):
    b = CPUBackend()
    grid = Grid(lo, hi, h, periodic)
    cells = grid.cells(xs)
    order = np.argsort(cells, kind="stable")
    xs = np.ascontiguousarray(xs[order])
    cs = grid.cell_start(cells[order])
    if same:
        xq = xs
    start = np.zeros(len(xq) + 1, np.int64)
    total = b.neighbour_counts(xq, same, xs, cs, grid, h, start)
    idx = np.zeros(max(total, 1), np.int64)
    b.neighbour_fill(xq, same, xs, cs, grid, h, start, idx)
    return xq, xs, [set(idx[start[i]:start[i + 1]]) for i in range(len(xq))]


def oracle(xq, xs, h, same):
    t = cKDTree(xs)
    out = []
    for i, p in enumerate(xq):
        # strictly inside: |d| < h, as the solver's test
        cand = t.query_ball_point(p, h * (1 + 1e-12))
        out.append({j for j in cand if np.sum((p - xs[j]) ** 2) < h * h and not (same and j == i)})
    return out


CASES = {
    "random": lambda rng: rng.uniform(0, 1, (800, 3)),
    "clustered": lambda rng: 0.51 + rng.uniform(0, 0.04, (300, 3)),  # all inside one cell
    "cell_faces": lambda rng: np.round(rng.uniform(0, 1, (600, 3)) / 0.1) * 0.1,  # on cell boundaries
    "one": lambda rng: np.array([[0.5, 0.5, 0.5]]),
    "edges": lambda rng: np.vstack([np.zeros(3), np.ones(3), rng.uniform(0, 1, (100, 3))]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fluid_fluid_matches_oracle(case):
    rng = np.random.default_rng(0)
    xs = CASES[case](rng)
    h = 0.1
    xq, xs_sorted, got = search(None, xs, [0, 0, 0], [1, 1, 1], h, True)
    assert got == oracle(xs_sorted, xs_sorted, h, True)


def test_query_against_other_set_and_empty():
    rng = np.random.default_rng(2)
    xs = rng.uniform(0, 1, (500, 3))
    xq = rng.uniform(0, 1, (200, 3))
    h = 0.13  # cell size not a divisor of the domain
    _, xs_sorted, got = search(xq, xs, [0, 0, 0], [1, 1, 1], h, False)
    assert got == oracle(xq, xs_sorted, h, False)
    # empty point set: every query has no neighbours and nothing is indexed out of bounds
    _, _, got = search(xq, np.zeros((0, 3)), [0, 0, 0], [1, 1, 1], h, False)
    assert all(len(s) == 0 for s in got)


@pytest.mark.parametrize("periodic", [(True, False, False), (False, True, True), (True, True, True)])
def test_periodic_search_matches_periodic_oracle(periodic):
    """Periodic axes: the neighbours across the opposite faces, by the minimum image (cKDTree with
    boxsize is the oracle); the domain 1.05 x 0.9 x 0.6 m with h = 0.13 m does not divide by h, so
    the grid must stretch its cells to a whole number per period."""
    rng = np.random.default_rng(5)
    lo, hi = np.array([0.0, -0.3, 0.1]), np.array([1.05, 0.6, 0.7])
    h = 0.13
    xs = lo + rng.uniform(0, 1, (900, 3)) * (hi - lo)
    xs[:40, 0] = lo[0] + rng.uniform(0, 1e-3, 40)  # right at the faces
    xs[40:80, 1] = hi[1] - rng.uniform(0, 1e-3, 40)
    xq, xs_sorted, got = search(None, xs, lo, hi, h, True, periodic)
    L = hi - lo
    box = np.where(periodic, L, 1e6)  # cKDTree: a huge period = open axis
    t = cKDTree(xs_sorted - lo, boxsize=box)
    want = []
    for i, p in enumerate(xs_sorted - lo):
        cand = t.query_ball_point(p, h * (1 + 1e-12))
        d = p - (xs_sorted[cand] - lo)
        d = np.where(periodic, d - L * np.round(d / L), d)
        want.append({j for j, dd in zip(cand, d) if np.sum(dd ** 2) < h * h and j != i})
    assert got == want
    # some pairs do cross a face (the test would not notice a missing wrap otherwise)
    crossing = sum(1 for i, s in enumerate(got) for j in s
                   if np.any(np.abs(xs_sorted[i] - xs_sorted[j])[list(periodic)] > h))
    assert crossing > 50


def test_periodic_grid_cells_divide_the_period_and_bad_lengths_raise():
    from volcano_sph.neighbors import periodic_cell_size
    g = Grid([0, 0, 0], [1.0, 0.5, 0.7], 0.13, (True, True, False))
    assert g.cell_size >= 0.13
    for a in (0, 1):
        n = (g.per[a]) / g.cell_size
        assert abs(n - round(n)) < 1e-9 and g.dims[a] == round(n)
    assert g.per == (1.0, 0.5, 0.0)
    with pytest.raises(ValueError, match="common cell size"):
        periodic_cell_size([0, 0, 0], [1.0, 0.77, 1.0], 0.1, (True, True, False))
