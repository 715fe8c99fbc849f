"""Neighbour search against a brute-force oracle (scipy cKDTree)."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from volcano_sph.backends.cpu import CPUBackend
from volcano_sph.neighbors import Grid


def search(xq, xs, lo, hi, h, same, periodic=(False, False, False), hashed=None):
    """Neighbour lists through the cell table; ``hashed`` True / False forces that table kind
    (None: the one the grid picks; these small grids pick the direct-mapped one)."""
    from volcano_sph.neighbors import DIRECT_CELLS_PER_ROW, new_table, sort_into_table, table_rows
    b = CPUBackend()
    grid = Grid(lo, hi, h, periodic)
    cells = grid.cells(xs)
    cs, order = grid.cell_table(cells)
    # direct-mapped iff the grid has at most 4 cells per hashed row the points would get
    assert (cs[0] < 0) == (grid.n_cells <= DIRECT_CELLS_PER_ROW * table_rows(len(cells)))
    if hashed is not None:
        n = len(cells)
        cs = new_table(n, grid.n_cells, direct=not hashed)
        assert (cs[0] >= 0) == hashed
        order = np.empty(n, np.int64)
        sort_into_table(cells, -1, cs, order, np.empty(n, np.int64), np.empty(n, np.int64))
    assert np.array_equal(order, np.argsort(cells, kind="stable"))  # cells in key order, stable
    xs = np.ascontiguousarray(xs[order])
    if same:
        xq = xs
    start = np.zeros(len(xq) + 1, np.int64)
    total = b.neighbour_counts(xq, same, xs, cs, grid, h, start)
    idx = np.zeros(max(total, 1), np.int64)
    b.neighbour_fill(xq, same, xs, cs, grid, h, start, idx)
    lists = [list(idx[start[i]:start[i + 1]]) for i in range(len(xq))]
    assert all(len(s) == len(set(s)) for s in lists)  # each neighbour once (no cell scanned twice)
    return xq, xs, [set(s) for s in lists]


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


@pytest.mark.parametrize("hashed", [False, True], ids=["direct", "hashed"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_fluid_fluid_matches_oracle(case, hashed):
    rng = np.random.default_rng(0)
    xs = CASES[case](rng)
    h = 0.1
    xq, xs_sorted, got = search(None, xs, [0, 0, 0], [1, 1, 1], h, True, hashed=hashed)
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


@pytest.mark.parametrize("hashed", [False, True], ids=["direct", "hashed"])
@pytest.mark.parametrize("periodic", [(True, False, False), (False, True, True), (True, True, True)])
def test_periodic_search_matches_periodic_oracle(periodic, hashed):
    """Periodic axes: the neighbours across the opposite faces, by the minimum image (cKDTree with
    boxsize is the oracle); the domain 1.05 x 0.9 x 0.6 m with h = 0.13 m does not divide by h, so
    the grid must stretch its cells to a whole number per period."""
    rng = np.random.default_rng(5)
    lo, hi = np.array([0.0, -0.3, 0.1]), np.array([1.05, 0.6, 0.7])
    h = 0.13
    xs = lo + rng.uniform(0, 1, (900, 3)) * (hi - lo)
    xs[:40, 0] = lo[0] + rng.uniform(0, 1e-3, 40)  # right at the faces
    xs[40:80, 1] = hi[1] - rng.uniform(0, 1e-3, 40)
    xq, xs_sorted, got = search(None, xs, lo, hi, h, True, periodic, hashed=hashed)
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


def test_cell_table_follows_the_points_not_the_grid():
    """A 1.3e9-cell grid (11 m box, h = 1 cm) with 400 points in two clusters at opposite corners:
    a dense grid would need 1.3e9 offsets (10 GB); the hashed table has 3 (P + 2) entries with
    P = 1024 rows, and the search still matches the brute-force oracle (the clusters' keys are
    ~1e9 apart, near the top of the key range, and collide in the table's rows)."""
    from volcano_sph.neighbors import MAX_KEY, table_rows
    rng = np.random.default_rng(7)
    lo, hi, h = [0.0, 0.0, 0.0], [11.0, 11.0, 11.0], 0.01
    grid = Grid(lo, hi, h)
    assert 1.3e9 < grid.n_cells < MAX_KEY
    xs = np.vstack([0.002 + rng.uniform(0, 0.03, (200, 3)), 10.968 + rng.uniform(0, 0.03, (200, 3))])
    tab, order = grid.cell_table(grid.cells(xs))
    assert tab.shape[0] == 3 * (table_rows(400) + 2) == 3 * 1026
    rows = tab[3:-3].reshape(-1, 3)
    occupied = rows[rows[:, 0] >= 0]
    assert len(occupied) == len(np.unique(grid.cells(xs)))  # one row per occupied cell
    assert occupied[:, 0].max() > 1.3e9  # keys at the far corner
    _, xs_sorted, got = search(None, xs, lo, hi, h, True)
    assert got == oracle(xs_sorted, xs_sorted, h, True)
    assert sum(len(s) for s in got) > 2000  # the clusters are dense: many pairs to find


def test_cell_table_rows_probe_past_collisions():
    """Keys that all hash to the same first row are found by probing, each with its own range."""
    from volcano_sph.neighbors import cell_range, hash_key, new_table, sort_into_table
    tab = new_table(20, 10 ** 9)  # hashed
    mask = tab[0]
    keys = [k for k in range(200000) if hash_key(k) & mask == 5][:12]
    assert len(keys) == 12
    cell = np.repeat(np.array(keys[::-1], np.int64), 3)  # 3 points per cell, inserted in reverse key order
    perm = np.empty(len(cell), np.int64)
    live = sort_into_table(cell, -1, tab, perm, np.empty(len(cell), np.int64), np.empty(len(cell), np.int64))
    assert live == len(cell)
    assert np.array_equal(cell[perm], np.sort(cell))  # cells in increasing key
    for c, k in enumerate(sorted(keys)):
        assert cell_range(k, tab) == (3 * c, 3 * c + 3)
    assert cell_range(keys[0] + 1, tab) == (0, 0)  # absent key: empty


def _lists(b, xq, xs, grid, cs, h, same):
    start = np.zeros(len(xq) + 1, np.int64)
    total = b.neighbour_counts(xq, same, xs, cs, grid, h, start)
    idx = np.full(max(total, 1), -7, np.int64)
    b.neighbour_fill(xq, same, xs, cs, grid, h, start, idx)
    return start, idx


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, False)], ids=["open", "periodic"])
def test_one_pass_rows_give_the_two_pass_lists_in_the_same_order(periodic, monkeypatch):
    """The CPU counting pass keeps each point's first K neighbours in a row and the fill copies the
    rows (one search instead of two) while every count fits K; a point with more makes the fill
    search again. Both must give the same CSR, index for index (the order fixes the sums, so CPU
    runs stay bit-reproducible), and K must grow after an overflow so the next search copies.
    Which path ran is counted (the second search is cpu.fill_neighbours / _periodic)."""
    from volcano_sph.backends import cpu
    searches = []
    for name in ("fill_neighbours", "fill_neighbours_periodic"):
        orig = getattr(cpu, name)
        monkeypatch.setattr(cpu, name, lambda *a, _f=orig: (searches.append(1), _f(*a))[1])
    rng = np.random.default_rng(11)
    xs = rng.uniform(0, 1, (3000, 3))
    xs[:60] = 0.5 + rng.uniform(0, 0.01, (60, 3))  # a clump: counts far above the rest
    h = 0.1
    grid = Grid([0, 0, 0], [1, 1, 1], h, periodic)
    cs, order = grid.cell_table(grid.cells(xs))
    xs = np.ascontiguousarray(xs[order])
    for same, xq in ((True, xs), (False, np.ascontiguousarray(rng.uniform(0, 1, (700, 3))))):
        wide = CPUBackend()
        wide._row_cap = 128  # every list fits a row: the fill copies
        del searches[:]
        s1, i1 = _lists(wide, xq, xs, grid, cs, h, same)
        assert len(searches) == 0  # copied, not searched again
        mx = int(np.diff(s1).max())
        assert mx <= 128 and wide._row_cap == 128
        narrow = CPUBackend()
        narrow._row_cap = 8  # the clump overflows: the fill searches again
        s2, i2 = _lists(narrow, xq, xs, grid, cs, h, same)
        assert len(searches) == 1 and mx > 8 and narrow._row_cap > 8  # grown for the next search
        assert np.array_equal(s1, s2) and np.array_equal(i1[:s1[-1]], i2[:s2[-1]])
        if not any(periodic):  # (the periodic lists against their oracle: test_periodic_search_...)
            assert [set(i1[s1[i]:s1[i + 1]]) for i in range(len(xq))] == oracle(xq, xs, h, same)
        # the grown capacity now holds the clump: copied rows, the same lists again
        s3, i3 = _lists(narrow, xq, xs, grid, cs, h, same)
        assert len(searches) == 1
        assert np.array_equal(s3, s1) and np.array_equal(i3[:s3[-1]], i1[:s1[-1]])
        # count only (rows=False, the set-up search): no rows kept, the fill searches; same lists
        s4 = np.zeros(len(xq) + 1, np.int64)
        t4 = narrow.neighbour_counts(xq, same, xs, cs, grid, h, s4, rows=False)
        i4 = np.zeros(max(t4, 1), np.int64)
        narrow.neighbour_fill(xq, same, xs, cs, grid, h, s4, i4)
        assert len(searches) == 2 and np.array_equal(s4, s1) and np.array_equal(i4[:t4], i1[:s1[-1]])


