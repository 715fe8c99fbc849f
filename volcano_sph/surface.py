"""Temperature-directed surface extraction, eq (12) of Zhang et al. 2017, and mesh/particle export.

Field: on a grid of spacing ``dx`` [m] covering only the occupied region (particle bounding box
padded by the support h), each vertex v gets the SPH volume fraction
    phi_v = sum_j (m_j / rho_j) W(|v - x_j|, h)          [-]   (1 inside bulk fluid, 0 outside)
and, in the same neighbour loop, the temperature of eq (12)
    T_v = sum_j T_j W(|v - x_j|, h) / sum_j W(|v - x_j|, h)   [K].
The iso-surface phi = ``iso`` (0.5: half-filled) comes from scikit-image's marching cubes (Lewiner
et al. 2003). Vertex temperatures are T interpolated linearly along the cut grid edge (the mesh
vertices lie on grid edges, so trilinear interpolation reduces to exactly that), and each triangle
gets the mean of its three vertices.
The field pass is a gather over grid vertices (each vertex looks into the 27 particle cells around
it), Numba-parallel, so it is deterministic; ``with_temperature=False`` skips the T accumulation to
measure what it costs.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from . import kernels as _k
from .stages import Stage


def field_vertex_i(g, ox, oy, oz, dx, ny, nz, x, vol, T, cell_start, order, cs, cnx, cny, cnz, h, W, with_T,
                   phi, Tv):
    """Grid vertex g (flat index over nx*ny*nz, z fastest): volume fraction phi [-] and, when
    with_T, the eq (12) temperature T_v [K] in the same neighbour loop. Particle cells of size cs [m]
    share the grid's origin; ``order`` lists particles by cell, ``cell_start`` their offsets.
    One source for both backends (njit on the CPU, a CUDA device function on the GPU)."""
    a = g // (ny * nz)
    b = (g // nz) % ny
    c = g % nz
    vx = ox + a * dx
    vy = oy + b * dx
    vz = oz + c * dx
    ci = int((vx - ox) / cs)
    cj = int((vy - oy) / cs)
    ck = int((vz - oz) / cs)
    h2 = h * h
    s = 0.0
    sw = 0.0
    st = 0.0
    for di in range(-1, 2):
        ii = ci + di
        if ii < 0 or ii >= cnx:
            continue
        for dj in range(-1, 2):
            jj = cj + dj
            if jj < 0 or jj >= cny:
                continue
            # the three cells kk-1..kk+1 of one (ii, jj) column are contiguous in ``order``
            k_lo = max(ck - 1, 0)
            k_hi = min(ck + 1, cnz - 1)
            row = (ii * cny + jj) * cnz
            for p in range(cell_start[row + k_lo], cell_start[row + k_hi + 1]):
                j = order[p]
                d0 = vx - x[j, 0]
                d1 = vy - x[j, 1]
                d2 = vz - x[j, 2]
                r2 = d0 * d0 + d1 * d1 + d2 * d2
                if r2 < h2:
                    w = W(math.sqrt(r2), h)
                    s += vol[j] * w
                    if with_T:
                        sw += w
                        st += T[j] * w
    phi[g] = s
    if with_T:
        Tv[g] = st / sw if sw > 0.0 else 0.0


def field(x, vol, T, h, dx, kernel="cubic_spline", with_temperature=True, backend=None):
    """phi [-] and T_v [K] on the occupied grid (spacing dx [m], particle support h [m]).

    ``backend``: None or a CPU backend runs the Numba-parallel pass; a CUDA backend runs one thread
    per vertex on the device (both: the stage ``surface_field`` declared at the end of this module).
    The cell sort of the particles is a host argsort here: frames come from the host or netCDF, and
    the sort is O(n log n) against the O(n_vertices * neighbours) field. Returns (origin [m], phi, T_v or None)."""
    x = np.ascontiguousarray(x, np.float64)
    lo = x.min(axis=0) - h - dx
    hi = x.max(axis=0) + h + dx
    n = np.maximum(2, np.ceil((hi - lo) / dx).astype(int) + 1)
    # particle cells of size h over the same box
    cn = np.maximum(1, np.ceil((hi - lo) / h).astype(int))
    c = np.minimum(((x - lo) / h).astype(np.int64), cn - 1)
    cid = (c[:, 0] * cn[1] + c[:, 1]) * cn[2] + c[:, 2]
    order = np.argsort(cid, kind="stable")
    counts = np.bincount(cid, minlength=int(np.prod(cn)))
    cell_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    nv = int(np.prod(n))
    Tin = np.ascontiguousarray(T if T is not None else np.zeros(len(x)), np.float64)
    volc = np.ascontiguousarray(vol, np.float64)
    args = (lo[0], lo[1], lo[2], dx, int(n[0]), int(n[1]), int(n[2]), x, volc, Tin, cell_start, order, h,
            int(cn[0]), int(cn[1]), int(cn[2]), h)
    if backend is None:
        from .backends import get_backend
        backend = get_backend("cpu", kernel)
    phi, Tv = backend.surface_field(*args, with_temperature, nv, kernel)
    shape = tuple(int(v) for v in n)
    return lo, phi.reshape(shape), (Tv.reshape(shape) if with_temperature else None)


def extract(x, vol, T, h, dx, iso=0.5, kernel="cubic_spline", with_temperature=True, backend=None):
    """Surface mesh of the particles x [m] with volumes vol [m^3] and temperatures T [K].

    Returns dict(verts [m] (n, 3), faces (m, 3), T_vert [K], T_face [K], timings [s])."""
    from scipy.ndimage import map_coordinates
    from skimage.measure import marching_cubes
    t0 = time.perf_counter()
    if len(x) == 0:  # a frame without lava (an eruption before its first layer)
        return dict(verts=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int64), T_vert=np.zeros(0),
                    T_face=np.zeros(0), timings=dict(field=0.0, mc=0.0, temperature=0.0))
    lo, phi, Tv = field(x, vol, T, h, dx, kernel, with_temperature, backend)
    t1 = time.perf_counter()
    if phi.max() <= iso:
        return dict(verts=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int64), T_vert=np.zeros(0),
                    T_face=np.zeros(0), timings=dict(field=t1 - t0, mc=0.0, temperature=0.0))
    verts, faces, _, _ = marching_cubes(phi, level=iso, spacing=(dx, dx, dx), allow_degenerate=False)
    t2 = time.perf_counter()
    Tvert = Tface = None
    if with_temperature:
        Tvert = map_coordinates(Tv, (verts / dx).T, order=1, mode="nearest")
        Tface = Tvert[faces].mean(axis=1)
    t3 = time.perf_counter()
    return dict(verts=verts + lo, faces=faces.astype(np.int64), T_vert=Tvert, T_face=Tface,
                timings=dict(field=t1 - t0, mc=t2 - t1, temperature=t3 - t2))


def area_volume(verts, faces):
    """Surface area [m^2] and enclosed volume [m^3] (divergence theorem) of a triangle mesh."""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    cr = np.cross(b - a, c - a)
    return 0.5 * np.linalg.norm(cr, axis=1).sum(), abs(np.einsum("ij,ij->", a, np.cross(b, c))) / 6.0


def is_watertight(faces):
    """True when every edge is shared by exactly two triangles (a closed 2-manifold surface)."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(len(counts) and np.all(counts == 2))


