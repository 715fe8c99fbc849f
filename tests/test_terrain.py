"""Terrain from heightfields: sampling in >= 2 layers normal to the surface at any slope, normals
from the gradient, .npy and 8/16-bit PNG input, the procedural volcano, clear errors."""
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from volcano_sph import scene as sc
from volcano_sph.terrain import load_heightfield, sample_terrain, volcano_heightfield

R0 = 0.02


def _ramp(theta_deg, cell=0.01):
    x = np.arange(0.0, 1.0 + 1e-9, cell)
    return np.tile(-math.tan(math.radians(theta_deg)) * x, (41, 1))


@pytest.mark.parametrize("theta", [0.0, 30.0, 45.0, 60.0])
@pytest.mark.parametrize("layers", [2, 3])
def test_no_holes_and_full_thickness_at_any_slope(theta, layers):
    H = _ramp(theta)
    x, n, d = sample_terrain(H, 0.01, (0.0, 0.0, 1.0), R0, layers, 0.0)
    t = math.tan(math.radians(theta))
    rng = np.random.default_rng(0)
    tree = cKDTree(x)
    for depth in np.linspace(0.0, (layers - 0.5) * R0, 4):  # probes on and below the surface
        q = rng.uniform([0.1, 0.1, 0.0], [0.9, 0.3, 0.0], (1000, 3))
        q[:, 2] = 1.0 - t * q[:, 0] - depth / math.cos(math.radians(theta))
        dist, _ = tree.query(q)
        assert dist.max() < 0.9 * R0 * math.sqrt(3), (depth, dist.max() / R0)  # a particle in every lattice cell
    nn = np.array([math.sin(math.radians(theta)), 0.0, math.cos(math.radians(theta))])
    assert np.allclose(n, nn, atol=1e-9)
    assert d.min() >= 0.0 and d.max() < layers * R0
    # effective thickness (count x r0^3 / area) = layers * r0 to within one lattice level along the
    # normal (<= r0; at 45 deg the levels are r0/sqrt(2) apart and a window may hold one more)
    area = 1.0 * 0.4 / math.cos(math.radians(theta))
    thick = len(x) * R0 ** 3 / area
    assert abs(thick - layers * R0) <= 0.75 * R0, thick / R0


def test_npy_and_png_heightfields(tmp_path):
    from PIL import Image
    H = np.outer(np.linspace(0, 1, 20), np.linspace(0, 1, 30))  # metres
    np.save(tmp_path / "h.npy", H)
    assert np.array_equal(load_heightfield(tmp_path / "h.npy", 1.0), H)
    a8 = np.round(H * 255).astype(np.uint8)
    Image.fromarray(a8).save(tmp_path / "h8.png")
    assert np.allclose(load_heightfield(tmp_path / "h8.png", 2.0), a8 / 255 * 2.0)
    a16 = np.round(H * 65535).astype(np.uint16)
    Image.fromarray(a16).save(tmp_path / "h16.png")
    assert np.allclose(load_heightfield(tmp_path / "h16.png", 2.0), H * 2.0, atol=2.0 / 65535)


def test_volcano_has_cone_crater_and_vent():
    H, (cx, cy), floor = volcano_heightfield([4.0, 4.0], 0.02, 1.0, 2.0, 0.4, 0.1, 0.1, 0.2)
    i, j = int(round(cy / 0.02)), int(round(cx / 0.02))
    assert H[i, j] == pytest.approx(floor - 0.2)  # vent pipe
    rim = 1.0 * (1 - 0.4 / 2.0) ** 1.5
    assert H.max() == pytest.approx(rim, rel=1e-3)  # the rim is the summit
    assert H[i, j + int(0.3 / 0.02)] < rim and H[i, j + int(0.3 / 0.02)] > floor  # crater bowl
    assert H[0, 0] == 0.0  # outside the cone base


