"""Pictures of a run, off screen with PyVista (VTK): terrain, glowing lava surface, smoke.

What a frame shows (``render_run``):
- **terrain**: a heightfield boundary is drawn from its own samples (exact elevations, at most
  HEIGHTFIELD_MAX_QUADS, over the framed box and one box width around it); every other boundary (walls, planes, obstacles) as a shaded surface of
  its particles (marching cubes of their volume fraction, the eq 12 field without temperature, at
  dx = r0, Taubin-smoothed). Walls are cut away where they hide the view: a near-vertical boundary
  particle (|n_z| < 0.3) whose fluid side faces away from the camera is a near wall, seen from
  outside, and is left out; the far walls stay as a backdrop (a dollhouse cut). The boundary is
  static, so this mesh is built once per render call. Lit by a low sun from the camera's side.
- **lava**: the eq 12 surface (``surface.extract``) coloured by its vertex temperature in the Fig 5
  colour map (``surface.LAVA_STOPS``). The paper renders hot lava as light-emitting and solid lava
  as dark rock; here a vertex's colour is ``c(T) * (g (0.7 + 0.3 d) + (1 - g) (0.25 + 0.75 d))``, d = |n . l|, glow
  weight g rising linearly from 0 at 900 K to 1 at 1300 K (lava at red heat and above emits its own
  colour whatever the light; below ~900 K it is lit like rock, and the colour map is already near
  black at 300-700 K). The shading is computed here (headlight l), so it is deterministic and does
  not depend on VTK's lights. Solid lava (kind 1, Algorithm 1) does not glow whatever its T.
- **smoke**: soft translucent Gaussian splats (VTK's point Gaussian mapper; sigma 1.5 h, drawn out to
  3 sigma), grey, their opacity
  falling linearly with age to 0 at the smoke lifetime (eq 10-11's particles, ``smoke_x``).
- a colour bar in K and the simulated time.

Camera: ``PRESETS`` per scene name, chosen after the paper's figure compositions (Fig 6: the slope
seen from the side, the flow running left to right; Fig 7: CASA from a bird's eye; Fig 8: the
eruption from a low three-quarter view), overridable (``elev``, ``azim``, ``zoom``, ``view``).
``elev`` is the camera's height angle above the horizontal [deg], ``azim`` its direction in the
x-y plane from +x [deg] (matplotlib's convention), ``zoom`` > 1 moves in, ``view`` = "lava" frames the
region the lava and smoke reach over the run (padded), "scene" the whole boundary.

PyVista is an optional extra: ``pip install 'volcano-sph[render]'``; without it ``RenderUnavailable``
says so (the CLI prints that line and exits 2).
"""
import json
import math
import time
from pathlib import Path

import numpy as np

from .surface import LAVA_STOPS, extract, lava_colormap, lava_norm

INSTALL_HINT = "PyVista is needed for rendering: pip install 'volcano-sph[render]' (or: make demo)"

#: camera presets per scene name (see the module docstring); unknown scenes get "default"
PRESETS = {
    "default": dict(elev=25.0, azim=-60.0, zoom=1.0, view="lava"),
    "slope": dict(elev=20.0, azim=-90.0, zoom=1.5, view="scene"),     # Fig 6: side view, flow to the right
    "casa": dict(elev=62.0, azim=-65.0, zoom=1.4, view="lava"),        # Fig 7: bird's eye
    "eruption": dict(elev=22.0, azim=-55.0, zoom=1.6, view="scene"),  # Fig 8: low three-quarter view
    "dam_break": dict(elev=25.0, azim=-60.0, zoom=1.1, view="scene"),
}

SKY_TOP, SKY_BOTTOM = (0.36, 0.48, 0.62), (0.78, 0.84, 0.90)  # background gradient (RGB 0-1)
ROCK = (0.47, 0.42, 0.37)                                     # terrain colour (lit by VTK)
SMOKE = (0.42, 0.42, 0.42)
WATER = (0.22, 0.42, 0.78)  # fluid of scenes without temperature and with water's density
UNIFORM_T = 1250.0  # K: colour of lava in scenes without temperature
TERRAIN_MAX_TRIANGLES = 20000  # particle surfaces (walls, planes) after decimation
HEIGHTFIELD_MAX_QUADS = 60000  # a heightfield's samples drawn (every s-th in x and y), two triangles each
#: VTK's 8x MSAA (PyVista's default) costs a third of a frame on a software renderer (Mesa llvmpipe),
#: and FXAA falls back to SSAA there (slower still): no anti-aliasing
MULTI_SAMPLES, ANTI_ALIASING = 1, None
SMOKE_SPLAT = 4.5  # splat footprint radius / support radius h (Gaussian sigma = footprint / 3: VTK cuts at 3 sigma)
GLOW_T0, GLOW_T1 = 900.0, 1300.0  # K: glow weight 0 -> 1 (see the module docstring)
WINDOW = (960, 640)
LAVA_KINDS = (0, 1)  # fluid and solid lava (io)


