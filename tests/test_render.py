"""Rendering (volcano_sph/render.py, PyVista off screen): the picture shows the lava where the lava
is and the terrain where the terrain is, judged by pixel colours at the projections of the geometry
(projected with the camera's own matrix, independently of the rasteriser); the same run renders
the same image; the commands write what they say and refuse bad input with one line."""
import json

import numpy as np
import pytest

from tests.scenes import tiny_hot_dam
from volcano_sph import render as rd
from volcano_sph.io import open_particles
from volcano_sph.solver import run

pytest.importorskip("pyvista")  # in the dev extra: CI has it

W, H = 320, 240


@pytest.fixture(scope="module")
def hot_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("hot_run")
    run(tiny_hot_dam(**{"solver.end_time": 0.06}), d, progress=False)
    return d


def _classes(img):
    """Boolean masks of lava-coloured (red-orange-yellow: red well above blue), rock-coloured
    (grey-brown: low saturation, red >= blue) and sky-coloured (blue above red) pixels."""
    f = img.astype(float)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    lava = (r > 120) & (r - b > 70) & (r >= g)
    rock = (np.max(f, axis=2) - np.min(f, axis=2) < 45) & (r >= b - 5) & (r < 200)
    sky = b > r + 20
    return lava, rock, sky


def _at(mask, cols, rows):
    c = np.clip(np.round(cols).astype(int), 0, mask.shape[1] - 1)
    r = np.clip(np.round(rows).astype(int), 0, mask.shape[0] - 1)
    return mask[r, c]


def _covered(cols, rows, faces, shape, grow):
    """Pixels inside the projected triangles ``faces`` (grown by ``grow`` px)."""
    from scipy.ndimage import binary_dilation
    from skimage.draw import polygon
    m = np.zeros(shape, bool)
    for f in faces:
        rr, cc = polygon(rows[f], cols[f], shape)
        m[rr, cc] = True
    return binary_dilation(m, iterations=grow) if grow else m


def test_lava_colours_where_the_lava_projects_terrain_where_the_terrain_projects(hot_run, tmp_path):
    ds = open_particles(hot_run)
    fr = ds.sizes["time"] - 1
    r = rd.FrameRenderer(ds, window=(W, H), title=False)
    img = r.image(fr)
    rd._write_png(tmp_path / "frame.png", img)  # to look at when this fails
    mesh = r.last_lava
    r.close()
    lava, rock, sky = _classes(img)
    # lava: the surface's vertices facing the camera (the others are behind the lava itself)
    v = mesh["verts"]
    cl, rl = r.world_to_pixel(v)
    frac_lava = _at(lava, cl, rl).mean()
    assert frac_lava > 0.8, frac_lava  # measured 0.92: silhouette vertices fall on the background
    # terrain: the kept boundary surface, away from where the lava covers it
    tv = r.terrain[0]
    ct, rt = r.world_to_pixel(tv)
    lava_zone = _covered(cl, rl, mesh["faces"], lava.shape, 2)
    away = ~_at(lava_zone, ct, rt)
    frac_rock = _at(rock, ct[away], rt[away]).mean()
    assert away.sum() > 100 and frac_rock > 0.75, frac_rock  # measured 0.88
    # sky where no geometry projects, and no lava colour there
    empty = ~(_covered(cl, rl, mesh["faces"], lava.shape, 3) | _covered(ct, rt, r.terrain[1], lava.shape, 3))
    assert empty.mean() > 0.1
    assert sky[empty].mean() > 0.98 and lava[empty].mean() < 0.01  # measured 1.0 and 0.0
    # the lava pixels are the lava's: none away from its projection
    assert (lava & ~_covered(cl, rl, mesh["faces"], lava.shape, 2)).sum() < 0.02 * lava.sum()  # measured 0