# ------------------------------------------------------------------------------- colour map
#: Fig 5-style temperature stops [K] -> colour: dark crust to incandescent yellow-white. The glow
#: temperatures follow the classic incandescence scale (visible red from the Draper point ~798 K,
#: cherry red ~1000 K, orange ~1200 K, yellow ~1400 K, white above ~1500 K).
LAVA_STOPS = [(300.0, (0.08, 0.07, 0.07)), (700.0, (0.25, 0.08, 0.05)), (800.0, (0.45, 0.05, 0.02)),
              (1000.0, (0.80, 0.10, 0.02)), (1200.0, (1.00, 0.45, 0.05)), (1400.0, (1.00, 0.85, 0.25)),
              (1600.0, (1.00, 0.98, 0.85))]


def lava_colormap():
    """The named matplotlib colormap 'volcano_lava' over LAVA_STOPS (use with lava_norm())."""
    from matplotlib.colors import LinearSegmentedColormap
    t0, t1 = LAVA_STOPS[0][0], LAVA_STOPS[-1][0]
    return LinearSegmentedColormap.from_list("volcano_lava", [((t - t0) / (t1 - t0), c) for t, c in LAVA_STOPS])


def lava_norm():
    from matplotlib.colors import Normalize
    return Normalize(LAVA_STOPS[0][0], LAVA_STOPS[-1][0], clip=True)