class RenderUnavailable(RuntimeError):
    """PyVista/VTK missing or no off-screen OpenGL context."""


def _pyvista():
    import os
    if not os.environ.get("DISPLAY"):  # headless: EGL straight away (VTK would try X first and warn)
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import pyvista as pv
    except ImportError as e:
        raise RenderUnavailable(INSTALL_HINT) from e
    pv.OFF_SCREEN = True
    return pv


_PROBED = []
_PROBE = ("import os, pyvista as pv; pv.OFF_SCREEN = True; p = pv.Plotter(off_screen=True, window_size=(8, 8)); "
          "p.add_mesh(pv.Sphere()); img = p.screenshot(return_img=True); p.close(); "
          "raise SystemExit(0 if img.shape[:2] == (8, 8) else 1)")


def probe_opengl(timeout=60):
    """Raise RenderUnavailable unless an off-screen OpenGL context renders here. Tried once per
    process in a child process: a missing EGL/OSMesa library can crash VTK outright, and the crash
    must not take the caller (a CLI command, the test suite) with it."""
    import os
    import subprocess
    import sys
    if _PROBED:
        return
    env = dict(os.environ)
    if not env.get("DISPLAY"):
        env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=timeout)
        ok = r.returncode == 0
    except Exception:
        ok = False
    if not ok:
        raise RenderUnavailable("no off-screen OpenGL here: VTK needs Mesa's EGL or OSMesa (Debian/Ubuntu: "
                                "apt install libegl1 libgl1-mesa-dri) or a display")
    _PROBED.append(True)


def camera_for(scene_name, **override):
    """The preset of ``scene_name`` with the given keys (not None) replaced."""
    c = dict(PRESETS.get(scene_name, PRESETS["default"]))
    c.update({k: v for k, v in override.items() if v is not None})
    if c["view"] not in ("lava", "scene"):
        raise ValueError(f"view: must be 'lava' or 'scene' (got {c['view']!r})")
    if not (-90.0 <= float(c["elev"]) <= 90.0):
        raise ValueError(f"elev: must be in [-90, 90] degrees (got {c['elev']})")
    if not (-360.0 <= float(c["azim"]) <= 360.0):
        raise ValueError(f"azim: must be in [-360, 360] degrees (got {c['azim']})")
    if not (0.05 <= float(c["zoom"]) <= 100.0):
        raise ValueError(f"zoom: must be in [0.05, 100] (got {c['zoom']})")
    return c


def _direction(elev, azim):
    """Unit vector from the focal point towards the camera."""
    e, a = math.radians(elev), math.radians(azim)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


def view_box(ds, cam):
    """(lo, hi) [m] of what the camera frames: the lava and smoke over the whole run, padded
    (view = "lava"), or the boundary's extent (view = "scene")."""
    r0 = float(ds.attrs["particle_spacing_m"])
    xb = ds["boundary_x"].values if "boundary_x" in ds else np.zeros((0, 3))
    xl = ds["x"].values.reshape(-1, 3)
    if "smoke_x" in ds:
        xl = np.concatenate([xl, ds["smoke_x"].values.reshape(-1, 3)])
    xl = xl[np.all(np.isfinite(xl), axis=1)]
    if cam["view"] == "scene" and len(xb):
        lo, hi = xb.min(axis=0), xb.max(axis=0)
        if len(xl):
            lo, hi = np.minimum(lo, xl.min(axis=0)), np.maximum(hi, xl.max(axis=0))
        return lo, hi
    if len(xl) == 0:
        xl = xb if len(xb) else np.zeros((1, 3))
    lo, hi = xl.min(axis=0), xl.max(axis=0)
    pad = 0.3 * np.maximum(hi - lo, 4 * r0)
    lo, hi = lo - pad, hi + pad
    if len(xb):  # down to the ground under the lava
        inside = np.all((xb[:, :2] >= lo[:2]) & (xb[:, :2] <= hi[:2]), axis=1)
        if inside.any():
            lo[2] = min(lo[2], xb[inside, 2].min())
    return lo, hi


