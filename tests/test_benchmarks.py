"""The benchmarks measure what they claim (no timing is asserted: speed is shown by running them):
bench_step times whole runs to the end time with setup and JIT apart; bench_peer builds the same
dam break for both codes; the README's verdict against SPlisHSPlasH only counts our variants that
are not more compressed; ptxas -v output is parsed into registers and spills."""
import numpy as np
import pytest
import xarray as xr


def test_bench_step_times_the_whole_run_with_setup_and_jit_apart():
    from benchmarks.bench_step import bench
    r = bench(2000, repeats=3, end_time=0.03)
    assert r["repeats"] == 3 and len(r["runs"]) == 3
    steps = {run["steps"] for run in r["runs"]}
    assert len(steps) == 1  # every repeat is the same whole run from t = 0 (a reused solver would go on)
    for run in r["runs"]:
        assert 0.03 - 1e-12 <= run["t_sim"] < 0.03 + 0.002  # to the end time, not beyond one dt_max
    assert r["us_min"] <= r["us_per_particle_step"] <= r["us_max"]
    assert r["us_per_particle_step"] in [run["us_per_particle_step"] for run in r["runs"]]  # a real repeat
    assert r["jit_s"] > 0 and r["setup_s"] > 0
    st = sum(r["stages_us"].values())  # the median repeat's stage timers cover its step, not more
    assert 0.5 * r["us_per_particle_step"] <= st <= r["us_per_particle_step"]


def test_bench_peer_scene_is_the_peer_geometry():
    from benchmarks import bench_peer as bp
    from volcano_sph.solver import Solver
    r0 = bp.spacing_for(3000)
    s = Solver(bp.our_scene(r0))
    x = s.fluid_host(["x"])["x"]
    n_axis = [round(c / r0) for c in bp.COLUMN]  # the lattice from r0/2 inside each face
    assert s.n_fluid == int(np.prod(n_axis))
    assert np.allclose(x.min(0), r0 / 2) and np.allclose(x.max(0), np.array(bp.COLUMN) - r0 / 2)
    sc = bp.splish_scene(r0)  # its y is our z; the same lattice: block [-r0/2, column + r0/2]
    fb = sc["FluidBlocks"][0]
    assert np.allclose(fb["start"], -r0 / 2)
    assert np.allclose(fb["end"], [bp.COLUMN[0] + r0 / 2, bp.COLUMN[2] + r0 / 2, bp.COLUMN[1] + r0 / 2])
    assert sc["Configuration"]["particleRadius"] == pytest.approx(r0 / 2)


def _peer_ds(comp_ours, comp_peer, us_ours, us_peer):
    """Our two variants: own settings (the given compression and time) and at its dt cap (less
    compressed, slower); one SPlisHSPlasH variant."""
    codes = ["volcano-sph", "volcano-sph, its dt cap", "SPlisHSPlasH min_it 2"]
    comp = np.array([comp_ours, 0.5 * comp_ours, comp_peer])[None, :, None]
    step = np.array([us_ours, 1.5 * us_ours, us_peer])[None, :, None]
    sims = np.array([0.8 * us_ours, 1.6 * us_ours, us_peer])[None, :, None]  # ours takes larger steps
    dims = ("target", "code", "repeat")
    v = {"compression_mean_avg": (dims, comp), "compression_max_avg": (dims, 5 * comp),
         "iterations": (dims, np.full_like(step, 3.0)), "steps": (dims, np.full_like(step, 100.0)),
         "n_fluid": (dims, np.full_like(step, 10000.0))}
    for k, arr in (("us_per_particle_step", step), ("us_per_particle_sim_s", sims)):
        v[k] = (dims, arr)
        for s in ("median", "min", "max"):
            v[f"{k}_{s}"] = (("target", "code"), arr[..., 0])
    return xr.Dataset(v, coords={"target": [10000], "code": codes, "repeat": [0]})


@pytest.mark.parametrize("comp_ours, us_ours, verdict, via", [
    (0.001, 0.4, "met.", "volcano-sph)"),  # less compressed, per step 0.4x, per simulated s 0.32x
    (0.001, 0.8, "not met", "volcano-sph)"),  # 0.8x per step: the larger of the two ratios decides
    (0.003, 0.4, "met.", "its dt cap)"),  # own settings more compressed: only the dt-cap variant (0.6x) counts
    (0.005, 0.5, "not met", "none of ours"),  # both of ours more compressed than it: nothing counts
])
def test_the_peer_verdict_counts_only_equal_or_lower_compression(tmp_path, comp_ours, us_ours, verdict, via):
    from validation.readme import _peer_block
    _peer_ds(comp_ours, 0.002, us_ours, 1.0).to_netcdf(tmp_path / "bench_peer.nc")
    text = "\n".join(_peer_block(tmp_path))
    goal = [ln for ln in text.splitlines() if ln.startswith("Goal (issue 15)")]
    assert len(goal) == 1 and verdict in goal[0] and (verdict != "met." or "not met" not in goal[0]), text
    assert via in text, text