def test_vent_pipe_wall_is_two_layers_thick_with_outward_normals():
    """The eruption volcano's vent pipe (a cliff of 0.2 m = 5 r0 in the heightfield): every probe
    point in the rock within 1.5 r0 of the pipe face has a boundary particle within 0.9 sqrt(3) r0
    (no hole), and no boundary normal points down (a heightfield has no overhang; downward normals
    at the foot of the wall once steered collision through the pipe floor)."""
    r0 = 0.04
    H, (cx, cy), floor = volcano_heightfield([2.0, 2.0], 0.02, 1.5, 2.5, 0.35, 0.15, 0.15, 0.2)
    x, n, d = sample_terrain(H, 0.02, (0.0, 0.0, 0.0), r0, 2, -0.5)
    assert n[:, 2].min() >= 0.0
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    rng = np.random.default_rng(3)
    phi = rng.uniform(0, 2 * np.pi, 3000)
    rr = 0.15 + rng.uniform(0.0, 1.5 * r0, 3000)  # inside the wall, up to 1.5 r0 from the face
    zz = rng.uniform(floor - 0.2 + 0.5 * r0, floor - 0.5 * r0, 3000)  # between pipe bottom and crater floor
    q = np.stack([cx + rr * np.cos(phi), cy + rr * np.sin(phi), zz], axis=1)
    dist, _ = cKDTree(x).query(q)
    assert dist.max() < 0.9 * r0 * math.sqrt(3), dist.max() / r0
    # the wall particles' normals point into the pipe (towards the axis; off-radial by the r0/4 probing)
    rb = np.hypot(x[:, 0] - cx, x[:, 1] - cy)
    wall = (rb > 0.15) & (rb < 0.15 + r0) & (x[:, 2] > floor - 0.2 + r0) & (x[:, 2] < floor - r0)
    radial = ((x[wall, 0] - cx) * n[wall, 0] + (x[wall, 1] - cy) * n[wall, 1]) / rb[wall]
    assert wall.sum() > 50 and radial.max() < 0.0, radial.max()  # none points into the rock


SCENE = """
[domain]
lower = [-0.1, -0.1, -0.2]
upper = [1.1, 1.1, 1.0]
[solver]
particle_spacing = 0.04
[[fluid]]
lower = [0.4, 0.4, 0.7]
upper = [0.6, 0.6, 0.9]
[[boundary]]
type = "terrain"
{extra}
"""


def test_terrain_scene_errors_name_the_key(tmp_path):
    with pytest.raises(sc.SceneError, match=r"boundary\[0\].file: file not found"):
        sc.loads(SCENE.format(extra='file = "missing.npy"'), base_dir=str(tmp_path))
    np.save(tmp_path / "nan.npy", np.full((5, 5), np.nan))
    with pytest.raises(sc.SceneError, match=r"boundary\[0\].file: .*NaN"):
        sc.loads(SCENE.format(extra='file = "nan.npy"'), base_dir=str(tmp_path))
    for name, arr, msg in (("line.npy", np.zeros(5), "2D numeric array"),
                           ("cube.npy", np.zeros((4, 4, 4)), "2D numeric array"),
                           ("text.npy", np.array([["a", "b"], ["c", "d"]]), "2D numeric array"),
                           ("dot.npy", np.zeros((1, 1)), "at least 2 x 2 samples")):
        np.save(tmp_path / name, arr)
        with pytest.raises(sc.SceneError, match=rf"boundary\[0\].file: .*{name}: .*{msg}"):
            sc.loads(SCENE.format(extra=f'file = "{name}"'), base_dir=str(tmp_path))
    with pytest.raises(sc.SceneError, match=r"boundary\[0\].crater_radius: must be < boundary\[0\].radius"):
        sc.loads(SCENE.format(extra="size = [1.0, 1.0]\nradius = 0.5\ncrater_radius = 0.6"))
    with pytest.raises(sc.SceneError, match=r"boundary\[0\].type: unknown value"):
        sc.loads(SCENE.format(extra="").replace('"terrain"', '"mesh"'))


@pytest.mark.parametrize("name", ["bad.npy", "bad.png"])
def test_unreadable_heightfield_is_one_clear_error(tmp_path, name):
    (tmp_path / name).write_bytes(b"junk")
    with pytest.raises(sc.SceneError, match=rf"boundary\[0\].file: .*{name}"):
        sc.loads(SCENE.format(extra=f'file = "{name}"'), base_dir=str(tmp_path))


def test_volcano_scene_builds_a_mountain_under_the_lava():
    from volcano_sph.solver import Solver
    s = Solver(sc.loads(SCENE.format(extra="size = [1.0, 1.0]\ncell_size = 0.01\nheight = 0.5\nradius = 0.5\n"
                                     "crater_radius = 0.15\ncrater_depth = 0.05\nvent_radius = 0.05\nvent_depth = 0.05")))
    xb = s.bnd_host["x"]
    assert s.n_boundary > 1000 and xb[:, 2].max() < 0.5
    for _ in range(5):
        s.step()
    assert np.all(np.isfinite(s.fluid_host(["x"])["x"]))