def near_walls(nb, to_camera):
    """Boolean mask of the boundary particles (fluid-side normals ``nb``) that are near walls for a
    camera in direction ``to_camera``: near-vertical (|n_z| < 0.3) with the fluid side facing away
    from the camera (n_h . c_h < -0.2), i.e. walls seen from outside, between camera and fluid."""
    nb = np.asarray(nb, float)
    return (np.abs(nb[:, 2]) < 0.3) & (nb[:, :2] @ np.asarray(to_camera, float)[:2] < -0.2)


def run_scene(ds):
    """The run's effective scene (its text with the overrides, scale and base folder the run
    recorded), or None when it no longer loads here (a warning says so once)."""
    from .scene import loads
    try:
        return loads(ds.attrs["scene"], json.loads(ds.attrs.get("scene_overrides", "{}") or "{}"),
                     base_dir=ds.attrs.get("scene_base_dir", ""), scale=ds.attrs.get("scene_scale", "") or None)
    except Exception as e:
        import sys
        print(f"warning: the run's scene does not load here ({' '.join(str(e).split())}); terrain from the "
              f"boundary particles, smoke fades with its oldest age", file=sys.stderr)
        return None


def heightfields(scene):
    """[(H [m], cell [m], origin (x, y, z) [m], layers)] of the scene's terrain boundaries (procedural
    volcanoes, heightfield files found from the scene's folder); [] when there is none."""
    if scene is None:
        return []
    from .terrain import terrain_of
    out = []
    for b in scene.boundary:
        if b.type == "terrain":
            try:
                out.append((*terrain_of(b, scene), int(b.layers)))
            except Exception as e:
                import sys
                print(f"warning: terrain {b.file}: {e}; drawn from the boundary particles", file=sys.stderr)
    return out


def on_heightfield(xb, H, cell, origin, below):
    """Mask of the points within the heightfield's x-y extent and between ``below`` [m] under its
    surface and r0-ish above it (``below`` / 4): the terrain's own boundary particles."""
    from .terrain import bilinear
    ox, oy, oz = (float(c) for c in origin)
    ny, nx = H.shape
    inside = ((xb[:, 0] >= ox) & (xb[:, 0] <= ox + (nx - 1) * cell)
              & (xb[:, 1] >= oy) & (xb[:, 1] <= oy + (ny - 1) * cell))
    z = np.full(len(xb), np.inf)
    if inside.any():
        z[inside] = oz + bilinear(H, cell, xb[inside, 0] - ox, xb[inside, 1] - oy)[0]
    return inside & (xb[:, 2] > z - below) & (xb[:, 2] < z + below / 4)


def heightfield_mesh(H, cell, origin, lo, hi, max_quads):
    """(verts, faces) of the heightfield surface over the box [lo, hi] in x-y, every s-th sample so
    that at most ``max_quads`` quads (two triangles each) are drawn; the exact elevations."""
    ox, oy, oz = (float(c) for c in origin)
    ny, nx = H.shape
    i0 = int(np.clip(np.floor((lo[0] - ox) / cell), 0, nx - 1))
    i1 = int(np.clip(np.ceil((hi[0] - ox) / cell), 0, nx - 1))
    j0 = int(np.clip(np.floor((lo[1] - oy) / cell), 0, ny - 1))
    j1 = int(np.clip(np.ceil((hi[1] - oy) / cell), 0, ny - 1))
    if i1 - i0 < 1 or j1 - j0 < 1:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    st = max(1, int(math.ceil(math.sqrt((i1 - i0) * (j1 - j0) / max_quads))))
    ii = np.unique(np.r_[np.arange(i0, i1, st), i1])
    jj = np.unique(np.r_[np.arange(j0, j1, st), j1])
    J, I = np.meshgrid(jj, ii, indexing="ij")
    verts = np.stack([ox + I * cell, oy + J * cell, oz + H[J, I]], axis=-1).reshape(-1, 3)
    m, n = len(jj), len(ii)
    a = (np.arange(m - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 1], axis=1), np.stack([a, a + n + 1, a + n], axis=1)])
    return verts, faces.astype(np.int64)


