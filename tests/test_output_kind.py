"""particles.nc tells solid lava from fluid lava (issue 12): kind 1 = lava_solid, 0 = lava_fluid."""
import numpy as np
import xarray as xr

from tests.scenes import tank_with_phase
from volcano_sph.solver import run


def test_solid_lava_is_written_as_kind_1(tmp_path):
    # k = 0: temperatures stay where they are put; cold particles (pid % 3 == 0) at 1300 K are below
    # T_solidify = 1350 K, so the state transition makes exactly those solid
    from volcano_sph.solver import Solver
    scene = tank_with_phase(**{"solver.end_time": 0.004, "solver.output_interval": 0.002})
    probe = Solver(scene)
    n = probe.n_fluid
    cold = np.arange(n) % 3 == 0
    scene.fluid[0].temperature = 1450.0
    import volcano_sph.solver as solver_mod
    orig = solver_mod.initial_state

    def state(sc_):
        st = orig(sc_)
        st.fluid["T"] = np.where(np.arange(len(st.fluid["T"])) % 3 == 0, 1300.0, 1450.0)
        return st
    solver_mod.initial_state = state
    try:
        run(scene, tmp_path, progress=False)
    finally:
        solver_mod.initial_state = orig
    with xr.open_dataset(tmp_path / "particles.nc") as p:
        assert set(p["kind"].attrs["flag_meanings"].split()) == {"lava_fluid", "lava_solid"}
        assert list(p["kind"].attrs["flag_values"]) == [0, 1]
        k = p["kind"].values[-1, :n]
    assert np.array_equal(k == 1, cold)  # rows are in particle-id order
    assert np.all((k == 0) | (k == 1))
