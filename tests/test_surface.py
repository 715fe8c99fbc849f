"""Surface extraction (eq 12), colour map, PLY/VTU export, the surface command on a real run."""
import numpy as np
import pytest

from tests.scenes import tiny_hot_dam
from volcano_sph import surface as su
from volcano_sph.sampling import lattice_block
from volcano_sph.solver import run


def _blob(r0=0.01, R=0.1):
    pts = lattice_block([-R] * 3, [R] * 3, r0)
    return pts[np.linalg.norm(pts, axis=1) < R]


def test_closed_blob_gives_a_watertight_mesh_with_the_right_volume():
    x = _blob()
    mesh = su.extract(x, np.full(len(x), 1e-6), np.full(len(x), 1200.0), 0.02, 0.005)
    assert su.is_watertight(mesh["faces"])
    A, V = su.area_volume(mesh["verts"], mesh["faces"])
    assert abs(V / (4 / 3 * np.pi * 0.1 ** 3) - 1) < 0.01  # measured 0.2 % (validation/surface_accuracy.py)
    assert np.allclose(mesh["T_vert"], 1200.0) and np.allclose(mesh["T_face"], 1200.0)  # constants exactly


def test_vertex_temperature_of_a_linear_field_within_the_shepard_bound():
    x = _blob()
    T = 1000.0 + 500.0 * x[:, 2]
    mesh = su.extract(x, np.full(len(x), 1e-6), T, 0.02, 0.005)
    err = np.abs(mesh["T_vert"] - (1000.0 + 500.0 * mesh["verts"][:, 2]))
    assert err.max() <= 500.0 * 0.02 / 2  # |grad T| h / 2


def test_temperature_pass_changes_no_geometry():
    x = _blob()
    a = su.extract(x, np.full(len(x), 1e-6), np.full(len(x), 900.0), 0.02, 0.005)
    b = su.extract(x, np.full(len(x), 1e-6), None, 0.02, 0.005, with_temperature=False)
    assert np.array_equal(a["verts"], b["verts"]) and np.array_equal(a["faces"], b["faces"])


def test_colour_map_runs_dark_to_bright():
    T = np.array([300.0, 800.0, 1000.0, 1200.0, 1400.0, 1600.0])
    rgb = su.lava_rgb(T).astype(float)
    lum = 0.2126 * rgb[:, 0] + 0.7152 * rgb[:, 1] + 0.0722 * rgb[:, 2]
    assert np.all(np.diff(lum) > 0) and su.lava_colormap().name == "volcano_lava"


def test_ply_round_trip(tmp_path):
    x = _blob()
    mesh = su.extract(x, np.full(len(x), 1e-6), 1000.0 + 100.0 * x[:, 0], 0.02, 0.01)
    su.write_ply(tmp_path / "m.ply", mesh["verts"], mesh["faces"], mesh["T_vert"])
    v, f, T = su.read_ply(tmp_path / "m.ply")
    assert np.array_equal(f, mesh["faces"]) and np.allclose(v, mesh["verts"], atol=1e-6)
    assert np.allclose(T, mesh["T_vert"], rtol=1e-6)


def test_surface_command_on_a_run(tmp_path):
    import meshio
    from volcano_sph.cli import main
    run(tiny_hot_dam(**{"solver.end_time": 0.04}), tmp_path, progress=False)
    assert main(["surface", str(tmp_path)]) == 0
    plys = sorted((tmp_path / "surface").glob("frame_*.ply"))
    vtus = sorted((tmp_path / "surface").glob("particles_*.vtu"))
    assert len(plys) >= 2 and len(plys) == len(vtus)
    v, f, T = su.read_ply(plys[-1])
    assert len(f) > 0 and T is not None and 300.0 <= T.min() and T.max() <= 1400.0 + 1e-3
    m = meshio.read(vtus[-1])
    assert {"T", "rho", "p"} <= set(m.point_data) and m.points.shape[1] == 3
    assert main(["surface", str(tmp_path / "nothing")]) == 2