def terrain_mesh(xb, nb, r0, h, lo, hi, to_camera, kernel="cubic_spline", fields=()):
    """(verts, faces, n_exact) of the boundary inside the box [lo, hi] (+ h): the heightfields in
    ``fields`` (see ``heightfields``) drawn from their own samples (the first n_exact vertices),
    every other boundary particle (walls, planes, obstacles) as the marching-cubes surface of their
    volume fraction, near walls cut away (``near_walls``). ``to_camera``: unit vector from the
    focal point to the camera."""
    vs, fs, n = [], [], 0
    taken = np.zeros(len(xb), bool)
    for H, cell, origin, layers in fields:
        # the ground reaches past the framed box (one box width each side, within the heightfield):
        # an oblique camera sees beyond the box, and the terrain should not end as a floating tile
        ext = np.r_[hi[:2] - lo[:2], 0.0]
        v, f = heightfield_mesh(H, cell, origin, lo - h - ext, hi + h + ext, HEIGHTFIELD_MAX_QUADS)
        vs.append(v); fs.append(f + n); n += len(v)
        if len(xb):
            taken |= on_heightfield(xb, H, cell, origin, (layers + 1.5) * r0)
    n_exact = n
    if len(xb):
        keep = np.all((xb >= lo - h) & (xb <= hi + h), axis=1) & ~near_walls(nb, to_camera) & ~taken
        x = xb[keep]
        if len(x):
            m = extract(x, np.full(len(x), r0 ** 3), None, h, r0, 0.5, kernel, with_temperature=False)
            vs.append(m["verts"]); fs.append(m["faces"] + n)
    if not vs:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), 0
    return np.concatenate(vs), np.concatenate(fs).astype(np.int64), n_exact


def _smooth_terrain(pv, poly):
    """Taubin smoothing (volume-preserving, no shrinkage) of the terrain mesh: removes the
    marching-cubes terraces of the particle layers; moves vertices by well under r0."""
    return poly.smooth_taubin(n_iter=30, pass_band=0.1)


def _polydata(pv, verts, faces):
    f = np.hstack([np.full((len(faces), 1), 3, np.int64), faces]).ravel()
    return pv.PolyData(np.asarray(verts, float), f)


def _solid_fraction(d, verts, k=4):
    """Per surface vertex: the share of solid lava (kind 1) among its k nearest lava particles."""
    from scipy.spatial import cKDTree
    x = d["x"].values
    kind = d["kind"].values
    ok = np.all(np.isfinite(x), axis=1) & np.isin(kind, LAVA_KINDS)
    if not np.any(kind[ok] == 1):
        return None
    k = min(k, int(ok.sum()))
    _, idx = cKDTree(x[ok]).query(verts, k=k)
    return (kind[ok][np.asarray(idx).reshape(len(verts), k)] == 1).mean(axis=1)


def lava_vertex_rgb(T, normals, to_camera, solid=None):
    """uint8 RGB per vertex: Fig 5 colour of T [K], self-lit when hot, shaded like rock when cold
    (module docstring); headlight shading with |n . l| (the mesh orientation does not matter).
    ``solid``: per-vertex share of solid lava (0-1); solid lava does not glow whatever its T (the
    state transition, Algorithm 1, decides what is solid; the colour still shows T)."""
    base = lava_colormap()(lava_norm()(np.asarray(T)))[:, :3]
    g = np.clip((np.asarray(T) - GLOW_T0) / (GLOW_T1 - GLOW_T0), 0.0, 1.0)
    if solid is not None:
        g = g * (1.0 - np.asarray(solid, float))
    return shaded_rgb(base, g, normals, to_camera)


def shaded_rgb(base, g, normals, to_camera):
    """uint8 RGB of colours ``base`` (n, 3; 0-1) with glow weights ``g`` (n,) under a headlight."""
    g = np.asarray(g, float)[:, None]
    l = to_camera + np.array([0.0, 0.0, 0.6])  # the light a little above the camera
    l /= np.linalg.norm(l)
    d = np.abs(normals @ l)[:, None]
    shade = g * (0.7 + 0.3 * d) + (1.0 - g) * (0.25 + 0.75 * d)  # a hint of shape even at white heat
    return np.clip(np.round(base * shade * 255.0), 0, 255).astype(np.uint8)


def _smoke_lifetime(scene):
    try:
        return float(scene.effects.smoke.lifetime)
    except Exception:  # no smoke effect, or no scene: fade with the oldest age
        return None


