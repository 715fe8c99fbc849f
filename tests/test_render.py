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


def _with_T(ds, fr, T_of_x):
    """A copy of the run whose frame ``fr`` has the temperatures T_of_x(x) [K] (a known field)."""
    ds = ds.copy(deep=True)
    x = ds["x"].values[fr]
    T = ds["T"].values.copy()
    T[fr] = T_of_x(x)
    ds["T"] = (ds["T"].dims, T, ds["T"].attrs)
    return ds


def _lava_particles(ds, fr):
    d = ds.isel(time=fr)
    ok = np.all(np.isfinite(d["x"].values), axis=1) & np.isin(d["kind"].values, rd.LAVA_KINDS)
    return d["x"].values[ok]


def test_lava_colours_where_the_lava_projects_terrain_where_the_terrain_projects(hot_run, tmp_path):
    ds = open_particles(hot_run)
    fr = ds.sizes["time"] - 1
    r = rd.FrameRenderer(ds, window=(W, H), title=False)
    img = r.image(fr)
    rd._write_png(tmp_path / "frame.png", img)  # to look at when this fails
    mesh = r.last_lava
    r.close()
    lava, rock, sky = _classes(img)
    # lava: the particles themselves (not the renderer's mesh), projected with the camera's matrix;
    # the surface lies ~r0/2 outside them, so nearly every particle falls inside its silhouette
    xl = _lava_particles(ds, fr)
    cl, rl = r.world_to_pixel(xl)
    frac_lava = _at(lava, cl, rl).mean()
    assert frac_lava > 0.85, frac_lava  # measured 0.98
    # terrain: the boundary particles the view keeps (near walls cut away, inside the framed box),
    # away from the lava
    xb, nb = ds["boundary_x"].values, ds["boundary_n"].values
    inside = np.all((xb >= r.lo) & (xb <= r.hi), axis=1)
    kept = xb[~rd.near_walls(nb, r.to_camera) & inside]
    ct, rt = r.world_to_pixel(kept)
    cm, rm = r.world_to_pixel(mesh["verts"])
    lava_zone = _covered(cm, rm, mesh["faces"], lava.shape, 3)
    away = ~_at(lava_zone, ct, rt)
    frac_rock = _at(rock, ct[away], rt[away]).mean()
    assert away.sum() > 50 and frac_rock > 0.9, frac_rock  # measured 1.0 over 74 particles
    # sky where no geometry projects, and no lava colour there
    empty = ~(lava_zone | _covered(*r.world_to_pixel(r.terrain[0]), r.terrain[1], lava.shape, 3))
    assert empty.mean() > 0.1
    assert sky[empty].mean() > 0.98 and lava[empty].mean() < 0.01  # measured 1.0 and 0.0
    # the lava pixels are the lava's: none away from its projection
    assert (lava & ~lava_zone).sum() < 0.02 * lava.sum()  # measured 0


def test_the_picture_follows_the_temperature_field(hot_run):
    """A known field, T from 800 K at one end of the lava to 1600 K at the other: the pixels over
    the particles follow the Fig 5 map (redder where cold, yellow to white where hot)."""
    ds = open_particles(hot_run)
    fr = ds.sizes["time"] - 1
    x = _lava_particles(ds, fr)
    lo, hi = x[:, 0].min(), x[:, 0].max()
    field = _with_T(ds, fr, lambda p: 800.0 + 800.0 * np.clip((p[:, 0] - lo) / (hi - lo), 0, 1))
    r = rd.FrameRenderer(field, window=(W, H), title=False)
    img = r.image(fr).astype(float)
    r.close()
    c, w = r.world_to_pixel(x)
    T = 800.0 + 800.0 * (x[:, 0] - lo) / (hi - lo)
    px = img[np.clip(np.round(w).astype(int), 0, H - 1), np.clip(np.round(c).astype(int), 0, W - 1)]
    green = px[:, 1] / np.maximum(px[:, 0], 1.0)  # the map's green/red ratio rises with T
    cold, hot = T < 1000.0, T > 1400.0
    assert cold.sum() > 10 and hot.sum() > 10
    assert np.median(green[hot]) > np.median(green[cold]) + 0.3  # measured 0.75 against 0.16
    from scipy.stats import spearmanr
    assert spearmanr(T, green).statistic > 0.7  # measured 0.9
    # the hot end is brighter: self-lit lava against cooling crust
    assert px[hot].sum(axis=1).mean() > 1.4 * px[cold].sum(axis=1).mean()