PTXAS_SAMPLE = """ptxas info    : 0 bytes gmem
ptxas info    : Compiling entry function '_Z8densityPdS_' for 'sm_90'
ptxas info    : Function properties for _Z8densityPdS_
    0 bytes stack frame, 0 bytes spill stores, 0 bytes spill loads
ptxas info    : Used 40 registers, used 0 barriers, 560 bytes cmem[0]
ptxas info    : Compiling entry function '_Z8pressurePdS_' for 'sm_90'
ptxas info    : Function properties for _Z8pressurePdS_
    24 bytes stack frame, 16 bytes spill stores, 20 bytes spill loads
ptxas info    : Function properties for helper_callee
    8 bytes stack frame, 4 bytes spill stores, 4 bytes spill loads
ptxas info    : Used 255 registers, used 1 barriers, 1024 bytes smem, 560 bytes cmem[0]
"""


def test_ptxas_output_is_parsed_into_registers_and_spills():
    from benchmarks.ptxas_report import parse_ptxas
    a, b = parse_ptxas(PTXAS_SAMPLE)
    assert (a["entry"], a["registers"], a["spill_stores"], a["spill_loads"], a["smem"]) == ("_Z8densityPdS_", 40,
                                                                                            0, 0, 0)
    assert (b["registers"], b["stack"], b["spill_stores"], b["spill_loads"], b["smem"]) == (255, 24, 16, 20, 1024)


def test_bench_paper_frames_refuses_a_frame_count_below_one(capsys):
    from benchmarks import bench_paper_frames
    assert bench_paper_frames.main(["--frames", "0"]) == 2
    assert "--frames must be >= 1" in capsys.readouterr().err


def test_bench_peer_refuses_a_min_iterations_below_one(capsys):
    """0 would name no variant (``our_code``) and merge with the dt-cap run in the output."""
    from benchmarks import bench_peer
    assert bench_peer.main(["--our-min-iterations", "0"]) == 2
    assert "each >= 1" in capsys.readouterr().err
    assert bench_peer.main(["--peer-min-iterations", "2", "0"]) == 2


def test_bench_weak_widens_the_dam_break_at_one_spacing():
    """Weak scaling keeps r0 and the flow per unit width: k times the fluid (to a lattice row), the same
    column length and height, the tank widened with it."""
    from benchmarks.bench_weak import COLUMN, widened
    from volcano_sph.solver import Solver
    a, b = Solver(widened(1000, 1000)), Solver(widened(4000, 1000))
    r0 = a.scene.solver.particle_spacing
    assert b.scene.solver.particle_spacing == r0 == pytest.approx((COLUMN[0] * COLUMN[1] * COLUMN[2] / 1000) ** (1 / 3))
    xa, xb = a.fluid_host(["x"])["x"], b.fluid_host(["x"])["x"]
    ny_a, ny_b = round(np.ptp(xa[:, 1]) / r0) + 1, round(np.ptp(xb[:, 1]) / r0) + 1
    assert b.n_fluid == a.n_fluid // ny_a * ny_b and abs(ny_b / ny_a - 4) <= 1.5 / ny_a
    for d in (0, 2):  # x and z: the base column, to the lattice
        assert np.ptp(xb[:, d]) == pytest.approx(np.ptp(xa[:, d]))
    ya, yb = (np.ptp(s.backend.to_host(s.bnd["x"])[:, 1]) for s in (a, b))  # the tank is widened with it
    assert yb - ya == pytest.approx(np.ptp(xb[:, 1]) - np.ptp(xa[:, 1]), abs=0.5 * r0)


def test_bench_weak_runs_each_count_whole_and_fits_the_exponent(tmp_path):
    from benchmarks import bench_weak
    out = tmp_path / "w.nc"
    assert bench_weak.main(["--counts", "500", "1000", "--base", "500", "--repeats", "2", "1", "--end-time", "0.01",
                            "--out", str(out)]) == 0
    d = xr.open_dataset(out)
    assert list(d.repeats.values) == [2, 1]
    for r, rec in zip(__import__("json").loads(d.attrs["rows"]), d.n.values):
        assert all(0.01 - 1e-12 <= q["t_sim"] < 0.01 + 0.002 for q in r["runs"])  # from rest to the end time
        assert r["us_min"] <= r["us"] <= r["us_max"] and r["n_fluid"] == rec
        st = sum(r["stages_us"].values())  # the stage timers cover the timed loop, not the JIT or the set-up
        assert 0.5 * r["us"] <= st <= r["us"]
        assert r["pairs_fluid"] > 10 * r["n_fluid"] and r["pairs_boundary"] > 0  # ~30 neighbours within 2 r0
        assert r["bytes_per_particle"] > 0
    n, w, st = d.n.values.astype(float), d.wall_s.values, d.steps.values
    assert d.attrs["alpha_wall"] == pytest.approx(np.log(w[1] / w[0]) / np.log(n[1] / n[0]))
    assert d.attrs["alpha_step"] == pytest.approx(np.log(w[1] / st[1] / (w[0] / st[0])) / np.log(n[1] / n[0]))


def test_bench_weak_refuses_counts_below_the_base(capsys):
    from benchmarks import bench_weak
    assert bench_weak.main(["--counts", "5000", "--base", "10000"]) == 2
    assert "--counts" in capsys.readouterr().err
    assert bench_weak.main(["--end-time", "0"]) == 2