def _lava_mesh(ds, d, dx_factor):
    r0, h = float(ds.attrs["particle_spacing_m"]), float(ds.attrs["support_radius_m"])
    mass = float(ds.attrs.get("particle_mass_kg", 0.0))
    x = d["x"].values
    ok = np.all(np.isfinite(x), axis=1) & np.isin(d["kind"].values, LAVA_KINDS)
    x = x[ok]
    vol = np.full(len(x), r0 ** 3)
    if "rho" in d and mass > 0:  # frame 0 has no density yet (0): keep r0^3 there
        rho = d["rho"].values[ok]
        vol = np.where(rho > 0, mass / np.where(rho > 0, rho, 1.0), r0 ** 3)
    T = d["T"].values[ok] if "T" in d else None
    if len(x) == 0:
        return None
    return extract(x, vol, T, h, dx_factor * r0, 0.5, ds.attrs.get("kernel", "cubic_spline"),
                   with_temperature=T is not None)


class FrameRenderer:
    """Renders the frames of one run (``ds`` from ``io.open_particles``) with one camera."""

    def __init__(self, ds, cam=None, window=WINDOW, dx_factor=0.75, title=None, box=None):
        self.pv = _pyvista()
        self.ds = ds
        self.cam = cam or camera_for(ds.attrs.get("scene_name", ""))
        self.window = tuple(int(v) for v in window)
        self.dx_factor = dx_factor
        self.title = ds.attrs.get("scene_name", "") if title is None else title
        self.r0, self.h = float(ds.attrs["particle_spacing_m"]), float(ds.attrs["support_radius_m"])
        self.lo, self.hi = view_box(ds, self.cam) if box is None else (np.asarray(box[0]), np.asarray(box[1]))
        self.to_camera = _direction(self.cam["elev"], self.cam["azim"])
        t0 = time.perf_counter()
        xb = ds["boundary_x"].values if "boundary_x" in ds else np.zeros((0, 3))
        nb = ds["boundary_n"].values if "boundary_n" in ds else np.zeros((0, 3))
        self.scene = run_scene(ds)
        tv, tf, self.n_exact = terrain_mesh(xb, nb, self.r0, self.h, self.lo, self.hi, self.to_camera,
                                            ds.attrs.get("kernel", "cubic_spline"), heightfields(self.scene))
        self.terrain = (tv, tf)
        self._p = None
        self.terrain_time = time.perf_counter() - t0
        self.lifetime = _smoke_lifetime(self.scene) if "smoke_x" in ds else None
        self.has_T = "T" in ds
        self.colour_bar = title is not False
        # scenes without a temperature field: water (rest density < 1500 kg/m^3) blue, lava at UNIFORM_T
        self.is_water = not self.has_T and float(ds.attrs.get("rest_density_kg_m3", 1000.0)) < 1500.0

    def _place_camera(self, p):
        c = 0.5 * (self.lo + self.hi)
        radius = 0.5 * float(np.linalg.norm(self.hi - self.lo))
        p.camera.focal_point = tuple(c)
        fov = 30.0
        p.camera.view_angle = fov
        dist = radius / math.tan(math.radians(fov / 2)) / float(self.cam["zoom"])
        p.camera.position = tuple(c + dist * self.to_camera)
        # view-up: the direction of rising elevation on the view sphere (z at the horizon, towards
        # -azim straight above): continuous in elev, so a top view keeps the azimuth's orientation
        e, a = math.radians(float(self.cam["elev"])), math.radians(float(self.cam["azim"]))
        p.camera.up = (-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e))
        p.camera.clipping_range = (max(dist - 3 * radius, 1e-3 * dist), dist + 3 * radius)

    def _scene_plotter(self):
        """The plotter with what every frame shares (terrain, colour bar, camera), built once."""
        if self._p is not None:
            return self._p
        pv = self.pv
        p = pv.Plotter(off_screen=True, window_size=self.window, lighting="none")
        # the terrain's lights (the lava shades itself, lava_vertex_rgb): a low sun from the side of
        # the camera, so slopes read by their brightness, and a weak headlight that fills the shadows
        sun = _direction(35.0, float(self.cam["azim"]) + 70.0)
        p.add_light(pv.Light(position=tuple(sun), focal_point=(0.0, 0.0, 0.0), intensity=0.95,
                             light_type="scene light", positional=False))
        p.add_light(pv.Light(light_type="headlight", intensity=0.35))
        p.ren_win.SetMultiSamples(MULTI_SAMPLES)
        if ANTI_ALIASING:
            p.enable_anti_aliasing(ANTI_ALIASING)
        p.set_background(SKY_BOTTOM, top=SKY_TOP)
        tv, tf = self.terrain
        ne = self.n_exact
        exact = tf[:, 0] < ne  # triangles of heightfields (exact, already sparse) and of the rest
        for name, f in (("terrain_hf", tf[exact]), ("terrain", tf[~exact] - ne)):
            if not len(f):
                continue
            if name == "terrain_hf":
                poly = _polydata(pv, tv[:ne], f)
            else:
                poly = _smooth_terrain(pv, _polydata(pv, tv[ne:], f))
                if poly.n_cells > TERRAIN_MAX_TRIANGLES:  # rendering cost, not shape: a plain needs few
                    poly = poly.decimate_pro(1.0 - TERRAIN_MAX_TRIANGLES / poly.n_cells, preserve_topology=True)
            p.add_mesh(poly, color=ROCK, smooth_shading=True, ambient=0.25, diffuse=0.8, specular=0.05,
                       name=name)
        if self.has_T and self.colour_bar:  # colour bar of the Fig 5 map: an invisible actor carries the lookup table
            bar = pv.PolyData(np.array([self.lo, self.lo]))
            bar.point_data["T [K]"] = np.array([LAVA_STOPS[0][0], LAVA_STOPS[-1][0]])
            a = p.add_mesh(bar, scalars="T [K]", cmap=lava_colormap(), clim=(LAVA_STOPS[0][0], LAVA_STOPS[-1][0]),
                           show_scalar_bar=False, name="colourbar")
            a.visibility = False
            sb = p.add_scalar_bar(" ", mapper=a.mapper, vertical=False, position_x=0.3, position_y=0.02,
                                  height=0.09, width=0.4, n_labels=6 if self.window[0] >= 640 else 3, fmt="%.0f K", color="black", title_font_size=14,
                                  label_font_size=12)
            sb.SetTextPositionToPrecedeScalarBar()  # labels (with their unit, K) under the bar
        self._place_camera(p)
        self._p = p
        return p

    def plotter(self, fr):
        """The plotter showing frame ``fr`` (shared between frames; ``close()`` releases it)."""
        pv, ds = self.pv, self.ds
        p = self._scene_plotter()
        for name in ("lava", "smoke", "time"):
            p.remove_actor(name, render=False)
        d = ds.isel(time=fr)
        mesh = _lava_mesh(ds, d, self.dx_factor)
        self.last_lava = mesh
        if mesh is not None and len(mesh["faces"]):
            poly = _polydata(pv, mesh["verts"], mesh["faces"])
            poly = poly.compute_normals(cell_normals=False, point_normals=True, split_vertices=False,
                                        consistent_normals=False, auto_orient_normals=False)
            nrm = np.asarray(poly.point_data["Normals"])
            if mesh["T_vert"] is not None:
                poly.point_data["rgb"] = lava_vertex_rgb(mesh["T_vert"], nrm, self.to_camera,
                                                         _solid_fraction(d, mesh["verts"]))
            elif self.is_water:  # a scene without temperature and water's density: water blue, lit
                poly.point_data["rgb"] = shaded_rgb(np.tile(WATER, (len(nrm), 1)), np.zeros(len(nrm)), nrm,
                                                    self.to_camera)
            else:  # lava without a heat effect (CASA): drawn at the colour of UNIFORM_T
                poly.point_data["rgb"] = lava_vertex_rgb(np.full(len(nrm), UNIFORM_T), nrm, self.to_camera)
            p.add_mesh(poly, scalars="rgb", rgb=True, lighting=False, name="lava", render=False)
        if "smoke_x" in d:
            xs = d["smoke_x"].values
            ok = np.all(np.isfinite(xs), axis=1)
            if ok.any():
                age = d["smoke_age"].values[ok] if "smoke_age" in d else np.zeros(ok.sum())
                life = self.lifetime or max(float(np.nanmax(age)), 1e-9)
                a = np.clip(1.0 - age / life, 0.0, 1.0) * 0.35
                rgba = np.empty((ok.sum(), 4), np.uint8)
                rgba[:, :3] = np.round(np.array(SMOKE) * 255)
                rgba[:, 3] = np.round(a * 255)
                pts = pv.PolyData(xs[ok])
                pts.point_data["rgba"] = rgba
                a = p.add_mesh(pts, scalars="rgba", rgba=True, style="points_gaussian", emissive=False,
                               render_points_as_spheres=False, name="smoke", render=False)
                a.mapper.SetScaleFactor(SMOKE_SPLAT * self.h / 3.0)  # sigma of the splat, world units [m]
        if self.title is not False:
            p.add_text(f"{self.title}   t = {float(ds['time'][fr]):.2f} s", position="upper_left", font_size=11,
                       color="black", name="time", render=False)
        p.ren_win.Render()  # the actors changed with render=False: draw once, here
        return p

    def image(self, fr):
        """uint8 RGB (rows, cols, 3) of frame ``fr``."""
        p = self.plotter(fr)
        return np.asarray(p.screenshot(return_img=True))[:, :, :3].copy()

    def close(self):
        if self._p is not None:
            self._p.close()
            self._p = None

    def world_to_pixel(self, pts):
        """(col, row) image coordinates [px] of world points [m] under this renderer's camera."""
        p = self.pv.Plotter(off_screen=True, window_size=self.window)
        try:
            self._place_camera(p)
            w, hgt = self.window
            m = p.camera.GetCompositeProjectionTransformMatrix(w / hgt, -1, 1)
            M = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        finally:
            p.close()
        q = np.c_[np.asarray(pts, float), np.ones(len(pts))] @ M.T
        ndc = q[:, :3] / q[:, 3:4]
        return (ndc[:, 0] + 1) * 0.5 * w, (1 - ndc[:, 1]) * 0.5 * hgt