def test_smoke_shows_as_grey_splats_where_it_is(hot_run, tmp_path):
    """A cloud of young smoke particles over the tank, and no lava: grey over the sky where the
    cloud projects; sky elsewhere; the colour bar and the time are drawn."""
    ds = open_particles(hot_run)
    fr = ds.sizes["time"] - 1
    rng = np.random.default_rng(1)
    xb = ds["boundary_x"].values
    c0 = 0.5 * (xb.min(axis=0) + xb.max(axis=0)) + np.array([0.0, 0.0, 0.45])
    cloud = c0 + rng.normal(scale=0.04, size=(400, 3))
    nt = ds.sizes["time"]
    sx = np.full((nt, 400, 3), np.nan)
    sx[fr] = cloud
    smoke = ds.copy(deep=True)
    smoke["kind"] = (ds["kind"].dims, np.full(ds["kind"].shape, 9.0, np.float32))  # no lava
    smoke["smoke_x"] = (("time", "smoke_particle", "vec"), sx)
    smoke["smoke_age"] = (("time", "smoke_particle"), np.zeros((nt, 400)))
    r = rd.FrameRenderer(smoke, cam=rd.camera_for("", view="scene"), window=(W, H))
    img = r.image(fr)
    rd._write_png(tmp_path / "smoke.png", img)  # to look at when this fails
    r.close()
    f = img.astype(float)
    cc, rr = r.world_to_pixel(cloud)
    core = _covered(cc, rr, np.zeros((0, 3), int), img.shape[:2], 0)
    core[np.clip(np.round(rr).astype(int), 0, H - 1), np.clip(np.round(cc).astype(int), 0, W - 1)] = True
    greyish = (np.max(f, axis=2) - np.min(f, axis=2)) < 30
    # the cloud is over the sky (above the tank): its pixels lose the sky's blue
    lava, rock, sky = _classes(img)
    assert greyish[core].mean() > 0.6, greyish[core].mean()
    # sky beyond the splats (footprint radius SMOKE_SPLAT h, in pixels at the cloud), off the terrain
    a = np.radians(r.cam["azim"])
    right = np.array([-np.sin(a), np.cos(a), 0.0]) * rd.SMOKE_SPLAT * r.h
    (c1, c2), (r1, r2) = r.world_to_pixel(np.array([c0, c0 + right]))
    R = int(np.ceil(np.hypot(c2 - c1, r2 - r1)))
    from scipy.ndimage import binary_dilation
    near_smoke = binary_dilation(core, iterations=R + 2)
    off = ~near_smoke & ~_covered(*r.world_to_pixel(r.terrain[0]), r.terrain[1], img.shape[:2], 3)
    off[int(0.85 * H):, :] = False  # the colour bar
    off[: H // 8, : W // 2] = False  # the time
    assert off.mean() > 0.05 and sky[off].mean() > 0.95, (off.mean(), sky[off].mean())
    assert (f[: H // 10, : W // 3].min(axis=2) < 60).any()  # the time, in black, top left
    bar = img[int(0.9 * H):, int(0.3 * W):int(0.7 * W)].astype(float)  # the colour bar: dark to bright
    assert bar.sum(axis=2).max() - bar.sum(axis=2).min() > 400


def test_heightfield_terrain_is_drawn_from_its_own_elevations():
    """The terrain mesh of a heightfield scene passes through the heightfield's samples exactly, and
    the terrain's own boundary particles are not meshed a second time."""
    from volcano_sph.terrain import sample_terrain, volcano_heightfield
    H, _, _ = volcano_heightfield([4.0, 4.0], 0.05, 1.0, 1.5, 0.3, 0.1, 0.1, 0.2)
    origin = (0.0, 0.0, 0.0)
    v, f = rd.heightfield_mesh(H, 0.05, origin, np.array([1.0, 1.0, -1.0]), np.array([3.0, 3.0, 2.0]), 400)
    ii = np.round(v[:, 0] / 0.05).astype(int)
    jj = np.round(v[:, 1] / 0.05).astype(int)
    assert np.allclose(v[:, 2], H[jj, ii]) and len(f) <= 2 * 441 and f.max() < len(v)
    assert v[:, 0].min() <= 1.0 and v[:, 0].max() >= 3.0
    xb = sample_terrain(H, 0.05, origin, 0.05, 2, 0.0)[0]
    assert rd.on_heightfield(xb, H, 0.05, origin, 3.5 * 0.05).mean() > 0.99
    above = xb + np.array([0.0, 0.0, 0.5])  # an obstacle half a metre above the ground is not terrain
    assert rd.on_heightfield(above, H, 0.05, origin, 3.5 * 0.05).mean() < 0.01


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
    (["--zoom", "inf"], "zoom"), (["--azim", "nan"], "azim"), (["--dx-factor", "0"], "--dx-factor"),
    (["--frames", "1,,2"], "--frames"), (["--frames", "999"], "--frames"),
])
def test_bad_render_options_give_one_line_and_exit_2(hot_run, capsys, argv, key):
    from volcano_sph.cli import main
    assert main(["render", str(hot_run), "--no-movie", "--frames", "0"] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0]


@pytest.mark.parametrize("argv, key", [
    (["--times", "100"], "--times"), (["--times", "0", "0"], "--times"), (["--times", "0", "--labels", "a"], "--labels"),
    (["--times", "0", "--source", "no/such/file"], "--source"),
])
def test_bad_compare_options_give_one_line_and_exit_2(hot_run, tmp_path, capsys, argv, key):
    from volcano_sph.cli import main
    assert main(["compare", str(hot_run), str(hot_run), "--out", str(tmp_path / "f.png")] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0], err
    assert not (tmp_path / "f.png").exists()


def test_without_opengl_the_command_says_so_instead_of_crashing(monkeypatch):
    """A broken EGL makes VTK segfault; the probe runs in a child process and reports one line."""
    monkeypatch.setattr(rd, "_PROBED", [])
    monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent.json")
    monkeypatch.setenv("LIBGL_ALWAYS_SOFTWARE", "1")
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(rd.RenderUnavailable, match="OpenGL"):
        rd.probe_opengl()


def test_without_pyvista_the_command_says_how_to_install(hot_run, capsys, monkeypatch):
    from volcano_sph.cli import main

    def missing():
        raise rd.RenderUnavailable(rd.INSTALL_HINT)
    monkeypatch.setattr(rd, "_pyvista", missing)
    assert main(["render", str(hot_run)]) == 2
    err = capsys.readouterr().err
    assert "volcano-sph[render]" in err and len(err.strip().splitlines()) == 1