def lava_rgb(T):
    """uint8 RGB (n, 3) of temperatures T [K] in the lava colour map."""
    return (lava_colormap()(lava_norm()(np.asarray(T)))[:, :3] * 255).round().astype(np.uint8)


# ---------------------------------------------------------------------------------- export
def write_ply(path, verts, faces, T_vert=None):
    """Binary little-endian PLY with per-vertex temperature [K] and colour (Blender, ParaView)."""
    n, m = len(verts), len(faces)
    has_T = T_vert is not None
    head = ["ply", "format binary_little_endian 1.0", "comment volcano-sph surface (eq 12); temperature in K",
            f"element vertex {n}", "property float x", "property float y", "property float z"]
    if has_T:
        head += ["property float temperature", "property uchar red", "property uchar green", "property uchar blue"]
    head += [f"element face {m}", "property list uchar int vertex_indices", "end_header"]
    vdt = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if has_T:
        vdt += [("temperature", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    v = np.empty(n, dtype=vdt)
    v["x"], v["y"], v["z"] = verts[:, 0], verts[:, 1], verts[:, 2]
    if has_T:
        rgb = lava_rgb(T_vert)
        v["temperature"], v["red"], v["green"], v["blue"] = T_vert, rgb[:, 0], rgb[:, 1], rgb[:, 2]
    f = np.empty(m, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    f["n"], f["i"] = 3, faces
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        fh.write(v.tobytes())
        fh.write(f.tobytes())


def read_ply(path):
    """Reads back what write_ply wrote (for tests): (verts, faces, temperature or None)."""
    with open(path, "rb") as fh:
        data = fh.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").splitlines()
    n = int(next(h for h in head if h.startswith("element vertex")).split()[-1])
    m = int(next(h for h in head if h.startswith("element face")).split()[-1])
    has_T = any("temperature" in h for h in head)
    vdt = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + ([("temperature", "<f4"), ("red", "u1"), ("green", "u1"),
                                                         ("blue", "u1")] if has_T else [])
    v = np.frombuffer(data, dtype=vdt, count=n, offset=end)
    f = np.frombuffer(data, dtype=[("n", "u1"), ("i", "<i4", (3,))], count=m, offset=end + v.nbytes)
    verts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    return verts, f["i"].astype(np.int64), (v["temperature"].astype(np.float64) if has_T else None)


def write_vtu(path, x, fields):
    """Particles as VTK unstructured points (.vtu) with every given field (meshio)."""
    import meshio
    n = len(x)
    cells = [("vertex", np.arange(n, dtype=np.int64)[:, None])]
    meshio.write_points_cells(str(path), np.asarray(x, float), cells,
                              point_data={k: np.asarray(v) for k, v in fields.items()})


def surface_run(run_dir, dx_factor=0.5, iso=0.5, frames=None, backend=None):
    """Writes RUN_DIR/surface/frame_NNNN.ply (lava surface with temperature) and particles_NNNN.vtu
    for every frame of RUN_DIR/particles.nc. dx = dx_factor * r0; ``backend`` (a backend object or
    None for the CPU) runs the field pass. Returns the files written."""
    from pathlib import Path

    import xarray as xr
    run = Path(run_dir)
    from .io import open_particles
    ds = open_particles(run)
    r0 = float(ds.attrs["particle_spacing_m"])
    h = float(ds.attrs["support_radius_m"])
    kernel = ds.attrs.get("kernel", "cubic_spline")
    out = run / "surface"
    out.mkdir(exist_ok=True)
    written = []
    import json
    import time
    times_file = out / "surface_times.json"
    times = json.loads(times_file.read_text()) if times_file.exists() else {}
    steps = {}
    for fr in (range(ds.sizes["time"]) if frames is None else frames):
        t0 = time.perf_counter()
        d = ds.isel(time=fr)
        fluid = np.isin(d["kind"].values, (0, 1))  # lava, fluid and solid (io.LAVA_KINDS)
        x = d["x"].values[fluid]
        ok = np.all(np.isfinite(x), axis=1)
        x = x[ok]
        mass = float(ds.attrs.get("particle_mass_kg", 0.0))
        vol = np.full(len(x), r0 ** 3)
        if "rho" in d and mass > 0:  # frame 0 has no density yet (0): keep r0^3 there
            rho = d["rho"].values[fluid][ok]
            vol = np.where(rho > 0, mass / np.where(rho > 0, rho, 1.0), r0 ** 3)
        T = d["T"].values[fluid][ok] if "T" in d else None
        mesh = extract(x, vol, T, h, dx_factor * r0, iso, kernel, with_temperature=T is not None, backend=backend)
        times[str(fr)] = time.perf_counter() - t0  # surface extraction (field, temperature, MC) [s]
        p = out / f"frame_{fr:04d}.ply"
        write_ply(p, mesh["verts"], mesh["faces"], mesh["T_vert"])
        write_mesh_vtu(out / f"surface_{fr:04d}.vtu", mesh["verts"], mesh["faces"], mesh["T_vert"])
        fields = {k: d[k].values[fluid][ok] for k in d.data_vars if d[k].dims[-1:] == ("particle",)
                  and d[k].ndim == 1 and k != "kind"}
        for k in ("v",):
            if k in d:
                fields[k] = d[k].values[fluid][ok]
        q = out / f"particles_{fr:04d}.vtu"
        write_vtu(q, x, fields)
        written += [p, q]
        steps[fr] = float(ds["time"].values[fr])
    times_file.write_text(json.dumps(times, indent=1))
    # ParaView collections: File > Open surface/particles.pvd (or surface.pvd) plays the run as a time series
    for name, pattern in (("particles.pvd", "particles_{:04d}.vtu"), ("surface.pvd", "surface_{:04d}.vtu")):
        write_pvd(out / name, [(t, pattern.format(fr)) for fr, t in sorted(steps.items())])
        written.append(out / name)
    return written


def write_mesh_vtu(path, verts, faces, T_vert=None):
    """The lava surface as a VTK XML unstructured grid of triangles (what a .pvd collection can list),
    with the vertex temperature T [K] as point data when there is one (meshio)."""
    import meshio
    v = np.asarray(verts, float).reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    pdata = {"T": np.asarray(T_vert, float)} if T_vert is not None and len(v) else {}
    meshio.write_points_cells(str(path), v, [("triangle", f)] if len(f) else [("vertex", np.zeros((0, 1), np.int64))],
                              point_data=pdata)


def write_pvd(path, entries):
    """A ParaView collection file: (time [s], file name relative to the .pvd) per frame."""
    rows = "\n".join(f'    <DataSet timestep="{t:.17g}" group="" part="0" file="{f}"/>' for t, f in entries)
    Path(path).write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                          f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n")


#: the per-particle stages of this module (volcano_sph/stages.py generates their launchers)
STAGES = (Stage(field_vertex_i, name="surface_field", over="phi"),)