def render_run(run_dir, dx_factor=0.75, frames=None, window=WINDOW, movie=True, **camera):
    """PNG frames RUN_DIR/render/frame_NNNN.png (and movie.mp4 with imageio-ffmpeg); render times per
    frame [s] next to the simulation's wall time per frame in render/render_times.json.
    ``camera``: elev, azim, zoom, view (see ``camera_for``). Returns (files, times dict)."""
    from .io import open_diagnostics, open_particles
    run = Path(run_dir)
    ds = open_particles(run)
    cam = camera_for(ds.attrs.get("scene_name", ""), **camera)
    t0 = time.perf_counter()
    r = FrameRenderer(ds, cam, window, dx_factor)
    setup = time.perf_counter() - t0
    out = run / "render"
    out.mkdir(exist_ok=True)
    files, per_frame = [], {}
    for fr in (range(ds.sizes["time"]) if frames is None else frames):
        t1 = time.perf_counter()
        img = r.image(fr)
        _write_png(out / f"frame_{fr:04d}.png", img)
        per_frame[int(fr)] = time.perf_counter() - t1
        files.append(out / f"frame_{fr:04d}.png")
    r.close()
    sim = _sim_time_per_frame(run, ds)
    times = {"camera": cam, "setup_s": setup, "terrain_mesh_s": r.terrain_time, "render_s_per_frame": per_frame,
             "render_s_median": float(np.median(list(per_frame.values()))) if per_frame else 0.0,
             "simulation_s_per_frame_median": sim, "window_px": list(window), "dx_factor": dx_factor}
    (out / "render_times.json").write_text(json.dumps(times, indent=1))
    if movie:
        try:
            import imageio.v2 as imageio
            import imageio_ffmpeg  # noqa: F401
            with imageio.get_writer(out / "movie.mp4", fps=10, macro_block_size=16) as w:
                for f in files:
                    w.append_data(imageio.imread(f))
            files.append(out / "movie.mp4")
        except ImportError:
            pass
    return files, times


