"""Terrain: a mountain as stationary boundary particles sampled from a heightfield.

Heightfields come from a file (``.npy``: elevations in metres; ``.png``: 8- or 16-bit grey values
scaled to ``vertical_scale`` metres at full scale) or from a procedural volcano (a cone with a
crater and a vent pipe, parameters in the scene). Row k of the array is y = origin_y + k*cell_size,
column l is x = origin_x + l*cell_size; the elevation is origin_z + value [m].

Sampling. Boundary particles sit on the cubic lattice of spacing r0 (x, y, z = lower + (k+1/2) r0)
and are kept where they lie below the surface and less than ``layers * r0`` deep, the depth being
measured along the surface normal, d = (H(x, y) - z) cos(alpha), alpha the local slope angle. So the
mountain has >= ``layers`` layers normal to its surface at any slope (no holes on steep flanks,
where vertical columns of ``layers`` particles would leave gaps). Normals come from the gradient of
the bilinearly interpolated heightfield, n = (-dH/dx, -dH/dy, 1)/|.|, not from the lattice.
Cliffs (steps of the heightfield such as a vent pipe wall) are sampled by the true distance to the
surface instead (see sample_terrain): a local-plane depth there leaves the wall one column thick,
and lava went through the pipe wall of the eruption volcano (measured, before this rule). Their
normals point from the particle to the nearest surface point (probed every r0/4), with the
vertical component clipped at 0 (a heightfield has no overhang).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


class TerrainError(ValueError):
    pass


def load_heightfield(path, vertical_scale):
    """Elevations [m] (2D float array) from a .npy (metres) or an 8/16-bit grey PNG
    (value / max * vertical_scale [m])."""
    p = Path(path)
    if not p.is_file():
        raise TerrainError(f"file not found: {p}")
    try:
        return _read_heightfield(p, vertical_scale)
    except TerrainError:
        raise
    except Exception as e:  # truncated, empty or foreign files: numpy/PIL raise many kinds
        raise TerrainError(f"{p}: not a readable heightfield ({type(e).__name__}: {e})") from None


def _read_heightfield(p, vertical_scale):
    if p.suffix.lower() == ".npy":
        H = np.load(p, allow_pickle=False)
        if H.ndim != 2 or not np.issubdtype(H.dtype, np.number):
            raise TerrainError(f"{p}: must hold a 2D numeric array (got {H.dtype} {H.shape})")
        H = H.astype(np.float64)
    elif p.suffix.lower() == ".png":
        from PIL import Image
        with Image.open(p) as im:
            a = np.array(im)
        if a.ndim == 3:  # grey stored as RGB(A): use the first channel
            a = a[..., 0]
        if a.dtype == np.uint8:
            full = 255.0
        elif a.dtype in (np.uint16, np.int32) and a.max() <= 65535:
            full = 65535.0
        else:
            raise TerrainError(f"{p}: PNG must be 8- or 16-bit grey (got {a.dtype})")
        H = a.astype(np.float64) / full * vertical_scale
    else:
        raise TerrainError(f"{p}: heightfield must be .npy (metres) or .png (8/16-bit grey)")
    if not np.all(np.isfinite(H)):
        raise TerrainError(f"{p}: heightfield holds NaN or inf")
    if min(H.shape) < 2:
        raise TerrainError(f"{p}: heightfield needs at least 2 x 2 samples (got {H.shape})")
    return H


def volcano_centre(size, cell):
    """Axis of the procedural volcano [m], relative to the terrain origin: the middle sample."""
    return (0.5 * int(round(size[0] / cell)) * cell, 0.5 * int(round(size[1] / cell)) * cell)


def volcano_heightfield(size, cell, height, radius, crater_radius, crater_depth, vent_radius, vent_depth):
    """Procedural volcano on a size[0] x size[1] m area sampled every ``cell`` m, centred.

    Radial profile [m]: a concave cone H = height (1 - r/radius)^1.5 ... outside the crater rim, a
    bowl of depth crater_depth inside it (parabolic), and a vertical vent pipe of radius vent_radius
    and depth vent_depth below the crater floor. Returns (H, centre_xy [m], crater floor elevation [m])
    with H relative to the terrain origin."""
    nx = int(round(size[0] / cell)) + 1
    ny = int(round(size[1] / cell)) + 1
    x = np.arange(nx) * cell
    y = np.arange(ny) * cell
    cx, cy = volcano_centre(size, cell)
    X, Y = np.meshgrid(x, y)  # rows: y, columns: x
    r = np.hypot(X - cx, Y - cy)
    cone = lambda rr: height * np.clip(1.0 - rr / radius, 0.0, None) ** 1.5  # noqa: E731
    rim = float(cone(crater_radius))
    H = cone(r)
    floor = rim - crater_depth
    inside = r < crater_radius
    H[inside] = floor + crater_depth * (r[inside] / crater_radius) ** 2
    H[r < vent_radius] = floor - vent_depth
    return H, (cx, cy), floor


def bilinear(H, cell, px, py):
    """Bilinear interpolation of H (rows y, columns x, spacing cell [m]) at (px, py) [m] relative to
    the origin, with its gradient. Points outside are clamped to the edge."""
    ny, nx = H.shape
    fx = np.clip(px / cell, 0.0, nx - 1 - 1e-9)
    fy = np.clip(py / cell, 0.0, ny - 1 - 1e-9)
    ix = np.floor(fx).astype(np.int64)
    iy = np.floor(fy).astype(np.int64)
    tx, ty = fx - ix, fy - iy
    h00, h10 = H[iy, ix], H[iy, ix + 1]
    h01, h11 = H[iy + 1, ix], H[iy + 1, ix + 1]
    h = (h00 * (1 - tx) + h10 * tx) * (1 - ty) + (h01 * (1 - tx) + h11 * tx) * ty
    dhdx = ((h10 - h00) * (1 - ty) + (h11 - h01) * ty) / cell
    dhdy = ((h01 - h00) * (1 - tx) + (h11 - h10) * tx) / cell
    return h, dhdx, dhdy


def sample_terrain(H, cell, origin, r0, layers, z_lattice0, clip_lo=None, clip_hi=None):
    """Boundary particles of a heightfield (module docstring).

    H: elevations [m] relative to origin[2]; cell: heightfield spacing [m]; origin: (x, y, z) of
    H[0, 0] [m]; r0: particle spacing [m]; layers: >= 2; z_lattice0: z of the lattice origin [m]
    (the domain's lower z, so fluid and terrain share one lattice). clip_lo/hi: keep particles inside
    this box [m]. Returns (x [m], n [-], depth [m]) arrays."""
    ny, nx = H.shape
    ox, oy, oz = (float(c) for c in origin)
    sx, sy = (nx - 1) * cell, (ny - 1) * cell
    # columns cover the whole heightfield (the last one may reach r0/2 past its edge, where the
    # elevation is the edge value), so lava clamped to a domain face that ends with the terrain
    # still stands on ground
    gx = ox + (np.arange(int(math.ceil(sx / r0 - 1e-9))) + 0.5) * r0
    gy = oy + (np.arange(int(math.ceil(sy / r0 - 1e-9))) + 0.5) * r0
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    h, hx, hy = bilinear(H, cell, X - ox, Y - oy)
    zs = oz + h
    cosa = 1.0 / np.sqrt(1.0 + hx * hx + hy * hy)
    L = layers * r0
    thick = L / cosa  # vertical extent of `layers` normal layers
    # cliffs (a step of the heightfield, e.g. a vent pipe wall): the local-plane depth misses points
    # beside a cliff that are close to its face; the true distance to the surface, probed on a stencil
    # of columns (r0/2 apart, within L), catches them. zlow: the lowest surface point within L.
    st = [(a * 0.5 * r0, b * 0.5 * r0) for a in range(-2 * layers, 2 * layers + 1)
          for b in range(-2 * layers, 2 * layers + 1) if a * a + b * b <= 4 * layers * layers]
    zlow = zs.copy()
    for a, b in st:
        zlow = np.minimum(zlow, oz + bilinear(H, cell, X + a - ox, Y + b - oy)[0])
    k_hi = np.floor((zs - z_lattice0) / r0 - 0.5).astype(np.int64)  # highest lattice level below the surface
    k_lo = np.ceil((np.minimum(zs - thick, zlow - L) - z_lattice0) / r0 - 0.5).astype(np.int64)
    cnt = np.maximum(k_hi - k_lo + 1, 0)
    col = np.repeat(np.arange(len(X)), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    k = k_lo[col] + (np.arange(cnt.sum()) - start)
    z = z_lattice0 + (k + 0.5) * r0
    depth = (zs[col] - z) * cosa[col]
    n = np.stack([-hx[col], -hy[col], np.ones(len(col))], axis=1) * cosa[col, None]
    plane_ok = (depth >= 0.0) & (depth < L)
    ext = np.flatnonzero(~plane_ok & (depth >= 0.0) & (zlow[col] - z < L))  # cliff candidates
    if len(ext):
        px, py, pz = X[col[ext]], Y[col[ext]], z[ext]
        best = np.full(len(ext), np.inf)
        near = np.zeros((len(ext), 3))
        # a finer stencil (r0/4) than for zlow: the bilinear cliff face spans one heightfield cell,
        # and with r0/2 probes a wall particle just above the foot of a cliff found its nearest
        # probe on the lower floor, beside and below it, instead of on the face (measured on the
        # eruption volcano's vent pipe: normals pointing down into the pipe floor, and collision
        # pushed lava through the floor along them)
        q = 4 * layers
        st_fine = [(a * 0.25 * r0, b * 0.25 * r0) for a in range(-q, q + 1) for b in range(-q, q + 1)
                   if a * a + b * b <= q * q]
        for a, b in st_fine:
            sz = oz + bilinear(H, cell, px + a - ox, py + b - oy)[0]
            d = np.sqrt(a * a + b * b + (sz - pz) ** 2)
            better = d < best
            best[better] = d[better]
            near[better] = np.stack([px[better] + a, py[better] + b, sz[better]], axis=1)
        okx = best < L
        idx = ext[okx]
        depth[idx] = best[okx]
        v = near[okx] - np.stack([px[okx], py[okx], pz[okx]], axis=1)
        # a heightfield has no overhang, so the outward normal never points down: a downward
        # direction to the nearest probe is the sampling of a lower floor past the cliff
        v[:, 2] = np.maximum(v[:, 2], 0.0)
        n[idx] = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-30)
        plane_ok[idx] = True
    col, z, depth, n = col[plane_ok], z[plane_ok], depth[plane_ok], n[plane_ok]
    x = np.stack([X[col], Y[col], z], axis=1)
    if clip_lo is not None:
        inside = np.all((x >= np.asarray(clip_lo)) & (x <= np.asarray(clip_hi)), axis=1)
        x, n, depth = x[inside], n[inside], depth[inside]
    return np.ascontiguousarray(x), np.ascontiguousarray(n), np.ascontiguousarray(depth)


def terrain_of(b, scene):
    """(H [m], cell [m], origin (x, y, z) [m]) for a scene boundary of type "terrain"."""
    if b.file:
        p = Path(b.file)
        if not p.is_absolute():
            p = Path(scene.base_dir or ".") / p
        H = load_heightfield(p, b.vertical_scale)
        return H, b.cell_size, tuple(b.origin)
    H, _, _ = volcano_heightfield(b.size, b.cell_size, b.height, b.radius, b.crater_radius, b.crater_depth,
                                  b.vent_radius, b.vent_depth)
    return H, b.cell_size, tuple(b.origin)


def depth_below(H, cell, origin, pts, reach):
    """Distance [m] of points below the heightfield surface to that surface (true distance, probed
    on a stencil of columns r0/2 apart within ``reach`` [m]; capped at ``reach``); 0 above it.
    A point r0/3 inside a vertical cliff is 0.33 r0 deep here, while z - H would call it far below."""
    ox, oy, oz = (float(c) for c in origin)
    px, py, pz = pts[:, 0], pts[:, 1], pts[:, 2]
    h0 = oz + bilinear(H, cell, px - ox, py - oy)[0]
    best = np.where(pz < h0, np.minimum(h0 - pz, reach), 0.0)
    step = 0.25 * reach
    m = 4
    for a in range(-m, m + 1):
        for b in range(-m, m + 1):
            if a * a + b * b > m * m or (a == 0 and b == 0):
                continue
            dx, dy = a * step, b * step
            sz = oz + bilinear(H, cell, px + dx - ox, py + dy - oy)[0]
            d = np.sqrt(dx * dx + dy * dy + np.maximum(sz - pz, 0.0) ** 2)
            best = np.where(pz < h0, np.minimum(best, d), 0.0)
    return best