def test_hot_lava_is_brighter_than_cold_lava_in_the_picture():
    """Self-lit when hot, dark when solid: the same surface normals, 1400 K against 500 K."""
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    to_cam = np.array([0.0, -0.7, 0.7])
    hot = rd.lava_vertex_rgb(np.full(4, 1400.0), n, to_cam).astype(float).mean()
    cold = rd.lava_vertex_rgb(np.full(4, 500.0), n, to_cam).astype(float).mean()
    assert hot > 4 * cold
    # glow: a hot vertex keeps most of its colour when it faces away from the light, a cold one does not
    side = np.tile([1.0, 0.0, 0.0], (4, 1))
    h2 = rd.lava_vertex_rgb(np.full(4, 1400.0), side, to_cam).astype(float).mean()
    c2 = rd.lava_vertex_rgb(np.full(4, 500.0), side, to_cam).astype(float).mean()
    assert h2 > 0.6 * hot and c2 < 0.5 * cold


def test_the_same_run_renders_the_same_image(hot_run):
    ds = open_particles(hot_run)
    fr = ds.sizes["time"] - 1
    a = rd.FrameRenderer(ds, window=(W, H))
    img_a = a.image(fr)
    a.close()
    b = rd.FrameRenderer(ds, window=(W, H))
    b.image(0)  # another frame first: the shared plotter must not carry anything over
    img_b = b.image(fr)
    b.close()
    assert np.array_equal(img_a, img_b)
    assert img_a.std() > 10  # not blank


def test_near_walls_are_cut_away_far_walls_kept():
    # the five faces of an open box, normals towards the fluid inside: x=0, x=1, y=0, y=1, floor
    nb = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    # a camera on the -y side, 20 degrees up: only the y = 0 wall stands between it and the fluid
    assert rd.near_walls(nb, rd._direction(20.0, -90.0)).tolist() == [False, False, True, False, False]
    # from the +x side (azim 0) the x = 1 wall goes; from straight above no wall is in the way
    assert rd.near_walls(nb, rd._direction(20.0, 0.0)).tolist() == [False, True, False, False, False]
    assert not rd.near_walls(nb, rd._direction(90.0, 0.0)).any()


def test_render_command_writes_frames_movie_and_times(hot_run):
    from volcano_sph.cli import main
    assert main(["render", str(hot_run), "--size", "320x240"]) == 0
    pngs = sorted((hot_run / "render").glob("frame_*.png"))
    n = open_particles(hot_run).sizes["time"]
    assert len(pngs) == n
    times = json.loads((hot_run / "render" / "render_times.json").read_text())
    assert len(times["render_s_per_frame"]) == n and times["simulation_s_per_frame_median"] > 0
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio
    with imageio.get_reader(hot_run / "render" / "movie.mp4") as r:
        assert sum(1 for _ in r) == n


def test_compare_writes_the_figure_and_its_record(hot_run, tmp_path):
    from volcano_sph.cli import main
    out = tmp_path / "fig.png"
    assert main(["compare", str(hot_run), str(hot_run), "--labels", "a", "b", "--times", "0", "0.06",
                 "--size", "240x160", "--out", str(out)]) == 0
    rec = json.loads(out.with_name("fig.png.json").read_text())
    assert len(rec["panels"]) == 4 and rec["source_hash"] and rec["git_rev"]
    assert sorted(p["time_s"] for p in rec["panels"])[-1] == pytest.approx(0.06, abs=0.011)


@pytest.mark.parametrize("argv, key", [
    (["--size", "12x9"], "--size"), (["--elev", "120"], "elev"), (["--zoom", "0"], "zoom"),
])
def test_bad_render_options_give_one_line_and_exit_2(hot_run, capsys, argv, key):
    from volcano_sph.cli import main
    assert main(["render", str(hot_run), "--no-movie", "--frames", "0"] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0]


def test_without_pyvista_the_command_says_how_to_install(hot_run, capsys, monkeypatch):
    from volcano_sph.cli import main

    def missing():
        raise rd.RenderUnavailable(rd.INSTALL_HINT)
    monkeypatch.setattr(rd, "_pyvista", missing)
    assert main(["render", str(hot_run)]) == 2
    err = capsys.readouterr().err
    assert "volcano-sph[render]" in err and len(err.strip().splitlines()) == 1