def _write_png(path, img, meta=None):
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo
    info = PngInfo()
    for k, v in (meta or {}).items():
        info.add_text(str(k), str(v))
    Image.fromarray(img).save(path, pnginfo=info, compress_level=1)  # fast: frames are intermediate


def _sim_time_per_frame(run, ds):
    """Median wall time [s] the simulation spent between two output frames (diagnostics), or None."""
    try:
        from .io import open_diagnostics
        dg = open_diagnostics(run)
        if "time_step" not in dg:
            return None
        w = np.cumsum(np.asarray(dg["time_step"].values, float))  # wall time of the steps [s]
        tt = np.asarray(dg["t"].values, float)
        ft = np.asarray(ds["time"].values, float)
        wf = np.interp(ft, tt, w)
        d = np.diff(wf)
        return float(np.median(d)) if len(d) else None
    except Exception:
        return None


def _nearest_frame(ds, t):
    tt = np.asarray(ds["time"].values, float)
    return int(np.argmin(np.abs(tt - t)))


def compare_runs(runs, labels, times, out, layout="rows", window=(720, 480), dx_factor=0.75, sources=(),
                 **camera):
    """One figure of several runs side by side at the same simulated times (the paper's Fig 6 and 7
    comparisons): ``layout`` "rows" puts each run in a row and the times in columns (Fig 6), "columns"
    each run in a column and the times in rows (Fig 7). Every panel has the same camera and view box
    (the union of the runs' boxes), so positions compare directly. Writes ``out`` (PNG) and
    ``out.json`` next to it: the runs (directory, git revision, scene hash, simulation wall time),
    the frame shown per panel and its time [s], render time per panel [s], and the provenance of the
    figure (revision, versions, source hash of volcano_sph/ plus ``sources``), which
    ``volcano-sph validate --stale`` checks. Returns the JSON record."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import provenance as pvn
    from .io import open_diagnostics, open_particles, versions
    t_start = time.perf_counter()
    dss = [open_particles(r) for r in runs]
    cam = camera_for(dss[0].attrs.get("scene_name", ""), **camera)
    boxes = [view_box(d, cam) for d in dss]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    panels, record_runs = {}, []
    for k, (ds, run) in enumerate(zip(dss, runs)):
        r = FrameRenderer(ds, cam, window, dx_factor, title=False, box=(lo, hi))
        for t in times:
            fr = _nearest_frame(ds, t)
            t1 = time.perf_counter()
            panels[k, t] = (r.image(fr), float(ds["time"].values[fr]), fr, time.perf_counter() - t1)
        r.close()
        try:
            sim = float(np.sum(open_diagnostics(run)["time_step"].values))
        except Exception:
            sim = None
        record_runs.append({"run": str(run), "label": labels[k], "git_rev": ds.attrs.get("git_rev", "?"),
                            "scene_hash": ds.attrs.get("scene_hash", "?"),
                            "source_hash": ds.attrs.get("source_hash", ""),  # volcano_sph/ that simulated it
                            "simulation_wall_s": sim})
    nr, nc = (len(runs), len(times)) if layout == "rows" else (len(times), len(runs))
    aspect = window[1] / window[0]
    pw = 4.0  # panel width [in]
    fig, axes = plt.subplots(nr, nc, figsize=(pw * nc, pw * aspect * nr * 1.1 + 0.9), squeeze=False,
                             layout="constrained")
    shown = []
    for (k, t), (img, tf, fr, dt) in panels.items():
        i, j = (k, times.index(t)) if layout == "rows" else (times.index(t), k)
        a = axes[i, j]
        a.imshow(img)
        a.set_xticks([]); a.set_yticks([])
        a.set_title(f"{labels[k]}, t = {tf:.2f} s", fontsize=8)
        shown.append({"run": labels[k], "frame": fr, "time_s": tf, "render_s": dt})
    if any("T" in d for d in dss):  # one colour bar for the figure (the panels carry none)
        sm = plt.cm.ScalarMappable(norm=lava_norm(), cmap=lava_colormap())
        fig.colorbar(sm, ax=axes, orientation="horizontal", fraction=0.04, pad=0.02, label="lava temperature T [K]")
    scene = dss[0].attrs.get("scene_name", "")
    paths = pvn.package_files() + [s for s in sources]
    rec = {"figure": Path(out).name, "scene": scene, "layout": layout, "camera": cam, "times_s": list(times),
           "window_px": list(window), "runs": record_runs, "panels": shown, "git_rev": pvn.git_rev(),
           "versions": versions(), "package_hash": pvn.source_hash(pvn.package_files()),
           "source_hash": pvn.source_hash(paths), "sources": paths, "source_file_hashes": pvn.file_hashes(paths),
           "wall_time_s": None}
    fig.suptitle(f"{scene}: " + " | ".join(labels), fontsize=10)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    rec["wall_time_s"] = time.perf_counter() - t_start
    fig.savefig(out, dpi=110, metadata={"Software": f"volcano-sph {rec['git_rev']}",
                                         "Description": json.dumps({k: rec[k] for k in ("scene", "git_rev",
                                                                                       "source_hash")})})
    plt.close(fig)
    import hashlib
    rec["png_sha256"] = hashlib.sha256(Path(out).read_bytes()).hexdigest()
    Path(str(out) + ".json").write_text(json.dumps(rec, indent=1))
    return rec