def _kernel_factors_at(s, x):
    """F(|x_i - x_j|) of every listed pair of the solver's lists at positions x (numpy, minimum
    image on periodic axes): nb_F and bnb_F must hold these wherever a pair loop reads them."""
    from volcano_sph import kernels
    F = np.vectorize(kernels.KERNELS[s.scene.solver.kernel][1])
    b = s.backend
    x = b.to_host(x)
    per = np.asarray(s.grid.per)
    out = []
    for start, idx, other in ((s.nb[0], s.nb[1], x), (s.nb[2], s.nb[3], b.to_host(s.bnd["x"]))):
        start, idx = b.to_host(start), b.to_host(idx)
        i = np.repeat(np.arange(len(x)), np.diff(start[:len(x) + 1]))
        d = x[i] - other[idx[:start[len(x)]]]
        d = np.where(per > 0, d - per * np.floor(d / np.where(per > 0, per, 1.0) + 0.5), d)
        out.append(F(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]), s.h))
    return out


@pytest.mark.parametrize("scene", ["tiny_dam", "tiny_hot_dam", "tiny_lava", "tiny_vent", "tiny_periodic"])
def test_pair_kernel_factors_are_the_kernel_at_the_positions_each_pair_force_sees(scene, monkeypatch):
    """nb_F / bnb_F (neighbors.pair_kernel_i), which the pressure, viscosity, heat and local-delta
    pair loops read instead of evaluating the kernel, equal the kernel's gradient factor at the
    positions each of those loops is handed, at every call (each backend method is wrapped), over
    steps with reordering, emission (the vent), heat, Seeton viscosity and periodic seams. A factor
    computed before the reorder, left from the last step, or missing a list shows here."""
    from tests import scenes
    from volcano_sph.solver import Solver
    calls = {}

    def wrap(name):
        orig = getattr(CPUBackend, name)

        def checked(self, x, *a, **k):
            ff, fb = _kernel_factors_at(sol, x)
            got_ff = sol.backend.to_host(sol.nb[4])[:len(ff)]
            got_fb = sol.backend.to_host(sol.nb[5])[:len(fb)]
            scale = max(np.abs(ff).max(initial=0.0), 1.0)
            np.testing.assert_allclose(got_ff, ff, rtol=1e-12, atol=1e-12 * scale)
            np.testing.assert_allclose(got_fb, fb, rtol=1e-12, atol=1e-12 * scale)
            calls.setdefault(name, []).append((len(ff), len(fb)))
            return orig(self, x, *a, **k)
        monkeypatch.setattr(CPUBackend, name, checked)
    for name in ("pressure_accel", "viscosity_var", "heat_rate", "local_delta"):
        wrap(name)
    ov = {"solver.local_delta": True, "solver.warm_start": True} if scene == "tiny_dam" else {}
    sol = Solver(getattr(scenes, scene)(**ov))
    n0 = sol.n_fluid
    for _ in range(6):
        sol.step()
    assert len(calls["pressure_accel"]) >= 18 and all(a > 0 for a, _ in calls["pressure_accel"])
    assert any(b > 0 for _, b in calls["pressure_accel"])  # boundary pairs were checked too
    want = {"tiny_dam": {"viscosity_var", "local_delta"}, "tiny_hot_dam": {"viscosity_var", "heat_rate"},
            "tiny_lava": {"viscosity_var", "heat_rate"}, "tiny_vent": {"viscosity_var"},
            "tiny_periodic": {"viscosity_var", "heat_rate"}}[scene]
    assert want <= set(calls)  # the other pair loops were checked where the scene runs them
    if scene == "tiny_vent":
        assert sol.n_fluid > n0  # particles were emitted during the checked steps
